//! The motion guard: the last check of a command before it goes to the base.
//!
//! The MPC keeps its clearance on a linearised model and may trade it for tracking when its
//! QP has no feasible plan (the exact-penalty slack). Its linearisation is poorest where the
//! footprint turns near an obstacle: a rectangle spinning on the spot beside a post sweeps
//! its corner into it faster than the first-order model predicts. The guard does not trust
//! the plan: it checks the motion a command commits the robot to — the command held for one
//! control period, then braking at the robot's limits to a standstill — on the exact model
//! against the perceived points, and refuses the command when that motion brings the
//! footprint closer than [`GUARD_FLOOR`] (or, already inside it, any closer than it is).
//!
//! Refused, the robot brakes ([`RobotModel::stop_command`]). The check is inductive: a
//! command passes only if braking after it is clear, so braking one period later follows a
//! motion already checked. That holds as far as the base follows commands at the model's
//! limits and the obstacles stand still; it is a last line behind the planner, not a
//! planner.

use crate::footprint::Footprint;
use crate::kinematics::{Control, Pose};
use crate::mpc::RobotModel;
use nalgebra::Vector2;

/// Least clearance [m] a guarded motion keeps between the footprint and a perceived point:
/// the least `d_min` the MPC accepts (its table's lower bound), so a plan that keeps its
/// d_min is never refused.
pub const GUARD_FLOOR: f64 = 0.02;

/// Time step of the checked motion [s].
const SAMPLE: f64 = 0.01;

/// Slack [m] below the current clearance that a robot already inside the floor may lose
/// without being refused: rounding only. Both clearances are measured on the same points,
/// so range noise is common to them and cancels.
const ROUNDING: f64 = 1e-6;

/// Why a command was refused: the motion it commits to comes too close.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refusal {
    /// Clearance of the footprint now [m].
    pub now: f64,
    /// Clearance at the first checked instant that broke the limit [m].
    pub least: f64,
    /// When that instant comes, from now [s].
    pub after: f64,
}

/// Checks commands against the motion they commit the robot to (see the module doc).
/// Sized at construction: a check given at most `max_points` points allocates nothing.
#[derive(Clone, Debug)]
pub struct MotionGuard {
    robot: RobotModel,
    /// Control period: how long a command is held before the next one [s].
    period: f64,
    /// The checked motion: poses at `SAMPLE` intervals, and the farthest any footprint
    /// point can move between a pose and the next [m].
    poses: Vec<(Pose, f64)>,
    /// Most samples of a checked motion (a full stop from the limits, and a period).
    samples: usize,
    /// The perceived points within reach of the motion.
    near: Vec<Vector2<f64>>,
}

impl MotionGuard {
    /// A guard for `robot` driven with a new command every `period` [s], checking against
    /// up to `max_points` perceived points without allocating.
    pub fn new(robot: &RobotModel, period: f64, max_points: usize) -> Self {
        let braking = robot.max_speed / robot.max_accel + robot.max_steer / robot.max_steer_rate;
        let samples = ((period + braking) / SAMPLE).ceil() as usize + 2;
        MotionGuard {
            robot: robot.clone(),
            period,
            poses: Vec::with_capacity(samples),
            samples,
            near: Vec::with_capacity(max_points),
        }
    }

    /// Admits `command` at `pose`, the base last commanded `last`, with the perceived world
    /// `points` [m] around it; `Err` names the clearance that refuses it.
    pub fn check(
        &mut self,
        pose: Pose,
        last: Control,
        command: Control,
        points: &[Vector2<f64>],
    ) -> Result<(), Refusal> {
        let now = clearance(&self.robot.footprint, points, pose);
        let limit = GUARD_FLOOR.min(now - ROUNDING);
        let reach =
            self.roll_out(pose, last, command) + self.robot.footprint.circumradius() + limit;
        self.near.clear();
        let origin = Vector2::new(pose.x, pose.y);
        self.near
            .extend(points.iter().filter(|p| (*p - origin).norm() <= reach));
        self.first_below(limit)
            .map_or(Ok(()), |(least, after)| Err(Refusal { now, least, after }))
    }

