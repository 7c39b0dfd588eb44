//! Global replanning: the paper's Algorithm 1, global part, with a GCOT service
//! (`[gcot]` in the configuration, [`serp_gcot_api::client::GcotClient`]).
//!
//! ```text
//! task ──► hold, ask GCOT (pose, new session) ──► plan → goal queue ──► drive goal 1, 2, …
//!                ▲                                                           │
//!                └──── ASE exhausted: hold, ask again with stuck_at(here) ◄──┘
//!                                                         last goal reached: done
//! ```
//!
//! A task is an instruction in plain language. The control socket's `task` command
//! ([`start_task`]) hands it to the runner ([`run`], an async task of the daemon), which asks
//! the service on a blocking-pool thread (`spawn_blocking`: the call may take seconds and
//! never runs on a runtime core thread) while the robot holds. The plan's steps become a
//! [`GoalQueue`]: each step's `via` points (the passages to cross), then its `position`,
//! each an ordinary navigation goal (x, y). The control loop tells the runner how each goal
//! ended ([`TaskBoard::goal_ended`]): reached → the next goal, and after the last one the
//! task is done; ASE exhausted → the service is asked again with the same session and
//! `feedback: [stuck_at(where the robot is)]`, the robot holding, and the new plan replaces
//! the queue; dropped for any other reason → the task is cancelled.
//!
//! A kill, an operator hold or a new goal cancels the task, so does a new task; a service
//! error (unreachable, timeout, not plannable, a malformed reply) fails it. Either way the
//! robot holds with a STATUSTEXT saying why, and nothing moves until the operator asks for
//! something new. The runner's goals pass through the navigation requests like the
//! operator's ([`NavKind::Goal`]), only while no other request came in meanwhile, so the
//! control loop's arming rules hold for them too. Without `[gcot]` no runner runs, the
//! `task` command is refused, and an exhausted ASE drops the goal as before.
//!
//! [`Planner`] is the task's state machine, free of threads and I/O; the runner around it
//! makes the calls and requests it asks for. The control socket's `status` shows its
//! [`TaskReport`].

use crate::events::{Events, Severity};
use crate::nav_outcome::{NavState, Outcome, Reason};
use crate::state::{Goal, HoldReason, NavKind, Shared, lock};
use serde::{Deserialize, Serialize};
use serp_core::kinematics::Pose;
use serp_gcot_api::client::{ClientError, GcotClient};
use serp_gcot_api::{Feedback, Method, PlanRequest, PlanResponse, PlanStep};
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};
use tokio::sync::mpsc;
use tokio::task::JoinHandle;
use tracing::{error, info};

/// Notices the runner's inbox holds; beyond it the control loop's are dropped (only a
/// runner that is not reading, i.e. none without `[gcot]`, lets it fill).
const INBOX: usize = 64;
/// Longest instruction accepted [bytes].
pub const MAX_INSTRUCTION: usize = 4096;

/// How the control loop finished a goal.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GoalEnd {
    /// Reached within the goal tolerance.
    Reached,
    /// Local replanning (ASE) was exhausted with the robot at `at` (world frame).
    Exhausted {
        /// Where the robot gave up [m, m, rad].
        at: Pose,
    },
    /// Refused (off the map, in an obstacle, no way through, not localised): the task
    /// fails.
    Refused(Reason),
    /// Given up for another reason: a kill, lost perception, an ASE error, an operator hold,
    /// or disarmed before it began; the task is cancelled.
    Dropped(Reason),
}

impl GoalEnd {
    /// How a goal that ended with `outcome`, the robot at `at` if known, ends for a task.
    pub fn of(outcome: Outcome, at: Option<Pose>) -> GoalEnd {
        match (outcome.reason(), at) {
            (None, _) => GoalEnd::Reached,
            (Some(Reason::AseExhausted), Some(at)) => GoalEnd::Exhausted { at },
            (Some(why), _) if outcome.state() == NavState::Refused => GoalEnd::Refused(why),
            (Some(why), _) => GoalEnd::Dropped(why),
        }
    }
}

/// What the runner is told.
#[derive(Clone, Debug, PartialEq)]
enum Input {
    /// The operator asked for a task.
    Start {
        instruction: String,
        session: String,
        pose: Pose,
    },
    /// The control loop finished the goal request `seq`.
    GoalEnded { seq: u64, end: GoalEnd },
    /// The kill latch was set.
    Disarmed,
}

/// Where a task stands.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TaskState {
    /// No task yet.
    #[default]
    Idle,
    /// Waiting for GCOT's plan; the robot holds.
    Planning,
    /// Driving the plan's goals.
    Driving,
    /// The last goal was reached.
    Done,
    /// GCOT gave no usable plan; the robot holds.
    Failed,
    /// A kill, a hold, a new goal or a new task ended it; the robot holds.
    Cancelled,
}

