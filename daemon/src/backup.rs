//! Backing up before a retry.
//!
//! A stall in front of a gap barely wider than the robot is often geometric: a car-like
//! robot that arrives 0.2 m off the gap's centre line, or turned across it, cannot shift
//! sideways in the last decimetre, whatever its cost weights, and its MPC (a few seconds of
//! horizon, no reversing manoeuvres) will not plan the way back. So after a stall or a near
//! collision the retry starts with a reverse of `ASE_BACKUP_DIST` at [`SPEED`]: the new
//! parameters then get room to approach again.
//!
//! The reverse steers toward a point on the path behind the robot (pure pursuit, driven
//! backwards), so it ends back on the path's line and facing along it: an MPC that stalled
//! after turning into the gap (it creeps forward at full lock while the clearance constraint
//! holds it) would otherwise back out straight, still turned, and meet the gap turned again.
//! Without such a point (no path, or the path does not lead back behind the robot) it
//! reverses straight. The reverse ends early when going further back would bring the
//! footprint closer than `ASE_CLEAR_MIN` to something that is already nearer than where the
//! robot stands (an obstacle behind), or after a time limit (a robot that does not move).

use nalgebra::Vector2;
use serp_core::kinematics::{Control, Kinematics, Pose};

/// Reversing speed [m/s].
pub const SPEED: f64 = 0.2;

/// How far behind the robot, along its heading, the aim point must lie to be steered
/// toward [m]; nearer (or ahead) the reverse goes straight.
const AIM_BEHIND: f64 = 0.3;

/// Time allowed beyond `dist / SPEED` before the reverse gives up [s].
const SLACK: f64 = 2.0;

/// One reverse manoeuvre, started at the first tick it commands.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Backup {
    dist: f64,
    steering: Steering,
    start: Option<(f64, Pose)>,
}

/// What the reverse needs to know to steer: the motion model and the steering limit
/// (|δ| [rad] for a bicycle, |ω| [rad/s] for a diff-drive base).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Steering {
    /// Motion model.
    pub kinematics: Kinematics,
    /// Steering limit.
    pub max_steer: f64,
}

impl Steering {
    /// The steering that reverses from `pose` at [`SPEED`] along the arc through `aim`
    /// (world frame [m]): curvature 2·y/ℓ² for the point at lateral offset y [m] and
    /// distance ℓ [m] in the robot frame, clamped to the limit; 0 unless `aim` lies at
    /// least [`AIM_BEHIND`] behind.
    fn toward(&self, pose: Pose, aim: Vector2<f64>) -> f64 {
        let (s, c) = pose.theta.sin_cos();
        let (dx, dy) = (aim.x - pose.x, aim.y - pose.y);
        let (ahead, left) = (c * dx + s * dy, c * dy - s * dx);
        if ahead > -AIM_BEHIND || ahead.is_nan() {
            return 0.0;
        }
        // Driving backwards, the arc through the point turns the heading by −2y/ℓ² per
        // metre: the yaw rate at speed −SPEED.
        let yaw_rate = -2.0 * SPEED * left / (ahead * ahead + left * left);
        let steer = match self.kinematics {
            Kinematics::Bicycle { wheelbase } => (-yaw_rate * wheelbase / SPEED).atan(),
            Kinematics::DiffDrive => yaw_rate,
        };
        steer.clamp(-self.max_steer, self.max_steer)
    }
}

/// Why a reverse ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Ended {
    /// It reversed the whole distance [m].
    Done(f64),
    /// Something behind: it stopped after this distance [m].
    Blocked(f64),
    /// The time limit passed after this distance [m].
    Timeout(f64),
}

impl std::fmt::Display for Ended {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Ended::Done(d) => write!(f, "reversing {d:.2} m"),
            Ended::Blocked(d) => write!(f, "reversing {d:.2} m: blocked behind"),
            Ended::Timeout(d) => write!(f, "reversing {d:.2} m: time limit"),
        }
    }
}

impl Backup {
    /// A reverse of `dist` [m], steered as `steering` allows.
    pub fn new(dist: f64, steering: Steering) -> Self {
        Backup {
            dist,
            steering,
            start: None,
        }
    }