    /// Samples the committed motion into `poses`; returns how far from `pose` any footprint
    /// point's reference may get [m] (add the circumradius for the footprint's reach).
    fn roll_out(&mut self, pose: Pose, last: Control, command: Control) -> f64 {
        let r = &self.robot;
        let radius = r.footprint.circumradius();
        let hold = ((self.period / SAMPLE).round() as usize).max(1);
        let mut u = clamp(r, last);
        let (mut s, mut farthest) = (pose, 0.0f64);
        self.poses.clear();
        while self.poses.len() + 1 < self.samples {
            let holding = self.poses.len() < hold;
            let target = if holding {
                clamp(r, command)
            } else {
                r.stop_command(u) // a car holds its steering, a diff-drive base stops turning
            };
            if !holding && u == target {
                break;
            }
            u = approach(r, u, target);
            let next = r.kinematics.step(s, u, SAMPLE);
            let moved = (next.x - s.x).hypot(next.y - s.y) + radius * (next.theta - s.theta).abs();
            self.poses.push((s, moved));
            farthest = farthest.max((next.x - pose.x).hypot(next.y - pose.y));
            s = next;
        }
        self.poses.push((s, 0.0));
        farthest
    }

    /// The first sampled pose whose clearance is below `limit`, with its clearance and time
    /// [s]. Skips poses the footprint cannot reach the limit by (its clearance falls by at
    /// most the distance its points move).
    fn first_below(&self, limit: f64) -> Option<(f64, f64)> {
        let footprint = &self.robot.footprint;
        let n = self.poses.len();
        let mut i = 0;
        while i < n {
            let c = clearance(footprint, &self.near, self.poses[i].0);
            if c < limit {
                return Some((c, i as f64 * SAMPLE));
            }
            let (mut budget, mut j) = (c - limit, i);
            while j + 1 < n && self.poses[j].1 < budget {
                budget -= self.poses[j].1;
                j += 1;
            }
            i = j + 1;
        }
        None
    }
}

/// Smallest signed distance [m] from `footprint` at `pose` to `points` (∞ without points).
pub fn clearance(footprint: &Footprint, points: &[Vector2<f64>], pose: Pose) -> f64 {
    points
        .iter()
        .map(|p| footprint.signed_distance(pose, *p))
        .fold(f64::INFINITY, f64::min)
}

/// `u` moved toward `target` by at most one sample's worth of the rate limits.
fn approach(r: &RobotModel, u: Control, target: Control) -> Control {
    let toward = |from: f64, to: f64, rate: f64| from + (to - from).clamp(-rate, rate);
    Control {
        v: toward(u.v, target.v, r.max_accel * SAMPLE),
        steer: toward(u.steer, target.steer, r.max_steer_rate * SAMPLE),
    }
}

