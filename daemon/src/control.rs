//! The control loop: a fixed-rate task (default 50 Hz) that turns the latest perception and
//! the global path into one base command per tick.
//!
//! Each tick: live parameter changes → operator navigation requests → perception snapshot
//! (copied into buffers sized at start) → pose estimate (the perception pose dead-reckoned
//! with the base's measured speed and steering since it arrived) → path reference → MPC →
//! [`crate::safety::Safety::command`] → status. The path reference drives the planned path's
//! forward and reverse stretches in turn ([`SegmentTracker`]: signed speeds, the robot's
//! heading), moving on at each cusp once the measured speed says the robot stopped there.
//! Nothing here allocates once the buffers have been sized: `tests/control_allocations.rs`
//! counts it.
//!
//! The loop stops the robot and drops its goal (so that nothing resumes by itself) when the
//! latch is set, when perception goes stale, and when the goal is reached. Only a new goal
//! moves it again; after a kill, an explicit arm as well.
//!
//! While driving, every tick goes to [`Recovery`]'s failure detector; on a failure the loop
//! holds while an ASE epoch is computed, then retries with the new parameters (see
//! [`crate::recovery`]).
//!
//! Every goal's end — reached, refused (by the navigator, or not localised when taken),
//! abandoned (ASE), stopped for lack of perception, cancelled — goes to the goal's record
//! ([`crate::nav_outcome`]) and to the GCOT task board ([`crate::global_plan::TaskBoard`]),
//! which drives a task's next goal; so does every kill.

use crate::config::{ControlConfig, PerceptionConfig};
use crate::events::Severity;
use crate::global_plan::GoalEnd;
use crate::nav_outcome::{NavState, Outcome, Reason};
use crate::recovery::{AseParts, Recovery, Verdict};
use crate::state::{ActiveGoal, HoldReason, Mode, NavKind, NavRequest, Shared, Status};
use nalgebra::Vector2;
use serp_core::ase::failure::Sample;
use serp_core::closed_loop::Sensor;
use serp_core::guard::{self, MotionGuard};
use serp_core::kinematics::{Control, Pose, wrap_angle};
use serp_core::mpc::{ConfigError, Mpc, Plan, RefPoint, RobotModel, StepInput};
use serp_core::reference::SegmentTracker;
use serp_hal::base::{Base, Feedback};
use serp_hal::perception::MAX_POINTS;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::watch;
use tokio::time::{Instant, MissedTickBehavior, interval};

/// Samples kept for the tick-time and wake-up-lateness percentiles.
const TIMING_WINDOW: usize = 512;

/// Below this speed [m/s] a robot within the goal's radius but not yet facing its heading
/// counts as arrived: the path ends there, it will turn no further.
const ARRIVED_SPEED: f64 = 0.02;

/// How far ahead of the robot the path's line is taken for a reverse before a retry to
/// rejoin [m]: about a car's length, where a stalled robot's front meets what stopped it.
const BACKUP_LINE_AHEAD: f64 = 1.0;

/// Where the pose comes from: the last perception frame and when it arrived.
#[derive(Clone, Copy, Debug)]
struct Fix {
    pose: Pose,
    seq: u32,
    at: Instant,
}

/// Rolling tick timing (fixed buffers).
struct Timing {
    tick_ms: Box<[f64; TIMING_WINDOW]>,
    late_ms: Box<[f64; TIMING_WINDOW]>,
    scratch: Box<[f64; TIMING_WINDOW]>,
    n: usize,
}

impl Timing {
    fn new() -> Self {
        Timing {
            tick_ms: Box::new([0.0; TIMING_WINDOW]),
            late_ms: Box::new([0.0; TIMING_WINDOW]),
            scratch: Box::new([0.0; TIMING_WINDOW]),
            n: 0,
        }
    }

    fn record(&mut self, tick_ms: f64, late_ms: f64) {
        let i = self.n % TIMING_WINDOW;
        self.tick_ms[i] = tick_ms;
        self.late_ms[i] = late_ms;
        self.n += 1;
    }

    /// 99th percentile of the window of `which` [ms] (no allocation).
    fn p99(&mut self, late: bool) -> f64 {
        let len = self.n.min(TIMING_WINDOW);
        if len == 0 {
            return 0.0;
        }
        let src = if late { &self.late_ms } else { &self.tick_ms };
        let buf = &mut self.scratch[..len];
        buf.copy_from_slice(&src[..len]);
        let k = ((len as f64 * 0.99).ceil() as usize).clamp(1, len) - 1;
        *buf.select_nth_unstable_by(k, f64::total_cmp).1
    }
}

