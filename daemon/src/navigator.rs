//! The navigator: keeps an occupancy grid of what the perception sees and plans the global
//! path to the active goal — at once when the goal changes, then every `replan_period` so
//! that the path follows the world (a box appears, a door closes).
//!
//! The planner is `serp_core::hybrid_astar`'s footprint-aware one: for a car-like robot
//! Hybrid-A* with the oriented footprint, forward and in reverse, to the goal's heading when
//! it has one; for diff-drive grid A* on the inflated grid. Its footprint is the vehicle's
//! grown by the clearance margin, the live parameter `NAV_MARGIN` (`[mpc] plan_margin`), on
//! every side ([`VehicleProfile::grown`]). The MPC keeps only d_min clear, so the robot may stand
//! nearer than the margin to an obstacle (it stopped beside a box): a start the grown
//! footprint collides at is planned for with the exact footprint by a second planner
//! (car-like only; it doubles the planner's memory), and one the exact footprint collides at
//! (the robot within a cell of a wall: the grid cannot tell) with the footprint less the
//! grid's quantisation.
//!
//! ASE on the global layer ([`serp_core::ase::margin`]): when the goal is in collision or
//! there is no way through with the margin in force, the margin is lowered step by step down
//! to its 1 cm floor and the goal planned again; the first margin that gives a path is put in
//! force (`NAV_MARGIN` shows it), reported as an episode of the global layer in the ASE log
//! and as STATUSTEXT, and the configured margin comes back with the next goal. The
//! path goes to the control loop as a [`SegmentTracker`], which drives its forward and
//! reverse stretches one after the other.
//!
//! It runs beside the control loop, not in it: planning takes milliseconds and allocates the
//! path tracker, which the loop then takes over by swapping ([`crate::state::PathMailbox`]).
//!
//! A goal whose first plan fails is refused at once, with the reason
//! ([`crate::nav_outcome::plan_reason`]: off the map, in an obstacle, no way through, …); one
//! that had a path is abandoned after [`ABANDON_AFTER`] failed replans in a row (the world
//! closed the way). Either way the delivery tells the control loop, which ends the goal.

use crate::config::MapConfig;
use crate::events::Severity;
use crate::nav_outcome::{Outcome, Reason, plan_reason};
use crate::recovery::EpisodeReport;
use crate::state::{ActiveGoal, Goal, Shared};
use nalgebra::Vector2;
use serp_core::ase::{MarginLadder, Tunables};
use serp_core::global_path::{ConfigError, OccupancyGrid};
use serp_core::hybrid_astar::{self, FootprintPlanner, HybridConfig, HybridError, PathPoint};
use serp_core::kinematics::{Kinematics, Pose};
use serp_core::params::ParamId;
use serp_core::reference::{PathError, SegmentTracker};
use serp_core::vehicle::VehicleProfile;
use serp_hal::perception::MAX_POINTS;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;
use tokio::time::{Instant, MissedTickBehavior, interval};
use tracing::warn;

/// How often new scans are folded into the grid.
const SCAN_PERIOD: Duration = Duration::from_millis(100);
/// Most points of one planned path (they are at most a grid cell apart).
const MAX_PATH_POINTS: usize = 4096;
/// Failed replans in a row after which a goal that had a path is abandoned.
pub const ABANDON_AFTER: u32 = 3;

/// The navigator's state.
pub struct Navigator {
    shared: Arc<Shared>,
    grid: OccupancyGrid,
    vehicle: VehicleProfile,
    /// The clearance margin the planner is set up for [m].
    margin: f64,
    /// The margin before ASE lowered it for the current goal [m]; put back at the next goal.
    lowered_from: Option<f64>,
    planner: FootprintPlanner,
    /// The planner for the exact footprint, for starts within the margin of an obstacle.
    exact: Option<FootprintPlanner>,
    path: Vec<PathPoint>,
    points: Vec<Vector2<f64>>,
    range: f64,
    replan_period: Duration,
    goal: watch::Receiver<ActiveGoal>,
    last_scan: Option<(u32, Instant)>,
    /// The current goal's planning so far.
    progress: Progress,
}

/// How planning for the current goal went.
#[derive(Clone, Copy, Debug, Default)]
struct Progress {
    /// A path was delivered.
    delivered: bool,
    /// Failed plans in a row.
    failures: u32,
    /// The last failure's reason (reported once per kind).
    last_error: Option<Reason>,
    /// The goal was given up: no more planning for it.
    given_up: bool,
}

