//! What the daemon's tasks share: the safety latch, live parameters, the navigation goal,
//! the latest status, the perception feed, the global path, the event queue, the GCOT
//! task board and where the parameters are kept.

use crate::events::Events;
use crate::global_plan::TaskBoard;
use crate::nav_outcome::{NavBoard, Outcome};
use crate::operator::stats::LinkReport;
use crate::param_state::ParamState;
use crate::perception_feed::Feed;
use crate::recovery::AseLog;
use crate::safety::Safety;
use serde::Serialize;
use serp_core::kinematics::Pose;
use serp_core::params::{ParamError, ParamId, PlannerParams};
use serp_core::reference::SegmentTracker;
use std::sync::{Mutex, MutexGuard, PoisonError};
use tokio::sync::watch;

/// Locks `m`, recovering from a poisoned lock (the data is plain values, always consistent).
pub fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(PoisonError::into_inner)
}

/// A navigation goal in the world frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Goal {
    /// Position [m].
    pub x: f64,
    /// Position [m].
    pub y: f64,
    /// Wanted final heading [rad], if any: the goal is reached within `control.yaw_tolerance`
    /// of it (or stopped at the path's end).
    pub yaw: Option<f64>,
}

/// What the operator asked of the navigation; each request has a new `seq`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NavRequest {
    /// Increases with every request.
    pub seq: u64,
    /// The request.
    pub kind: NavKind,
}

/// A navigation request.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NavKind {
    /// Nothing asked yet.
    None,
    /// Drive to this goal.
    Goal(Goal),
    /// Stop and hold; carries why.
    Hold(HoldReason),
}

/// Why the robot holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HoldReason {
    /// Asked by the operator (mode HOLD).
    Operator,
    /// The ground station's heartbeat was lost (`fs_gcs_timeout`).
    GcsLost,
    /// A task waits for its plan from GCOT ([`crate::global_plan`]).
    Replanning,
}

/// The goal the control loop is driving to, tagged with the request that set it; the
/// navigator plans for it.
pub type ActiveGoal = Option<(u64, Goal)>;

/// The control loop's mode.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize)]
pub enum Mode {
    /// Standing still, no goal.
    #[default]
    Hold,
    /// Driving to a goal.
    Navigate,
}

/// The latest state, published by the control loop every tick.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Status {
    /// Estimated pose (world frame).
    pub pose: Pose,
    /// Whether the robot is localised: a pose from perception no older than
    /// `perception.stale_after` (goals are refused otherwise).
    pub localised: bool,
    /// Measured speed [m/s].
    pub speed: f64,
    /// Measured yaw rate [rad/s].
    pub yaw_rate: f64,
    /// Commanded control: speed [m/s], steering [rad] or yaw rate [rad/s].
    pub command: [f64; 2],
    /// Battery voltage [V].
    pub battery_v: f64,
    /// Mode.
    pub mode: Mode,
    /// The goal being driven to.
    pub goal: Option<Goal>,
    /// Path length left to the goal [m].
    pub remaining: f64,
    /// Control ticks run.
    pub ticks: u64,
    /// Ticks that took longer than the period.
    pub overruns: u64,
    /// Ticks whose MPC solve failed (a stop was commanded instead).
    pub failed_solves: u64,
    /// Ticks whose command the motion guard refused (the base braked instead).
    pub guard_stops: u64,
    /// QP solves made so far (each MPC step makes 1 to `relin_passes`).
    pub qp_solves: u64,
    /// Duration of the last tick's MPC step [ms].
    pub solve_ms: f64,
    /// Age of the perception used by the last tick [s].
    pub perception_age: f64,
    /// 99th percentile of the tick's compute time over the last 512 ticks [ms].
    pub tick_p99_ms: f64,
    /// 99th percentile of the tick's wake-up lateness over the last 512 ticks [ms] (jitter).
    pub late_p99_ms: f64,
}

/// Planner parameters that the operator can change while the MPC runs.
#[derive(Debug)]
pub struct ParamStore {
    params: Mutex<PlannerParams>,
    /// Bumped on every change; a watch channel, so tasks can wait for changes.
    version: watch::Sender<u64>,
}

impl ParamStore {
    /// A store holding `params`.
    pub fn new(params: PlannerParams) -> Self {
        ParamStore {
            params: Mutex::new(params),
            version: watch::channel(0).0,
        }
    }