/// `u` within the robot's speed and steering limits.
fn clamp(r: &RobotModel, u: Control) -> Control {
    Control {
        v: u.v.clamp(-r.max_speed, r.max_speed),
        steer: u.steer.clamp(-r.max_steer, r.max_steer),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Kinematics;
    use crate::test_rng::Rng;

    /// A Clearpath Jackal as the BARN runs model it.
    fn jackal() -> RobotModel {
        RobotModel {
            kinematics: Kinematics::DiffDrive,
            footprint: Footprint::rectangle(0.508, 0.43, 0.254).unwrap(),
            max_speed: 2.0,
            max_steer: 2.0,
            max_accel: 2.0,
            max_steer_rate: 6.0,
        }
    }

    fn hunter() -> RobotModel {
        crate::vehicle::VehicleProfile::hunter2()
            .robot_model()
            .unwrap()
    }

    fn go(v: f64, steer: f64) -> Control {
        Control { v, steer }
    }

    #[test]
    fn driving_at_a_wall_is_refused_once_the_braking_distance_reaches_the_floor() {
        // Closed form: held at 1 m/s for a period, then braking at 1 m/s² covers
        // v·period + v²/(2a) = 0.02 + 0.5 m (the sampled ramp brakes a little sooner).
        let robot = hunter();
        let front = 0.98 - 0.165;
        let travel = 0.02 + 0.5;
        let mut guard = MotionGuard::new(&robot, 0.02, 64);
        let at = |gap: f64| vec![Vector2::new(front + travel + GUARD_FLOOR + gap, 0.0)];
        let (pose, v) = (Pose::new(0.0, 0.0, 0.0), go(1.0, 0.0));
        assert_eq!(guard.check(pose, v, v, &at(0.01)), Ok(()));
        let refusal = guard.check(pose, v, v, &at(-0.02)).unwrap_err();
        assert!(
            refusal.least < GUARD_FLOOR && refusal.now > 0.5,
            "{refusal:?}"
        );
        // The stop comes at 1.02 s; the last centimetres of it are the slowest.
        assert!(refusal.after > 0.6 && refusal.after < 1.02, "{refusal:?}");
        // Braking at once is the motion every admitted command ends in: it is admitted.
        let stop = robot.stop_command(v);
        assert_eq!(guard.check(pose, v, stop, &at(-0.02)), Ok(()));
    }

    #[test]
    fn a_jackal_spinning_beside_a_post_is_refused_and_driving_past_is_not() {
        // The BARN world 280 contact: facing +y, a post of 7.5 cm radius 7 cm from the
        // right side near the rear; a left spin swings the rear-right corner into it.
        let robot = jackal();
        let mut guard = MotionGuard::new(&robot, 0.02, 64);
        let pose = Pose::new(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        // The post's surface, sampled as a lidar sees it (points on its near side).
        let centre = Vector2::new(0.215 + 0.07 + 0.075, -0.12);
        let post: Vec<_> = (0..12)
            .map(|k| {
                let a = std::f64::consts::PI * (0.5 + k as f64 / 11.0);
                centre + 0.075 * Vector2::new(a.cos(), a.sin())
            })
            .collect();
        let now = clearance(&robot.footprint, &post, pose);
        assert!((now - 0.07).abs() < 0.005, "{now}");
        let spinning = go(0.0, 2.0);
        let refusal = guard.check(pose, spinning, spinning, &post).unwrap_err();
        assert!(refusal.least < GUARD_FLOOR, "{refusal:?}");
        let (still, ahead) = (go(0.0, 0.0), go(1.0, 0.0));
        assert_eq!(guard.check(pose, still, ahead, &post), Ok(()));
        assert_eq!(guard.check(pose, still, go(0.0, -2.0), &post), Ok(()));
    }

    #[test]
    fn inside_the_floor_the_robot_may_move_away_but_not_closer() {
        let robot = hunter();
        let mut guard = MotionGuard::new(&robot, 0.02, 64);
        let front = 0.98 - 0.165;
        let wall: Vec<_> = (-10..=10)
            .map(|k| Vector2::new(front + 0.01, 0.05 * k as f64))
            .collect();
        let pose = Pose::new(0.0, 0.0, 0.0);
        let still = go(0.0, 0.0);
        assert_eq!(guard.check(pose, still, go(-0.5, 0.0), &wall), Ok(()));
        assert_eq!(guard.check(pose, still, still, &wall), Ok(()));
        let creeping = go(0.3, 0.0);
        assert!(guard.check(pose, creeping, creeping, &wall).is_err());
    }

    #[test]
    fn skipping_poses_finds_what_checking_every_pose_finds() {
        let mut rng = Rng(7);
        for robot in [jackal(), hunter()] {
            let mut guard = MotionGuard::new(&robot, 0.02, 64);
            let (mut refused, mut admitted) = (0, 0);
            for _ in 0..300 {
                let points: Vec<_> = (0..20)
                    .map(|_| Vector2::new(rng.uniform(-2.0, 2.0), rng.uniform(-2.0, 2.0)))
                    .collect();
                let pose = Pose::new(0.0, 0.0, rng.uniform(-3.0, 3.0));
                let u = |rng: &mut Rng| {
                    go(
                        rng.uniform(-robot.max_speed, robot.max_speed),
                        rng.uniform(-robot.max_steer, robot.max_steer),
                    )
                };
                let (last, command) = (u(&mut rng), u(&mut rng));
                let got = guard.check(pose, last, command, &points);
                let now = clearance(&robot.footprint, &points, pose);
                let limit = GUARD_FLOOR.min(now - ROUNDING);
                let brute = guard
                    .poses
                    .iter()
                    .position(|(p, _)| clearance(&robot.footprint, &points, *p) < limit);
                assert_eq!(got.is_err(), brute.is_some(), "{got:?} {brute:?}");
                if let (Err(r), Some(i)) = (got, brute) {
                    assert!((r.after - i as f64 * SAMPLE).abs() < 1e-9, "{r:?} {i}");
                }
                refused += usize::from(got.is_err());
                admitted += usize::from(got.is_ok());
            }
            assert!(
                refused > 30 && admitted > 30,
                "{refused} refused, {admitted} admitted"
            );
        }
    }
}