/// The task as the control socket's `status` shows it.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct TaskReport {
    /// The instruction.
    pub instruction: Option<String>,
    /// The session id sent with every request of the task.
    pub session: Option<String>,
    /// Where it stands.
    pub state: TaskState,
    /// The plan step being driven, 1-based (0: none yet).
    pub step: usize,
    /// Steps in the plan.
    pub steps: usize,
    /// The step being driven in the paper's notation, `goto(id[tag])`.
    pub target: Option<String>,
    /// The goal being driven to (a passage of the step, or its target).
    pub goal: Option<Goal>,
    /// The plan in the paper's notation.
    pub plan_text: Option<String>,
    /// Replans after an exhausted ASE.
    pub replans: u32,
    /// Why the task last failed or was cancelled.
    pub last_error: Option<String>,
}

/// What the daemon's tasks share about global replanning: the runner's inbox and its
/// report. Lives in [`Shared`].
#[derive(Debug)]
pub struct TaskBoard {
    inbox: mpsc::Sender<Input>,
    /// The inbox's receiving end until the runner takes it.
    unclaimed: Mutex<Option<mpsc::Receiver<Input>>>,
    report: Mutex<TaskReport>,
    /// Whether a runner serves tasks (`[gcot]` configured).
    serving: AtomicBool,
    /// Tasks started, numbering the sessions.
    started: AtomicU64,
}

impl Default for TaskBoard {
    fn default() -> Self {
        let (inbox, unclaimed) = mpsc::channel(INBOX);
        TaskBoard {
            inbox,
            unclaimed: Mutex::new(Some(unclaimed)),
            report: Mutex::new(TaskReport::default()),
            serving: AtomicBool::new(false),
            started: AtomicU64::new(0),
        }
    }
}

impl TaskBoard {
    /// The control loop finished goal request `seq` this way (no allocation: it is called
    /// from the tick).
    pub fn goal_ended(&self, seq: u64, end: GoalEnd) {
        let _ = self.inbox.try_send(Input::GoalEnded { seq, end });
    }

    /// The kill latch was set (a task, even one waiting for its plan, is cancelled).
    pub fn disarmed(&self) {
        let _ = self.inbox.try_send(Input::Disarmed);
    }

    /// The task as it stands.
    pub fn report(&self) -> TaskReport {
        lock(&self.report).clone()
    }

    /// Takes the inbox for the runner, and marks tasks served; `None` if taken already.
    fn claim(&self) -> Option<mpsc::Receiver<Input>> {
        let inbox = lock(&self.unclaimed).take()?;
        self.serving.store(true, Ordering::SeqCst);
        Some(inbox)
    }
}

/// The control socket's `task` command: starts a task for `instruction` from the robot's
/// current pose. Returns the task's session id, or why it was refused (no `[gcot]`, not
/// armed, not localised, a bad instruction).
pub fn start_task(shared: &Shared, instruction: &str) -> Result<String, String> {
    let board = &shared.task;
    if !board.serving.load(Ordering::SeqCst) {
        return Err("no GCOT service configured ([gcot] in the config)".into());
    }
    let instruction = instruction.trim();
    if instruction.is_empty() || instruction.len() > MAX_INSTRUCTION {
        return Err(format!("instruction must be 1 to {MAX_INSTRUCTION} bytes"));
    }
    if !shared.safety.arming().is_armed() {
        return Err("not armed: arm over MAVLink first".into());
    }
    let status = shared.status();
    if !status.localised {
        return Err("not localised: no fresh pose from perception to plan from".into());
    }
    let n = board.started.fetch_add(1, Ordering::SeqCst) + 1;
    let unix_s = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let session = format!("{}-{unix_s}-{n}", shared.robot_id);
    board
        .inbox
        .try_send(Input::Start {
            instruction: instruction.to_string(),
            session: session.clone(),
            pose: status.pose,
        })
        .map_err(|_| "the global planner is busy: try again".to_string())?;
    Ok(session)
}

/// One goal of a task: a passage to cross or a step's target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Waypoint {
    /// The goal (x, y) [m].
    pub goal: Goal,
    /// Index of the plan step it belongs to.
    pub step: usize,
}

/// A plan's goals in driving order: each step's `via` points, then its `position`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GoalQueue {
    waypoints: VecDeque<Waypoint>,
}

impl GoalQueue {
    /// The goals of `plan` (heights dropped: goals are planar).
    pub fn new(plan: &[PlanStep]) -> Self {
        let waypoints = plan
            .iter()
            .enumerate()
            .flat_map(|(step, s)| {
                s.via
                    .iter()
                    .chain(std::iter::once(&s.position))
                    .map(move |p| Waypoint {
                        goal: Goal {
                            x: p[0],
                            y: p[1],
                            yaw: None,
                        },
                        step,
                    })
            })
            .collect();
        GoalQueue { waypoints }
    }

