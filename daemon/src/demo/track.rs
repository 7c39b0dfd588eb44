//! Following a run on serp-sim's ground truth: the footprint's clearance to the world, the
//! obstacle points the robot perceived, and the [`Tracker`] that sees when the run ends.

use super::events::{EventRecord, EventTap, Logged};
use super::report::milli;
use super::setup::Setup;
use super::sim::{SimProcess, Truth};
use super::{DemoError, Outcome, say};
use crate::perception_feed::Feed;
use crate::safety::Arming;
use crate::state::{Goal, Mode, Shared, Status};
use nalgebra::Vector2;
use serp_core::footprint::{Footprint, MAX_VERTICES};
use serp_core::kinematics::Pose;
use serp_sim::scenario::{EventQueue, Scenario};
use serp_sim::world::World;
use std::collections::HashSet;
use std::time::Duration;

/// Below this ground-truth speed the vehicle stands still [m/s].
const STOPPED: f64 = 0.01;
/// Allowance past the daemon's goal tolerance for braking after it declared the goal [m].
const BRAKING_MARGIN: f64 = 0.2;
/// Grid on which perceived points are deduplicated [m].
pub(super) const CLOUD_CELL: f64 = 0.05;
/// Most perceived points kept for the plot.
const MAX_CLOUD: usize = 20_000;
/// Trajectory points closer than this to the previous one are not kept [m].
const TRACE_STEP: f64 = 0.01;
/// Most events kept for the report (all are printed).
const MAX_EVENTS: usize = 1_000;

/// The closest approach of the vehicle's footprint to the scenario's world, with the
/// scenario's events replayed on sim time.
struct Clearance {
    world: World,
    events: EventQueue,
    footprint: Footprint,
    /// Smallest so far [m].
    min: f64,
}

impl Clearance {
    fn new(scenario: &Scenario) -> Result<Clearance, DemoError> {
        let footprint = scenario
            .profile
            .footprint()
            .map_err(|e| DemoError::Setup(format!("scenario vehicle: {e}")))?;
        Ok(Clearance {
            world: scenario.world.clone(),
            events: scenario.event_queue(),
            footprint,
            min: f64::INFINITY,
        })
    }

    fn update(&mut self, t: f64, pose: Pose) {
        self.events.apply_due(t, &mut self.world);
        self.min = self
            .min
            .min(footprint_clearance(&self.world, &self.footprint, pose));
    }
}

/// Distance [m] from `footprint` at `pose` to the nearest solid thing in `world`; 0 when they
/// touch. Exact for a convex footprint: between disjoint convex shapes the closest pair has a
/// vertex of one of them.
fn footprint_clearance(world: &World, footprint: &Footprint, pose: Pose) -> f64 {
    if world.collides_footprint(footprint, pose) {
        return 0.0;
    }
    let mut corners = [Vector2::zeros(); MAX_VERTICES];
    let n = footprint.world_vertices(pose, &mut corners);
    let corners = &corners[..n];
    let segments = world.segments().iter().map(|s| {
        let ends = footprint
            .signed_distance(pose, s.a)
            .min(footprint.signed_distance(pose, s.b));
        corners
            .iter()
            .map(|&c| s.distance_to(c))
            .fold(ends, f64::min)
    });
    let objects = world
        .objects()
        .iter()
        .filter(|o| o.solid)
        .map(|o| footprint.signed_distance(pose, o.position) - o.radius);
    segments
        .chain(objects)
        .fold(f64::INFINITY, f64::min)
        .max(0.0)
}

/// The obstacle points the robot perceived, in the world frame, on a [`CLOUD_CELL`] grid; at
/// most [`MAX_CLOUD`] cells.
#[derive(Default)]
pub(super) struct Cloud {
    pub(super) cells: HashSet<(i32, i32)>,
    /// Sequence number of the last frame taken.
    seq: Option<u32>,
    /// The last frame's points (robot frame), copied out of the feed's lock.
    scratch: Vec<[f32; 2]>,
}

impl Cloud {
    /// Adds the feed's latest frame, if it is new and carries a pose.
    fn absorb(&mut self, feed: &Feed) {
        let pose = {
            let snapshot = feed.lock();
            let frame = &snapshot.perception;
            let Some(pose) = frame.pose.filter(|_| Some(frame.seq) != self.seq) else {
                return;
            };
            self.seq = Some(frame.seq);
            self.scratch.clear();
            self.scratch.extend_from_slice(&frame.points);
            pose
        };
        let (s, c) = pose.theta.sin_cos();
        for &[x, y] in &self.scratch {
            if self.cells.len() >= MAX_CLOUD {
                return;
            }
            let (x, y) = (f64::from(x), f64::from(y));
            let world = (pose.x + c * x - s * y, pose.y + s * x + c * y);
            // Saturating casts: a far-off point lands on the grid's edge, harmlessly.
            let cell = (world.0 / CLOUD_CELL).round() as i32;
            self.cells
                .insert((cell, (world.1 / CLOUD_CELL).round() as i32));
        }
    }