    /// The current values.
    pub fn get(&self) -> PlannerParams {
        *lock(&self.params)
    }

    /// Bumped on every change.
    pub fn version(&self) -> u64 {
        *self.version.borrow()
    }

    /// The version, to wait for changes with (`changed().await`); a burst of changes wakes
    /// a waiter once.
    pub fn subscribe(&self) -> watch::Receiver<u64> {
        self.version.subscribe()
    }

    /// Applies `f` to a copy; keeps the result only if `f` succeeds (then bumps the
    /// version). Restart-scope parameters are refused: they resize the MPC.
    pub fn update<R>(
        &self,
        f: impl FnOnce(&mut PlannerParams) -> Result<R, ParamError>,
    ) -> Result<R, ParamError> {
        let mut guard = lock(&self.params);
        let mut next = *guard;
        let result = f(&mut next)?;
        next.validate()?;
        if let Some(changed) = restart_scope_change(&guard, &next) {
            return Err(ParamError::NeedsRestart {
                name: changed.spec().name,
            });
        }
        if next != *guard {
            *guard = next;
            self.version.send_modify(|v| *v += 1);
        }
        Ok(result)
    }
}

/// The first restart-scope parameter that differs between `a` and `b`.
fn restart_scope_change(a: &PlannerParams, b: &PlannerParams) -> Option<ParamId> {
    serp_core::params::TABLE
        .iter()
        .find(|s| s.scope == serp_core::params::Scope::Restart && a.get(s.id) != b.get(s.id))
        .map(|s| s.id)
}

/// The global path handed from the navigator to the control loop by swapping, so that
/// neither side allocates or frees in the control tick.
#[derive(Debug, Default)]
pub struct PathMailbox {
    slot: Mutex<Delivery>,
}

/// A path for the goal request `seq`; `version` increases with every delivery.
#[derive(Debug, Default)]
pub struct Delivery {
    /// Increases with every delivered path.
    pub version: u64,
    /// The goal request the path was planned for.
    pub seq: u64,
    /// The path (after a swap: the control loop's previous path, freed by the navigator).
    pub path: Option<SegmentTracker>,
    /// The navigator gives the goal up this way (refused, abandoned): no path will come.
    pub end: Option<Outcome>,
}

impl PathMailbox {
    /// The slot, locked.
    pub fn lock(&self) -> MutexGuard<'_, Delivery> {
        lock(&self.slot)
    }
}

/// Kill latencies kept for the statistics.
const LATENCY_WINDOW: usize = 1024;

/// The last [`LATENCY_WINDOW`] kill latencies: operator datagram received → stop frame
/// written [µs].
#[derive(Debug)]
pub struct LatencyLog {
    samples: Mutex<(Box<[f64; LATENCY_WINDOW]>, usize)>,
}

/// Percentiles of a [`LatencyLog`] [µs].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct LatencySummary {
    /// Kills recorded (all time).
    pub n: usize,
    /// Median over the window.
    pub p50: f64,
    /// 99th percentile over the window.
    pub p99: f64,
    /// Largest in the window.
    pub max: f64,
}

impl Default for LatencyLog {
    fn default() -> Self {
        LatencyLog {
            samples: Mutex::new((Box::new([0.0; LATENCY_WINDOW]), 0)),
        }
    }
}

impl LatencyLog {
    /// Records one latency [µs].
    pub fn record(&self, us: f64) {
        let mut guard = lock(&self.samples);
        let (buf, n) = &mut *guard;
        buf[*n % LATENCY_WINDOW] = us;
        *n += 1;
    }

    /// Percentiles over the window.
    pub fn summary(&self) -> LatencySummary {
        let (buf, n) = &*lock(&self.samples);
        let mut window: Vec<f64> = buf[..(*n).min(LATENCY_WINDOW)].to_vec();
        if window.is_empty() {
            return LatencySummary::default();
        }
        window.sort_by(f64::total_cmp);
        let at =
            |q: f64| window[((window.len() as f64 * q).ceil() as usize).clamp(1, window.len()) - 1];
        LatencySummary {
            n: *n,
            p50: at(0.5),
            p99: at(0.99),
            max: window[window.len() - 1],
        }
    }
}