/// The loop's own state; built once, ticked forever.
pub struct ControlLoop<B: Base> {
    shared: Arc<Shared>,
    base: Arc<B>,
    mpc: Mpc,
    /// The last check of every motion command (see [`serp_core::guard`]).
    guard: MotionGuard,
    robot: RobotModel,
    config: ControlConfig,
    perception: PerceptionConfig,
    reference: Vec<RefPoint>,
    world: Vec<Vector2<f64>>,
    sensor: Sensor,
    tracker: Option<SegmentTracker>,
    path_version: u64,
    goal: ActiveGoal,
    nav: watch::Receiver<NavRequest>,
    feedback: watch::Receiver<Feedback>,
    last_control: Control,
    params_version: u64,
    fix: Option<Fix>,
    /// When the last perception datagram (with a pose or without) arrived.
    heard: Option<Instant>,
    was_armed: bool,
    stale: bool,
    status: Status,
    timing: Timing,
    recovery: Recovery,
}

impl<B: Base> ControlLoop<B> {
    /// A loop for `robot` with the shared state's current parameters and local replanning
    /// with `ase` (see [`Recovery::new`]).
    pub fn new(
        shared: Arc<Shared>,
        base: Arc<B>,
        robot: RobotModel,
        config: ControlConfig,
        perception: PerceptionConfig,
        ase: AseParts,
    ) -> Result<Self, String> {
        let params = shared.params.get();
        let mpc = Mpc::new(robot.clone(), params).map_err(|e: ConfigError| e.to_string())?;
        let recovery = Recovery::new(&mpc, ase)?;
        let nav = shared.nav.subscribe();
        let feedback = base.feedback();
        Ok(ControlLoop {
            reference: vec![RefPoint::default(); mpc.reference_capacity()],
            world: Vec::with_capacity(MAX_POINTS),
            sensor: Sensor::new(params.max_points, perception.range),
            params_version: shared.params.version(),
            guard: MotionGuard::new(&robot, 1.0 / config.rate, MAX_POINTS),
            was_armed: shared.safety.arming().is_armed(),
            shared,
            base,
            mpc,
            robot,
            config,
            perception,
            tracker: None,
            path_version: 0,
            goal: None,
            nav,
            feedback,
            last_control: Control::default(),
            fix: None,
            heard: None,
            stale: false,
            status: Status::default(),
            timing: Timing::new(),
            recovery,
        })
    }

    /// Runs at `config.rate` until `stop` turns true (or its sender is gone).
    pub async fn run(mut self, mut stop: watch::Receiver<bool>) {
        let period = Duration::from_secs_f64(1.0 / self.config.rate);
        let mut tick = interval(period);
        tick.set_missed_tick_behavior(MissedTickBehavior::Skip);
        let mut due = Instant::now();
        loop {
            tokio::select! {
                _ = tick.tick() => {}
                changed = stop.wait_for(|s| *s) => {
                    let _ = changed;
                    return;
                }
            }
            let began = Instant::now();
            let late = began.saturating_duration_since(due);
            self.tick(began);
            let took = began.elapsed();
            due += period;
            if due < began {
                due = began + period;
            }
            self.account(took, late, period);
        }
    }

    fn account(&mut self, took: Duration, late: Duration, period: Duration) {
        self.timing
            .record(took.as_secs_f64() * 1e3, late.as_secs_f64() * 1e3);
        if took > period {
            self.status.overruns += 1;
            if self.status.overruns.is_power_of_two() {
                let ms = took.as_secs_f64() * 1e3;
                self.shared.events.emit(
                    Severity::Warning,
                    format_args!("tick overrun {ms:.1} ms (#{})", self.status.overruns),
                );
            }
        }
        if self.status.ticks.is_multiple_of(50) {
            self.status.tick_p99_ms = self.timing.p99(false);
            self.status.late_p99_ms = self.timing.p99(true);
        }
    }

    /// One control tick at `now`.
    pub fn tick(&mut self, now: Instant) {
        self.sync_params();
        self.take_request();
        self.watch_latch();
        self.read_perception();
        self.take_path();
        let feedback = *self.feedback.borrow();
        let pose = self.pose_estimate(now, &feedback);
        let control = self.decide(now, pose, feedback.speed);
        let control = pose.map_or(control, |pose| self.guarded(pose, control));
        if self.was_armed {
            // Refused only when latched meanwhile (the latch already stopped the base) or
            // when the base is not ready (its driver holds a zero setpoint then).
            let _ = self.shared.safety.command(&*self.base, control);
        }
        self.last_control = control;
        self.publish(pose, &feedback, control);
    }