    /// The next goal, taken off the queue; `None` when all were driven.
    pub fn pop(&mut self) -> Option<Waypoint> {
        self.waypoints.pop_front()
    }

    /// Goals left.
    pub fn len(&self) -> usize {
        self.waypoints.len()
    }

    /// Whether no goal is left.
    pub fn is_empty(&self) -> bool {
        self.waypoints.is_empty()
    }
}

/// What the runner must do for the [`Planner`].
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    /// Nothing.
    Idle,
    /// Ask GCOT for `request` on behalf of task `task`; with `hold`, stop the robot first.
    Ask {
        /// The task asking (its reply is dropped if another task runs by then).
        task: u64,
        /// The request.
        request: PlanRequest,
        /// Stop the robot first (it may be driving an operator's goal).
        hold: bool,
    },
    /// Request this goal, then tell [`Planner::issued`] its request number, or
    /// [`Planner::superseded`] if another request came first.
    Drive(Goal),
}

/// A task in progress.
#[derive(Debug)]
struct Task {
    id: u64,
    instruction: String,
    session: String,
    plan: Vec<PlanStep>,
    queue: GoalQueue,
    /// The goal request being driven, once issued.
    driving: Option<u64>,
}

/// The task state machine: what each event leads to, with the report and STATUSTEXTs.
#[derive(Debug)]
pub struct Planner {
    events: Events,
    task: Option<Task>,
    report: TaskReport,
    /// Tasks begun, numbering them.
    begun: u64,
}

impl Planner {
    /// A planner with no task, reporting on `events`.
    pub fn new(events: Events) -> Self {
        Planner {
            events,
            task: None,
            report: TaskReport::default(),
            begun: 0,
        }
    }

    /// The task as it stands.
    pub fn report(&self) -> &TaskReport {
        &self.report
    }

    /// A new task (replacing any): hold and ask GCOT from `pose`.
    pub fn start(&mut self, instruction: String, session: String, pose: Pose) -> Step {
        self.begun += 1;
        self.report = TaskReport {
            instruction: Some(instruction.clone()),
            session: Some(session.clone()),
            state: TaskState::Planning,
            ..TaskReport::default()
        };
        let task = Task {
            id: self.begun,
            instruction,
            session,
            plan: Vec::new(),
            queue: GoalQueue::default(),
            driving: None,
        };
        let step = ask(&task, pose, Vec::new(), true);
        self.task = Some(task);
        self.events
            .emit(Severity::Info, format_args!("task: asking GCOT for a plan"));
        step
    }

    /// GCOT answered task `id`'s request (a stale answer is dropped).
    pub fn planned(&mut self, id: u64, reply: Result<PlanResponse, ClientError>) -> Step {
        let Some(task) = self
            .task
            .as_mut()
            .filter(|t| t.id == id && t.driving.is_none())
        else {
            return Step::Idle;
        };
        match reply {
            Ok(plan) if plan.plan.is_empty() => {
                self.fail("GCOT returned a plan without steps".into(), "empty plan")
            }
            Ok(plan) => {
                task.queue = GoalQueue::new(&plan.plan);
                task.plan = plan.plan;
                self.report.steps = task.plan.len();
                self.report.plan_text = Some(plan.plan_text);
                self.events.emit(
                    Severity::Info,
                    format_args!("task plan: {} steps", self.report.steps),
                );
                self.next_goal()
            }
            Err(e) => self.fail(e.to_string(), &summary(&e)),
        }
    }

    /// The runner requested the goal of the last [`Step::Drive`] as request `seq`.
    pub fn issued(&mut self, seq: u64) {
        if let Some(task) = self.task.as_mut() {
            task.driving = Some(seq);
        }
    }

    /// The control loop finished goal request `seq` (another request's end is ignored).
    pub fn goal_ended(&mut self, seq: u64, end: GoalEnd) -> Step {
        let Some(task) = self.task.as_mut().filter(|t| t.driving == Some(seq)) else {
            return Step::Idle;
        };
        match end {
            GoalEnd::Reached => self.next_goal(),
            GoalEnd::Exhausted { at } => {
                task.driving = None;
                let stuck = Feedback::StuckAt {
                    position: [at.x, at.y, 0.0],
                };
                let step = ask(task, at, vec![stuck], false);
                self.report.state = TaskState::Planning;
                self.report.goal = None;
                self.report.replans += 1;
                self.events.emit(
                    Severity::Notice,
                    format_args!("task: ASE exhausted, asking GCOT again"),
                );
                step
            }
            GoalEnd::Refused(why) => {
                let at = self
                    .report
                    .goal
                    .map_or(String::new(), |g| format!(" ({:.2}, {:.2})", g.x, g.y));
                self.fail(format!("goal{at} refused: {}", why.text()), why.text())
            }
            GoalEnd::Dropped(why) => {
                self.cancel(why.text());
                Step::Idle
            }
        }
    }

