//! One BARN run: the Jackal driven from the start to the goal in simulated time by the
//! navigation stack as serpd composes it.
//!
//! Every tick of the control loop (50 Hz): the lidar scans the simulator's world at the
//! scan rate, and each scan is folded into the occupancy grid
//! ([`OccupancyGrid::integrate_scan`]) and becomes the MPC's obstacle points (world frame,
//! as serpd's control loop transforms the perception feed's); the footprint-aware planner
//! ([`FootprintPlanner`], diff-drive: grid A* on the grid inflated by half the width plus
//! the profile's `plan_margin`) plans from the robot's pose to the goal at once, then every
//! `replan_period` and at the next scan whenever the map blocks the path ahead; the plan
//! goes to a [`SegmentTracker`], whose reference the [`Mpc`] tracks; local replanning
//! ([`Recovery`]) watches every tick. The vehicle is the simulator's plant (its actuator
//! limits, the exact diff-drive arc). The pose is the simulator's ground truth (perfect
//! localisation, no dead reckoning).
//!
//! The run ends reached when the robot is within [`GOAL_RADIUS`] of the goal, collided
//! when the simulator's footprint touches a post, and timed out at [`TIME_LIMIT`] — or when
//! the stack gives up (no path at the first plan or [`ABANDON_AFTER`] failed replans in a
//! row, ASE exhausted): the robot would stand there until the time limit.

use super::data::{Grid, Run};
use super::jackal::JackalProfile;
use super::posts;
use super::recovery::{Counts, Recovery, Verdict};
use super::score::{self, GOAL, START, START_HEADING};
use crate::rng::Rng;
use nalgebra::Vector2;
use serde::Serialize;
use serp_core::ase::failure::Sample;
use serp_core::closed_loop::Sensor;
use serp_core::distance_field::DistanceField;
use serp_core::footprint::Footprint;
use serp_core::global_path::OccupancyGrid;
use serp_core::guard::{self, MotionGuard};
use serp_core::hybrid_astar::{self, FootprintPlanner, HybridConfig, PathPoint};
use serp_core::kinematics::{Control, Pose};
use serp_core::mpc::{Mpc, RefPoint, StepInput};
use serp_core::reference::SegmentTracker;
use serp_sim::lidar::{Lidar, LidarConfig, Scan};
use serp_sim::vehicle::Vehicle;
use serp_sim::world::World;

/// A run succeeds within this distance of the goal [m].
pub const GOAL_RADIUS: f64 = 1.0;
/// Simulated time limit of a run [s].
pub const TIME_LIMIT: f64 = 100.0;
/// Failed replans in a row after which the goal is abandoned (serpd's navigator).
pub const ABANDON_AFTER: u32 = 3;
/// Largest start offset along x and y [m] and in heading [rad] of a run (seeded).
pub const START_JITTER: (f64, f64) = (0.05, 0.05);
/// The trajectory is recorded every this many control ticks (25 Hz at 50 Hz).
const RECORD_EVERY: usize = 2;
/// Most points of a planned path.
const MAX_PATH_POINTS: usize = 4096;
/// The map: its lower-left corner [m] and size [m], the grid with margin all round.
const MAP_ORIGIN: (f64, f64) = (-8.0, -1.0);
const MAP_SIZE: (f64, f64) = (12.0, 18.0);

/// What to run: a world, the run's index and the seed of the run's draws.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct RunSpec {
    /// World index.
    pub world: usize,
    /// Run index on that world.
    pub run: usize,
    /// Seed of the start jitter and the lidar noise.
    pub seed: u64,
}

/// One pose of a trajectory: time [s], x [m], y [m], heading [rad].
pub type TrajectoryPoint = [f64; 4];

/// The run's outcome.
#[derive(Clone, Debug, Serialize)]
pub struct Outcome {
    /// The results line.
    #[serde(flatten)]
    pub run: Run,
    /// Run index on the world.
    pub index: usize,
    /// The ground-truth trajectory (every [`RECORD_EVERY`] ticks, and the last pose).
    #[serde(skip)]
    pub trajectory: Vec<TrajectoryPoint>,
    /// Local replanning's failures, epochs and verified episodes.
    pub ase: Counts,
    /// Global plans made and how many failed.
    pub plans: usize,
    /// See [`Outcome::plans`].
    pub plan_failures: usize,
    /// Control ticks whose command the motion guard refused (the robot braked instead).
    pub guard_stops: usize,
    /// Least distance from the footprint to a post over the run [m] (simulator geometry).
    pub min_clearance: f64,
    /// Why the stack gave up, if it did.
    pub gave_up: Option<String>,
    /// Wall time of the run [s].
    pub wall_s: f64,
}

