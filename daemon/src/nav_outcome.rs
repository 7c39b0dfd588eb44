//! Navigation outcomes: what became of each goal, so that an operator (and `serpd goal
//! --wait`) can see it.
//!
//! ```text
//! pending ──► planning ──► driving ──► reached
//!    │           │            ├──────► abandoned     (ASE gave up; no way any more)
//!    │           │            ├──────► no_perception (the feed went silent) / no_pose
//!    ├───────────┴────────────┴──────► cancelled     (hold, kill)
//!    └───────────┴───────────────────► refused       (off the map, in an obstacle, no way
//!                                                      through, not localised, not armed,
//!                                                      superseded by a newer goal)
//! ```
//!
//! Every goal request gets a record keyed by its request number (`id`, the
//! [`NavRequest`](crate::state::NavRequest) `seq`). The first final state wins: a record
//! that ended is never changed again, so a hold that cancels a goal the planner refused a
//! moment before leaves it refused. A newer goal refuses an older one still in progress as
//! superseded; a hold request cancels it. Each final state is an event (log, `serpd status`,
//! STATUSTEXT): reached as Info, cancelled as Notice, every other as Warning. The last
//! [`KEPT`] records are kept, for `serpd status` (`nav`, the newest) and for waiters
//! (`{"cmd":"nav","id":n}`).
//!
//! Nothing here allocates: the control loop records outcomes from its tick.

use crate::events::{Events, Severity};
use crate::state::{Goal, HoldReason, lock};
use heapless::Deque;
use serde::{Deserialize, Serialize, Serializer};
use serp_core::hybrid_astar::HybridError;
use std::sync::Mutex;
use std::time::Instant;

/// Records kept for waiters and `serpd status`.
pub const KEPT: usize = 16;

/// Where a goal stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NavState {
    /// Requested; the control loop has not taken it yet.
    Pending,
    /// Taken; the global path is being planned.
    Planning,
    /// A path was delivered; the robot drives.
    Driving,
    /// Reached within the goal tolerance.
    Reached,
    /// Never driven, or given up at once: the reason says why.
    Refused,
    /// Given up while driving (local recovery exhausted, no way any more).
    Abandoned,
    /// The perception feed went silent while driving; the robot stopped.
    NoPerception,
    /// The perception feed carries no pose; the robot stopped.
    NoPose,
    /// Ended by the operator or the safety latch (hold, kill).
    Cancelled,
}

impl NavState {
    /// Whether the goal has ended (nothing changes it any more).
    pub fn is_final(self) -> bool {
        !matches!(
            self,
            NavState::Pending | NavState::Planning | NavState::Driving
        )
    }
}

/// Why a goal did not end reached.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reason {
    /// The goal is outside the map the global path is planned on.
    OffMap,
    /// The robot's footprint (grown by the clearance margin) at the goal touches an obstacle
    /// (at the goal heading; at every heading for a goal without one).
    GoalBlocked,
    /// The robot is boxed in: its footprint (grown by the clearance margin) touches an
    /// obstacle where it stands.
    StartBlocked,
    /// The robot is outside the map.
    StartOffMap,
    /// No way through from the robot to the goal.
    NoWay,
    /// The planner's search budget ran out before it found a way (the log and the warning
    /// event give the count).
    SearchBudget,
    /// The planner failed for a reason of its own (grid mismatch, path too long, path
    /// unusable).
    PlannerFault,
    /// No fresh pose from perception.
    NotLocalised,
    /// The robot is not armed.
    NotArmed,
    /// A newer goal came before this one ended.
    Superseded,
    /// Local recovery (ASE) ran out of epochs.
    AseExhausted,
    /// Local recovery (ASE) stopped on an error.
    AseStopped,
    /// No perception datagram for longer than `perception.stale_after`.
    PerceptionSilent,
    /// Perception datagrams come, but without a pose.
    PerceptionWithoutPose,
    /// The kill latch was set (or the robot disarmed).
    Disarmed,
    /// A hold request; carries who asked.
    Hold(HoldReason),
}