    /// The kill latch was set: a task is cancelled.
    pub fn disarmed(&mut self) {
        self.cancel("disarmed");
    }

    /// Another navigation request (an operator's goal or hold) came in: a task is
    /// cancelled.
    pub fn superseded(&mut self) {
        self.cancel("operator goal or hold");
    }

    /// Whether a task is planning or driving.
    pub fn active(&self) -> bool {
        self.task.is_some()
    }

    /// Drives the next goal of the queue, or ends the task when none is left.
    fn next_goal(&mut self) -> Step {
        let Some(task) = self.task.as_mut() else {
            return Step::Idle;
        };
        task.driving = None;
        let Some(waypoint) = task.queue.pop() else {
            let steps = task.plan.len();
            self.task = None;
            self.report.state = TaskState::Done;
            self.report.goal = None;
            self.events
                .emit(Severity::Info, format_args!("task done: {steps} steps"));
            return Step::Idle;
        };
        let step = &task.plan[waypoint.step];
        let new_step = self.report.step != waypoint.step + 1;
        self.report.state = TaskState::Driving;
        self.report.step = waypoint.step + 1;
        self.report.target = Some(step.notation());
        self.report.goal = Some(waypoint.goal);
        if new_step {
            self.events.emit(
                Severity::Info,
                format_args!(
                    "task step {}/{}: {}",
                    waypoint.step + 1,
                    task.plan.len(),
                    step.id
                ),
            );
        }
        Step::Drive(waypoint.goal)
    }

    /// Ends the task as failed: `why` in the report, `short` in the STATUSTEXT.
    fn fail(&mut self, why: String, short: &str) -> Step {
        self.task = None;
        self.report.state = TaskState::Failed;
        self.report.goal = None;
        self.report.last_error = Some(why);
        self.events.emit(
            Severity::Warning,
            format_args!("task failed: {short}: holding"),
        );
        Step::Idle
    }

    /// Ends a running task as cancelled, because of `why`.
    fn cancel(&mut self, why: &str) {
        if self.task.take().is_none() {
            return;
        }
        self.report.state = TaskState::Cancelled;
        self.report.goal = None;
        self.report.last_error = Some(format!("cancelled: {why}"));
        self.events
            .emit(Severity::Notice, format_args!("task cancelled: {why}"));
    }
}

/// The request for `task` from `pose` after `feedback`.
fn ask(task: &Task, pose: Pose, feedback: Vec<Feedback>, hold: bool) -> Step {
    Step::Ask {
        task: task.id,
        request: PlanRequest {
            task: task.instruction.clone(),
            pose: Some(serp_gcot_api::Pose {
                position: [pose.x, pose.y, 0.0],
                yaw: pose.theta,
            }),
            feedback,
            session: Some(task.session.clone()),
            method: Method::Gcot,
        },
        hold,
    }
}

/// A service error in a few words, for a STATUSTEXT.
fn summary(e: &ClientError) -> String {
    match e {
        ClientError::Service { error, .. } => format!("GCOT {:?}", error.code),
        ClientError::Transport { timeout: true, .. } => "GCOT timed out".into(),
        ClientError::Transport { .. } => "GCOT unreachable".into(),
        ClientError::Status { status, .. } => format!("GCOT HTTP {status}"),
        ClientError::Malformed { .. } => "GCOT reply malformed".into(),
        ClientError::Config(_) => "GCOT client".into(),
    }
}

/// A GCOT call in flight: the task it is for and the blocking call.
type Pending = (u64, JoinHandle<Result<PlanResponse, ClientError>>);

/// The runner's state around the [`Planner`].
struct Runner {
    shared: Arc<Shared>,
    client: Arc<GcotClient>,
    planner: Planner,
    /// The navigation request number as the runner last saw it.
    seen: u64,
    /// The runner's own last request.
    own: Option<u64>,
    pending: Option<Pending>,
}