impl Navigator {
    /// A navigator on the grid `map` for `vehicle`, ignoring scan points beyond `range` [m].
    pub fn new(
        shared: Arc<Shared>,
        map: &MapConfig,
        vehicle: &VehicleProfile,
        range: f64,
        replan_period: f64,
    ) -> Result<Self, ConfigError> {
        let cells = |extent: f64| (extent / map.resolution).ceil() as usize;
        let origin = Vector2::new(map.origin[0], map.origin[1]);
        let grid = OccupancyGrid::new(
            origin,
            map.resolution,
            cells(map.size[0]),
            cells(map.size[1]),
        )?;
        let margin = shared.params.get().plan_margin;
        let profile = vehicle.grown(margin);
        let mut config = HybridConfig::for_profile(vehicle);
        config.diff_margin = 0.0; // the profile is grown already
        let planner = FootprintPlanner::new(&grid, &profile, config)?;
        let exact = match vehicle.kinematics {
            Kinematics::Bicycle { .. } if profile != *vehicle => {
                Some(FootprintPlanner::new(&grid, vehicle, config)?)
            }
            _ => None,
        };
        let goal = shared.active_goal.subscribe();
        Ok(Navigator {
            shared,
            grid,
            vehicle: *vehicle,
            margin,
            lowered_from: None,
            planner,
            exact,
            path: Vec::with_capacity(MAX_PATH_POINTS),
            points: Vec::with_capacity(MAX_POINTS),
            range,
            replan_period: Duration::from_secs_f64(replan_period),
            goal,
            last_scan: None,
            progress: Progress::default(),
        })
    }

    /// Runs until `stop` turns true (or its sender is gone).
    pub async fn run(mut self, mut stop: watch::Receiver<bool>) {
        let mut scans = interval(SCAN_PERIOD);
        scans.set_missed_tick_behavior(MissedTickBehavior::Skip);
        let mut next_plan = Instant::now();
        loop {
            tokio::select! {
                _ = scans.tick() => {}
                _ = stop.wait_for(|s| *s) => return,
                changed = self.goal.changed() => {
                    if changed.is_err() {
                        return;
                    }
                    next_plan = Instant::now();
                    self.progress = Progress::default();
                    self.restore_margin();
                }
            }
            self.integrate();
            let goal = *self.goal.borrow();
            if let Some((seq, goal)) = goal
                && Instant::now() >= next_plan
                && !self.progress.given_up
            {
                next_plan = Instant::now() + self.replan_period;
                self.plan(seq, goal);
            }
        }
    }

    /// Folds the latest scan into the grid, once per scan.
    fn integrate(&mut self) {
        let pose = {
            let snapshot = self.shared.feed.lock();
            let (Some(at), Some(pose)) = (snapshot.received, snapshot.perception.pose) else {
                return;
            };
            let key = (snapshot.perception.seq, at);
            if self.last_scan == Some(key) {
                return;
            }
            self.last_scan = Some(key);
            self.points.clear();
            self.points.extend(
                snapshot
                    .perception
                    .points
                    .iter()
                    .map(|p| Vector2::new(f64::from(p[0]), f64::from(p[1]))),
            );
            pose
        };
        self.grid.integrate_scan(pose, &self.points, self.range);
    }

    fn plan(&mut self, seq: u64, goal: Goal) {
        let status = self.shared.status();
        let Some(start) = self.start(status.localised, status.pose) else {
            return;
        };
        let target = hybrid_astar::Goal {
            position: Vector2::new(goal.x, goal.y),
            heading: goal.yaw,
        };
        let wanted = self.shared.params.get().plan_margin;
        if wanted != self.margin {
            self.use_margin(wanted);
        }
        let mut planned = self.plan_once(start, target);
        if matches!(
            planned,
            Err(HybridError::NoWayThrough { .. } | HybridError::GoalInCollision { .. })
        ) {
            planned = self.lower_margin(goal, start, target, planned);
        }
        let delivered = self.progress.delivered;
        let planned = planned
            .map_err(|e| (plan_reason(&e), e.to_string()))
            .and_then(|_| match SegmentTracker::new(&self.path) {
                // The robot stands on the goal, still turning to its heading: the path in
                // force takes it there.
                Err(PathError::TooShort) if delivered => Ok(None),
                tracker => tracker
                    .map(Some)
                    .map_err(|e| (Reason::PlannerFault, format!("path unusable: {e}"))),
            });
        match planned {
            Ok(None) => {}
            Ok(Some(tracker)) => {
                self.progress = Progress {
                    delivered: true,
                    ..Progress::default()
                };
                self.deliver(seq, Some(tracker), None);
            }
            Err((why, detail)) => self.failed(seq, why, &detail),
        }
    }