    fn sync_params(&mut self) {
        let version = self.shared.params.version();
        if version == self.params_version {
            return;
        }
        self.params_version = version;
        let params = self.shared.params.get();
        if let Err(e) = self.recovery.set_params(&params) {
            self.shared
                .events
                .emit(Severity::Warning, format_args!("ASE thresholds: {e}"));
        }
        match self.mpc.set_params(&params) {
            Ok(()) => self.shared.events.emit(
                Severity::Notice,
                format_args!("planner uses params v{version}"),
            ),
            Err(e) => self
                .shared
                .events
                .emit(Severity::Warning, format_args!("params not applied: {e}")),
        }
    }

    fn take_request(&mut self) {
        if !self.nav.has_changed().unwrap_or(false) {
            return;
        }
        let request = *self.nav.borrow_and_update();
        match request.kind {
            NavKind::None => {}
            NavKind::Goal(_) if !self.shared.safety.arming().is_armed() => {
                self.refuse(request.seq, Reason::NotArmed);
            }
            NavKind::Goal(_) if self.fix.is_none() || self.stale => {
                self.refuse(request.seq, Reason::NotLocalised);
            }
            NavKind::Goal(goal) => {
                self.set_goal(Some((request.seq, goal)));
                self.shared.goals.advance(request.seq, NavState::Planning);
            }
            NavKind::Hold(reason) => {
                self.end_goal(Outcome::cancelled(Reason::Hold(reason)), None);
                let why = match reason {
                    HoldReason::Operator => "operator",
                    HoldReason::GcsLost => "GCS heartbeat lost",
                    HoldReason::Replanning => "waiting for a GCOT plan",
                };
                self.shared
                    .events
                    .emit(Severity::Notice, format_args!("hold: {why}"));
            }
        }
    }

    fn set_goal(&mut self, goal: ActiveGoal) {
        if goal.is_some() || self.goal.is_some() {
            self.goal = goal;
            self.tracker = None;
            self.mpc.reset();
            self.recovery.restart(&self.shared, self.mpc.params());
            self.shared.active_goal.send_replace(goal);
        }
    }

    /// Refuses goal request `seq` before it began, because of `why`.
    fn refuse(&mut self, seq: u64, why: Reason) {
        let outcome = Outcome::refused(why);
        self.shared.goals.finish(seq, outcome);
        self.shared.task.goal_ended(seq, GoalEnd::of(outcome, None));
    }

    /// Ends the goal with `outcome` (the robot at `at`, if known), telling its record and
    /// the task board.
    fn end_goal(&mut self, outcome: Outcome, at: Option<Pose>) {
        if let Some((seq, _)) = self.goal {
            self.shared.goals.finish(seq, outcome);
            self.shared.task.goal_ended(seq, GoalEnd::of(outcome, at));
        }
        self.set_goal(None);
    }

    /// A kill drops the goal: arming again never resumes it.
    fn watch_latch(&mut self) {
        let armed = self.shared.safety.arming().is_armed();
        if self.was_armed && !armed {
            self.shared.task.disarmed();
            self.end_goal(Outcome::cancelled(Reason::Disarmed), None);
        }
        self.was_armed = armed;
    }

    /// Copies a new perception frame into the loop's buffers (world frame).
    fn read_perception(&mut self) {
        let snapshot = self.shared.feed.lock();
        self.heard = snapshot.received;
        let (Some(at), Some(pose)) = (snapshot.received, snapshot.perception.pose) else {
            return;
        };
        let seq = snapshot.perception.seq;
        if self.fix.is_some_and(|f| f.seq == seq && f.at == at) {
            return;
        }
        self.fix = Some(Fix { pose, seq, at });
        let (s, c) = pose.theta.sin_cos();
        self.world.clear();
        self.world
            .extend(snapshot.perception.points.iter().map(|p| {
                let (x, y) = (f64::from(p[0]), f64::from(p[1]));
                Vector2::new(pose.x + c * x - s * y, pose.y + s * x + c * y)
            }));
    }

