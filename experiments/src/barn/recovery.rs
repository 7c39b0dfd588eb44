//! Local replanning in simulated time, as serpd's recovery runs it on the robot: every
//! driving tick goes to the [`FailureDetector`]; on a failure the robot stops, one ASE epoch
//! (AD on the exact gradient at the failing tick, IL with the offline advisor at k ∈ X) is
//! computed on the live MPC, its P is put in force, and after a stall or a near collision
//! the retry starts with a straight reverse of `ASE_BACKUP_DIST`. A retry that gets
//! `ASE_PASS_DIST` closer to the goal than where it failed verifies the episode; Y failed
//! epochs exhaust it, and the run gives up (the daemon would hold). The epoch is computed at
//! once: simulated time does not advance while it runs (serpd's take milliseconds).

use serp_core::ase::failure::Sample;
use serp_core::ase::{
    Ase, AseSettings, EpochInput, Failure, FailureDetector, FailureKind, FailureThresholds,
    OfflineAdvisor, Outcome, Status, Tunables,
};
use serp_core::kinematics::{Control, Pose};
use serp_core::mpc::Mpc;
use serp_core::sensitivity::{LossWeights, Sensitivity};

/// Ticks of history a failure's context carries.
const HISTORY_TICKS: usize = 250;
/// Reversing speed [m/s] (serpd's).
const BACKUP_SPEED: f64 = 0.2;
/// Time allowed beyond `distance / speed` before a reverse gives up [s].
const BACKUP_SLACK: f64 = 2.0;
/// How far behind the robot a reverse checks the clearance [m].
const BEHIND: f64 = 0.1;

/// What the control loop does this tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Verdict {
    /// Drive on with the MPC.
    Drive,
    /// Send this command instead (stopping after a failure, reversing before a retry).
    Command(Control),
    /// ASE is exhausted or could not go on: the run gives up.
    GiveUp,
}

/// What local replanning did in a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct Counts {
    /// Failures the detector reported.
    pub failures: usize,
    /// Epochs computed.
    pub epochs: usize,
    /// Episodes verified.
    pub verified: usize,
    /// The kind of the last failure, if any.
    pub last_failure: Option<&'static str>,
}

/// A reverse before a retry: where and when it began.
#[derive(Clone, Copy, Debug)]
struct Backup {
    distance: f64,
    start: Option<(f64, Pose)>,
}

/// Local replanning for one run.
pub struct Recovery {
    detector: FailureDetector,
    sensitivity: Sensitivity,
    /// The running episode and the goal distance of its latest failure [m].
    episode: Option<(Ase, f64)>,
    backup: Option<Backup>,
    settings: AseSettings,
    pass_dist: f64,
    backup_dist: f64,
    clear_min: f64,
    counts: Counts,
}

impl Recovery {
    /// Recovery for `mpc` with its parameters' thresholds and epoch settings.
    pub fn new(mpc: &Mpc) -> Result<Self, String> {
        let p = mpc.params();
        let mut detector = FailureDetector::new(FailureThresholds::from(&p.ase), HISTORY_TICKS)
            .map_err(|e| format!("ASE thresholds: {e}"))?;
        detector.begin(Tunables::of(p));
        Ok(Recovery {
            detector,
            sensitivity: Sensitivity::new(mpc),
            episode: None,
            backup: None,
            settings: AseSettings::from(&p.ase),
            pass_dist: p.ase.pass_dist,
            backup_dist: p.ase.backup_dist,
            clear_min: p.ase.clear_min,
            counts: Counts::default(),
        })
    }

    /// What local replanning did so far.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// While a reverse runs, its command at `pose` and time `now` [s]; `clearance` gives the
    /// footprint's clearance at a pose [m] (asked here and [`BEHIND`] further back).
    pub fn backing_up(
        &mut self,
        now: f64,
        pose: Pose,
        clearance: impl Fn(Pose) -> f64,
        params: Tunables,
    ) -> Option<Control> {
        let backup = self.backup.as_mut()?;
        let (t0, p0) = *backup.start.get_or_insert((now, pose));
        let moved = (pose.x - p0.x).hypot(pose.y - p0.y);
        let (s, c) = pose.theta.sin_cos();
        let back = Pose::new(pose.x - BEHIND * c, pose.y - BEHIND * s, pose.theta);
        let (here, behind) = (clearance(pose), clearance(back));
        let blocked = behind < self.clear_min && behind < here;
        let late = now - t0 > backup.distance / BACKUP_SPEED + BACKUP_SLACK;
        if moved >= backup.distance || blocked || late {
            self.backup = None;
            self.detector.begin(params);
            return None;
        }
        Some(Control {
            v: -BACKUP_SPEED,
            steer: 0.0,
        })
    }

    /// Feeds one driving tick (`sample`, to the goal `goal`); on a failure runs an epoch on
    /// `mpc` (which solved this tick) and puts its P in force there.
    pub fn observe(&mut self, sample: &Sample, mpc: &mut Mpc, goal: Pose) -> Verdict {
        let failure = match self.detector.observe(sample) {
            Ok(Some(f)) => f.clone(),
            Ok(None) => {
                self.check_passed(sample);
                return Verdict::Drive;
            }
            Err(_) => return Verdict::Drive,
        };
        self.counts.failures += 1;
        self.counts.last_failure = Some(failure.kind.name());
        let stop = mpc.robot().stop_command(sample.command);
        match self.epoch(&failure, sample, mpc, goal) {
            Ok(()) => Verdict::Command(stop),
            Err(()) => Verdict::GiveUp,
        }
    }

    /// A retry that got `pass_dist` closer to the goal than where it failed ends its episode
    /// verified.
    fn check_passed(&mut self, sample: &Sample) {
        let Some((ase, failed_at)) = self.episode.as_mut() else {
            return;
        };
        let passed = sample
            .goal_distance
            .is_some_and(|d| *failed_at - d >= self.pass_dist);
        if passed && self.backup.is_none() && ase.record(Outcome::Verified).is_ok() {
            self.counts.verified += 1;
            self.episode = None;
        }
    }

    /// One epoch for `failure`; `Err` when the episode is exhausted or cannot go on.
    fn epoch(
        &mut self,
        failure: &Failure,
        sample: &Sample,
        mpc: &mut Mpc,
        goal: Pose,
    ) -> Result<(), ()> {
        let mut ase = match self.episode.take() {
            Some((mut ase, _)) => match ase.record(Outcome::Failed(failure.kind)) {
                Ok(Status::Failed) => ase,
                _ => return Err(()),
            },
            None => Ase::new(
                Tunables::of(mpc.params()),
                LossWeights::default(),
                self.settings,
            )
            .map_err(|_| ())?,
        };
        let evaluation = ase
            .evaluate(mpc, &mut self.sensitivity, goal)
            .map_err(|_| ())?;
        let input = EpochInput {
            failure,
            evaluation,
        };
        let epoch = ase.next(&input, &OfflineAdvisor).map_err(|_| ())?;
        let params = epoch.params.apply(mpc.params()).map_err(|_| ())?;
        mpc.set_params(&params).map_err(|_| ())?;
        self.counts.epochs += 1;
        self.episode = Some((ase, sample.goal_distance.unwrap_or(0.0)));
        let wedged = matches!(
            failure.kind,
            FailureKind::Stationary | FailureKind::Collision | FailureKind::Clearance
        );
        self.backup = (wedged && self.backup_dist > 0.0).then_some(Backup {
            distance: self.backup_dist,
            start: None,
        });
        self.detector.begin(epoch.params);
        Ok(())
    }
}
