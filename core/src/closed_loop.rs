//! Closed-loop evaluation of the MPC on the exact nonlinear model: the robot drives, sensing
//! only the obstacle points within range, until it reaches the goal, collides or runs out of
//! steps. Used by the `closed_loop` example, the acceptance tests and (later) ASE's retries.

use crate::footprint::Footprint;
use crate::kinematics::{Control, Pose};
use crate::mpc::{ConfigError, Mpc, RefPoint, RobotModel, StepError, StepInput};
use crate::params::PlannerParams;
use crate::reference::{PathError, PathTracker};
use nalgebra::Vector2;
use serde::Serialize;
use std::fmt;
use std::ops::ControlFlow;
use std::time::Instant;

/// A navigation problem: a robot, where it starts and must go, the path to follow, obstacles.
#[derive(Clone, Debug)]
pub struct Scenario {
    /// Vehicle model.
    pub robot: RobotModel,
    /// Start pose.
    pub start: Pose,
    /// Goal pose (reached when the position is within `goal_tolerance`).
    pub goal: Pose,
    /// Global path to follow [m].
    pub path: Vec<Vector2<f64>>,
    /// Cruise speed along the path [m/s].
    pub ref_speed: f64,
    /// Obstacle points in the world frame [m].
    pub obstacles: Vec<Vector2<f64>>,
    /// Planner parameters (horizon, dt, weights …).
    pub params: PlannerParams,
    /// Step cap.
    pub max_steps: usize,
    /// Goal radius [m].
    pub goal_tolerance: f64,
    /// Obstacle points farther than this from the robot are not seen [m].
    pub sensing_range: f64,
}

/// One closed-loop step, as the example prints it.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct StepRecord {
    /// Time at the start of the step [s].
    pub t: f64,
    /// Pose at the start of the step [x m, y m, θ rad].
    pub state: [f64; 3],
    /// Command applied [v m/s, δ rad or ω rad/s].
    pub control: [f64; 2],
    /// Wall time of the MPC tick [ms].
    pub solve_ms: f64,
    /// The reference's detour round an obstacle on it [m, + left] (see `Plan::detour`).
    pub detour: f64,
}

/// Distribution of MPC tick times [ms].
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Timing {
    /// Median.
    pub median: f64,
    /// 99th percentile.
    pub p99: f64,
    /// Maximum.
    pub max: f64,
}

impl Timing {
    /// Median, 99th percentile (nearest rank) and maximum of `times` (sorted in place);
    /// all zero for no samples.
    pub fn of(times: &mut [f64]) -> Timing {
        if times.is_empty() {
            return Timing::default();
        }
        times.sort_by(f64::total_cmp);
        let at = |q: f64| times[((times.len() - 1) as f64 * q).round() as usize];
        Timing {
            median: at(0.5),
            p99: at(0.99),
            max: times[times.len() - 1],
        }
    }
}

/// Outcome of a run.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Summary {
    /// Ended within `goal_tolerance` of the goal.
    pub reached: bool,
    /// The footprint touched an obstacle point at some step.
    pub collided: bool,
    /// Steps driven.
    pub steps: usize,
    /// Smallest signed distance from any obstacle point to the footprint over the run [m].
    pub min_clearance: f64,
    /// Distance driven [m].
    pub path_length: f64,
    /// Tick times.
    pub solve_ms: Timing,
    /// Ticks whose solve failed (the robot was given the stop command).
    pub failed_ticks: usize,
}

/// The run could not start.
#[derive(Debug)]
pub enum RunError {
    /// The MPC could not be built.
    Config(ConfigError),
    /// The path is unusable.
    Path(PathError),
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunError::Config(e) => write!(f, "{e}"),
            RunError::Path(e) => write!(f, "path: {e}"),
        }
    }
}

impl std::error::Error for RunError {}

/// Runs the scenario, calling `on_step` after every step.
pub fn run(scenario: &Scenario, mut on_step: impl FnMut(&StepRecord)) -> Result<Summary, RunError> {
    run_until(scenario, |r| {
        on_step(r);
        ControlFlow::Continue(())
    })
}

