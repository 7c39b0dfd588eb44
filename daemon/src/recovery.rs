//! Local replanning on the robot: the paper's Algorithm 1, local part, driven by the
//! control loop.
//!
//! ```text
//! driving ──failure──► stop, L and ∂L/∂P at the failing tick ──► epoch on the ASE thread
//!    ▲                      (control thread, ≈ ms)                (AD step, or IL: advisor)
//!    │                                                                    │
//!    └──── retry from here with P⁽ᵏ⁺¹⁾ (PARAM shows it) ◄── new P, weights ┘
//! passed (ASE_PASS_DIST closer to the goal) or goal reached → verified (keep P)
//! another failure → next epoch · Y epochs → exhausted: hold
//! ```
//!
//! The control loop feeds every driving tick to a [`FailureDetector`]. When it fires, the tick
//! commands a stop and the loss and its exact gradient are evaluated on the MPC's failing tick
//! (one more QP solve and the KKT sensitivity, on the control thread). The epoch itself —
//! an AD step, or at `k ∈ X` the advisor, which may be an LLM taking seconds — runs on a
//! thread of its own, so the loop keeps ticking (and holding) meanwhile. The new P goes into
//! the [`ParamStore`](crate::state::ParamStore) like an operator's PARAM_SET, so the MAVLink
//! parameter list and dumps show it, and the robot retries *from where it stopped* — after a
//! stall or near collision first reversing `ASE_BACKUP_DIST` ([`crate::backup`]): the
//! retry is verified when it gets `ASE_PASS_DIST` closer to the goal than where it last
//! failed (the obstacle is behind it: the local plan worked), or reaches the goal, with no
//! failure. A course with several obstacles thus gets one episode per obstacle, each
//! starting from the parameters the last one verified, rather than one episode whose
//! epochs (and IL schedule) run on across obstacles it has long passed.
//!
//! Each episode starts from the loss weights (1, 1, 1, 1) and the parameters in force. An
//! exhausted episode restores P⁽⁰⁾ and gives the goal up ([`Verdict::Exhausted`]): the robot
//! holds, and in a task global replanning ([`crate::global_plan`]) takes over there. A kill, a hold or a new goal abandons an episode; the
//! parameters stay as they are (visible in PARAM), nothing moves until the operator asks.
//!
//! Every failure and epoch is reported as a STATUSTEXT and recorded in the [`AseLog`], which
//! the control socket serves and field dumps carry (`ase_history`).
//!
//! With a [`ParamMemory`], the scene at the first failure is captioned; if a similar scene
//! was remembered, the first retry uses the parameters verified there (no epoch), and the
//! epochs start from them if that fails too. A verified episode is remembered with its
//! scene. The describer captions and recalls on the control thread (≈ ms); a captioner that
//! blocks (a VLM, seconds) never runs there: the first epoch's job carries the scan, and the
//! ASE thread captions and recalls before the epoch — it sends back the recalled parameters
//! instead of an epoch when the memory has some — while the loop holds as for any epoch.

use crate::backup::{Backup, Steering};
use crate::events::Severity;
use crate::param_memory::{ParamMemory, Recalled, Scene, footprint_width};
use crate::state::{Goal, Shared, lock};
use nalgebra::Vector2;
use serde::{Deserialize, Serialize};
use serp_core::ase::epochs::STATUSTEXT_LEN;
use serp_core::ase::failure::Sample;
use serp_core::ase::{
    Advisor, AdvisorContext, AdvisorError, Ase, AseError, AseSettings, Epoch, EpochInput,
    EpochRecord, Evaluation, Failure, FailureDetector, FailureKind, FailureThresholds, Layer,
    Outcome, Status, Tunables,
};
use serp_core::kinematics::{Control, Pose};
use serp_core::mpc::Mpc;
use serp_core::params::{ParamError, PlannerParams};
use serp_core::sensitivity::{LossWeights, Sensitivity};
use std::cell::Cell;
use std::collections::VecDeque;
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime};

/// Episodes the [`AseLog`] keeps (oldest dropped first).
pub const EPISODES_KEPT: usize = 16;

/// How far behind the robot a reverse checks the clearance [m].
const BEHIND: f64 = 0.1;

/// How much further back along the path's line than the reverse's length its aim point
/// lies [m]: aiming beyond where it stops, the robot ends heading along the line, not
/// across it.
const AIM_LEAD: f64 = 1.0;

/// Ticks of history a failure's context carries (5 s at 50 Hz).
const HISTORY_TICKS: usize = 250;

/// How an episode ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EpisodeEnd {
    /// Still running.
    Running,
    /// A retry reached the goal: its P was kept.
    Verified,
    /// Y epochs failed: P⁽⁰⁾ was restored and the goal dropped.
    Exhausted,
    /// A kill, a hold or a new goal ended it.
    Abandoned,
    /// ASE could not go on (no gradient, parameters refused); the goal was dropped.
    Error(String),
}

/// One epoch as the daemon ran it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpochReport {
    /// Core's record (k, kind, failure, loss, gradient, P, weights, outcome, reason).
    #[serde(flatten)]
    pub record: EpochRecord,
    /// Compute spent on the epoch: the loss and gradient evaluation plus the step, without
    /// the advisor's own time [ms].
    pub compute_ms: f64,
    /// Time spent waiting for the advisor [ms] (0 for AD epochs).
    pub advisor_ms: f64,
}

/// One local replanning episode.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpisodeReport {
    /// When the first failure fired (RFC 3339 UTC).
    pub started: String,
    /// The goal being driven to.
    pub goal: Goal,
    /// The failure that started it, in words.
    pub failure: String,
    /// Where the robot was at that failure (world frame) [m, m, rad]: where the scene was
    /// captioned. Dumps of older versions lack it.
    pub pose: Pose,
    /// The scene caption at the first failure (with a parameter memory).
    pub scene: Option<String>,
    /// Who wrote `scene` (`describer`, `vlm:<model>`).
    pub captioner: Option<String>,
    /// Parameters recalled from the memory for that scene, and the similarity.
    pub recalled: Option<(Tunables, f32)>,
    /// P⁽⁰⁾.
    pub initial: Tunables,
    /// The epochs, oldest first (none for the global layer).
    pub epochs: Vec<EpochReport>,
    /// How it ended.
    pub end: EpisodeEnd,
    /// Which planning layer it changed: the MPC's P (local) or the planner's margin (global).
    pub layer: Layer,
    /// Global layer: the planner's clearance margin before and after [m, m].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan_margin: Option<[f64; 2]>,
}