    /// The command at time `now` [s] and `pose`, where the footprint's clearance is `here`
    /// and `behind` a little further back [m], steering toward `aim` (a point on the path
    /// behind, world frame [m]) if given; `Err` once the reverse is over.
    pub fn command(
        &mut self,
        now: f64,
        pose: Pose,
        (here, behind): (f64, f64),
        clear_min: f64,
        aim: Option<Vector2<f64>>,
    ) -> Result<Control, Ended> {
        let (t0, p0) = *self.start.get_or_insert((now, pose));
        let moved = (pose.x - p0.x).hypot(pose.y - p0.y);
        if moved >= self.dist {
            return Err(Ended::Done(moved));
        }
        if behind < clear_min && behind < here {
            return Err(Ended::Blocked(moved));
        }
        if now - t0 > self.dist / SPEED + SLACK {
            return Err(Ended::Timeout(moved));
        }
        Ok(Control {
            v: -SPEED,
            steer: aim.map_or(0.0, |a| self.steering.toward(pose, a)),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const CLEAR: (f64, f64) = (1.0, 1.0);

    /// A Hunter 2.0's steering.
    const HUNTER: Steering = Steering {
        kinematics: Kinematics::Bicycle { wheelbase: 0.65 },
        max_steer: 0.461,
    };

    /// Reverses from `start` with `steering` toward `aim` on the exact model (50 Hz) until
    /// the backup ends; the final pose.
    fn reverse(steering: Steering, start: Pose, aim: Option<Vector2<f64>>) -> Pose {
        let mut b = Backup::new(1.0, steering);
        let (mut pose, mut t) = (start, 0.0);
        while let Ok(u) = b.command(t, pose, CLEAR, 0.05, aim) {
            assert!(u.steer.abs() <= steering.max_steer);
            pose = steering.kinematics.step(pose, u, 0.02);
            t += 0.02;
        }
        pose
    }

    #[test]
    fn it_backs_onto_the_path_and_along_it() {
        // Stalled at a gate on a path along y = 0, 5 cm to the left and turned 0.18 rad
        // (10°) left, as an MPC leaves a car-like robot that crept into a narrow gap.
        let stalled = Pose::new(5.0, 0.05, 0.18);
        let aim = Vector2::new(3.0, 0.0);
        let straight = reverse(HUNTER, stalled, None);
        assert!((straight.theta - 0.18).abs() < 1e-9, "{straight:?}");
        assert!(
            straight.y < -0.12,
            "straight back, it crosses the line: {straight:?}"
        );
        let diff = Steering {
            kinematics: Kinematics::DiffDrive,
            max_steer: 2.0,
        };
        for steering in [HUNTER, diff] {
            let end = reverse(steering, stalled, Some(aim));
            assert!(
                end.theta.abs() < 0.05 && end.y.abs() < 0.06,
                "{steering:?}: {end:?}"
            );
            assert!((3.9..4.1).contains(&end.x), "{end:?}");
        }
    }

    #[test]
    fn an_aim_ahead_or_beside_is_not_steered_toward() {
        let at = Pose::new(0.0, 0.0, 0.0);
        for aim in [(1.0, 0.5), (-0.1, 1.0), (0.0, -2.0)] {
            let mut b = Backup::new(1.0, HUNTER);
            let u = b.command(0.0, at, CLEAR, 0.05, Some(Vector2::new(aim.0, aim.1)));
            assert_eq!(u.map(|u| u.steer), Ok(0.0), "{aim:?}");
        }
        // Behind and to the left: reversing toward it turns the wheels left (the tail swings
        // left), up to the limit.
        let mut b = Backup::new(1.0, HUNTER);
        let u = b.command(0.0, at, CLEAR, 0.05, Some(Vector2::new(-0.5, 2.0)));
        assert_eq!(u.map(|u| u.steer), Ok(HUNTER.max_steer));
    }

    #[test]
    fn it_reverses_straight_until_the_distance_is_covered() {
        let mut b = Backup::new(1.0, HUNTER);
        let mut x = 5.0;
        let mut t = 0.0;
        loop {
            match b.command(t, Pose::new(x, 0.0, 0.0), CLEAR, 0.05, None) {
                Ok(c) => {
                    assert_eq!((c.v, c.steer), (-SPEED, 0.0));
                    x += c.v * 0.02;
                    t += 0.02;
                }
                Err(e) => {
                    assert!(
                        matches!(e, Ended::Done(d) if (1.0..1.01).contains(&d)),
                        "{e:?}"
                    );
                    break;
                }
            }
        }
        assert!((3.99..=4.0).contains(&x), "{x}");
    }

    #[test]
    fn something_behind_or_no_motion_ends_it_early() {
        let mut b = Backup::new(1.0, HUNTER);
        let at = Pose::new(0.0, 0.0, 0.0);
        assert!(
            b.command(0.0, at, (0.05, 0.2), 0.1, None).is_ok(),
            "nearer in front: go"
        );
        assert_eq!(
            b.command(0.1, at, (0.3, 0.04), 0.1, None),
            Err(Ended::Blocked(0.0))
        );
        // At a door frame (5 cm each side) reversing does not get closer: not blocked.
        let mut b = Backup::new(1.0, HUNTER);
        assert!(b.command(0.0, at, (0.05, 0.05), 0.1, None).is_ok());
        assert!(b.command(6.9, at, (0.05, 0.05), 0.1, None).is_ok());
        assert_eq!(
            b.command(7.1, at, (0.05, 0.05), 0.1, None),
            Err(Ended::Timeout(0.0))
        );
    }
}