/// Runs the scenario like [`run`], but stops as soon as `on_step` breaks (e.g. once a
/// failure detector fired: the rest of a failed attempt is not worth simulating). The step
/// that broke is still driven, so [`Summary::steps`] counts it.
pub fn run_until(
    scenario: &Scenario,
    mut on_step: impl FnMut(&StepRecord) -> ControlFlow<()>,
) -> Result<Summary, RunError> {
    let mut mpc = Mpc::new(scenario.robot.clone(), scenario.params).map_err(RunError::Config)?;
    let mut tracker = PathTracker::new(&scenario.path).map_err(RunError::Path)?;
    let mut sensor = Sensor::new(scenario.params.max_points, scenario.sensing_range);
    let mut reference = vec![RefPoint::default(); mpc.reference_capacity()];
    let mut times = Vec::with_capacity(scenario.max_steps);
    let fp = &scenario.robot.footprint;
    let (dt, decel) = (scenario.params.dt, 0.5 * scenario.robot.max_accel);
    let mut pose = scenario.start;
    let mut control = Control::default();
    let mut summary = Summary {
        reached: false,
        collided: false,
        steps: 0,
        min_clearance: clearance(fp, pose, &scenario.obstacles),
        path_length: 0.0,
        solve_ms: Timing::default(),
        failed_ticks: 0,
    };
    for step in 0..scenario.max_steps {
        if goal_distance(pose, scenario.goal) <= scenario.goal_tolerance {
            summary.reached = true;
            break;
        }
        tracker.reference(pose, scenario.ref_speed, decel, dt, &mut reference);
        let seen = sensor.sense(pose, &scenario.obstacles);
        let input = StepInput {
            pose,
            last_control: control,
            reference: &reference,
            obstacles: seen,
        };
        let began = Instant::now();
        let result = mpc.step(&input).map(|plan| (plan.control, plan.detour));
        let solve_ms = began.elapsed().as_secs_f64() * 1e3;
        times.push(solve_ms);
        let detour;
        (control, detour) = result.unwrap_or_else(|e: StepError| {
            summary.failed_ticks += 1;
            (e.stop, 0.0)
        });
        let flow = on_step(&StepRecord {
            t: step as f64 * dt,
            state: [pose.x, pose.y, pose.theta],
            control: [control.v, control.steer],
            solve_ms,
            detour,
        });
        let next = scenario.robot.kinematics.step(pose, control, dt);
        summary.path_length += (next.x - pose.x).hypot(next.y - pose.y);
        pose = next;
        summary.steps = step + 1;
        let c = clearance(fp, pose, &scenario.obstacles);
        summary.min_clearance = summary.min_clearance.min(c);
        summary.collided |= c <= 0.0;
        if flow.is_break() {
            break;
        }
    }
    summary.reached |= goal_distance(pose, scenario.goal) <= scenario.goal_tolerance;
    summary.solve_ms = Timing::of(&mut times);
    Ok(summary)
}

fn goal_distance(pose: Pose, goal: Pose) -> f64 {
    (pose.x - goal.x).hypot(pose.y - goal.y)
}

fn clearance(fp: &Footprint, pose: Pose, obstacles: &[Vector2<f64>]) -> f64 {
    obstacles
        .iter()
        .map(|p| fp.signed_distance(pose, *p))
        .fold(f64::INFINITY, f64::min)
}

/// A lidar-like view of the obstacle points: of the points within range, the nearest in each
/// of `bins` equal angular sectors around the robot (what a scan with that many beams keeps).
/// Buffers are sized at construction.
pub struct Sensor {
    range: f64,
    nearest: Vec<Option<(f64, Vector2<f64>)>>,
    seen: Vec<Vector2<f64>>,
}

impl Sensor {
    /// A sensor keeping at most `bins` points within `range` [m].
    pub fn new(bins: usize, range: f64) -> Self {
        Sensor {
            range,
            nearest: vec![None; bins],
            seen: Vec::with_capacity(bins),
        }
    }

    /// The points seen from `pose`: at most one per angular sector, the nearest.
    pub fn sense(&mut self, pose: Pose, obstacles: &[Vector2<f64>]) -> &[Vector2<f64>] {
        self.nearest.iter_mut().for_each(|b| *b = None);
        let last = self.nearest.len() - 1;
        let bins = self.nearest.len() as f64;
        for p in obstacles {
            let (dx, dy) = (p.x - pose.x, p.y - pose.y);
            let r = dx.hypot(dy);
            if r > self.range {
                continue;
            }
            let sector =
                ((dy.atan2(dx) + std::f64::consts::PI) / std::f64::consts::TAU * bins) as usize;
            let slot = &mut self.nearest[sector.min(last)];
            if slot.is_none_or(|(best, _)| r < best) {
                *slot = Some((r, *p));
            }
        }
        self.seen.clear();
        self.seen
            .extend(self.nearest.iter().flatten().map(|(_, p)| *p));
        &self.seen
    }
}