impl Reason {
    /// The reason in a few words (fits a STATUSTEXT with the goal's number).
    pub fn text(self) -> &'static str {
        match self {
            Reason::OffMap => "off the map",
            Reason::GoalBlocked => "in an obstacle or too near one",
            Reason::StartBlocked => "robot boxed in by obstacles",
            Reason::StartOffMap => "robot off the map",
            Reason::NoWay => "no way through",
            Reason::SearchBudget => "planner search budget exhausted",
            Reason::PlannerFault => "planner fault",
            Reason::NotLocalised => "not localised",
            Reason::NotArmed => "not armed",
            Reason::Superseded => "superseded by a newer goal",
            Reason::AseExhausted => "ASE exhausted",
            Reason::AseStopped => "ASE stopped on an error",
            Reason::PerceptionSilent => "perception feed silent",
            Reason::PerceptionWithoutPose => "perception without a pose",
            Reason::Disarmed => "disarmed",
            Reason::Hold(HoldReason::Operator) => "operator hold",
            Reason::Hold(HoldReason::GcsLost) => "GCS heartbeat lost",
            Reason::Hold(HoldReason::Replanning) => "a task holds for its plan",
        }
    }
}

impl Serialize for Reason {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.text())
    }
}

/// Why the global planner's error `e` ends a goal: the one place planner errors meet
/// outcomes (a planner with more kinds of error adds its lines here).
pub fn plan_reason(e: &HybridError) -> Reason {
    match e {
        HybridError::GoalOutside => Reason::OffMap,
        HybridError::GoalInCollision { .. } => Reason::GoalBlocked,
        HybridError::StartInCollision => Reason::StartBlocked,
        HybridError::StartOutside => Reason::StartOffMap,
        HybridError::NoWayThrough { .. } => Reason::NoWay,
        HybridError::BudgetExhausted { .. } => Reason::SearchBudget,
        HybridError::GridMismatch | HybridError::PathTooLong { .. } => Reason::PlannerFault,
    }
}

/// How a goal ended: a final [`NavState`] and, unless reached, why.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Outcome {
    state: NavState,
    reason: Option<Reason>,
}

impl Outcome {
    /// The final state.
    pub fn state(self) -> NavState {
        self.state
    }

    /// Why it ended; `None` for reached.
    pub fn reason(self) -> Option<Reason> {
        self.reason
    }

    /// Reached.
    pub const REACHED: Outcome = Outcome {
        state: NavState::Reached,
        reason: None,
    };

    /// Refused because of `why`.
    pub fn refused(why: Reason) -> Outcome {
        Outcome::ended(NavState::Refused, why)
    }

    /// Abandoned because of `why`.
    pub fn abandoned(why: Reason) -> Outcome {
        Outcome::ended(NavState::Abandoned, why)
    }

    /// Cancelled because of `why`.
    pub fn cancelled(why: Reason) -> Outcome {
        Outcome::ended(NavState::Cancelled, why)
    }

    /// Stopped for lack of perception (silent feed) or of a pose in it.
    pub fn perception(why: Reason) -> Outcome {
        let state = match why {
            Reason::PerceptionWithoutPose => NavState::NoPose,
            _ => NavState::NoPerception,
        };
        Outcome::ended(state, why)
    }

    fn ended(state: NavState, why: Reason) -> Outcome {
        Outcome {
            state,
            reason: Some(why),
        }
    }

    /// The event's urgency and the verb its text uses.
    fn event(self) -> (Severity, &'static str) {
        match self.state {
            NavState::Reached => (Severity::Info, "reached"),
            NavState::Cancelled => (Severity::Notice, "cancelled"),
            NavState::Refused => (Severity::Warning, "refused"),
            NavState::Abandoned => (Severity::Warning, "abandoned"),
            _ => (Severity::Warning, "stopped"),
        }
    }
}

/// One goal's record.
#[derive(Clone, Copy, Debug)]
struct Record {
    id: u64,
    goal: Goal,
    state: NavState,
    reason: Option<Reason>,
    since: Instant,
}

/// A goal's record as `serpd status` and `{"cmd":"nav"}` show it.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct NavReport {
    /// Where it stands.
    pub state: NavState,
    /// Why it ended, unless reached or in progress.
    pub reason: Option<Reason>,
    /// The goal (world frame).
    pub goal: Goal,
    /// Time in this state [s].
    pub since_s: f64,
    /// The goal's request number.
    pub id: u64,
}

impl Record {
    fn report(&self) -> NavReport {
        NavReport {
            state: self.state,
            reason: self.reason,
            goal: self.goal,
            since_s: self.since.elapsed().as_secs_f64(),
            id: self.id,
        }
    }

    fn set(&mut self, state: NavState, reason: Option<Reason>) {
        self.state = state;
        self.reason = reason;
        self.since = Instant::now();
    }
}