    /// Takes a path the navigator delivered for the goal; a first path means driving, a
    /// delivery without one that gives the goal up ends it.
    fn take_path(&mut self) {
        let Some((seq, _)) = self.goal else {
            return;
        };
        let end = {
            let mut slot = self.shared.path.lock();
            if slot.version == self.path_version || slot.seq != seq {
                return;
            }
            self.path_version = slot.version;
            std::mem::swap(&mut self.tracker, &mut slot.path);
            slot.end
        };
        if let Some(outcome) = end {
            self.end_goal(outcome, None);
        } else if self.tracker.is_some() {
            self.shared.goals.advance(seq, NavState::Driving);
        }
    }

    /// The perception pose advanced by the measured motion since it arrived.
    fn pose_estimate(&self, now: Instant, feedback: &Feedback) -> Option<Pose> {
        let fix = self.fix?;
        let age = now.saturating_duration_since(fix.at).as_secs_f64();
        let measured = Control {
            v: feedback.speed,
            steer: feedback.steer,
        };
        let pose = self.robot.kinematics.step(fix.pose, measured, age);
        Some(pose)
    }

    /// The command for this tick: the MPC's while navigating, else a stop.
    fn decide(&mut self, now: Instant, pose: Option<Pose>, speed: f64) -> Control {
        let stop = self.robot.stop_command(self.last_control);
        let Some(pose) = pose.filter(|_| !self.check_stale(now)) else {
            return stop;
        };
        let Some((_, goal)) = self.goal else {
            return stop;
        };
        let to_goal = (pose.x - goal.x).hypot(pose.y - goal.y);
        if to_goal <= self.config.goal_tolerance && self.arrived(pose, speed, goal.yaw) {
            self.recovery.arrived(&self.shared);
            self.end_goal(Outcome::REACHED, Some(pose));
            return stop;
        }
        match self.recovery.poll(&self.shared) {
            Verdict::Drive => {}
            Verdict::Hold => return stop,
            give_up => {
                self.give_up(give_up, pose);
                return stop;
            }
        }
        let params = *self.mpc.params();
        let (footprint, world) = (&self.robot.footprint, &self.world);
        let clearance = |p: Pose| guard::clearance(footprint, world, p);
        let tracker = self.tracker.as_ref();
        let path_behind = |back| tracker.map(|t| t.line_behind(BACKUP_LINE_AHEAD, back));
        if let Some(reverse) =
            self.recovery
                .backing_up(&self.shared, pose, clearance, path_behind, &params)
        {
            return reverse;
        }
        let Some(tracker) = self.tracker.as_mut() else {
            return stop; // waiting for the navigator's first path
        };
        let decel = 0.5 * self.robot.max_accel;
        tracker.reference(
            pose,
            speed,
            self.config.ref_speed,
            decel,
            params.dt,
            &mut self.reference,
        );
        self.status.remaining = tracker.remaining();
        let control = self.solve(pose);
        let sample = Sample {
            time: self.recovery.clock(),
            pose,
            speed,
            command: control,
            clearance: self.clearance(pose),
            obstacles: &self.world,
            goal_distance: Some(to_goal),
            target_seen: None,
            loss: None,
        };
        match self
            .recovery
            .observe(&self.shared, &sample, &mut self.mpc, goal)
        {
            Verdict::Drive => control,
            Verdict::Hold => stop,
            give_up => {
                self.give_up(give_up, pose);
                stop
            }
        }
    }

    /// Whether the robot, within the goal's radius at `pose` driving at `speed` [m/s], has
    /// arrived: on the path's last stretch (a path that passes the goal before, in a
    /// manoeuvre, is driven on) and facing the goal's `yaw` [rad] within the tolerance — or,
    /// failing the heading, come to a stop there (the reference tapers to a stop at the
    /// path's end, and a car cannot turn on the spot).
    fn arrived(&self, pose: Pose, speed: f64, yaw: Option<f64>) -> bool {
        let last_stretch = self.tracker.as_ref().is_none_or(|t| t.on_last_stretch());
        let facing =
            yaw.is_none_or(|yaw| wrap_angle(pose.theta - yaw).abs() <= self.config.yaw_tolerance);
        last_stretch && (facing || speed.abs() < ARRIVED_SPEED)
    }

    /// Abandons the goal as recovery's `verdict` says (exhausted at `pose`, or stopped).
    fn give_up(&mut self, verdict: Verdict, pose: Pose) {
        let why = match verdict {
            Verdict::Exhausted => Reason::AseExhausted,
            _ => Reason::AseStopped,
        };
        self.end_goal(Outcome::abandoned(why), Some(pose));
    }