/// How a run ended.
enum End {
    Reached,
    Collided,
    TimedOut,
    GaveUp(String),
}

/// The simulated robot and its stack.
struct Stack {
    world: World,
    vehicle: Vehicle,
    footprint: Footprint,
    lidar: Lidar,
    scan: Scan,
    /// The latest scan's returns: robot frame, then world frame [m].
    points: Vec<Vector2<f64>>,
    seen: Vec<Vector2<f64>>,
    grid: OccupancyGrid,
    field: DistanceField,
    planner: FootprintPlanner,
    path: Vec<PathPoint>,
    tracker: Option<SegmentTracker>,
    mpc: Mpc,
    guard: MotionGuard,
    sensor: Sensor,
    reference: Vec<RefPoint>,
    recovery: Recovery,
    last_control: Control,
    profile: JackalProfile,
    plans: usize,
    plan_failures: usize,
    failures_in_row: u32,
    guard_stops: usize,
}

/// Drives one run of `grid` (optimal time `ot` [s]) with `profile`.
pub fn drive(grid: &Grid, ot: f64, profile: &JackalProfile, spec: RunSpec) -> Outcome {
    let began = std::time::Instant::now();
    let mut trajectory = Vec::new();
    let mut min_clearance = f64::INFINITY;
    let (end, time, counts, plans) = match Stack::new(grid, profile, spec) {
        Ok(mut stack) => {
            let (end, time) = stack.run(&mut trajectory, &mut min_clearance);
            let plans = (stack.plans, stack.plan_failures, stack.guard_stops);
            (end, time, stack.recovery.counts(), plans)
        }
        Err(e) => (End::GaveUp(e), 0.0, Counts::default(), (0, 0, 0)),
    };
    let success = matches!(end, End::Reached);
    let time_s = if matches!(end, End::GaveUp(_)) {
        TIME_LIMIT
    } else {
        time
    };
    Outcome {
        run: Run {
            world: spec.world,
            success,
            collided: matches!(end, End::Collided),
            timeout: matches!(end, End::TimedOut | End::GaveUp(_)),
            time_s,
            metric: score::score(success, time_s, ot),
        },
        index: spec.run,
        trajectory,
        ase: counts,
        plans: plans.0,
        plan_failures: plans.1,
        guard_stops: plans.2,
        min_clearance,
        gave_up: match end {
            End::GaveUp(why) => Some(why),
            _ => None,
        },
        wall_s: began.elapsed().as_secs_f64(),
    }
}

/// The start pose of a run: the benchmark's, offset by the seeded jitter.
pub fn start_pose(rng: &mut Rng) -> Pose {
    let (dxy, dtheta) = START_JITTER;
    Pose::new(
        START.x + rng.uniform(-dxy, dxy),
        START.y + rng.uniform(-dxy, dxy),
        START_HEADING + rng.uniform(-dtheta, dtheta),
    )
}

impl Stack {
    fn new(grid: &Grid, profile: &JackalProfile, spec: RunSpec) -> Result<Self, String> {
        let world = posts::world(grid).map_err(|e| format!("world: {e}"))?;
        let mut rng = Rng::keyed(&[spec.seed, spec.world as u64, spec.run as u64]);
        let start = start_pose(&mut rng);
        let lidar = Lidar::new(LidarConfig {
            seed: rng.next_u64(),
            ..profile.lidar
        })
        .map_err(|e| e.to_string())?;
        let cells = |extent: f64| (extent / profile.resolution).ceil() as usize;
        let map = OccupancyGrid::new(
            Vector2::new(MAP_ORIGIN.0, MAP_ORIGIN.1),
            profile.resolution,
            cells(MAP_SIZE.0),
            cells(MAP_SIZE.1),
        )
        .map_err(|e| format!("map: {e}"))?;
        let vehicle = &profile.vehicle;
        // Diff-drive: grid A* keeps half the width plus the margin clear, as serpd's
        // navigator's grown profile does.
        let mut config = HybridConfig::for_profile(vehicle);
        config.diff_margin = profile.params.plan_margin;
        let planner =
            FootprintPlanner::new(&map, vehicle, config).map_err(|e| format!("planner: {e}"))?;
        let robot = vehicle.robot_model().map_err(|e| e.to_string())?;
        let mpc = Mpc::new(robot, profile.params).map_err(|e| format!("MPC: {e}"))?;
        let recovery = Recovery::new(&mpc)?;
        let guard = MotionGuard::new(mpc.robot(), 1.0 / profile.control_rate, profile.lidar.rays);
        Ok(Stack {
            world,
            vehicle: Vehicle::new(*vehicle, start),
            footprint: vehicle.footprint().map_err(|e| e.to_string())?,
            scan: lidar.new_scan(),
            lidar,
            points: Vec::new(),
            seen: Vec::new(),
            field: DistanceField::new(&map),
            grid: map,
            planner,
            path: Vec::with_capacity(MAX_PATH_POINTS),
            tracker: None,
            sensor: Sensor::new(profile.params.max_points, profile.range),
            reference: vec![RefPoint::default(); mpc.reference_capacity()],
            mpc,
            guard,
            recovery,
            last_control: Control::default(),
            profile: *profile,
            plans: 0,
            plan_failures: 0,
            failures_in_row: 0,
            guard_stops: 0,
        })
    }