/// The last [`KEPT`] goals' records, shared by whoever requests goals and the control loop.
#[derive(Debug)]
pub struct NavBoard {
    records: Mutex<Deque<Record, KEPT>>,
    events: Events,
}

impl NavBoard {
    /// An empty board telling final states on `events`.
    pub fn new(events: Events) -> Self {
        NavBoard {
            records: Mutex::new(Deque::new()),
            events,
        }
    }

    /// Goal request `id` for `goal` was made: a pending record; a goal still in progress
    /// is refused as superseded.
    pub fn begin(&self, id: u64, goal: Goal) {
        let ended = {
            let mut records = lock(&self.records);
            let ended = records
                .back_mut()
                .and_then(|r| end(r, Outcome::refused(Reason::Superseded)));
            if records.is_full() {
                records.pop_front();
            }
            let record = Record {
                id,
                goal,
                state: NavState::Pending,
                reason: None,
                since: Instant::now(),
            };
            let _ = records.push_back(record);
            ended
        };
        self.tell(ended);
    }

    /// A hold was requested: the goal in progress, if any, is cancelled.
    pub fn hold(&self, why: HoldReason) {
        let ended = lock(&self.records)
            .back_mut()
            .and_then(|r| end(r, Outcome::cancelled(Reason::Hold(why))));
        self.tell(ended);
    }

    /// Goal `id` moved on to `state` (planning, driving); ignored if it ended or is
    /// further already.
    pub fn advance(&self, id: u64, state: NavState) {
        let mut records = lock(&self.records);
        if let Some(r) = records.iter_mut().find(|r| r.id == id)
            && !r.state.is_final()
            && (state as u8) > (r.state as u8)
        {
            r.set(state, None);
        }
    }

    /// Goal `id` ended with `outcome`; ignored if it ended already.
    pub fn finish(&self, id: u64, outcome: Outcome) {
        let ended = lock(&self.records)
            .iter_mut()
            .find(|r| r.id == id)
            .and_then(|r| end(r, outcome));
        self.tell(ended);
    }

    /// Goal `id`'s record, if still kept.
    pub fn report(&self, id: u64) -> Option<NavReport> {
        lock(&self.records)
            .iter()
            .find(|r| r.id == id)
            .map(Record::report)
    }

    /// The newest goal's record.
    pub fn latest(&self) -> Option<NavReport> {
        lock(&self.records).back().map(Record::report)
    }

    /// Emits the event of a goal that ended.
    fn tell(&self, ended: Option<Record>) {
        let Some(r) = ended else {
            return;
        };
        let (severity, verb) = Outcome {
            state: r.state,
            reason: r.reason,
        }
        .event();
        match r.reason {
            None => self.events.emit(
                severity,
                format_args!("goal {verb} {:.2} {:.2}", r.goal.x, r.goal.y),
            ),
            Some(why) => self.events.emit(
                severity,
                format_args!("goal #{} {verb}: {}", r.id, why.text()),
            ),
        }
    }
}