impl EpisodeReport {
    /// An episode of the global layer for `goal`, from `pose`, with the MPC's parameters
    /// `initial` in force (unchanged by it): no path because of `why` with the margin
    /// `margins[0]`; `found` with `margins[1]` (else that was the last tried).
    pub fn global(
        goal: Goal,
        pose: Pose,
        initial: Tunables,
        why: &str,
        margins: [f64; 2],
        found: bool,
    ) -> Self {
        EpisodeReport {
            started: crate::dump::rfc3339(SystemTime::now()),
            goal,
            failure: format!("{}: {why}", FailureKind::NoGlobalPath.name()),
            pose,
            scene: None,
            captioner: None,
            recalled: None,
            initial,
            epochs: Vec::new(),
            end: if found {
                EpisodeEnd::Verified
            } else {
                EpisodeEnd::Exhausted
            },
            layer: Layer::Global,
            plan_margin: Some(margins),
        }
    }

    /// A global episode in one STATUSTEXT line.
    pub fn global_text(&self) -> String {
        let [from, to] = self.plan_margin.unwrap_or([f64::NAN; 2]);
        let mut text = match self.end {
            EpisodeEnd::Verified => format!("ASE global: margin {from:.3}->{to:.3} m, path found"),
            _ => format!("ASE global: no path down to margin {to:.3} m"),
        };
        text.truncate(STATUSTEXT_LEN);
        text
    }
}

/// The record of local replanning: the episodes (the last [`EPISODES_KEPT`]).
#[derive(Debug, Default)]
pub struct AseLog {
    episodes: std::sync::Mutex<VecDeque<EpisodeReport>>,
}

impl AseLog {
    /// The episodes, oldest first.
    pub fn episodes(&self) -> Vec<EpisodeReport> {
        lock(&self.episodes).iter().cloned().collect()
    }

    /// Adds an episode (the oldest is dropped beyond [`EPISODES_KEPT`]).
    pub fn record(&self, report: EpisodeReport) {
        let mut episodes = lock(&self.episodes);
        if episodes.len() == EPISODES_KEPT {
            episodes.pop_front();
        }
        episodes.push_back(report);
    }

    /// Applies `f` to the running (last) episode.
    fn update(&self, f: impl FnOnce(&mut EpisodeReport)) {
        if let Some(last) = lock(&self.episodes).back_mut() {
            f(last);
        }
    }
}

/// An advisor made shareable across the ASE thread boundary.
pub type BoxedAdvisor = Box<dyn Advisor + Send>;

/// What local replanning is configured with.
pub struct AseParts {
    /// Asked at the IL epochs.
    pub advisor: BoxedAdvisor,
    /// Where verified parameters are remembered and recalled; `None`: no memory.
    pub memory: Option<ParamMemory>,
}

/// An epoch to compute.
struct Job {
    /// The episode it belongs to.
    episode: u64,
    ase: Ase,
    failure: Failure,
    evaluation: Evaluation,
    /// The first failure's scan, to caption and recall for before the epoch.
    scan: Option<Scan>,
}

/// A scan for a captioner too slow for the control thread.
struct Scan {
    /// Where the robot was (world frame) [m, m, rad].
    pose: Pose,
    /// Perceived points (world frame) [m].
    world: Vec<Vector2<f64>>,
    /// Robot width [m].
    width: f64,
    /// Speed [m/s].
    speed: f64,
    /// The episode's ASE settings, for a restart from recalled parameters.
    settings: AseSettings,
}

/// What the ASE thread did with a job.
enum Work {
    /// It computed the epoch.
    Epoch(Result<Epoch, AseError>),
    /// The memory held parameters for the scan's scene: retry with them, no epoch.
    Recalled(Recalled),
}

/// A done job.
struct Done {
    episode: u64,
    ase: Ase,
    work: Work,
    /// The job's scan captioned, or why not; `None`: the job had no scan.
    scene: Option<Result<Scene, String>>,
    step: Duration,
    advisor: Duration,
}

/// The ASE thread: runs [`Ase::next`] (and so the advisor), and a blocking captioner, off
/// the control thread.
struct Worker {
    jobs: mpsc::Sender<Job>,
    done: mpsc::Receiver<Done>,
}

impl Worker {
    fn spawn(advisor: BoxedAdvisor, memory: Option<ParamMemory>) -> std::io::Result<Worker> {
        let (jobs, inbox) = mpsc::channel::<Job>();
        let (outbox, done) = mpsc::channel();
        std::thread::Builder::new()
            .name("serpd-ase".into())
            .spawn(move || {
                for job in inbox {
                    if outbox
                        .send(run_job(job, &*advisor, memory.as_ref()))
                        .is_err()
                    {
                        return;
                    }
                }
            })?;
        Ok(Worker { jobs, done })
    }
}

/// Captions the job's scan and recalls for it, then runs the epoch unless parameters were
/// recalled.
fn run_job(mut job: Job, advisor: &dyn Advisor, memory: Option<&ParamMemory>) -> Done {
    let Some((scan, memory)) = job.scan.take().zip(memory) else {
        return run_epoch(job, advisor);
    };
    let scene = memory.scene(scan.pose, &scan.world, scan.width, scan.speed);
    let current = *job.ase.params();
    let found = scene
        .as_ref()
        .ok()
        .and_then(|s| recalled_episode(memory, s, current, scan.settings));
    let scene = Some(scene);
    match found {
        Some((ase, recalled)) => Done {
            episode: job.episode,
            ase,
            work: Work::Recalled(recalled),
            scene,
            step: Duration::ZERO,
            advisor: Duration::ZERO,
        },
        None => Done {
            scene,
            ..run_epoch(job, advisor)
        },
    }
}

/// An episode restarted from what `memory` verified in a scene like `scene`, with those
/// parameters; `None` if nothing similar is remembered, or only `current` (what just failed).
fn recalled_episode(
    memory: &ParamMemory,
    scene: &Scene,
    current: Tunables,
    settings: AseSettings,
) -> Option<(Ase, Recalled)> {
    let r = memory.recall(scene)?;
    if r.params == current {
        return None;
    }
    let weights = [r.weights, LossWeights::default()];
    let ase = weights
        .iter()
        .find_map(|w| Ase::new(r.params, *w, settings).ok())?;
    Some((ase, r))
}