/// Runs global replanning with `client` until the daemon stops: serves the `task` command
/// and the control loop's goal ends (see the module doc). Returns at once if another runner
/// serves the daemon already.
pub async fn run(shared: Arc<Shared>, client: Arc<GcotClient>) {
    let Some(mut inbox) = shared.task.claim() else {
        error!("global planner: another one runs already");
        return;
    };
    let mut nav = shared.nav.subscribe();
    let mut runner = Runner {
        seen: nav.borrow_and_update().seq,
        planner: Planner::new(shared.events.clone()),
        shared,
        client,
        own: None,
        pending: None,
    };
    info!("global replanning: GCOT tasks served");
    loop {
        tokio::select! {
            input = inbox.recv() => match input {
                Some(input) => runner.take(input),
                None => return,
            },
            Ok(()) = nav.changed() => {
                let seq = nav.borrow_and_update().seq;
                runner.navigation_changed(seq);
            }
            (task, reply) = reply(&mut runner.pending) => {
                let step = runner.planner.planned(task, reply);
                runner.perform(step);
            }
        }
        *lock(&runner.shared.task.report) = runner.planner.report().clone();
    }
}

/// The reply of the call in flight; never ready without one.
async fn reply(pending: &mut Option<Pending>) -> (u64, Result<PlanResponse, ClientError>) {
    let Some((task, call)) = pending.as_mut() else {
        return std::future::pending().await;
    };
    let task = *task;
    let result = call
        .await
        .unwrap_or_else(|e| Err(ClientError::Config(format!("the GCOT call ended: {e}"))));
    *pending = None;
    (task, result)
}

impl Runner {
    fn take(&mut self, input: Input) {
        let step = match input {
            Input::Start {
                instruction,
                session,
                pose,
            } => self.planner.start(instruction, session, pose),
            Input::GoalEnded { seq, end } => self.planner.goal_ended(seq, end),
            Input::Disarmed => {
                self.planner.disarmed();
                Step::Idle
            }
        };
        self.perform(step);
    }

    /// A navigation request that is not the runner's own cancels the task.
    fn navigation_changed(&mut self, seq: u64) {
        if self.own != Some(seq) && self.planner.active() {
            self.planner.superseded();
        }
        self.seen = seq;
    }

    fn perform(&mut self, step: Step) {
        match step {
            Step::Idle => {}
            Step::Ask {
                task,
                request,
                hold,
            } => {
                if hold {
                    self.request(NavKind::Hold(HoldReason::Replanning), false);
                }
                let client = self.client.clone();
                let call = tokio::task::spawn_blocking(move || client.plan(&request));
                // A call still out for an earlier task finishes in the background, unheard.
                self.pending = Some((task, call));
            }
            Step::Drive(goal) => match self.request(NavKind::Goal(goal), true) {
                Some(seq) => self.planner.issued(seq),
                None => self.planner.superseded(),
            },
        }
    }