    /// One plan with the margin in force; the exact footprint when the start is within the
    /// margin; and when even that touches at the start, the footprint less the grid's
    /// quantisation (half a cell's diagonal): the robot stands there, so the map, not the
    /// world, is what collides (a wall a few centimetres away shares the robot's cells).
    fn plan_once(
        &mut self,
        start: Pose,
        goal: hybrid_astar::Goal,
    ) -> Result<hybrid_astar::PathSummary, HybridError> {
        let planned = self.planner.plan(&self.grid, start, goal, &mut self.path);
        let Some(exact) = self.exact.as_mut() else {
            return planned;
        };
        if !matches!(planned, Err(HybridError::StartInCollision)) {
            return planned;
        }
        let planned = exact.plan(&self.grid, start, goal, &mut self.path);
        if !matches!(planned, Err(HybridError::StartInCollision)) {
            return planned;
        }
        let quantisation = self.grid.resolution() * std::f64::consts::FRAC_1_SQRT_2;
        let shrunk = self.vehicle.shrunk(quantisation);
        if exact.set_profile(&shrunk).is_err() {
            return planned;
        }
        let escaped = exact.plan(&self.grid, start, goal, &mut self.path);
        if let Err(e) = exact.set_profile(&self.vehicle) {
            warn!("exact planner not restored: {e}");
        }
        escaped
    }

    /// ASE's global layer (module doc): plans with ever lower margins until one gives a path;
    /// puts it in force and logs the episode. Returns the last plan's result.
    fn lower_margin(
        &mut self,
        goal: Goal,
        start: Pose,
        target: hybrid_astar::Goal,
        failed: Result<hybrid_astar::PathSummary, HybridError>,
    ) -> Result<hybrid_astar::PathSummary, HybridError> {
        let from = self.margin;
        let why = failed
            .as_ref()
            .err()
            .map(ToString::to_string)
            .unwrap_or_default();
        let mut planned = failed;
        for margin in MarginLadder::below(from) {
            self.use_margin(margin);
            planned = self.plan_once(start, target);
            if planned.is_ok() {
                break;
            }
        }
        let to = self.margin;
        if planned.is_err() {
            self.use_margin(from);
        } else if self
            .shared
            .params
            .update(|p| p.set(ParamId::PlanMargin, to))
            .is_ok()
        {
            self.lowered_from.get_or_insert(from);
        }
        let initial = Tunables::of(&self.shared.params.get());
        let report = EpisodeReport::global(goal, start, initial, &why, [from, to], planned.is_ok());
        let text = report.global_text();
        self.shared.ase.record(report);
        self.shared
            .events
            .emit(Severity::Warning, format_args!("{text}"));
        planned
    }

    /// Sets the planners up for clearance margin `margin` [m] (the exact planner stays).
    fn use_margin(&mut self, margin: f64) {
        match self.planner.set_profile(&self.vehicle.grown(margin)) {
            Ok(()) => self.margin = margin,
            Err(e) => warn!("plan margin {margin} m refused: {e}"),
        }
    }

    /// Puts the margin ASE lowered for the last goal back.
    fn restore_margin(&mut self) {
        let Some(from) = self.lowered_from.take() else {
            return;
        };
        let restored = self
            .shared
            .params
            .update(|p| p.set(ParamId::PlanMargin, from));
        if restored.is_ok() {
            self.shared.events.emit(
                Severity::Info,
                format_args!("ASE global: plan margin back to {from:.3} m"),
            );
        }
    }

    /// Hands `path` (or none, ending the goal with `end`) for goal request `seq` to the
    /// control loop.
    fn deliver(&self, seq: u64, path: Option<SegmentTracker>, end: Option<Outcome>) {
        let mut slot = self.shared.path.lock();
        slot.version += 1;
        slot.seq = seq;
        slot.path = path;
        slot.end = end;
    }

    /// The robot's pose, or the last perception pose before the loop has one.
    fn start(&self, localised: bool, pose: Pose) -> Option<Pose> {
        if localised {
            return Some(pose);
        }
        self.shared.feed.lock().perception.pose
    }