/// One epoch, timing the advisor apart from the rest.
fn run_epoch(mut job: Job, advisor: &dyn Advisor) -> Done {
    let timed = Timed {
        inner: advisor,
        spent: Cell::new(Duration::ZERO),
    };
    let began = Instant::now();
    let input = EpochInput {
        failure: &job.failure,
        evaluation: job.evaluation,
    };
    let epoch = job.ase.next(&input, &timed);
    let advisor = timed.spent.get();
    Done {
        episode: job.episode,
        ase: job.ase,
        work: Work::Epoch(epoch),
        scene: None,
        step: began.elapsed().saturating_sub(advisor),
        advisor,
    }
}

/// An advisor that adds up the time spent in it.
struct Timed<'a> {
    inner: &'a dyn Advisor,
    spent: Cell<Duration>,
}

impl Advisor for Timed<'_> {
    fn advise(&self, ctx: &AdvisorContext) -> Result<serp_core::ase::Advice, AdvisorError> {
        let began = Instant::now();
        let advice = self.inner.advise(ctx);
        self.spent.set(self.spent.get() + began.elapsed());
        advice
    }
}

/// What the control loop must do this tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Drive on.
    Drive,
    /// Stand still: an epoch is being computed (or has just failed).
    Hold,
    /// Give the goal up (ASE could not go on); the robot holds.
    DropGoal,
    /// Give the goal up because the episode's epochs are exhausted; the robot holds and a
    /// task asks GCOT for another plan.
    Exhausted,
}

/// An episode in progress.
struct Episode {
    /// Tells its epochs from those of an abandoned episode still on the ASE thread.
    id: u64,
    /// The loop, `None` while the ASE thread has it.
    ase: Option<Ase>,
    /// Evaluation time of the pending epoch.
    evaluate: Duration,
    p0: PlannerParams,
    /// The captioned scene of the first failure (with a memory).
    scene: Option<Scene>,
    /// Straight-line distance to the goal at the latest failure [m].
    failed_at: f64,
}

/// The daemon's local replanning: failure detection, epochs, retries.
pub struct Recovery {
    detector: FailureDetector,
    sensitivity: Sensitivity,
    worker: Worker,
    episode: Option<Episode>,
    episodes: u64,
    origin: Instant,
    memory: Option<ParamMemory>,
    /// Robot width for scene captions [m].
    width: f64,
    /// `ASE_PASS_DIST` [m].
    pass_dist: f64,
    /// `ASE_BACKUP_DIST` and `ASE_CLEAR_MIN` [m].
    backup_dist: f64,
    clear_min: f64,
    /// How the reverse before a retry may steer.
    steering: Steering,
    /// The reverse before the running retry, while it lasts.
    backup: Option<Backup>,
}

impl Recovery {
    /// Recovery for `mpc`'s problem size with its parameters' thresholds; epochs ask
    /// `parts.advisor`; verified parameters are remembered in, and recalled from,
    /// `parts.memory`.
    pub fn new(mpc: &Mpc, parts: AseParts) -> Result<Self, String> {
        let AseParts { advisor, memory } = parts;
        let thresholds = FailureThresholds::from(&mpc.params().ase);
        let detector = FailureDetector::new(thresholds, HISTORY_TICKS)
            .map_err(|e| format!("ASE thresholds: {e}"))?;
        let worker =
            Worker::spawn(advisor, memory.clone()).map_err(|e| format!("ASE thread: {e}"))?;
        Ok(Recovery {
            detector,
            sensitivity: Sensitivity::new(mpc),
            worker,
            episode: None,
            episodes: 0,
            origin: Instant::now(),
            memory,
            width: footprint_width(&mpc.robot().footprint),
            pass_dist: mpc.params().ase.pass_dist,
            backup_dist: mpc.params().ase.backup_dist,
            clear_min: mpc.params().ase.clear_min,
            steering: Steering {
                kinematics: mpc.robot().kinematics,
                max_steer: mpc.robot().max_steer,
            },
            backup: None,
        })
    }

    /// Seconds since start, the detector's clock.
    pub fn clock(&self) -> f64 {
        self.origin.elapsed().as_secs_f64()
    }

    /// Whether an episode is running.
    pub fn active(&self) -> bool {
        self.episode.is_some()
    }

    /// Takes new thresholds from changed parameters.
    pub fn set_params(&mut self, params: &PlannerParams) -> Result<(), String> {
        self.pass_dist = params.ase.pass_dist;
        (self.backup_dist, self.clear_min) = (params.ase.backup_dist, params.ase.clear_min);
        self.detector
            .set_thresholds(FailureThresholds::from(&params.ase))
            .map_err(|e| e.to_string())
    }

    /// A new goal began, or the goal was dropped (kill, hold, new goal): an episode in
    /// progress is abandoned and the detector starts over.
    pub fn restart(&mut self, shared: &Shared, params: &PlannerParams) {
        self.backup = None;
        if self.episode.take().is_some() {
            shared.ase.update(|e| e.end = EpisodeEnd::Abandoned);
            shared.events.emit(
                Severity::Notice,
                format_args!("ASE abandoned: goal changed"),
            );
        }
        self.detector.begin(Tunables::of(params));
    }

    /// Collects a finished epoch; [`Verdict::Hold`] while one is being computed.
    pub fn poll(&mut self, shared: &Shared) -> Verdict {
        let Some(episode) = self.episode.as_mut() else {
            return Verdict::Drive;
        };
        if episode.ase.is_some() {
            return Verdict::Drive;
        }
        // An abandoned episode's epoch may still arrive: it is dropped.
        let id = episode.id;
        let Some(done) = self.worker.done.try_iter().find(|d| d.episode == id) else {
            return Verdict::Hold;
        };
        let evaluate = episode.evaluate;
        episode.ase = Some(done.ase);
        if let Some(scene) = done.scene {
            keep_scene(shared, episode, scene);
        }
        match done.work {
            Work::Epoch(Ok(epoch)) => self.retry(shared, epoch, evaluate + done.step, done.advisor),
            Work::Epoch(Err(e)) => self.fail(shared, format!("epoch refused: {e}")),
            Work::Recalled(r) if self.use_recalled(shared, &r) => Verdict::Drive,
            Work::Recalled(_) => self.fail(shared, "recalled P refused".into()),
        }
    }

    /// Feeds one driving tick; on a failure starts an epoch and says to hold.
    pub fn observe(
        &mut self,
        shared: &Shared,
        sample: &Sample,
        mpc: &mut Mpc,
        goal: Goal,
    ) -> Verdict {
        let failure = match self.detector.observe(sample) {
            Ok(Some(f)) => f.clone(),
            Ok(None) => {
                self.check_passed(shared, sample);
                return Verdict::Drive;
            }
            Err(e) => {
                shared
                    .events
                    .emit(Severity::Warning, format_args!("ASE sample refused: {e}"));
                return Verdict::Drive;
            }
        };
        shared.events.emit(
            Severity::Warning,
            format_args!("failure: {}", failure.summary()),
        );
        self.start_epoch(shared, (failure, sample), mpc, goal)
    }