    /// Smallest signed distance from the footprint at `pose` to the perceived points [m].
    fn clearance(&self, pose: Pose) -> f64 {
        guard::clearance(&self.robot.footprint, &self.world, pose)
    }

    /// `control`, or braking when the motion it commits the robot to (held a period, then
    /// a stop at the limits, from the last command) comes closer to a perceived point than
    /// the guard's floor. A stop is never refused: it is what a refusal sends.
    fn guarded(&mut self, pose: Pose, control: Control) -> Control {
        let stop = self.robot.stop_command(self.last_control);
        if control == stop {
            return control;
        }
        match self
            .guard
            .check(pose, self.last_control, control, &self.world)
        {
            Ok(()) => control,
            Err(refusal) => {
                self.status.guard_stops += 1;
                if self.status.guard_stops.is_power_of_two() {
                    self.shared.events.emit(
                        Severity::Warning,
                        format_args!(
                            "guard braked: {:.3} m in {:.2} s (now {:.3} m)",
                            refusal.least, refusal.after, refusal.now
                        ),
                    );
                }
                stop
            }
        }
    }

    fn solve(&mut self, pose: Pose) -> Control {
        let seen = self.sensor.sense(pose, &self.world);
        let input = StepInput {
            pose,
            last_control: self.last_control,
            reference: &self.reference,
            obstacles: seen,
        };
        let began = Instant::now();
        let result = self.mpc.step(&input).map(|plan| {
            trace_plan(pose, plan);
            (plan.control, plan.passes)
        });
        self.status.solve_ms = began.elapsed().as_secs_f64() * 1e3;
        match result {
            Ok((control, passes)) => {
                self.status.qp_solves += u64::from(passes);
                control
            }
            Err(e) => {
                self.status.failed_solves += 1;
                if self.status.failed_solves.is_power_of_two() {
                    self.shared
                        .events
                        .emit(Severity::Warning, format_args!("MPC failed: {e}"));
                }
                e.stop
            }
        }
    }

    /// Whether perception is stale; going stale stops the goal (reported once): no pose if
    /// datagrams still come, but without one, else no perception.
    fn check_stale(&mut self, now: Instant) -> bool {
        let age_of = |at: Instant| now.saturating_duration_since(at).as_secs_f64();
        let age = self.fix.map_or(f64::INFINITY, |f| age_of(f.at));
        self.status.perception_age = age;
        let stale = age > self.perception.stale_after;
        if stale && !self.stale && self.goal.is_some() {
            let heard = self
                .heard
                .is_some_and(|at| age_of(at) <= self.perception.stale_after);
            let why = if heard {
                Reason::PerceptionWithoutPose
            } else {
                Reason::PerceptionSilent
            };
            self.end_goal(Outcome::perception(why), None);
            self.shared.events.emit(
                Severity::Critical,
                format_args!("perception lost ({age:.1} s): stopped"),
            );
        }
        self.stale = stale;
        stale
    }

    fn publish(&mut self, pose: Option<Pose>, feedback: &Feedback, control: Control) {
        let s = &mut self.status;
        s.ticks += 1;
        s.localised = pose.is_some() && !self.stale;
        s.pose = pose.unwrap_or_default();
        s.speed = feedback.speed;
        s.yaw_rate = feedback.yaw_rate;
        s.battery_v = feedback.battery_v;
        s.command = [control.v, control.steer];
        s.goal = self.goal.map(|(_, g)| g);
        s.mode = if self.goal.is_some() {
            Mode::Navigate
        } else {
            Mode::Hold
        };
        if s.goal.is_none() {
            s.remaining = 0.0;
        }
        *crate::state::lock(&self.shared.status) = *s;
    }
}

/// Logs one tick's plan at debug level (target `serpd::plan`), for tuning in the field: the
/// pose [m, rad], the command [m/s, rad], the planned clearance and its shortfall below d_min
/// [m], and the reference's detour [m].
fn trace_plan(pose: Pose, plan: &Plan) {
    let least = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
    let most = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    tracing::debug!(
        target: "serpd::plan",
        x = pose.x,
        y = pose.y,
        theta = pose.theta,
        v = plan.control.v,
        steer = plan.control.steer,
        clearance = least(&plan.clearance),
        shortfall = most(&plan.shortfall),
        detour = plan.detour,
        iterations = plan.iterations,
    );
}