    /// Queues `kind` (with `only_if_unchanged`: unless another request came in since the
    /// runner last looked) and returns its number.
    fn request(&mut self, kind: NavKind, only_if_unchanged: bool) -> Option<u64> {
        let seen = only_if_unchanged.then_some(self.seen);
        let issued = self.shared.request_unless_changed(kind, seen);
        if let Some(seq) = issued {
            (self.own, self.seen) = (Some(seq), seq);
        }
        issued
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Event;
    use serp_gcot_api::{ApiError, ErrorCode, TargetKind, TokenFigures};
    use tokio::sync::mpsc::Receiver;

    fn step(id: &str, position: [f64; 2], via: &[[f64; 2]]) -> PlanStep {
        PlanStep {
            action: "goto".into(),
            id: id.into(),
            tag: "room".into(),
            kind: TargetKind::Room,
            position: [position[0], position[1], 0.5],
            via: via.iter().map(|v| [v[0], v[1], 0.0]).collect(),
            subtask: 0,
        }
    }

    fn plan(steps: Vec<PlanStep>) -> PlanResponse {
        PlanResponse {
            session: None,
            method: Method::Gcot,
            reasoner: "offline".into(),
            subtasks: vec!["t".into()],
            plan_text: steps
                .iter()
                .map(PlanStep::notation)
                .collect::<Vec<_>>()
                .join(", "),
            plan: steps,
            graph_ids: vec![],
            graph_text: String::new(),
            graph_updates: vec![],
            tokens: TokenFigures {
                encoding: "o200k_base".into(),
                graph_tokens: 1,
                full_graph_tokens: 2,
                calls: 1,
                rgtr: 0.5,
                prompt_tokens: 0,
                completion_tokens: 0,
            },
            iterations: 1,
            selected: Vec::new(),
            latency_ms: 1.0,
        }
    }

    fn goal(x: f64, y: f64) -> Goal {
        Goal { x, y, yaw: None }
    }

    fn texts(rx: &mut Receiver<Event>) -> Vec<String> {
        std::iter::from_fn(|| rx.try_recv().ok())
            .map(|e| e.text().to_string())
            .collect()
    }

    /// A planner that started a task from (1, 2) and got `steps` planned.
    fn driving(steps: Vec<PlanStep>) -> (Planner, Receiver<Event>, Step) {
        let (events, rx) = Events::new(64);
        let mut p = Planner::new(events);
        let Step::Ask {
            task,
            request,
            hold,
        } = p.start("go".into(), "s-1".into(), Pose::new(1.0, 2.0, 0.3))
        else {
            panic!("a task starts by asking");
        };
        assert!(hold, "the robot holds while GCOT plans");
        assert_eq!(request.session.as_deref(), Some("s-1"));
        assert_eq!(request.pose.unwrap().position, [1.0, 2.0, 0.0]);
        assert!(request.feedback.is_empty());
        let first = p.planned(task, Ok(plan(steps)));
        (p, rx, first)
    }

    /// The next goal request after `after`, waiting for it (at most 30 s).
    async fn next_goal_request(shared: &Shared, after: u64) -> (u64, Goal) {
        let mut nav = shared.nav.subscribe();
        let request = tokio::time::timeout(
            std::time::Duration::from_secs(30),
            nav.wait_for(|r| r.seq > after && matches!(r.kind, NavKind::Goal(_))),
        )
        .await
        .expect("no goal requested")
        .map(|r| *r)
        .unwrap();
        match request.kind {
            NavKind::Goal(goal) => (request.seq, goal),
            _ => unreachable!(),
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn the_runner_replans_after_exhaustion_and_yields_to_an_operator_goal() {
        use serp_llm::loopback::{LoopbackServer, ScriptedResponse};
        let reply = |steps| serde_json::to_value(plan(steps)).unwrap();
        let server = LoopbackServer::start(vec![
            ScriptedResponse::json(200, &reply(vec![step("a", [2.0, 0.0], &[])])),
            ScriptedResponse::json(200, &reply(vec![step("b", [5.0, 5.0], &[])])),
        ])
        .unwrap();
        let client = GcotClient::new(serp_gcot_api::client::ClientSettings {
            base_url: server.base_url().trim_end_matches("/v1").to_string(),
            token: None,
            timeout: std::time::Duration::from_secs(5),
            retries: 0,
            backoff: std::time::Duration::from_millis(10),
        })
        .unwrap();
        let (events, _rx) = Events::new(64);
        let params = serp_core::params::PlannerParams::default();
        let shared = Arc::new(Shared::new("r".into(), 0, params, true, events));
        lock(&shared.status).localised = true;
        tokio::spawn(run(shared.clone(), Arc::new(client)));
        let session = loop {
            match start_task(&shared, "go") {
                Ok(session) => break session,
                Err(_) => tokio::time::sleep(std::time::Duration::from_millis(5)).await,
            }
        };
        let (first, goal_a) = next_goal_request(&shared, 0).await;
        assert_eq!(goal_a, goal(2.0, 0.0));
        let stuck = Pose::new(1.5, 0.2, 0.0);
        shared
            .task
            .goal_ended(first, GoalEnd::Exhausted { at: stuck });
        let (second, goal_b) = next_goal_request(&shared, first).await;
        assert_eq!(goal_b, goal(5.0, 5.0), "the new plan replaces the queue");
        let requests = server.requests();
        assert_eq!(requests.len(), 2);
        assert_eq!(requests[1].body["session"], session.as_str());
        assert_eq!(
            requests[1].body["feedback"],
            serde_json::json!([{"kind": "stuck_at", "position": [1.5, 0.2, 0.0]}])
        );
        shared.request(NavKind::Goal(goal(9.0, 9.0)));
        let seen = shared.nav.subscribe();
        for _ in 0..3000 {
            if shared.task.report().state == TaskState::Cancelled {
                break;
            }
            tokio::time::sleep(std::time::Duration::from_millis(10)).await;
        }
        let report = shared.task.report();
        assert_eq!(report.state, TaskState::Cancelled, "{report:?}");
        assert_eq!(report.replans, 1);
        shared.task.goal_ended(second, GoalEnd::Reached);
        tokio::time::sleep(std::time::Duration::from_millis(50)).await;
        assert!(
            !seen.has_changed().unwrap(),
            "a cancelled task requests nothing more"
        );
    }

    #[test]
    fn a_task_needs_a_runner_an_armed_robot_a_pose_and_an_instruction() {
        let shared = |armed| {
            let (events, _rx) = Events::new(8);
            let params = serp_core::params::PlannerParams::default();
            Shared::new("r1".into(), 0, params, armed, events)
        };
        let unarmed = shared(false);
        let e = start_task(&unarmed, "go").unwrap_err();
        assert!(e.contains("[gcot]"), "{e}");
        let _inbox = unarmed.task.claim().unwrap();
        assert!(unarmed.task.claim().is_none(), "one runner");
        assert!(
            start_task(&unarmed, "go")
                .unwrap_err()
                .contains("not armed")
        );
        let armed = shared(true);
        let mut inbox = armed.task.claim().unwrap();
        assert!(start_task(&armed, " ").unwrap_err().contains("instruction"));
        assert!(
            start_task(&armed, "go")
                .unwrap_err()
                .contains("not localised")
        );
        let pose = Pose::new(3.0, 4.0, 0.5);
        {
            let mut status = lock(&armed.status);
            status.localised = true;
            status.pose = pose;
        }
        let session = start_task(&armed, "  go  ").unwrap();
        assert!(
            session.starts_with("r1-") && session.ends_with("-1"),
            "{session}"
        );
        assert_eq!(
            inbox.try_recv().unwrap(),
            Input::Start {
                instruction: "go".into(),
                session,
                pose
            }
        );
    }

    #[test]
    fn a_refused_goal_fails_the_task_with_the_reason_and_outcomes_map_to_goal_ends() {
        let (mut p, mut rx, _) = driving(vec![step("a", [3.0, 0.0], &[])]);
        p.issued(4);
        assert_eq!(p.goal_ended(4, GoalEnd::Refused(Reason::NoWay)), Step::Idle);
        assert_eq!(p.report().state, TaskState::Failed);
        assert_eq!(
            p.report().last_error.as_deref(),
            Some("goal (3.00, 0.00) refused: no way through")
        );
        assert_eq!(
            texts(&mut rx).last().map(String::as_str),
            Some("task failed: no way through: holding")
        );
        let at = Pose::new(1.0, 2.0, 0.0);
        let cases = [
            (Outcome::REACHED, Some(at), GoalEnd::Reached),
            (
                Outcome::abandoned(Reason::AseExhausted),
                Some(at),
                GoalEnd::Exhausted { at },
            ),
            (
                Outcome::abandoned(Reason::AseExhausted),
                None,
                GoalEnd::Dropped(Reason::AseExhausted),
            ),
            (
                Outcome::refused(Reason::OffMap),
                None,
                GoalEnd::Refused(Reason::OffMap),
            ),
            (
                Outcome::perception(Reason::PerceptionSilent),
                Some(at),
                GoalEnd::Dropped(Reason::PerceptionSilent),
            ),
            (
                Outcome::cancelled(Reason::Disarmed),
                None,
                GoalEnd::Dropped(Reason::Disarmed),
            ),
        ];
        for (outcome, at, end) in cases {
            assert_eq!(GoalEnd::of(outcome, at), end, "{outcome:?}");
        }
    }

    #[test]
    fn the_queue_drives_each_steps_passages_then_its_target() {
        let steps = [
            step("a", [3.0, 0.0], &[[1.0, 0.0], [2.0, 0.0]]),
            step("b", [5.0, 1.0], &[]),
        ];
        let mut q = GoalQueue::new(&steps);
        assert_eq!(q.len(), 4);
        let order: Vec<(f64, f64, usize)> = std::iter::from_fn(|| q.pop())
            .map(|w| (w.goal.x, w.goal.y, w.step))
            .collect();
        assert_eq!(
            order,
            [(1.0, 0.0, 0), (2.0, 0.0, 0), (3.0, 0.0, 0), (5.0, 1.0, 1)]
        );
        assert!(q.is_empty());
    }

    #[test]
    fn reaching_each_goal_starts_the_next_and_the_last_ends_the_task() {
        let (mut p, mut rx, first) = driving(vec![
            step("a", [3.0, 0.0], &[[2.0, 0.0]]),
            step("b", [5.0, 1.0], &[]),
        ]);
        assert_eq!(first, Step::Drive(goal(2.0, 0.0)));
        p.issued(7);
        assert_eq!((p.report().step, p.report().steps), (1, 2));
        assert_eq!(p.report().state, TaskState::Driving);
        assert_eq!(
            p.goal_ended(6, GoalEnd::Reached),
            Step::Idle,
            "another goal's end is not the task's"
        );
        assert_eq!(
            p.goal_ended(7, GoalEnd::Reached),
            Step::Drive(goal(3.0, 0.0))
        );
        assert_eq!(
            p.goal_ended(7, GoalEnd::Reached),
            Step::Idle,
            "until issued, no goal is the task's"
        );
        p.issued(8);
        assert_eq!(
            p.goal_ended(8, GoalEnd::Reached),
            Step::Drive(goal(5.0, 1.0))
        );
        p.issued(9);
        assert_eq!(p.report().step, 2);
        assert_eq!(p.report().target.as_deref(), Some("goto(b[room])"));
        assert_eq!(p.goal_ended(9, GoalEnd::Reached), Step::Idle);
        assert_eq!(p.report().state, TaskState::Done);
        assert!(!p.active());
        let texts = texts(&mut rx);
        assert_eq!(
            texts,
            [
                "task: asking GCOT for a plan",
                "task plan: 2 steps",
                "task step 1/2: a",
                "task step 2/2: b",
                "task done: 2 steps"
            ]
        );
    }

    #[test]
    fn an_exhausted_ase_asks_again_with_the_session_and_where_it_stuck() {
        let (mut p, _rx, _) = driving(vec![step("a", [9.0, 0.0], &[[4.0, 0.0]])]);
        p.issued(3);
        let stuck = Pose::new(2.5, 0.1, 0.2);
        let Step::Ask {
            task,
            request,
            hold,
        } = p.goal_ended(3, GoalEnd::Exhausted { at: stuck })
        else {
            panic!("exhaustion asks GCOT again");
        };
        assert!(!hold, "the control loop dropped the goal already");
        assert_eq!(request.session.as_deref(), Some("s-1"));
        assert_eq!(
            request.feedback,
            [Feedback::StuckAt {
                position: [2.5, 0.1, 0.0]
            }]
        );
        assert_eq!(request.pose.unwrap().position, [2.5, 0.1, 0.0]);
        assert_eq!(
            (p.report().state, p.report().replans),
            (TaskState::Planning, 1)
        );
        let replanned = p.planned(task, Ok(plan(vec![step("c", [2.5, 3.0], &[])])));
        assert_eq!(
            replanned,
            Step::Drive(goal(2.5, 3.0)),
            "the new plan replaces the queue"
        );
        p.issued(4);
        assert_eq!(p.goal_ended(4, GoalEnd::Reached), Step::Idle);
        assert_eq!(p.report().state, TaskState::Done);
    }

    #[test]
    fn a_service_error_fails_the_task_and_says_why() {
        let (events, mut rx) = Events::new(64);
        let mut p = Planner::new(events);
        let Step::Ask { task, .. } = p.start("go".into(), "s".into(), Pose::default()) else {
            panic!()
        };
        let refused = ClientError::Service {
            status: 422,
            error: ApiError::new(ErrorCode::NotPlannable, "every way is blocked"),
            attempts: 1,
        };
        assert_eq!(p.planned(task, Err(refused)), Step::Idle);
        assert_eq!(p.report().state, TaskState::Failed);
        assert!(
            p.report()
                .last_error
                .as_deref()
                .is_some_and(|e| e.contains("every way is blocked")),
            "{:?}",
            p.report()
        );
        assert!(!p.active());
        assert_eq!(
            texts(&mut rx).last().map(String::as_str),
            Some("task failed: GCOT NotPlannable: holding")
        );
        let Step::Ask { task, .. } = p.start("go".into(), "s2".into(), Pose::default()) else {
            panic!()
        };
        assert_eq!(p.planned(task, Ok(plan(vec![]))), Step::Idle);
        assert_eq!(p.report().state, TaskState::Failed, "an empty plan fails");
    }

    #[test]
    fn kills_holds_new_tasks_and_dropped_goals_cancel_and_stale_replies_are_dropped() {
        let (events, _rx) = Events::new(64);
        let mut p = Planner::new(events);
        let Step::Ask { task: old, .. } = p.start("a".into(), "s1".into(), Pose::default()) else {
            panic!()
        };
        p.disarmed();
        assert_eq!(p.report().state, TaskState::Cancelled);
        assert_eq!(
            p.planned(old, Ok(plan(vec![step("a", [1.0, 1.0], &[])]))),
            Step::Idle,
            "the plan of a cancelled task is not driven"
        );
        let Step::Ask { task: first, .. } = p.start("b".into(), "s2".into(), Pose::default())
        else {
            panic!()
        };
        let Step::Ask { task: second, .. } = p.start("c".into(), "s3".into(), Pose::default())
        else {
            panic!()
        };
        assert_eq!(
            p.planned(first, Ok(plan(vec![step("a", [1.0, 1.0], &[])]))),
            Step::Idle,
            "a replaced task's reply is dropped"
        );
        let drive = p.planned(second, Ok(plan(vec![step("a", [1.0, 1.0], &[])])));
        assert_eq!(drive, Step::Drive(goal(1.0, 1.0)));
        p.issued(5);
        p.superseded();
        assert_eq!(p.report().state, TaskState::Cancelled);
        assert_eq!(p.goal_ended(5, GoalEnd::Reached), Step::Idle);
        let (mut p, _rx, _) = driving(vec![step("a", [1.0, 1.0], &[])]);
        p.issued(2);
        assert_eq!(
            p.goal_ended(2, GoalEnd::Dropped(Reason::Disarmed)),
            Step::Idle
        );
        assert_eq!(p.report().state, TaskState::Cancelled);
        assert!(!p.active());
    }
}