/// Everything the tasks share.
#[derive(Debug)]
pub struct Shared {
    /// Names the robot in dumps and STATUSTEXT.
    pub robot_id: String,
    /// Hash of the effective configuration (dumps carry it).
    pub config_hash: u64,
    /// Operator kill → stop frame latencies.
    pub kill_latency: LatencyLog,
    /// Arming and the kill latch.
    pub safety: Safety,
    /// Live planner parameters.
    pub params: ParamStore,
    /// Operator navigation requests.
    pub nav: watch::Sender<NavRequest>,
    /// The goal the control loop is driving to.
    pub active_goal: watch::Sender<ActiveGoal>,
    /// What became of each goal ([`crate::nav_outcome`]).
    pub goals: NavBoard,
    /// Latest status.
    pub status: Mutex<Status>,
    /// The perception feed's latest frame.
    pub feed: Feed,
    /// Global path delivery.
    pub path: PathMailbox,
    /// Operator-visible events.
    pub events: Events,
    /// Local replanning episodes (ASE).
    pub ase: AseLog,
    /// Global replanning (GCOT tasks).
    pub task: TaskBoard,
    /// The operator link's counters, ground station and key.
    pub link: LinkReport,
    /// Where the live parameters are kept across restarts (`[params] state_file`), if
    /// anywhere.
    pub param_state: Option<ParamState>,
}

impl Shared {
    /// Shared state for robot `robot_id` (configuration hash `config_hash`) starting with
    /// `params`, armed if `armed`.
    pub fn new(
        robot_id: String,
        config_hash: u64,
        params: PlannerParams,
        armed: bool,
        events: Events,
    ) -> Self {
        Shared {
            robot_id,
            config_hash,
            kill_latency: LatencyLog::default(),
            safety: Safety::new(armed),
            params: ParamStore::new(params),
            nav: watch::channel(NavRequest {
                seq: 0,
                kind: NavKind::None,
            })
            .0,
            active_goal: watch::channel(None).0,
            goals: NavBoard::new(events.clone()),
            status: Mutex::new(Status::default()),
            feed: Feed::default(),
            path: PathMailbox::default(),
            events,
            ase: AseLog::default(),
            task: TaskBoard::default(),
            link: LinkReport::default(),
            param_state: None,
        }
    }

    /// This state, keeping the live parameters in `state` (`[params]`).
    pub fn with_param_state(self, state: Option<ParamState>) -> Self {
        Shared {
            param_state: state,
            ..self
        }
    }

    /// The latest status.
    pub fn status(&self) -> Status {
        *lock(&self.status)
    }

    /// Queues a navigation request (replacing any unread one) and returns its number (a
    /// goal's id).
    pub fn request(&self, kind: NavKind) -> u64 {
        self.request_unless_changed(kind, None).unwrap_or_default()
    }

    /// Queues a navigation request — with `seen`, only if the last request is still number
    /// `seen` — and returns its number; `None` if another came first. A goal gets its record
    /// on [`Shared::goals`] (a hold cancels the one in progress) before the control loop can
    /// see the request.
    pub fn request_unless_changed(&self, kind: NavKind, seen: Option<u64>) -> Option<u64> {
        let mut issued = None;
        self.nav.send_if_modified(|r| {
            if seen.is_some_and(|seen| r.seq != seen) {
                return false;
            }
            r.seq += 1;
            r.kind = kind;
            match kind {
                NavKind::Goal(goal) => self.goals.begin(r.seq, goal),
                NavKind::Hold(why) => self.goals.hold(why),
                NavKind::None => {}
            }
            issued = Some(r.seq);
            true
        });
        issued
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parameter_updates_are_all_or_nothing_and_restart_scope_is_refused() {
        let store = ParamStore::new(PlannerParams::default());
        store.update(|p| p.set(ParamId::Eta, 2.0)).unwrap();
        assert_eq!((store.get().eta, store.version()), (2.0, 1));
        let e = store
            .update(|p| {
                p.set(ParamId::QS, 3.0)?;
                p.set(ParamId::DMax, 99.0)
            })
            .unwrap_err();
        assert!(matches!(e, ParamError::OutOfBounds { .. }), "{e}");
        assert_eq!(
            (store.get().q_s, store.version()),
            (1.0, 1),
            "nothing applied"
        );
        let e = store.update(|p| p.set(ParamId::Horizon, 12.0)).unwrap_err();
        assert_eq!(
            e,
            ParamError::NeedsRestart {
                name: "MPC_HORIZON"
            }
        );
        store.update(|p| p.set(ParamId::Eta, 2.0)).unwrap();
        assert_eq!(store.version(), 1, "an unchanged value is not a change");
    }
}