    /// The cells' centres [m].
    pub(super) fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.cells
            .iter()
            .map(|&(i, j)| (f64::from(i) * CLOUD_CELL, f64::from(j) * CLOUD_CELL))
    }
}

/// What the demo learns while following a run.
pub(super) struct Tracker {
    /// The goal: set by the demo, or the latest the daemon drove to.
    pub(super) goal: Option<Goal>,
    /// The vehicle is at the goal within this [m].
    pub(super) reach_radius: f64,
    pub(super) start: Pose,
    /// Sim time the daemon took the goal [s].
    active_since: Option<f64>,
    /// Sim time the vehicle stood still at the goal [s].
    reached_at: Option<f64>,
    pub(super) last: Option<Truth>,
    pub(super) path_length: f64,
    pub(super) trajectory: Vec<(f64, f64)>,
    clearance: Clearance,
    pub(super) cloud: Cloud,
    pub(super) events: Vec<EventRecord>,
    /// Sim time of the next once-a-second line [s].
    next_line: f64,
}

impl Tracker {
    pub(super) fn new(setup: &Setup, goal_tolerance: f64) -> Result<Tracker, DemoError> {
        Ok(Tracker {
            goal: setup.goal,
            reach_radius: goal_tolerance + BRAKING_MARGIN,
            start: setup.scenario.start,
            active_since: None,
            reached_at: None,
            last: None,
            path_length: 0.0,
            trajectory: Vec::new(),
            clearance: Clearance::new(&setup.scenario)?,
            cloud: Cloud::default(),
            events: Vec::new(),
            next_line: 0.0,
        })
    }

    /// Takes one ground-truth line; returns how the run ended, if it did.
    fn on_truth(&mut self, truth: Truth, shared: &Shared) -> Option<Outcome> {
        self.trace(&truth);
        self.cloud.absorb(&shared.feed);
        let status = shared.status();
        self.watch_goal(truth.t, &status);
        // Sim time accumulates rounding error: 1.9999999 s is the line for 2 s.
        let t = truth.t + 1e-6;
        if t >= self.next_line {
            self.next_line = t.floor() + 1.0;
            self.print_line(&truth, &status, shared.safety.arming());
        }
        self.last = Some(truth);
        if truth.collided {
            return Some(Outcome::Collision);
        }
        if self.at_goal(&truth, &status) {
            self.reached_at = Some(truth.t);
            return Some(Outcome::Reached);
        }
        None
    }

    /// Path length, trajectory and clearance.
    fn trace(&mut self, truth: &Truth) {
        let p = (truth.pose[0], truth.pose[1]);
        if let Some(prev) = &self.last {
            self.path_length += (p.0 - prev.pose[0]).hypot(p.1 - prev.pose[1]);
        }
        let moved = |q: &(f64, f64)| (p.0 - q.0).hypot(p.1 - q.1) >= TRACE_STEP;
        if self.trajectory.last().is_none_or(moved) {
            self.trajectory.push(p);
        }
        self.clearance.update(truth.t, truth.pose());
    }

    /// Notes when the daemon takes a goal (ours, or a new one from the operator).
    fn watch_goal(&mut self, t: f64, status: &Status) {
        if let Some(goal) = status.goal
            && (self.active_since.is_none() || self.goal != Some(goal))
        {
            self.goal = Some(goal);
            self.active_since = Some(t);
        }
    }

    /// The daemon took a goal and let it go, and the vehicle stands still at it. Where it is
    /// and whether it moves is serp-sim's ground truth, never the daemon's belief: a daemon
    /// fooled about its pose (a forged perception datagram) lets the goal go away from it,
    /// and that is no success.
    fn at_goal(&self, truth: &Truth, status: &Status) -> bool {
        let near = self
            .goal
            .is_some_and(|g| truth.distance_to(g) <= self.reach_radius);
        self.active_since.is_some()
            && status.mode == Mode::Hold
            && near
            && truth.speed.abs() < STOPPED
    }

    fn print_line(&self, truth: &Truth, status: &Status, arming: Arming) {
        let left = if status.mode == Mode::Navigate && status.remaining > 0.0 {
            Some(status.remaining)
        } else {
            self.goal.map(|g| truth.distance_to(g))
        };
        let left = left.map_or("     -".into(), |d| format!("{d:6.2}"));
        let mode = match (arming, status.mode) {
            (Arming::Latched(why), _) => format!("stopped ({why})"),
            (Arming::Armed, Mode::Navigate) => "navigate".into(),
            (Arming::Armed, Mode::Hold) => "hold".into(),
        };
        say(format_args!(
            "t={:6.1} s  x={:6.2} m  y={:6.2} m  v={:5.2} m/s  left={left} m  {mode}",
            truth.t, truth.pose[0], truth.pose[1], truth.speed
        ));
    }

    pub(super) fn on_event(&mut self, logged: Logged) {
        let event = EventRecord::new(milli(self.last.map_or(0.0, |l| l.t)), logged);
        say(format_args!("{event}"));
        if self.events.len() < MAX_EVENTS {
            self.events.push(event);
        }
    }

