//! One local-replanning episode in simulation: `verify_plan` on the in-process closed loop
//! ([`attempt`]), the MPC rebuilt and solved at a failure's tick for AD ([`failing_tick`]),
//! and the whole ASE loop of the paper's Algorithm 1 (local part), every epoch retried from
//! the start of the course ([`run_episode`]). The core tests and the experiments share it.

use super::{
    Advisor, Ase, AseError, AseSettings, EpochInput, EpochRecord, Failure, FailureDetector,
    Outcome, Status, Tunables, epochs::EvalError, failure::DetectorError, failure::Sample,
};
use crate::closed_loop::{self, RunError, Scenario, Sensor, Summary};
use crate::kinematics::{Control, Pose};
use crate::mpc::{ConfigError, Mpc, RefPoint, StepError, StepInput};
use crate::params::ParamError;
use crate::reference::{PathError, PathTracker};
use crate::sensitivity::{LossWeights, Sensitivity};
use serde::Serialize;
use std::fmt;
use std::ops::ControlFlow;

/// How the robot moved during one attempt (from the commanded speeds, which the kinematic
/// model drives exactly).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize)]
pub struct Motion {
    /// Time driven until arrival or the failure [s].
    pub time: f64,
    /// Mean speed [m/s].
    pub speed_mean: f64,
    /// Standard deviation of the speed [m/s].
    pub speed_std: f64,
    /// Mean absolute acceleration (tick-to-tick speed change over dt, from rest) [m/s²].
    pub accel_mean: f64,
    /// Standard deviation of the absolute acceleration [m/s²].
    pub accel_std: f64,
}

/// Running sums for [`Motion`]'s means and standard deviations.
#[derive(Default)]
struct Moments {
    n: f64,
    sum: f64,
    sum_sq: f64,
}

impl Moments {
    fn add(&mut self, x: f64) {
        self.n += 1.0;
        self.sum += x;
        self.sum_sq += x * x;
    }

    /// (mean, population standard deviation); zeros for no samples.
    fn mean_std(&self) -> (f64, f64) {
        if self.n == 0.0 {
            return (0.0, 0.0);
        }
        let mean = self.sum / self.n;
        (mean, (self.sum_sq / self.n - mean * mean).max(0.0).sqrt())
    }
}

/// One drive of a scenario from its start with fixed parameters.
#[derive(Clone, Debug, Serialize)]
pub struct Attempt {
    /// The first failure the detector reported (the drive stopped there), if any.
    pub failure: Option<Failure>,
    /// The closed loop's summary.
    pub summary: Summary,
    /// Speeds and accelerations.
    pub motion: Motion,
}

impl Attempt {
    /// Reached the goal without any failure: `verify_plan` passed.
    pub fn verified(&self) -> bool {
        self.failure.is_none() && self.summary.reached
    }
}

/// Why an episode could not be carried out (as opposed to ending unverified).
#[derive(Debug)]
pub enum EpisodeError {
    /// The closed loop could not start.
    Run(RunError),
    /// The step cap ended a drive that neither failed nor arrived: the scenario's
    /// `max_steps · dt` must exceed the detector's `goal_time`.
    Undecided(Summary),
    /// The detector refused a sample.
    Detector(DetectorError),
    /// The MPC of a re-solved tick could not be built.
    Config(ConfigError),
    /// The scenario's path is unusable.
    Path(PathError),
    /// A re-solved tick failed.
    Step(StepError),
    /// The loss or its gradient could not be evaluated.
    Eval(EvalError),
    /// The epoch loop refused a call or P⁽⁰⁾.
    Ase(AseError),
    /// An epoch's P does not fit the scenario's parameters.
    Param(ParamError),
}

impl fmt::Display for EpisodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EpisodeError::Run(e) => write!(f, "closed loop: {e}"),
            EpisodeError::Undecided(s) => write!(
                f,
                "step cap after {} steps without a failure or arrival",
                s.steps
            ),
            EpisodeError::Detector(e) => write!(f, "detector: {e}"),
            EpisodeError::Config(e) => write!(f, "MPC: {e}"),
            EpisodeError::Path(e) => write!(f, "path: {e}"),
            EpisodeError::Step(e) => write!(f, "MPC tick: {e}"),
            EpisodeError::Eval(e) => write!(f, "evaluation: {e}"),
            EpisodeError::Ase(e) => write!(f, "ASE: {e}"),
            EpisodeError::Param(e) => write!(f, "epoch parameters: {e}"),
        }
    }
}

impl std::error::Error for EpisodeError {}

/// Drives `s` from the start with its parameters, feeding `detector` every tick
/// (`verify_plan`), and stops at the first failure. Clearance is the footprint's signed
/// distance to the nearest of all the scenario's obstacle points.
pub fn attempt(s: &Scenario, detector: &mut FailureDetector) -> Result<Attempt, EpisodeError> {
    detector.begin(Tunables::of(&s.params));
    let fp = &s.robot.footprint;
    let dt = s.params.dt;
    let (mut speed, mut accel, mut last_v) = (Moments::default(), Moments::default(), 0.0);
    let mut detector_error = None;
    let summary = closed_loop::run_until(s, |r| {
        let pose = Pose::new(r.state[0], r.state[1], r.state[2]);
        let clearance = s
            .obstacles
            .iter()
            .map(|p| fp.signed_distance(pose, *p))
            .fold(f64::INFINITY, f64::min);
        let to_goal = (pose.x - s.goal.x).hypot(pose.y - s.goal.y);
        let v = r.control[0];
        speed.add(v);
        accel.add(((v - last_v) / dt).abs());
        last_v = v;
        let sample = Sample {
            time: r.t,
            pose,
            speed: v,
            command: Control {
                v,
                steer: r.control[1],
            },
            clearance,
            obstacles: &s.obstacles,
            goal_distance: (to_goal > s.goal_tolerance).then_some(to_goal),
            target_seen: None,
            loss: None,
        };
        match detector.observe(&sample) {
            Ok(None) => ControlFlow::Continue(()),
            Ok(Some(_)) => ControlFlow::Break(()),
            Err(e) => {
                detector_error = Some(e);
                ControlFlow::Break(())
            }
        }
    })
    .map_err(EpisodeError::Run)?;
    if let Some(e) = detector_error {
        return Err(EpisodeError::Detector(e));
    }
    let failure = detector.failure().cloned();
    if failure.is_none() && !summary.reached {
        return Err(EpisodeError::Undecided(summary));
    }
    let ((speed_mean, speed_std), (accel_mean, accel_std)) = (speed.mean_std(), accel.mean_std());
    Ok(Attempt {
        failure,
        motion: Motion {
            time: summary.steps as f64 * dt,
            speed_mean,
            speed_std,
            accel_mean,
            accel_std,
        },
        summary,
    })
}