/// Ends `r` with `outcome` unless it ended already; returns it if it ended now.
fn end(r: &mut Record, outcome: Outcome) -> Option<Record> {
    if r.state.is_final() {
        return None;
    }
    r.set(outcome.state, outcome.reason);
    Some(*r)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Event;
    use tokio::sync::mpsc::Receiver;

    fn board() -> (NavBoard, Receiver<Event>) {
        let (events, rx) = Events::new(32);
        (NavBoard::new(events), rx)
    }

    fn goal(x: f64) -> Goal {
        Goal {
            x,
            y: 0.0,
            yaw: None,
        }
    }

    fn state(b: &NavBoard, id: u64) -> (NavState, Option<&'static str>) {
        let r = b.report(id).unwrap();
        (r.state, r.reason.map(Reason::text))
    }

    fn texts(rx: &mut Receiver<Event>) -> Vec<(Severity, String)> {
        std::iter::from_fn(|| rx.try_recv().ok())
            .map(|e| (e.severity, e.text().to_string()))
            .collect()
    }

    #[test]
    fn a_goal_moves_forward_only_and_its_first_end_wins() {
        let (b, mut rx) = board();
        assert!(b.latest().is_none());
        b.begin(3, goal(4.0));
        assert_eq!(state(&b, 3), (NavState::Pending, None));
        b.advance(3, NavState::Driving);
        b.advance(3, NavState::Planning);
        assert_eq!(state(&b, 3).0, NavState::Driving, "never backwards");
        b.finish(3, Outcome::REACHED);
        b.finish(3, Outcome::abandoned(Reason::AseExhausted));
        b.advance(3, NavState::Driving);
        b.hold(HoldReason::Operator);
        assert_eq!(
            state(&b, 3),
            (NavState::Reached, None),
            "the first end wins"
        );
        let report = b.latest().unwrap();
        assert_eq!((report.id, report.goal), (3, goal(4.0)));
        assert!(report.since_s >= 0.0 && report.since_s < 5.0, "{report:?}");
        assert_eq!(
            texts(&mut rx),
            [(Severity::Info, "goal reached 4.00 0.00".to_string())]
        );
        b.finish(99, Outcome::REACHED);
        assert!(b.report(99).is_none(), "an unknown goal is not made up");
    }

    #[test]
    fn a_newer_goal_supersedes_and_a_hold_cancels_the_goal_in_progress() {
        let (b, mut rx) = board();
        b.begin(1, goal(1.0));
        b.advance(1, NavState::Planning);
        b.begin(2, goal(2.0));
        assert_eq!(
            state(&b, 1),
            (NavState::Refused, Some("superseded by a newer goal"))
        );
        assert_eq!(state(&b, 2).0, NavState::Pending);
        b.hold(HoldReason::GcsLost);
        assert_eq!(
            state(&b, 2),
            (NavState::Cancelled, Some("GCS heartbeat lost"))
        );
        b.finish(2, Outcome::cancelled(Reason::Disarmed));
        assert_eq!(
            state(&b, 2),
            (NavState::Cancelled, Some("GCS heartbeat lost"))
        );
        b.begin(3, goal(3.0));
        b.finish(3, Outcome::perception(Reason::PerceptionSilent));
        b.begin(4, goal(4.0));
        assert_eq!(
            state(&b, 3).0,
            NavState::NoPerception,
            "an ended goal stays"
        );
        b.finish(4, Outcome::perception(Reason::PerceptionWithoutPose));
        assert_eq!(state(&b, 4).0, NavState::NoPose);
        assert_eq!(
            texts(&mut rx),
            [
                (
                    Severity::Warning,
                    "goal #1 refused: superseded by a newer goal".to_string()
                ),
                (
                    Severity::Notice,
                    "goal #2 cancelled: GCS heartbeat lost".to_string()
                ),
                (
                    Severity::Warning,
                    "goal #3 stopped: perception feed silent".to_string()
                ),
                (
                    Severity::Warning,
                    "goal #4 stopped: perception without a pose".to_string()
                ),
            ]
        );
    }

    #[test]
    fn the_board_keeps_the_last_sixteen_goals() {
        let (b, _rx) = board();
        for id in 1..=20 {
            b.begin(id, goal(id as f64));
        }
        assert!(b.report(4).is_none());
        assert_eq!(state(&b, 5).0, NavState::Refused);
        assert_eq!(b.latest().unwrap().id, 20);
    }

    #[test]
    fn planner_errors_map_to_reasons_a_user_reads() {
        let cases = [
            (HybridError::GoalOutside, "off the map"),
            (
                HybridError::GoalInCollision { any_heading: false },
                "in an obstacle or too near one",
            ),
            (
                HybridError::GoalInCollision { any_heading: true },
                "in an obstacle or too near one",
            ),
            (HybridError::StartInCollision, "robot boxed in by obstacles"),
            (HybridError::StartOutside, "robot off the map"),
            (HybridError::NoWayThrough { expanded: 12 }, "no way through"),
            (
                HybridError::BudgetExhausted {
                    nodes: 200_000,
                    expanded: 150_000,
                },
                "planner search budget exhausted",
            ),
            (HybridError::GridMismatch, "planner fault"),
            (
                HybridError::PathTooLong {
                    needed: 600,
                    capacity: 512,
                },
                "planner fault",
            ),
        ];
        for (e, text) in cases {
            assert_eq!(plan_reason(&e).text(), text, "{e}");
        }
        let json = serde_json::to_value(NavReport {
            state: NavState::NoPerception,
            reason: Some(Reason::OffMap),
            goal: goal(1.0),
            since_s: 0.5,
            id: 7,
        })
        .unwrap();
        assert_eq!(
            json,
            serde_json::json!({"state": "no_perception", "reason": "off the map",
                "goal": {"x": 1.0, "y": 0.0, "yaw": null}, "since_s": 0.5, "id": 7})
        );
        for s in [NavState::Pending, NavState::Planning, NavState::Driving] {
            assert!(!s.is_final(), "{s:?}");
        }
    }
}