    /// A plan for goal request `seq` failed because of `why` (`detail`, the planner's own
    /// words with its counts, for the log and the warning event): the goal ends as
    /// [`Progress::fail`] says; meanwhile its old path is dropped (it leads into what is now
    /// blocked) and the control loop holds.
    fn failed(&mut self, seq: u64, why: Reason, detail: &str) {
        let (end, first_of_kind) = self.progress.fail(why);
        if end.is_some() && !first_of_kind {
            warn!(goal = seq, "no global path: {detail}");
        } else if first_of_kind {
            self.shared
                .events
                .emit(Severity::Warning, format_args!("no global path: {detail}"));
        }
        self.deliver(seq, None, end);
    }
}

impl Progress {
    /// Counts a failed plan because of `why`. A goal without a path yet is refused, one that
    /// had a path is abandoned after [`ABANDON_AFTER`] failures in a row. Returns how the
    /// goal ends, if it does, and whether `why` differs from the last failure's (to report
    /// once per kind).
    fn fail(&mut self, why: Reason) -> (Option<Outcome>, bool) {
        self.failures += 1;
        let end = if !self.delivered {
            Some(Outcome::refused(why))
        } else if self.failures >= ABANDON_AFTER {
            Some(Outcome::abandoned(why))
        } else {
            None
        };
        self.given_up = end.is_some();
        let first_of_kind = self.last_error.replace(why) != Some(why);
        (end, first_of_kind)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A navigator for a Hunter 2.0 on a 12 × 6 m map of 0.1 m cells, with a wall along
    /// y = −1.3 m.
    fn hunter_by_a_wall() -> Navigator {
        let (events, _rx) = crate::events::Events::new(16);
        let params = serp_core::params::PlannerParams::default();
        let shared = Arc::new(Shared::new("r".into(), 0, params, true, events));
        let map = MapConfig {
            origin: [-1.0, -3.0],
            size: [12.0, 6.0],
            resolution: 0.1,
            inflation: None,
        };
        let mut nav = Navigator::new(shared, &map, &VehicleProfile::hunter2(), 10.0, 1.0).unwrap();
        for k in 0..120 {
            nav.grid
                .mark_occupied(Vector2::new(-1.0 + 0.1 * k as f64, -1.3));
        }
        nav
    }

    #[test]
    fn a_robot_within_a_cell_of_a_wall_is_planned_for_not_boxed_in() {
        let mut nav = hunter_by_a_wall();
        let goal = hybrid_astar::Goal {
            position: Vector2::new(8.0, 0.0),
            heading: None,
        };
        // The Hunter's right flank 4 cm from the wall (its half-width is 0.3725 m): free in
        // the world, but it shares its cells with the wall, and the exact footprint touches
        // on the grid.
        let start = Pose::new(1.0, -1.3 + 0.3725 + 0.04, 0.0);
        let exact = nav.exact.as_mut().unwrap();
        let touching = exact.plan(&nav.grid, start, goal, &mut nav.path);
        assert_eq!(touching.unwrap_err(), HybridError::StartInCollision);
        let planned = nav.plan_once(start, goal);
        assert!(planned.is_ok(), "{planned:?}");
        let end = nav.path.last().unwrap().pose;
        assert!((end.x - 8.0).hypot(end.y) < 0.3, "{end:?}");
        // The exact planner has its footprint back: it still refuses that start.
        let exact = nav.exact.as_mut().unwrap();
        let again = exact.plan(&nav.grid, start, goal, &mut nav.path);
        assert_eq!(again.unwrap_err(), HybridError::StartInCollision);
    }

    #[test]
    fn a_first_plan_that_fails_refuses_and_a_lost_way_abandons_after_three_in_a_row() {
        let mut fresh = Progress::default();
        assert_eq!(
            fresh.fail(Reason::OffMap),
            (Some(Outcome::refused(Reason::OffMap)), true)
        );
        assert!(fresh.given_up);
        let mut driving = Progress {
            delivered: true,
            ..Progress::default()
        };
        assert_eq!(driving.fail(Reason::NoWay), (None, true));
        assert_eq!(driving.fail(Reason::NoWay), (None, false), "told once");
        assert!(!driving.given_up, "the world may open again");
        assert_eq!(
            driving.fail(Reason::GoalBlocked),
            (Some(Outcome::abandoned(Reason::GoalBlocked)), true)
        );
        assert!(driving.given_up);
    }
}