    /// The goal was reached: a running episode is verified.
    pub fn arrived(&mut self, shared: &Shared) {
        self.verify(shared, "goal reached");
    }

    /// A retry that got `pass_dist` closer to the goal than where it failed is verified.
    fn check_passed(&mut self, shared: &Shared, sample: &Sample) {
        let passed = match (&self.episode, sample.goal_distance) {
            (Some(e), Some(d)) => e.ase.is_some() && e.failed_at - d >= self.pass_dist,
            _ => false,
        };
        if passed {
            self.verify(shared, "passed");
        }
    }

    /// Ends a running episode as verified (`how`: passed or goal reached) and remembers it.
    fn verify(&mut self, shared: &Shared, how: &str) {
        let Some(mut episode) = self.episode.take() else {
            return;
        };
        let Some(ase) = episode.ase.as_mut() else {
            return; // cannot happen: the loop holds while an epoch is out
        };
        let verified = if ase.history().is_empty() {
            Some(*ase.params()) // the recalled parameters, without an epoch
        } else {
            match ase.record(Outcome::Verified) {
                Ok(Status::Verified(p)) => Some(p),
                _ => None,
            }
        };
        let Some(p) = verified else {
            return;
        };
        let k = ase.history().len();
        sync_history(shared, ase, EpisodeEnd::Verified);
        shared.events.emit(
            Severity::Info,
            format_args!("ASE verified after {k} epochs ({how}): eta {:.2}", p.eta),
        );
        if let (Some(memory), Some(scene)) = (&self.memory, &episode.scene) {
            memory.remember(scene, p, *ase.weights(), k);
        }
    }

    fn start_epoch(
        &mut self,
        shared: &Shared,
        (failure, sample): (Failure, &Sample),
        mpc: &mut Mpc,
        goal: Goal,
    ) -> Verdict {
        let mut episode = match self.episode.take() {
            Some(mut episode) => match self.record_failure(shared, &mut episode, &failure) {
                Some(()) => episode,
                None => return self.exhausted(shared, episode),
            },
            None => match self.open(shared, &failure, mpc, goal) {
                Ok(episode) => episode,
                Err(e) => return self.fail(shared, e),
            },
        };
        episode.failed_at = sample.goal_distance.unwrap_or(0.0);
        let fresh = episode.ase.as_ref().is_some_and(|a| a.history().is_empty());
        let mut scan = None;
        if episode.scene.is_none() && fresh {
            if self.memory.as_ref().is_some_and(ParamMemory::scenes_block) {
                scan = self.scan(&episode, sample);
            } else if let Some(verdict) = self.recall(shared, &mut episode, sample) {
                self.episode = Some(episode);
                return verdict;
            }
        }
        let began = Instant::now();
        let Some(ase) = episode.ase.take() else {
            return Verdict::Hold;
        };
        let goal_pose = Pose::new(
            goal.x,
            goal.y,
            goal.yaw.unwrap_or(failure.context.tick.pose.theta),
        );
        let evaluation = match ase.evaluate(mpc, &mut self.sensitivity, goal_pose) {
            Ok(ev) => ev,
            Err(e) => return self.fail(shared, format!("no gradient: {e}")),
        };
        episode.evaluate = began.elapsed();
        let job = Job {
            episode: episode.id,
            ase,
            failure,
            evaluation,
            scan,
        };
        if self.worker.jobs.send(job).is_err() {
            return self.fail(shared, "ASE thread gone".into());
        }
        self.episode = Some(episode);
        Verdict::Hold
    }

    /// A new episode starting from the parameters in force.
    fn open(
        &mut self,
        shared: &Shared,
        failure: &Failure,
        mpc: &Mpc,
        goal: Goal,
    ) -> Result<Episode, String> {
        let p0 = *mpc.params();
        let settings = AseSettings::from(&p0.ase);
        let ase = Ase::new(Tunables::of(&p0), LossWeights::default(), settings)
            .map_err(|e| format!("cannot start: {e}"))?;
        shared.ase.record(EpisodeReport {
            started: crate::dump::rfc3339(SystemTime::now()),
            goal,
            failure: failure.summary(),
            pose: failure.context.tick.pose,
            scene: None,
            captioner: None,
            recalled: None,
            initial: Tunables::of(&p0),
            epochs: Vec::new(),
            end: EpisodeEnd::Running,
            layer: Layer::Local,
            plan_margin: None,
        });
        self.episodes += 1;
        Ok(Episode {
            id: self.episodes,
            ase: Some(ase),
            evaluate: Duration::ZERO,
            p0,
            scene: None,
            failed_at: 0.0,
        })
    }

    /// Records the failed retry; `None` when that exhausted the episode.
    fn record_failure(
        &self,
        shared: &Shared,
        episode: &mut Episode,
        failure: &Failure,
    ) -> Option<()> {
        let ase = episode.ase.as_mut()?;
        if ase.history().is_empty() {
            return Some(()); // the recalled parameters failed: epochs start from them
        }
        let status = ase.record(Outcome::Failed(failure.kind)).ok()?;
        sync_history(shared, ase, EpisodeEnd::Running);
        (status == Status::Failed).then_some(())
    }

    fn exhausted(&mut self, shared: &Shared, episode: Episode) -> Verdict {
        shared.ase.update(|e| e.end = EpisodeEnd::Exhausted);
        let restored = shared.params.update(|p| restore(p, &episode.p0));
        shared.events.emit(
            Severity::Critical,
            format_args!("ASE exhausted: P0 back, holding"),
        );
        if let Err(e) = restored {
            shared
                .events
                .emit(Severity::Warning, format_args!("P0 not restored: {e}"));
        }
        Verdict::Exhausted
    }

    fn fail(&mut self, shared: &Shared, why: String) -> Verdict {
        self.episode = None;
        shared
            .events
            .emit(Severity::Critical, format_args!("ASE stopped: {why}"));
        shared.ase.update(|e| e.end = EpisodeEnd::Error(why));
        Verdict::DropGoal
    }