    /// Time from the daemon taking the goal to the vehicle standing at it [s].
    pub(super) fn time_to_goal(&self) -> Option<f64> {
        Some(self.reached_at? - self.active_since?)
    }

    pub(super) fn min_clearance(&self) -> Option<f64> {
        Some(self.clearance.min).filter(|m| m.is_finite())
    }
}

/// Follows the run until it ends (see [`Outcome`]; a daemon task ending is seen by
/// [`crate::daemon::Daemon::run_until`]).
pub(super) async fn follow(
    sim: &mut SimProcess,
    shared: &Shared,
    tap: &mut EventTap,
    tracker: &mut Tracker,
    timeout: f64,
) -> Outcome {
    let deadline = tokio::time::sleep(Duration::from_secs_f64(timeout));
    let interrupt = tokio::signal::ctrl_c();
    tokio::pin!(deadline, interrupt);
    loop {
        tokio::select! {
            truth = sim.next_truth() => match truth {
                Some(truth) => {
                    if let Some(outcome) = tracker.on_truth(truth, shared) {
                        return outcome;
                    }
                }
                None => return Outcome::SimExited,
            },
            Some(logged) = tap.0.recv() => tracker.on_event(logged),
            () = &mut deadline => return Outcome::Timeout(timeout),
            _ = &mut interrupt => return Outcome::Interrupted,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demo::testing::corridor;

    #[test]
    fn clearance_is_the_gap_between_footprint_and_walls() {
        let setup = corridor(&[]);
        let mut clearance = Clearance::new(&setup.scenario).unwrap();
        // Mid-corridor, heading +x, before the box at x = 6 m: the side walls are nearest.
        clearance.update(0.0, Pose::new(2.0, 0.0, 0.0));
        let side = 1.2 - 0.5 * setup.scenario.profile.width;
        assert!((clearance.min - side).abs() < 1e-9, "{}", clearance.min);
        clearance.update(0.1, Pose::new(4.5, 0.0, 0.0));
        assert!(clearance.min < side, "the box is nearer: {}", clearance.min);
        clearance.update(0.2, Pose::new(2.0, 1.0, 0.0));
        assert_eq!(clearance.min, 0.0, "through the wall");
    }

    #[test]
    fn the_goal_counts_as_reached_on_the_ground_truth_not_on_the_daemon_s_word() {
        let setup = corridor(&[]);
        let goal = setup.goal.unwrap();
        let mut tracker = Tracker::new(&setup, 0.3).unwrap();
        let (events, _rx) = crate::events::Events::new(4);
        let shared = Shared::new("r".into(), 0, Default::default(), true, events);
        let truth = |t: f64, x: f64, speed: f64| Truth {
            t,
            pose: [x, 0.0, 0.0],
            speed,
            collided: false,
        };
        let says = |mode: Mode, goal: Option<Goal>| {
            let mut s = crate::state::lock(&shared.status);
            (s.mode, s.goal) = (mode, goal);
        };
        says(Mode::Navigate, Some(goal));
        assert_eq!(tracker.on_truth(truth(1.0, 5.0, 0.8), &shared), None);
        // The daemon believes it arrived (a forged pose at the goal) and holds 11 m short.
        says(Mode::Hold, None);
        assert_eq!(tracker.on_truth(truth(2.0, 5.0, 0.0), &shared), None);
        assert_eq!(tracker.on_truth(truth(3.0, 5.0, 0.0), &shared), None);
        // Standing at the goal, but still rolling: not yet.
        assert_eq!(tracker.on_truth(truth(4.0, goal.x, 0.2), &shared), None);
        let reached = tracker.on_truth(truth(5.0, goal.x - 0.1, 0.0), &shared);
        assert_eq!(reached, Some(Outcome::Reached));
        assert_eq!(tracker.time_to_goal(), Some(4.0));
    }

    #[test]
    fn the_cloud_keeps_one_point_per_cell_in_the_world_frame_and_is_bounded() {
        let feed = Feed::default();
        let mut cloud = Cloud::default();
        {
            let mut s = feed.lock();
            s.perception.seq = 1;
            s.perception.pose = Some(Pose::new(1.0, 2.0, std::f64::consts::FRAC_PI_2));
            s.perception.points = vec![[1.0, 0.0], [1.01, 0.0], [0.0, 1.0]];
        }
        cloud.absorb(&feed);
        cloud.absorb(&feed);
        let mut points: Vec<_> = cloud.points().collect();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        assert_eq!(points.len(), 2, "{points:?}");
        assert!((points[0].0 - 0.0).abs() < 1e-9 && (points[0].1 - 2.0).abs() < 1e-9);
        assert!((points[1].0 - 1.0).abs() < 1e-9 && (points[1].1 - 3.0).abs() < 1e-9);
        {
            let mut s = feed.lock();
            s.perception.seq = 2;
            s.perception.points = (0..30_000).map(|i| [i as f32 * 0.1, 0.0]).collect();
        }
        cloud.absorb(&feed);
        assert_eq!(cloud.cells.len(), MAX_CLOUD);
    }
}