    /// Runs to the end, recording the trajectory and the least true clearance [m]; returns
    /// how it ended and when [s].
    fn run(
        &mut self,
        trajectory: &mut Vec<TrajectoryPoint>,
        min_clearance: &mut f64,
    ) -> (End, f64) {
        let dt = 1.0 / self.profile.control_rate;
        let scan_every = (self.profile.control_rate / self.profile.scan_rate)
            .round()
            .max(1.0) as usize;
        let plan_every = (self.profile.replan_period * self.profile.control_rate)
            .round()
            .max(1.0) as usize;
        let goal = Pose::new(GOAL.x, GOAL.y, 0.0);
        let mut tick = 0usize;
        loop {
            let t = tick as f64 * dt;
            let pose = self.vehicle.pose();
            if tick.is_multiple_of(RECORD_EVERY) {
                trajectory.push([t, pose.x, pose.y, pose.theta]);
            }
            *min_clearance = min_clearance.min(self.true_clearance(pose));
            if self.world.collides_footprint(&self.footprint, pose) {
                return self.finish(trajectory, End::Collided, t);
            }
            let to_goal = (pose.x - goal.x).hypot(pose.y - goal.y);
            if to_goal <= GOAL_RADIUS {
                return self.finish(trajectory, End::Reached, t);
            }
            if t >= TIME_LIMIT {
                return self.finish(trajectory, End::TimedOut, t);
            }
            let mut replan = tick.is_multiple_of(plan_every);
            if tick.is_multiple_of(scan_every) {
                self.sense(pose);
                replan |= self.blocked(pose);
            }
            if replan && let Err(why) = self.plan(pose) {
                return self.finish(trajectory, End::GaveUp(why), t);
            }
            let control = match self.decide(t, pose, to_goal) {
                Some(c) => c,
                None => return self.finish(trajectory, End::GaveUp("ASE gave up".into()), t),
            };
            let control = self.guarded(pose, control);
            self.vehicle.step(control, dt);
            self.last_control = control;
            tick += 1;
        }
    }

    /// Ends the run `end` at `t` [s], with the last pose in the trajectory.
    fn finish(&self, trajectory: &mut Vec<TrajectoryPoint>, end: End, t: f64) -> (End, f64) {
        let p = self.vehicle.pose();
        if trajectory.last().is_none_or(|last| last[0] < t) {
            trajectory.push([t, p.x, p.y, p.theta]);
        }
        (end, t)
    }

    /// Scans from `pose`, folds the scan into the map and keeps its world-frame points.
    fn sense(&mut self, pose: Pose) {
        self.lidar.scan(&self.world, pose, &mut self.scan);
        self.lidar.points(&self.scan, &mut self.points);
        self.grid
            .integrate_scan(pose, &self.points, self.profile.range);
        let (s, c) = pose.theta.sin_cos();
        self.seen.clear();
        self.seen.extend(
            self.points
                .iter()
                .map(|p| Vector2::new(pose.x + c * p.x - s * p.y, pose.y + s * p.x + c * p.y)),
        );
    }