    /// Applies the epoch's P and retries.
    fn retry(
        &mut self,
        shared: &Shared,
        epoch: Epoch,
        compute: Duration,
        advisor: Duration,
    ) -> Verdict {
        let applied = shared.params.update(|p| {
            *p = epoch.params.apply(p)?;
            Ok(())
        });
        if let Err(e) = applied {
            return self.fail(shared, format!("P refused: {e}"));
        }
        let Some(ase) = self.episode.as_ref().and_then(|e| e.ase.as_ref()) else {
            return Verdict::Hold;
        };
        let record = ase.history().last().cloned();
        if let Some(record) = record {
            shared
                .events
                .emit(Severity::Notice, format_args!("{}", record.status_text()));
            shared.ase.update(|e| {
                e.epochs.push(EpochReport {
                    record,
                    compute_ms: compute.as_secs_f64() * 1e3,
                    advisor_ms: advisor.as_secs_f64() * 1e3,
                })
            });
        }
        self.begin_retry(epoch.params);
        Verdict::Drive
    }

    /// Starts watching a retry with `params`, after a reverse if the failure was a stall or
    /// a near collision ([`crate::backup`]).
    fn begin_retry(&mut self, params: Tunables) {
        let wedged = self.detector.failure().is_some_and(|f| {
            matches!(
                f.kind,
                FailureKind::Stationary | FailureKind::Collision | FailureKind::Clearance
            )
        });
        self.backup = (wedged && self.backup_dist > 0.0)
            .then(|| Backup::new(self.backup_dist, self.steering));
        self.detector.begin(params);
    }

    /// While the retry's reverse runs, its command at `pose` (`clearance`: the footprint's
    /// at a pose [m], asked here and [`BEHIND`] further back), steering toward the point
    /// `path_behind(back)` gives if any: the path's line `back` [m] behind the robot
    /// (`ASE_BACKUP_DIST` and [`AIM_LEAD`] beyond); `None` when driving normally. The stall
    /// clock starts when the reverse ends.
    pub fn backing_up(
        &mut self,
        shared: &Shared,
        pose: Pose,
        clearance: impl Fn(Pose) -> f64,
        path_behind: impl FnOnce(f64) -> Option<Vector2<f64>>,
        params: &PlannerParams,
    ) -> Option<Control> {
        let (now, clear_min) = (self.clock(), self.clear_min);
        let backup = self.backup.as_mut()?;
        let (s, c) = pose.theta.sin_cos();
        let back = Pose::new(pose.x - BEHIND * c, pose.y - BEHIND * s, pose.theta);
        let clearance = (clearance(pose), clearance(back));
        let aim = path_behind(self.backup_dist + AIM_LEAD);
        match backup.command(now, pose, clearance, clear_min, aim) {
            Ok(c) => Some(c),
            Err(ended) => {
                self.backup = None;
                shared
                    .events
                    .emit(Severity::Info, format_args!("ASE retry after {ended}"));
                self.detector.begin(Tunables::of(params));
                None
            }
        }
    }

    /// Captions the scene of the episode's first failure (at `sample`); if the memory holds
    /// a similar scene with other verified parameters, retries with those first
    /// (`Some(Drive)`).
    fn recall(
        &mut self,
        shared: &Shared,
        episode: &mut Episode,
        sample: &Sample,
    ) -> Option<Verdict> {
        let memory = self.memory.as_ref()?;
        let pose = self.detector.failure()?.context.tick.pose;
        let scene = memory.scene(pose, sample.obstacles, self.width, sample.speed);
        keep_scene(shared, episode, scene);
        let current = episode.ase.as_ref().map(|a| *a.params())?;
        let settings = AseSettings::from(&episode.p0.ase);
        let (ase, r) = recalled_episode(memory, episode.scene.as_ref()?, current, settings)?;
        if !self.use_recalled(shared, &r) {
            return None;
        }
        episode.ase = Some(ase);
        Some(Verdict::Drive)
    }

    /// The scan of the first failure at `sample`, for the ASE thread to caption.
    fn scan(&self, episode: &Episode, sample: &Sample) -> Option<Scan> {
        Some(Scan {
            pose: self.detector.failure()?.context.tick.pose,
            world: sample.obstacles.to_vec(),
            width: self.width,
            speed: sample.speed,
            settings: AseSettings::from(&episode.p0.ase),
        })
    }

    /// Puts the recalled P in force and retries with it; `false` if it is refused.
    fn use_recalled(&mut self, shared: &Shared, r: &Recalled) -> bool {
        let applied = shared.params.update(|p| {
            *p = r.params.apply(p)?;
            Ok(())
        });
        if applied.is_err() {
            return false;
        }
        shared
            .ase
            .update(|e| e.recalled = Some((r.params, r.similarity)));
        shared.events.emit(
            Severity::Notice,
            format_args!("ASE recall sim {:.2} e{:.2}", r.similarity, r.params.eta),
        );
        self.begin_retry(r.params);
        true
    }
}

/// Keeps the captioned scene of the episode's first failure, in the episode and its log
/// (a caption that failed is reported).
fn keep_scene(shared: &Shared, episode: &mut Episode, scene: Result<Scene, String>) {
    match scene {
        Ok(scene) => {
            let (caption, captioner) = (scene.caption.clone(), scene.captioner().to_owned());
            shared.ase.update(|e| {
                e.scene = Some(caption);
                e.captioner = Some(captioner);
            });
            episode.scene = Some(scene);
        }
        Err(e) => shared
            .events
            .emit(Severity::Warning, format_args!("memory: no caption: {e}")),
    }
}

/// Copies the outcomes core recorded into the log and sets how the episode stands.
fn sync_history(shared: &Shared, ase: &Ase, end: EpisodeEnd) {
    shared.ase.update(|e| {
        for (report, record) in e.epochs.iter_mut().zip(ase.history()) {
            report.record.outcome = record.outcome;
        }
        e.end = end;
    });
}