/// A fresh MPC for `s` solved once at the failure's tick (its pose and last command): what
/// AD differentiates.
pub fn failing_tick(s: &Scenario, failure: &Failure) -> Result<Mpc, EpisodeError> {
    let tick = failure.context.tick;
    solved_tick(s, tick.pose, tick.command)
}

/// A fresh MPC for `s` solved once at `pose` after `last_control`, with the path reference
/// and the points sensed there.
pub fn solved_tick(s: &Scenario, pose: Pose, last_control: Control) -> Result<Mpc, EpisodeError> {
    let mut mpc = Mpc::new(s.robot.clone(), s.params).map_err(EpisodeError::Config)?;
    let mut tracker = PathTracker::new(&s.path).map_err(EpisodeError::Path)?;
    let mut reference = vec![RefPoint::default(); mpc.reference_capacity()];
    let decel = 0.5 * s.robot.max_accel;
    tracker.reference(pose, s.ref_speed, decel, s.params.dt, &mut reference);
    let mut sensor = Sensor::new(s.params.max_points, s.sensing_range);
    let input = StepInput {
        pose,
        last_control,
        reference: &reference,
        obstacles: sensor.sense(pose, &s.obstacles),
    };
    mpc.step(&input).map_err(EpisodeError::Step)?;
    Ok(mpc)
}

/// A whole episode: the attempt with P⁽⁰⁾ and, if it failed, the ASE epochs.
#[derive(Clone, Debug, Serialize)]
pub struct Episode {
    /// The drive with P⁽⁰⁾.
    pub first: Attempt,
    /// The parameters that passed `verify_plan` (P⁽⁰⁾ itself if the first drive did), or
    /// none if the Y epochs were exhausted.
    pub verified: Option<Tunables>,
    /// Every epoch, oldest first (empty if P⁽⁰⁾ passed); its length is the epochs used.
    pub history: Vec<EpochRecord>,
    /// The last drive (the verified one, the last failed retry, or `first`).
    pub last: Attempt,
}

impl Episode {
    /// Epochs used (0 if P⁽⁰⁾ passed).
    pub fn epochs(&self) -> usize {
        self.history.len()
    }
}

/// Runs ASE on `s` from `p0` (applied over `s.params`) with initial loss `weights`: drives
/// once, and while the drive fails runs one epoch (AD on the exact gradient at the failing
/// tick, or IL asking `advisor` at `k ∈ X`), retrying from the start each time, until a retry
/// is verified or `settings.epochs` retries failed. `detector` is reused for every drive.
pub fn run_episode(
    s: &Scenario,
    p0: Tunables,
    weights: LossWeights,
    settings: AseSettings,
    detector: &mut FailureDetector,
    advisor: &dyn Advisor,
) -> Result<Episode, EpisodeError> {
    let mut s = s.clone();
    s.params = p0.apply(&s.params).map_err(EpisodeError::Param)?;
    let first = attempt(&s, detector)?;
    let Some(mut failure) = first.failure.clone() else {
        return Ok(Episode {
            verified: Some(p0),
            history: Vec::new(),
            last: first.clone(),
            first,
        });
    };
    let mut ase = Ase::new(p0, weights, settings).map_err(EpisodeError::Ase)?;
    loop {
        let mut mpc = failing_tick(&s, &failure)?;
        let mut sens = Sensitivity::new(&mpc);
        let evaluation = ase
            .evaluate(&mut mpc, &mut sens, s.goal)
            .map_err(EpisodeError::Eval)?;
        let input = EpochInput {
            failure: &failure,
            evaluation,
        };
        let epoch = ase.next(&input, advisor).map_err(EpisodeError::Ase)?;
        s.params = epoch.params.apply(&s.params).map_err(EpisodeError::Param)?;
        let retry = attempt(&s, detector)?;
        let outcome = match &retry.failure {
            None => Outcome::Verified,
            Some(f) => {
                failure = f.clone();
                Outcome::Failed(f.kind)
            }
        };
        let verified = match ase.record(outcome).map_err(EpisodeError::Ase)? {
            Status::Verified(p) => Some(p),
            Status::Failed => continue,
            Status::Exhausted => None,
        };
        return Ok(Episode {
            first,
            verified,
            history: ase.history().to_vec(),
            last: retry,
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn moments_give_mean_and_population_deviation() {
        let mut m = Moments::default();
        assert_eq!(m.mean_std(), (0.0, 0.0));
        [1.0, 3.0].iter().for_each(|&x| m.add(x));
        assert_eq!(m.mean_std(), (2.0, 1.0));
    }
}