    /// Whether the map now blocks the path ahead of `pose`: a path point nearer than the
    /// half-width the planner keeps clear (less a cell, so that noise at the edge does not
    /// count) to an occupied cell.
    fn blocked(&mut self, pose: Pose) -> bool {
        if self.path.is_empty() {
            return false;
        }
        self.field.update(&self.grid);
        let here = Vector2::new(pose.x, pose.y);
        let distance = |p: &PathPoint| (Vector2::new(p.pose.x, p.pose.y) - here).norm();
        let nearest = (0..self.path.len())
            .min_by(|&a, &b| distance(&self.path[a]).total_cmp(&distance(&self.path[b])))
            .unwrap_or(0);
        let half_width = 0.5 * self.profile.vehicle.width;
        let limit = half_width + self.profile.params.plan_margin - self.profile.resolution;
        self.path[nearest..].iter().any(|p| {
            let cell = self.grid.world_to_cell(Vector2::new(p.pose.x, p.pose.y));
            cell.and_then(|c| self.field.distance(c))
                .is_some_and(|d| d < limit)
        })
    }

    /// Plans from `pose` to the goal; `Err` when the goal is given up as serpd's navigator
    /// would (the first plan failed, or [`ABANDON_AFTER`] in a row). A failed plan drops
    /// the path: the robot holds.
    fn plan(&mut self, pose: Pose) -> Result<(), String> {
        self.plans += 1;
        let goal = hybrid_astar::Goal {
            position: GOAL,
            heading: None,
        };
        let planned = self
            .planner
            .plan(&self.grid, pose, goal, &mut self.path)
            .map_err(|e| e.to_string())
            .and_then(|_| SegmentTracker::new(&self.path).map_err(|e| e.to_string()));
        match planned {
            Ok(tracker) => {
                self.tracker = Some(tracker);
                self.failures_in_row = 0;
                Ok(())
            }
            Err(why) => {
                self.plan_failures += 1;
                self.failures_in_row += 1;
                let first = self.plans == self.plan_failures;
                self.tracker = None;
                self.path.clear();
                if first || self.failures_in_row >= ABANDON_AFTER {
                    Err(format!("no global path: {why}"))
                } else {
                    Ok(())
                }
            }
        }
    }

    /// This tick's command at `pose` and time `t` [s]; none when ASE gives up.
    fn decide(&mut self, t: f64, pose: Pose, to_goal: f64) -> Option<Control> {
        let stop = self.mpc.robot().stop_command(self.last_control);
        let (footprint, seen) = (&self.footprint, &self.seen);
        let clearance = |p: Pose| guard::clearance(footprint, seen, p);
        let params = serp_core::ase::Tunables::of(self.mpc.params());
        if let Some(reverse) = self.recovery.backing_up(t, pose, clearance, params) {
            return Some(reverse);
        }
        let Some(tracker) = self.tracker.as_mut() else {
            return Some(stop);
        };
        let speed = self.vehicle.actual().v;
        let dt = self.mpc.params().dt;
        let decel = 0.5 * self.mpc.robot().max_accel;
        tracker.reference(
            pose,
            speed,
            self.profile.ref_speed,
            decel,
            dt,
            &mut self.reference,
        );
        let obstacles = self.sensor.sense(pose, &self.seen);
        let input = StepInput {
            pose,
            last_control: self.last_control,
            reference: &self.reference,
            obstacles,
        };
        let control = match self.mpc.step(&input) {
            Ok(plan) => plan.control,
            Err(e) => e.stop,
        };
        let sample = Sample {
            time: t,
            pose,
            speed,
            command: control,
            clearance: guard::clearance(&self.footprint, &self.seen, pose),
            obstacles: &self.seen,
            goal_distance: Some(to_goal),
            target_seen: None,
            loss: None,
        };
        let goal = Pose::new(GOAL.x, GOAL.y, pose.theta);
        match self.recovery.observe(&sample, &mut self.mpc, goal) {
            Verdict::Drive => Some(control),
            Verdict::Command(c) => Some(c),
            Verdict::GiveUp => None,
        }
    }

    /// `control`, or braking when the motion guard refuses it against the latest scan.
    fn guarded(&mut self, pose: Pose, control: Control) -> Control {
        match self
            .guard
            .check(pose, self.vehicle.actual(), control, &self.seen)
        {
            Ok(()) => control,
            Err(_) => {
                self.guard_stops += 1;
                self.mpc.robot().stop_command(self.last_control)
            }
        }
    }

    /// Least distance from the footprint at `pose` to a post [m] (0 in contact).
    fn true_clearance(&self, pose: Pose) -> f64 {
        self.world
            .posts()
            .iter()
            .map(|p| (self.footprint.signed_distance(pose, p.centre) - p.radius).max(0.0))
            .fold(f64::INFINITY, f64::min)
    }
}