/// `p` with the evolved values of `p0`.
fn restore(p: &mut PlannerParams, p0: &PlannerParams) -> Result<(), ParamError> {
    *p = Tunables::of(p0).apply(p)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{AseConfig, CaptionsKind};
    use crate::events::Events;
    use nalgebra::Vector2;
    use serp_core::ase::OfflineAdvisor;
    use serp_core::kinematics::Control;
    use serp_core::mpc::{RefPoint, StepInput};
    use serp_core::vehicle::VehicleProfile;
    use serp_llm::OpenAiSettings;
    use serp_llm::loopback::{LoopbackServer, ScriptedResponse};

    const GOAL: Goal = Goal {
        x: 5.0,
        y: 0.0,
        yaw: None,
    };

    #[test]
    fn a_global_episode_names_its_layer_and_margins_and_fits_a_statustext() {
        let goal = Goal {
            x: 6.5,
            y: 0.0,
            yaw: None,
        };
        let p = Tunables::of(&PlannerParams::default());
        let found = EpisodeReport::global(goal, Pose::default(), p, "no way", [0.08, 0.024], true);
        assert_eq!(
            (found.layer, found.end.clone()),
            (Layer::Global, EpisodeEnd::Verified)
        );
        assert_eq!(found.plan_margin, Some([0.08, 0.024]));
        assert_eq!(found.initial, p);
        assert!(found.failure.starts_with("no global path: no way"));
        let text = found.global_text();
        assert_eq!(text, "ASE global: margin 0.080->0.024 m, path found");
        let lost = EpisodeReport::global(goal, Pose::default(), p, "no way", [0.08, 0.01], false);
        assert_eq!(lost.end, EpisodeEnd::Exhausted);
        assert!(lost.global_text().len() <= STATUSTEXT_LEN);
        let json = serde_json::to_value(&lost).unwrap();
        assert_eq!(json["layer"], "global");
    }

    /// An MPC solved once for a robot at the origin heading to `GOAL`.
    fn solved_mpc(params: PlannerParams) -> Mpc {
        let robot = VehicleProfile::hunter2().robot_model().unwrap();
        let mut mpc = Mpc::new(robot, params).unwrap();
        let reference: Vec<RefPoint> = (1..=params.horizon)
            .map(|h| RefPoint {
                pose: Pose::new(0.1 * h as f64, 0.0, 0.0),
                v: 0.5,
            })
            .collect();
        let obstacles = [Vector2::new(1.5, 0.0)];
        let input = StepInput {
            pose: Pose::default(),
            last_control: Control::default(),
            reference: &reference,
            obstacles: &obstacles,
        };
        mpc.step(&input).unwrap();
        mpc
    }

    /// Standing still at the origin at time `t` [s], 5 m from the goal.
    fn still(t: f64) -> Sample<'static> {
        Sample {
            time: t,
            pose: Pose::default(),
            speed: 0.0,
            command: Control::default(),
            clearance: f64::INFINITY,
            obstacles: &[],
            goal_distance: Some(5.0),
            target_seen: None,
            loss: None,
        }
    }

    /// Stands still at the origin until the detector reports a stall (the hold it asks for).
    fn stall(recovery: &mut Recovery, shared: &Shared, mpc: &mut Mpc, from: f64) -> f64 {
        let mut t = from;
        loop {
            let sample = still(t);
            if recovery.observe(shared, &sample, mpc, GOAL) == Verdict::Hold {
                return t;
            }
            t += 0.1;
            assert!(t < from + 60.0, "no stall reported");
        }
    }

    /// Polls until the pending epoch is back.
    fn collect(recovery: &mut Recovery, shared: &Shared) -> Verdict {
        for _ in 0..1000 {
            match recovery.poll(shared) {
                Verdict::Hold => std::thread::sleep(Duration::from_millis(2)),
                v => return v,
            }
        }
        panic!("the epoch never came back");
    }

    /// The offline rules with `memory`.
    fn offline(memory: Option<ParamMemory>) -> AseParts {
        AseParts {
            advisor: Box::new(OfflineAdvisor),
            memory,
        }
    }

    /// The memory at `path`, once no one else holds it.
    fn reopen(path: &std::path::Path) -> ParamMemory {
        for _ in 0..500 {
            if let Ok(m) = ParamMemory::open(path, "t") {
                return m;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        panic!("the memory stayed locked");
    }

    /// A directory for a memory, and the shared state at the default P⁽⁰⁾ (with its events).
    fn at_p0() -> (
        tempfile::TempDir,
        Shared,
        tokio::sync::mpsc::Receiver<crate::events::Event>,
    ) {
        let (events, rx) = Events::new(64);
        let shared = Shared::new("t".into(), 0, PlannerParams::default(), true, events);
        (tempfile::tempdir().unwrap(), shared, rx)
    }

    /// The last episode retries with `verified`, recalled for a scene alike, without an epoch.
    fn assert_recalled(shared: &Shared, verified: Tunables) {
        assert_eq!(Tunables::of(&shared.params.get()), verified);
        let episode = shared.ase.episodes().pop().unwrap();
        let (recalled, similarity) = episode.recalled.unwrap();
        assert_eq!(recalled, verified);
        assert!(similarity > 0.99, "{similarity}");
        assert!(episode.epochs.is_empty());
    }

    #[test]
    fn verified_parameters_are_remembered_and_recalled_in_the_same_scene() {
        let (dir, shared, _rx) = at_p0();
        let path = dir.path().join("params.mem");
        let p0 = PlannerParams::default();
        let mut mpc = solved_mpc(p0);
        let memory = ParamMemory::open(&path, "t").unwrap();
        let mut recovery = Recovery::new(&mpc, offline(Some(memory))).unwrap();
        recovery.restart(&shared, &p0);
        let t = stall(&mut recovery, &shared, &mut mpc, 0.0);
        assert_eq!(collect(&mut recovery, &shared), Verdict::Drive);
        recovery.arrived(&shared);
        let verified = Tunables::of(&shared.params.get());
        assert_ne!(verified, Tunables::of(&p0));
        assert!(shared.ase.episodes()[0].scene.is_some());
        drop(recovery);

        // Restarted with P⁽⁰⁾ again: the same stall retries with the remembered P at once.
        let remembered = reopen(&path);
        drop(remembered);
        let store = serp_memory::Store::open(&path).unwrap();
        assert_eq!(store.entries().len(), 1);
        drop(store);
        let memory = reopen(&path);
        shared
            .params
            .update(|p| {
                *p = p0;
                Ok(())
            })
            .unwrap();
        let mut recovery = Recovery::new(&mpc, offline(Some(memory))).unwrap();
        recovery.restart(&shared, &p0);
        let mut t = t + 1.0;
        let verdict = loop {
            let sample = still(t);
            match recovery.observe(&shared, &sample, &mut mpc, GOAL) {
                Verdict::Drive if recovery.active() => break Verdict::Drive,
                Verdict::Drive => t += 0.1,
                other => break other,
            }
        };
        assert_eq!(verdict, Verdict::Drive, "recalled: no epoch, no hold");
        assert_recalled(&shared, verified);
        // Reaching the goal verifies the recalled P without an epoch.
        recovery.arrived(&shared);
        assert_eq!(
            shared.ase.episodes().pop().unwrap().end,
            EpisodeEnd::Verified
        );
    }

    /// How long the loopback VLM takes to caption.
    const VLM_DELAY: Duration = Duration::from_millis(800);

    /// The memory at `path` captioning with the VLM at `server`.
    fn vlm_memory(path: &std::path::Path, server: &LoopbackServer, mpc: &Mpc) -> ParamMemory {
        let ase = AseConfig {
            captions: CaptionsKind::Vlm,
            openai: Some(OpenAiSettings {
                base_url: server.base_url(),
                model: "vlm-test".into(),
                max_retries: 0,
                ..OpenAiSettings::default()
            }),
            ..AseConfig::default()
        };
        let vlm = crate::param_memory::captioner(&ase, &mpc.robot().footprint).unwrap();
        reopen(path).with_captioner(vlm)
    }

    /// Stalls while the VLM takes its time: the loop is told to hold at once, and the epoch
    /// (or recall) comes back once the caption is there.
    fn stall_off_thread(
        recovery: &mut Recovery,
        shared: &Shared,
        mpc: &mut Mpc,
        t: f64,
    ) -> Verdict {
        let began = Instant::now();
        stall(recovery, shared, mpc, t);
        assert!(
            began.elapsed() < VLM_DELAY,
            "the control thread waited for the VLM"
        );
        assert_eq!(recovery.poll(shared), Verdict::Hold);
        collect(recovery, shared)
    }

    #[test]
    fn a_vlm_captions_the_first_failure_off_the_control_thread_and_is_recalled_after_a_restart() {
        let caption = "A corridor 2 m wide with a box 1.5 m ahead leaving no gap the robot fits.";
        let reply = ScriptedResponse::completion(caption).with_delay(VLM_DELAY);
        let server = LoopbackServer::start(vec![reply; 2]).unwrap();
        let (dir, shared, _rx) = at_p0();
        let path = dir.path().join("params.mem");
        let p0 = PlannerParams::default();
        let mut mpc = solved_mpc(p0);
        let memory = vlm_memory(&path, &server, &mpc);
        let mut recovery = Recovery::new(&mpc, offline(Some(memory))).unwrap();
        recovery.restart(&shared, &p0);
        let verdict = stall_off_thread(&mut recovery, &shared, &mut mpc, 0.0);
        assert_eq!(verdict, Verdict::Drive, "nothing remembered: the epoch ran");
        let episode = shared.ase.episodes().pop().unwrap();
        assert_eq!(episode.epochs.len(), 1);
        assert_eq!(episode.scene.as_deref(), Some(caption));
        assert_eq!(episode.captioner.as_deref(), Some("vlm:vlm-test"));
        recovery.arrived(&shared);
        let verified = Tunables::of(&shared.params.get());
        drop(recovery);

        // Restarted with P⁽⁰⁾: the same stall, the same caption, the remembered P.
        let memory = vlm_memory(&path, &server, &mpc);
        shared.params.update(|p| restore(p, &p0)).unwrap();
        let mut recovery = Recovery::new(&mpc, offline(Some(memory))).unwrap();
        recovery.restart(&shared, &p0);
        let verdict = stall_off_thread(&mut recovery, &shared, &mut mpc, 100.0);
        assert_eq!(verdict, Verdict::Drive, "recalled: retry, no epoch");
        assert_recalled(&shared, verified);
        assert_eq!(server.requests().len(), 2);
        drop(recovery);
        let store = serp_memory::Store::read(&path).unwrap();
        let entry = &store.entries[0];
        assert_eq!(
            (entry.caption.as_str(), entry.embedding.captioner.as_str()),
            (caption, "vlm:vlm-test")
        );
    }

    /// all-MiniLM-L6-v2 as `[ase] embedder = "minilm"` loads it.
    #[cfg(feature = "minilm")]
    fn minilm() -> crate::param_memory::SharedEmbedder {
        let ase = AseConfig {
            embedder: crate::config::EmbedderKind::Minilm,
            ..AseConfig::default()
        };
        crate::param_memory::embedder(&ase)
            .unwrap_or_else(|e| panic!("{e} (scripts/fetch-minilm fetches the model)"))
    }

    #[cfg(feature = "minilm")]
    #[test]
    fn with_minilm_a_scene_is_embedded_off_the_control_thread_and_recalled_after_a_restart() {
        let (dir, shared, _rx) = at_p0();
        let path = dir.path().join("params.mem");
        let p0 = PlannerParams::default();
        let mut mpc = solved_mpc(p0);
        let memory = reopen(&path).with_embedder(minilm());
        assert!(
            memory.scenes_block(),
            "≈ 16 ms an embedding: not on the control thread"
        );
        let mut recovery = Recovery::new(&mpc, offline(Some(memory))).unwrap();
        recovery.restart(&shared, &p0);
        stall(&mut recovery, &shared, &mut mpc, 0.0);
        assert_eq!(collect(&mut recovery, &shared), Verdict::Drive);
        let episode = shared.ase.episodes().pop().unwrap();
        assert_eq!(episode.epochs.len(), 1, "nothing remembered: the epoch ran");
        let caption = episode.scene.expect("captioned on the ASE thread");
        recovery.arrived(&shared);
        let verified = Tunables::of(&shared.params.get());
        drop(recovery);

        let memory = reopen(&path).with_embedder(minilm());
        shared.params.update(|p| restore(p, &p0)).unwrap();
        let mut recovery = Recovery::new(&mpc, offline(Some(memory))).unwrap();
        recovery.restart(&shared, &p0);
        stall(&mut recovery, &shared, &mut mpc, 100.0);
        assert_eq!(collect(&mut recovery, &shared), Verdict::Drive);
        assert_recalled(&shared, verified);
        drop(recovery);
        let store = serp_memory::Store::read(&path).unwrap();
        let entry = &store.entries[0];
        assert_eq!(entry.caption, caption);
        assert!(entry.embedding.embedder.starts_with("all-MiniLM-L6-v2"));
        assert_eq!(entry.embedding.dim, 384);
    }

    /// After the first stall of a drive with the default parameters and its epoch.
    struct Retrying {
        shared: Shared,
        mpc: Mpc,
        recovery: Recovery,
        p0: PlannerParams,
        /// When the stall fired [s].
        t: f64,
        _events: tokio::sync::mpsc::Receiver<crate::events::Event>,
    }

    /// The first stall of a drive with the default parameters, its epoch still out.
    fn stalled() -> Retrying {
        let (events, rx) = Events::new(64);
        let p0 = PlannerParams::default();
        let shared = Shared::new("t".into(), 0, p0, true, events);
        let mut mpc = solved_mpc(p0);
        let mut recovery = Recovery::new(&mpc, offline(None)).unwrap();
        recovery.restart(&shared, &p0);
        let t = stall(&mut recovery, &shared, &mut mpc, 0.0);
        Retrying {
            shared,
            mpc,
            recovery,
            p0,
            t,
            _events: rx,
        }
    }

    /// [`stalled`], its epoch back and the retry driving.
    fn retrying() -> Retrying {
        let mut r = stalled();
        assert_eq!(collect(&mut r.recovery, &r.shared), Verdict::Drive);
        r
    }

    #[test]
    fn a_retry_that_gets_past_the_failure_verifies_and_the_next_failure_starts_afresh() {
        let Retrying {
            shared,
            mut mpc,
            mut recovery,
            t,
            ..
        } = retrying();
        let evolved = shared.params.get();
        // Driving on, 5 m from the goal where it failed: verified once 3 m closer.
        let driving = |t: f64, to_goal: f64| Sample {
            speed: 0.5,
            pose: Pose::new(5.0 - to_goal, 0.0, 0.0),
            goal_distance: Some(to_goal),
            ..still(t)
        };
        for (i, to_goal) in [4.5, 3.0, 2.1].into_iter().enumerate() {
            let sample = driving(t + 0.1 * (i + 1) as f64, to_goal);
            assert_eq!(
                recovery.observe(&shared, &sample, &mut mpc, GOAL),
                Verdict::Drive
            );
            assert!(
                recovery.active(),
                "{to_goal} m from the goal is not yet passed"
            );
        }
        let sample = driving(t + 0.5, 1.9);
        assert_eq!(
            recovery.observe(&shared, &sample, &mut mpc, GOAL),
            Verdict::Drive
        );
        assert!(!recovery.active(), "3.1 m past the failure: verified");
        let episodes = shared.ase.episodes();
        assert_eq!(episodes[0].end, EpisodeEnd::Verified);
        assert_eq!(shared.params.get(), evolved, "the verified P stays");
        // The next stall opens a second episode from the verified P, with epoch 0 again.
        let mut mpc = solved_mpc(evolved);
        recovery.restart(&shared, &evolved);
        stall(&mut recovery, &shared, &mut mpc, t + 1.0);
        assert_eq!(collect(&mut recovery, &shared), Verdict::Drive);
        let episodes = shared.ase.episodes();
        assert_eq!(episodes.len(), 2);
        assert_eq!(episodes[1].initial, Tunables::of(&evolved));
        assert_eq!(episodes[1].epochs[0].record.k, 0);
    }

    #[test]
    fn an_exhausted_episode_restores_p0_and_says_so_for_global_replanning() {
        let Retrying {
            shared,
            mut mpc,
            mut recovery,
            p0,
            mut t,
            ..
        } = retrying();
        let verdict = loop {
            t += 0.1;
            assert!(t < 600.0, "never exhausted");
            match recovery.observe(&shared, &still(t), &mut mpc, GOAL) {
                Verdict::Drive => {}
                Verdict::Hold => assert_eq!(collect(&mut recovery, &shared), Verdict::Drive),
                end => break end,
            }
        };
        assert_eq!(verdict, Verdict::Exhausted);
        let episodes = shared.ase.episodes();
        assert_eq!(episodes.len(), 1);
        assert_eq!(episodes[0].end, EpisodeEnd::Exhausted);
        assert_eq!(shared.params.get(), p0, "P0 restored");
        assert!(!recovery.active());
    }

    #[test]
    fn a_retry_after_a_stall_first_reverses_its_distance() {
        let Retrying {
            shared,
            mut mpc,
            mut recovery,
            p0,
            ..
        } = retrying();
        let open = |_: Pose| 1.0;
        let reverse = recovery.backing_up(&shared, Pose::default(), open, |_| None, &p0);
        assert!(
            reverse.is_some_and(|c| c.v < 0.0 && c.steer == 0.0),
            "{reverse:?}"
        );
        let half = Pose::new(-0.5, 0.0, 0.0);
        assert!(
            recovery
                .backing_up(&shared, half, open, |_| None, &p0)
                .is_some()
        );
        let done = Pose::new(-p0.ase.backup_dist, 0.0, 0.0);
        assert_eq!(
            recovery.backing_up(&shared, done, open, |_| None, &p0),
            None
        );
        assert_eq!(
            recovery.backing_up(&shared, done, open, |_| None, &p0),
            None,
            "once"
        );
        // Blocked behind: a second stall's reverse ends at once.
        let later = recovery.clock() + 1.0;
        stall(&mut recovery, &shared, &mut mpc, later);
        assert_eq!(collect(&mut recovery, &shared), Verdict::Drive);
        let wall_behind = |p: Pose| if p.x < 0.0 { 0.01 } else { 0.5 };
        let at = Pose::default();
        assert_eq!(
            recovery.backing_up(&shared, at, wall_behind, |_| None, &p0),
            None
        );
    }

    #[test]
    fn an_abandoned_episode_never_feeds_its_epoch_to_the_next() {
        let Retrying {
            shared,
            mut recovery,
            p0: first,
            t,
            ..
        } = stalled();
        // A kill while the epoch is out: abandoned; its result stays queued on the channel.
        recovery.restart(&shared, &first);
        std::thread::sleep(Duration::from_millis(50));
        let mut second = first;
        second.eta = 3.0;
        shared
            .params
            .update(|p| p.set(serp_core::params::ParamId::Eta, 3.0))
            .unwrap();
        let mut mpc = solved_mpc(second);
        recovery.restart(&shared, &second);
        stall(&mut recovery, &shared, &mut mpc, t + 1.0);
        assert_eq!(collect(&mut recovery, &shared), Verdict::Drive);
        let episodes = shared.ase.episodes();
        assert_eq!(episodes.len(), 2);
        assert_eq!(episodes[0].end, EpisodeEnd::Abandoned);
        assert_eq!(episodes[1].initial.eta, 3.0);
        let epoch = &episodes[1].epochs[0].record;
        assert_eq!(epoch.k, 0);
        // The AD step started from the second episode's η = 3 (the first one's was 1).
        assert_eq!(shared.params.get().eta, epoch.params.eta);
        assert!(
            (epoch.params.eta / 3.0 - 1.0).abs() < 0.5,
            "{:?}",
            epoch.params
        );
        assert!(episodes[1].epochs[0].compute_ms > 0.0);
    }
}
