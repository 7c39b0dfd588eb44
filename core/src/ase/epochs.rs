//! The ASE epoch loop (paper Algorithm 1, local part) as a state machine the caller drives:
//!
//! ```text
//! attempt with P⁽⁰⁾ fails ─► next(failure, L, ∂L/∂P) ─► Epoch{P⁽ᵏ⁺¹⁾} ─► caller retries ─► record(outcome)
//!                              ▲                                                             │
//!                              └───────────── Failed (fewer than Y epochs) ◄─────────────────┤
//!                                   Verified(P): done        Exhausted after Y epochs: global ┘
//! ```
//!
//! At epoch `k ∉ X` an **AD** step moves P against the exact gradient of the self-evolution
//! loss (computed by [`evaluate`] on the MPC at the failing tick); at `k ∈ X` (the positive
//! multiples of `il_every`) an **IL** step asks an [`Advisor`] for new P *and* new loss
//! weights (α, β, γ, ω), checked by [`validate_advice`]. An advisor error falls back to an AD
//! step. After `Y = epochs` failed epochs the loop is exhausted and global replanning takes
//! over.
//!
//! **When AD stalls** the advisor is asked at once rather than at the next `k ∈ X` — the
//! paper's IL as a "global reset to a distant point" when the gradient gets stuck. AD has
//! stalled when its line search finds no descent on the failing tick (the AD step would
//! retry the same P), or when its last [`AD_STALL_RETRIES`] retries together got less than
//! [`AD_PROGRESS_MIN`] nearer the goal than the failure before them (the robot keeps failing
//! at the same place: the tick's loss is descending but the closed loop is not improving).
//! This applies only where X is not empty (`il_every < epochs`): AD-only stays AD-only.
//!
//! **Verified** means: the caller retried the task with the epoch's P and its
//! [`FailureDetector`](super::FailureDetector) reported nothing until the local goal was
//! reached (no collision, no clearance below `clear_min`, no stall, within `goal_time`, and
//! the target seen where the caller checks it).
//!
//! # Step scaling
//!
//! q_s [1/m²], p_v [s²/m²] and η [1/m] have different units, and their useful values span
//! decades (NeuPAN's η = 10 against q_s = 1). A plain step `x − ε·∂L/∂x` would need one
//! learning rate per parameter and per scene. AD therefore steps in log space, along
//! `g = ∂L/∂ln x = x·∂L/∂x` — the loss change per *relative* change of x, unit-free, so one
//! step size serves all three (weights of a cost act through their ratios, which a relative
//! step changes evenly).
//!
//! Nor does one step size serve every failure: the loss at a failing tick ranges from
//! about 8 to 40 between two stalls a few centimetres apart, and its gradient with it, so a
//! fixed ε either crawls (the daemon measured 0.05 % per epoch at ε = 0.01) or leaps. Every
//! epoch costs a retry on the robot (seconds), so AD takes a *normalised* steepest-descent
//! step with a backtracking (Armijo) line search on the failing tick itself, which the MPC
//! can re-solve in well under a millisecond:
//!
//! ```text
//! d = −g / ‖g‖∞                       (the steepest value moves by the full step)
//! for s = lr, lr/2, … (DESCENT_TRIALS, each at most ln step_max):
//!     x' = Π(x · exp(s·d));  accept the first with L(x') ≤ L(x) + c·g·(ln x' − ln x)
//! none accepted: x is kept (no descent within the trust region on this tick)
//! ```
//!
//! Every accepted step lowers the tick's loss, so on a fixed (convex) loss AD descends
//! monotonically; the largest step is a trust region (no epoch changes a value by more
//! than `step_max`, the same cap the advisor's advice is held to). Π clips to the table
//! bounds; below a small floor (1e-4 of a row's maximum) steps start from the floor, and a
//! coordinate whose step would move against its gradient (possible only from below the
//! floor) is left unchanged.
//!
//! # Why AD leaves d_max and d_min alone
//!
//! [`Tunables`] also carries the clearance band (d_max, d_min), but only IL changes it. The
//! exact ∂L/∂d_max is `−γ` per horizon step whose clearance sits at the cap: the loss rewards
//! clearance and d_max is what stops it, so descent would push d_max to its upper bound in
//! open space — yet a large d_max is what makes the robot stall about d_max short of every
//! obstacle, a closed-loop effect one tick's loss cannot see. d_min is a safety margin with no
//! gradient of its own. Its gradient is still recorded, for the advisor.

use super::advisor::{Advisor, AdvisorContext, validate_advice};
use super::failure::{Failure, FailureKind};
use super::{Range, Tunables, WEIGHT_BOUNDS, weights_to_array};
use crate::kinematics::Pose;
use crate::mpc::{Mpc, StepError};
use crate::params::{AseParams, ParamError, ParamId, check};
use crate::sensitivity::{LossGradient, LossWeights, ParamGradient, Sensitivity, SensitivityError};
use serde::Serialize;
use std::fmt;

/// The AD coordinates (q_s, p_v, η).
const AD: usize = Tunables::AD_COUNT;

/// Longest STATUSTEXT a MAVLink message carries, in characters.
pub const STATUSTEXT_LEN: usize = 50;

/// The loop's settings; defaults are the parameter table's ASE rows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AseSettings {
    /// Most epochs Y before global replanning.
    pub epochs: usize,
    /// AD's first trial step: ln of the factor by which the value with the steepest
    /// log-gradient moves (module doc, "Step scaling").
    pub lr: f64,
    /// IL at the positive multiples of this (X) and when AD stalls (module doc); AD at the
    /// other epochs.
    pub il_every: usize,
    /// Largest factor one epoch may change a tuned value or loss weight by.
    pub step_max: f64,
}

impl From<&AseParams> for AseSettings {
    fn from(p: &AseParams) -> Self {
        AseSettings {
            epochs: p.epochs,
            lr: p.lr,
            il_every: p.il_every,
            step_max: p.step_max,
        }
    }
}

impl Default for AseSettings {
    fn default() -> Self {
        AseSettings::from(&AseParams::default())
    }
}

impl AseSettings {
    fn check(&self) -> Result<(), ParamError> {
        check(ParamId::Epochs, self.epochs as f64)?;
        check(ParamId::LearningRate, self.lr)?;
        check(ParamId::IlEvery, self.il_every as f64)?;
        check(ParamId::StepMax, self.step_max)
    }

    /// Whether epoch `k` is an IL epoch (`k ∈ X`).
    pub fn is_il(&self, k: usize) -> bool {
        k > 0 && k.is_multiple_of(self.il_every)
    }

    /// Whether any epoch before Y is an IL epoch (X is not empty).
    pub fn schedules_il(&self) -> bool {
        self.il_every < self.epochs
    }
}

/// AD retries that must fail without progress before AD counts as stalled (module doc).
pub const AD_STALL_RETRIES: usize = 2;

/// Least net approach to the goal [m] over [`AD_STALL_RETRIES`] failed AD retries for AD
/// not to count as stalled: less, and the robot is failing at the same obstacle.
pub const AD_PROGRESS_MIN: f64 = 0.25;

/// How an epoch computed its P.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EpochKind {
    /// Gradient step on the loss.
    Ad,
    /// Advice (new P and loss weights).
    Il,
}

/// What the caller learned from the failed attempt: the failure and the evaluation of its
/// failing tick under the current P and weights (see [`Ase::evaluate`]).
#[derive(Clone, Copy, Debug)]
pub struct EpochInput<'a> {
    /// The failure of the attempt.
    pub failure: &'a Failure,
    /// L, ∂L/∂P and the AD descent at the failing tick.
    pub evaluation: Evaluation,
}

/// One failing tick evaluated: L and ∂L/∂(q_s, p_v, η, d_max) at the current P, and the
/// step an AD epoch takes from there ([`descend`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Evaluation {
    /// Loss and gradient at the current P.
    pub at: LossGradient,
    /// The line search's result.
    pub descent: Descent,
}

/// Trial steps of the AD line search (halving from `lr`).
pub const DESCENT_TRIALS: usize = 5;

/// Armijo constant c: an accepted step lowers the loss by at least this fraction of what
/// the gradient predicts.
pub const ARMIJO: f64 = 1e-4;

/// Where the AD line search ended.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Descent {
    /// The accepted P (the current P if no trial was accepted).
    pub params: Tunables,
    /// Loss at `params` on the failing tick.
    pub loss: f64,
    /// The accepted step (ln of the steepest value's factor), 0 if none.
    pub step: f64,
    /// Losses evaluated.
    pub trials: usize,
}

impl Descent {
    /// No step: `params` kept, with their `loss`.
    pub fn kept(params: Tunables, loss: f64) -> Self {
        Descent {
            params,
            loss,
            step: 0.0,
            trials: 0,
        }
    }
}

/// The result of retrying with an epoch's P.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// The retry reached the goal without any failure.
    Verified,
    /// The retry failed this way.
    Failed(FailureKind),
}

/// One epoch, for dumps and STATUSTEXT.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct EpochRecord {
    /// Epoch index k (0-based).
    pub k: usize,
    /// AD or IL.
    pub kind: EpochKind,
    /// The failure that started the epoch.
    pub failure: FailureKind,
    /// Loss at the failing tick under the previous P and weights.
    pub loss: f64,
    /// Its gradient.
    pub gradient: ParamGradient,
    /// The P this epoch proposed (and the retry ran with).
    pub params: Tunables,
    /// The loss weights in force from this epoch on.
    pub weights: LossWeights,
    /// The retry's outcome; `None` while it runs.
    pub outcome: Option<Outcome>,
    /// Why this P: the advisor's reason and any clipping, or the AD note.
    pub reason: String,
}

impl EpochRecord {
    /// The epoch in one STATUSTEXT line (at most [`STATUSTEXT_LEN`] characters).
    pub fn status_text(&self) -> String {
        let kind = match self.kind {
            EpochKind::Ad => "AD",
            EpochKind::Il => "IL",
        };
        let outcome = match self.outcome {
            None => "..",
            Some(Outcome::Verified) => "ok",
            Some(Outcome::Failed(_)) => "fail",
        };
        let p = &self.params;
        let mut text = format!(
            "ASE {} {kind} q{:.2} p{:.2} e{:.2} d{:.2} L{:.2} {outcome}",
            self.k, p.q_s, p.p_v, p.eta, p.d_max, self.loss
        );
        text.truncate(STATUSTEXT_LEN);
        text
    }
}

/// What [`Ase::next`] asks the caller to do: retry with `params`, then [`Ase::record`] the
/// outcome.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Epoch {
    /// Epoch index k.
    pub k: usize,
    /// AD or IL.
    pub kind: EpochKind,
    /// P to retry with.
    pub params: Tunables,
    /// The loss weights now in force (for the next [`Ase::evaluate`]).
    pub weights: LossWeights,
}

/// Where the loop stands after [`Ase::record`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Status {
    /// The retry was verified: keep these parameters.
    Verified(Tunables),
    /// The retry failed; evaluate it and call [`Ase::next`] again.
    Failed,
    /// The last of the Y epochs failed: hand over to global replanning.
    Exhausted,
}

/// A call the loop cannot accept.
#[derive(Clone, Debug, PartialEq)]
pub enum AseError {
    /// [`Ase::next`] while a retry's outcome is still to be recorded.
    OutcomePending,
    /// [`Ase::record`] with no retry running.
    NoRetry,
    /// The loop is over (verified or exhausted).
    Finished,
    /// A NaN or infinite input (names which).
    NonFinite(&'static str),
    /// Initial parameters or settings outside the table.
    Param(ParamError),
    /// Initial loss weights outside [`WEIGHT_BOUNDS`].
    Weights,
}

impl fmt::Display for AseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AseError::OutcomePending => write!(f, "record the running retry's outcome first"),
            AseError::NoRetry => write!(f, "no retry is running"),
            AseError::Finished => write!(f, "the self-evolution loop is over"),
            AseError::NonFinite(what) => write!(f, "non-finite {what}"),
            AseError::Param(e) => write!(f, "{e}"),
            AseError::Weights => write!(
                f,
                "loss weights must lie in [{}, {}]",
                WEIGHT_BOUNDS.0, WEIGHT_BOUNDS.1
            ),
        }
    }
}

impl std::error::Error for AseError {}

/// Why the loss could not be evaluated at a P.
#[derive(Clone, Debug, PartialEq)]
pub enum EvalError {
    /// P does not fit the MPC's parameters.
    Param(ParamError),
    /// The re-solve failed.
    Step(StepError),
    /// The gradient failed.
    Sensitivity(SensitivityError),
}

impl fmt::Display for EvalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            EvalError::Param(e) => write!(f, "{e}"),
            EvalError::Step(e) => write!(f, "re-solve: {e}"),
            EvalError::Sensitivity(e) => write!(f, "gradient: {e}"),
        }
    }
}

impl std::error::Error for EvalError {}

/// Loss and exact gradient at `params`: re-solves `mpc`'s last tick with them
/// ([`Mpc::resolve`]; the MPC keeps them) and differentiates under `weights` towards `goal`.
pub fn evaluate(
    mpc: &mut Mpc,
    sens: &mut Sensitivity,
    params: &Tunables,
    weights: &LossWeights,
    goal: Pose,
) -> Result<LossGradient, EvalError> {
    let full = params.apply(mpc.params()).map_err(EvalError::Param)?;
    mpc.resolve(&full).map_err(EvalError::Step)?;
    sens.gradient(mpc, weights, goal)
        .map_err(EvalError::Sensitivity)
}

/// Log-space gradient `∂L/∂ln x` of the AD coordinates (q_s, p_v, η), each from the row's
/// floor upwards (module doc). A non-finite component, or one whose descent is blocked by
/// its bound, counts as 0 (so it does not shrink the normalised step of the others).
fn log_gradient(p: &Tunables, grad: &ParamGradient) -> [f64; AD] {
    let v = p.to_array();
    let g = [grad.q_s, grad.p_v, grad.eta];
    std::array::from_fn(|i| {
        let range = Range::of(Tunables::IDS[i]);
        let d = v[i].max(range.floor) * g[i];
        let blocked = range.scale(v[i], -1e-6 * d.signum()) == v[i];
        if d.is_finite() && !blocked { d } else { 0.0 }
    })
}

/// `p` moved by the log step `s · d` (projected onto the table bounds); d_max and d_min are
/// kept, and so is a value whose move would go against its gradient `g`. Also returns
/// `g · (ln x' − ln x)`, the loss change the gradient predicts.
fn trial(p: &Tunables, g: &[f64; AD], d: &[f64; AD], s: f64) -> (Tunables, f64) {
    let mut v = p.to_array();
    let mut predicted = 0.0;
    for (i, x) in v.iter_mut().enumerate().take(Tunables::AD_COUNT) {
        let range = Range::of(Tunables::IDS[i]);
        let next = range.scale(*x, s * d[i]);
        if (next - *x) * g[i] <= 0.0 {
            predicted += g[i] * (range.log(next) - range.log(*x));
            *x = next;
        }
    }
    (Tunables::from_array(v), predicted)
}

/// The AD step from `p` (module doc, "Step scaling"): normalised steepest descent in log
/// space with a backtracking line search. `at` is L and ∂L/∂P at `p`; `loss` evaluates L at
/// a trial P on the same tick (`None`: that P could not be solved, the trial is refused).
pub fn descend(
    p: &Tunables,
    at: &LossGradient,
    settings: &AseSettings,
    mut loss: impl FnMut(&Tunables) -> Option<f64>,
) -> Descent {
    let g = log_gradient(p, &at.grad);
    let norm = g.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let mut descent = Descent::kept(*p, at.loss);
    if norm == 0.0 || !at.loss.is_finite() {
        return descent;
    }
    let d = g.map(|x| -x / norm);
    let mut s = settings.lr.min(settings.step_max.ln());
    for _ in 0..DESCENT_TRIALS {
        let (next, predicted) = trial(p, &g, &d, s);
        if predicted >= 0.0 {
            break; // pinned at the bounds: nothing left to move
        }
        descent.trials += 1;
        if let Some(l) = loss(&next).filter(|l| *l <= at.loss + ARMIJO * predicted) {
            (descent.params, descent.loss, descent.step) = (next, l, s);
            break;
        }
        s *= 0.5;
    }
    descent
}

/// [`descend`] on the MPC's failing tick: each trial re-solves it (loss only). The MPC is
/// left with the parameters of `p` (not solved with them: the caller's next tick is).
pub fn descend_on_tick(
    mpc: &mut Mpc,
    p: &Tunables,
    at: &LossGradient,
    weights: &LossWeights,
    goal: Pose,
    settings: &AseSettings,
) -> Result<Descent, EvalError> {
    let base = *mpc.params();
    let descent = descend(p, at, settings, |t| {
        let full = t.apply(&base).ok()?;
        mpc.resolve(&full).ok()?;
        crate::sensitivity::loss(mpc, weights, goal).ok()
    });
    mpc.set_params(&base).map_err(EvalError::Param)?;
    Ok(descent)
}

/// Where the loop stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    /// An attempt failed: waiting for [`Ase::next`].
    Failed,
    /// A retry runs: waiting for [`Ase::record`].
    Retrying,
    /// Verified or exhausted.
    Over,
}

/// The self-evolution loop of one local replanning episode.
pub struct Ase {
    settings: AseSettings,
    initial: Tunables,
    params: Tunables,
    weights: LossWeights,
    history: Vec<EpochRecord>,
    /// Goal distance [m] of the failure that started each epoch (`None`: no goal).
    failed_at: Vec<Option<f64>>,
    phase: Phase,
}

impl Ase {
    /// A loop starting from `p0` (which just failed) and loss weights `weights`.
    pub fn new(
        p0: Tunables,
        weights: LossWeights,
        settings: AseSettings,
    ) -> Result<Self, AseError> {
        settings.check().map_err(AseError::Param)?;
        p0.apply(&Default::default()).map_err(AseError::Param)?;
        let w = Range::weight();
        if !weights_to_array(&weights).iter().all(|&x| w.clip(x) == x) {
            return Err(AseError::Weights);
        }
        Ok(Ase {
            settings,
            initial: p0,
            params: p0,
            weights,
            history: Vec::with_capacity(settings.epochs),
            failed_at: Vec::with_capacity(settings.epochs),
            phase: Phase::Failed,
        })
    }

    /// The settings.
    pub fn settings(&self) -> &AseSettings {
        &self.settings
    }

    /// P in force (the last proposed, or P⁽⁰⁾).
    pub fn params(&self) -> &Tunables {
        &self.params
    }

    /// The loss weights in force.
    pub fn weights(&self) -> &LossWeights {
        &self.weights
    }

    /// Every epoch so far.
    pub fn history(&self) -> &[EpochRecord] {
        &self.history
    }

    /// Loss and gradient of the current P and weights on the MPC's failing tick, and the
    /// AD line search there: the [`EpochInput::evaluation`] for [`Ase::next`]. See
    /// [`evaluate`] and [`descend_on_tick`] (together 1 + [`DESCENT_TRIALS`] solves at most).
    pub fn evaluate(
        &self,
        mpc: &mut Mpc,
        sens: &mut Sensitivity,
        goal: Pose,
    ) -> Result<Evaluation, EvalError> {
        let (p, w) = (&self.params, &self.weights);
        let at = evaluate(mpc, sens, p, w, goal)?;
        let descent = descend_on_tick(mpc, p, &at, w, goal, &self.settings)?;
        Ok(Evaluation { at, descent })
    }

    /// Runs epoch k after a failed attempt (AD or IL) and asks for a retry with its P.
    pub fn next(&mut self, input: &EpochInput, advisor: &dyn Advisor) -> Result<Epoch, AseError> {
        match self.phase {
            Phase::Retrying => return Err(AseError::OutcomePending),
            Phase::Over => return Err(AseError::Finished),
            Phase::Failed => {}
        }
        check_evaluation(&input.evaluation.at)?;
        let k = self.history.len();
        let scheduled = self.settings.is_il(k);
        let stalled = (!scheduled).then(|| self.ad_stalled(input)).flatten();
        let (kind, params, weights, reason) = if scheduled || stalled.is_some() {
            self.il_step(k, input, advisor, stalled)
        } else {
            self.ad(&input.evaluation, None)
        };
        self.failed_at.push(input.failure.context.goal_distance);
        self.history.push(EpochRecord {
            k,
            kind,
            failure: input.failure.kind,
            loss: input.evaluation.at.loss,
            gradient: input.evaluation.at.grad,
            params,
            weights,
            outcome: None,
            reason,
        });
        (self.params, self.weights, self.phase) = (params, weights, Phase::Retrying);
        Ok(Epoch {
            k,
            kind,
            params,
            weights,
        })
    }

    /// Records the outcome of the running retry: verified ends the loop with its P, a failure
    /// of the Y-th epoch exhausts it.
    pub fn record(&mut self, outcome: Outcome) -> Result<Status, AseError> {
        if self.phase != Phase::Retrying {
            return Err(AseError::NoRetry);
        }
        if let Some(last) = self.history.last_mut() {
            last.outcome = Some(outcome);
        }
        let status = match outcome {
            Outcome::Verified => Status::Verified(self.params),
            Outcome::Failed(_) if self.history.len() >= self.settings.epochs => Status::Exhausted,
            Outcome::Failed(_) => Status::Failed,
        };
        self.phase = match status {
            Status::Failed => Phase::Failed,
            _ => Phase::Over,
        };
        Ok(status)
    }

    /// AD: the line search's P (`why`: the advisor failure it stands in for).
    fn ad(
        &self,
        evaluation: &Evaluation,
        why: Option<String>,
    ) -> (EpochKind, Tunables, LossWeights, String) {
        let d = &evaluation.descent;
        let step = if d.step > 0.0 {
            format!(
                "AD step x{:.2} on the steepest value: L {:.3} -> {:.3} on the failing tick \
                 ({} trials)",
                d.step.exp(),
                evaluation.at.loss,
                d.loss,
                d.trials
            )
        } else {
            format!(
                "AD: no descent within the trust region on the failing tick ({} trials); P kept",
                d.trials
            )
        };
        let reason = match why {
            Some(why) => format!("advisor failed ({why}); {step}"),
            None => step,
        };
        (EpochKind::Ad, d.params, self.weights, reason)
    }

    /// Why AD has stalled before this epoch, if it has (module doc, "When AD stalls").
    fn ad_stalled(&self, input: &EpochInput) -> Option<&'static str> {
        if !self.settings.schedules_il() {
            return None;
        }
        if input.evaluation.descent.step == 0.0 {
            return Some("no descent on the failing tick");
        }
        let n = self.history.len();
        let recent = self.history.get(n.checked_sub(AD_STALL_RETRIES)?..)?;
        if recent.iter().any(|r| r.kind != EpochKind::Ad) {
            return None;
        }
        let before = self.failed_at[n - AD_STALL_RETRIES]?;
        let now = input.failure.context.goal_distance?;
        (before - now < AD_PROGRESS_MIN).then_some("its retries keep failing at the same place")
    }

    /// IL: the advisor's advice, validated; an AD step if the advisor fails or its advice is
    /// refused. `stalled`: why AD stalled, when that is why IL runs now.
    fn il_step(
        &self,
        k: usize,
        input: &EpochInput,
        advisor: &dyn Advisor,
        stalled: Option<&str>,
    ) -> (EpochKind, Tunables, LossWeights, String) {
        let ctx = AdvisorContext {
            epoch: k,
            failure: input.failure,
            params: self.params,
            weights: self.weights,
            initial: self.initial,
            evaluation: input.evaluation.at,
            step_max: self.settings.step_max,
            history: &self.history,
        };
        let advice = advisor
            .advise(&ctx)
            .map_err(|e| e.to_string())
            .and_then(|a| validate_advice(&a, &ctx).map_err(|e| e.to_string()));
        match advice {
            Ok(v) => {
                // Appended: the advisor reads the start of earlier reasons (its rule names).
                let reason = match stalled {
                    Some(why) => format!("{} [asked at once: AD stalled, {why}]", v.describe()),
                    None => v.describe(),
                };
                (EpochKind::Il, v.advice.params, v.advice.weights, reason)
            }
            Err(e) => self.ad(&input.evaluation, Some(e)),
        }
    }
}

fn check_evaluation(e: &LossGradient) -> Result<(), AseError> {
    let g = &e.grad;
    let values = [
        ("loss", e.loss),
        ("gradient", g.q_s),
        ("gradient", g.p_v),
        ("gradient", g.eta),
        ("gradient", g.d_max),
    ];
    match values.iter().find(|(_, v)| !v.is_finite()) {
        Some((what, _)) => Err(AseError::NonFinite(what)),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ase::advisor::{Advice, AdvisorError};
    use crate::ase::failure::FailureContext;
    use std::cell::Cell;

    fn failure(kind: FailureKind) -> Failure {
        Failure {
            kind,
            context: FailureContext::default(),
        }
    }

    /// A convex loss of the AD coordinates: Σ (x − x*)², and its gradient.
    fn convex(p: &Tunables) -> LossGradient {
        let (a, b, c) = (p.q_s - 2.0, p.p_v - 3.0, p.eta - 4.0);
        LossGradient {
            loss: a * a + b * b + c * c,
            grad: ParamGradient {
                q_s: 2.0 * a,
                p_v: 2.0 * b,
                eta: 2.0 * c,
                d_max: 0.0,
                d_min: 0.0,
            },
        }
    }

    /// The convex loss at the loop's P, with the line search on it.
    fn convex_eval(ase: &Ase) -> Evaluation {
        let at = convex(ase.params());
        let descent = descend(ase.params(), &at, ase.settings(), |p| Some(convex(p).loss));
        Evaluation { at, descent }
    }

    /// A gradient, and a line search that accepts its first trial.
    fn accepted(p: &Tunables, grad: ParamGradient, settings: &AseSettings) -> Descent {
        let at = LossGradient { loss: 0.0, grad };
        descend(p, &at, settings, |_| Some(f64::MIN))
    }

    /// Answers with fixed advice and counts its calls.
    struct Fixed {
        calls: Cell<usize>,
        answer: Result<Advice, AdvisorError>,
    }

    impl Advisor for Fixed {
        fn advise(&self, _: &AdvisorContext) -> Result<Advice, AdvisorError> {
            self.calls.set(self.calls.get() + 1);
            self.answer.clone()
        }
    }

    fn fixed(answer: Result<Advice, AdvisorError>) -> Fixed {
        Fixed {
            calls: Cell::new(0),
            answer,
        }
    }

    fn neupan() -> Tunables {
        Tunables {
            eta: 10.0,
            d_max: 1.0,
            ..Tunables::default()
        }
    }

    fn settings(epochs: usize, il_every: usize) -> AseSettings {
        AseSettings {
            epochs,
            il_every,
            ..AseSettings::default()
        }
    }

    /// Runs failing epochs on the convex loss until the loop ends; the statuses.
    fn fail_every_epoch(ase: &mut Ase, advisor: &dyn Advisor) -> Vec<Status> {
        let f = failure(FailureKind::Stationary);
        let mut statuses = Vec::new();
        loop {
            let input = EpochInput {
                failure: &f,
                evaluation: convex_eval(ase),
            };
            ase.next(&input, advisor).unwrap();
            let status = ase.record(Outcome::Failed(f.kind)).unwrap();
            statuses.push(status);
            if status != Status::Failed {
                return statuses;
            }
        }
    }

    #[test]
    fn ad_descends_monotonically_on_a_convex_loss() {
        let mut ase = Ase::new(neupan(), LossWeights::default(), settings(40, 100)).unwrap();
        fail_every_epoch(&mut ase, &fixed(Err(AdvisorError("unused".into()))));
        let losses: Vec<f64> = ase.history().iter().map(|r| r.loss).collect();
        let kept = |r: &EpochRecord| r.reason.contains("P kept");
        for (w, r) in losses.windows(2).zip(ase.history()) {
            match kept(r) {
                true => assert_eq!(w[1], w[0], "{}", r.reason),
                false => assert!(w[1] < w[0], "{losses:?}"),
            }
        }
        // Converged as far as the smallest trial step resolves (lr / 16 ≈ 2.5 %).
        let last = convex(ase.params()).loss;
        assert!(last < 1e-2 * losses[0], "{last} from {}", losses[0]);
        assert!(ase.history().iter().all(|r| r.kind == EpochKind::Ad));
        // Large early steps: the first epoch moves η by the full first trial.
        let first = ase.history()[0].params.eta;
        assert!((first - 10.0 * (-0.4f64).exp()).abs() < 1e-9, "{first}");
    }

    #[test]
    fn the_line_search_backtracks_until_the_loss_falls() {
        let p = neupan();
        let at = convex(&p);
        let s = AseSettings::default();
        // A loss that only falls for steps below 0.1 in ln η: two halvings of 0.4.
        let mut asked = Vec::new();
        let d = descend(&p, &at, &s, |t| {
            asked.push(t.eta);
            Some(if t.eta < 10.0 * (-0.1f64).exp() - 1e-9 {
                1e9
            } else {
                0.0
            })
        });
        assert_eq!(d.trials, 3, "{asked:?}");
        assert!((d.step - 0.1).abs() < 1e-12);
        assert_eq!(d.loss, 0.0);
        // Nothing falls: P kept after every trial.
        let none = descend(&p, &at, &s, |_| Some(at.loss));
        assert_eq!(
            (none.params, none.step, none.trials),
            (p, 0.0, DESCENT_TRIALS)
        );
        // A trial that cannot be solved is refused, not accepted.
        let unsolvable = descend(&p, &at, &s, |_| None);
        assert_eq!(unsolvable.params, p);
    }

    #[test]
    fn ad_steps_are_relative_capped_and_leave_the_band_alone() {
        let p = neupan();
        let g = ParamGradient {
            q_s: 1.0,
            p_v: -1e9,
            eta: 0.0,
            d_max: -5.0,
            d_min: 0.0,
        };
        let first = accepted(&p, g, &AseSettings::default()).params;
        assert!((first.p_v - 0.4f64.exp()).abs() < 1e-12, "relative step");
        assert!((first.q_s - (-0.4e-9f64).exp()).abs() < 1e-12, "normalised");
        let wide = AseSettings {
            lr: 1.0,
            ..AseSettings::default()
        };
        let next = accepted(&p, g, &wide).params;
        assert!((next.p_v - 2.0).abs() < 1e-12, "trust region");
        assert_eq!(
            (next.eta, next.d_max, next.d_min),
            (p.eta, p.d_max, p.d_min)
        );
    }

    #[test]
    fn projection_keeps_p_in_the_table_bounds() {
        let zero = Tunables {
            q_s: 0.0,
            ..neupan()
        };
        let up = ParamGradient {
            q_s: 1e6,
            p_v: -1e6,
            eta: -1e6,
            d_max: 0.0,
            d_min: 0.0,
        };
        let wide = AseSettings {
            lr: 1.0,
            step_max: 10.0,
            ..AseSettings::default()
        };
        let mut p = zero;
        for _ in 0..50 {
            p = accepted(&p, up, &wide).params;
            for (i, id) in Tunables::IDS.iter().enumerate() {
                let s = id.spec();
                let v = p.to_array()[i];
                assert!(s.min <= v && v <= s.max, "{} = {v}", s.name);
            }
        }
        // q_s sat at its lower bound 0 and its gradient asks for less: it must not grow.
        assert_eq!(p.q_s, 0.0);
        assert_eq!((p.p_v, p.eta), (100.0, 100.0));
    }

    #[test]
    fn il_runs_at_the_epochs_in_x_and_ad_elsewhere() {
        let advice = Advice {
            params: neupan(),
            weights: LossWeights::default(),
            reason: "fixed".into(),
        };
        let advisor = fixed(Ok(advice));
        let mut ase = Ase::new(neupan(), LossWeights::default(), settings(20, 5)).unwrap();
        let statuses = fail_every_epoch(&mut ase, &advisor);
        let il: Vec<usize> = ase
            .history()
            .iter()
            .filter(|r| r.kind == EpochKind::Il)
            .map(|r| r.k)
            .collect();
        assert_eq!(il, vec![5, 10, 15]);
        assert_eq!(advisor.calls.get(), 3);
        assert!(ase.history()[5].reason.starts_with("fixed"));
        assert_eq!(statuses.len(), 20, "exhausts at Y");
        assert_eq!(statuses.last(), Some(&Status::Exhausted));
        let f = failure(FailureKind::Stationary);
        let input = EpochInput {
            failure: &f,
            evaluation: convex_eval(&ase),
        };
        assert_eq!(ase.next(&input, &advisor), Err(AseError::Finished));
    }

    /// The epochs started from `p0` by failures `goal` m from the goal (one each), on the
    /// convex loss, with an advisor that always answers.
    fn epochs_failing_at(settings: AseSettings, p0: Tunables, goal: &[f64]) -> Vec<EpochRecord> {
        let advice = Advice {
            params: neupan(),
            weights: LossWeights::default(),
            reason: "fixed".into(),
        };
        let advisor = fixed(Ok(advice));
        let mut ase = Ase::new(p0, LossWeights::default(), settings).unwrap();
        for &d in goal {
            let mut f = failure(FailureKind::Stationary);
            f.context.goal_distance = Some(d);
            let input = EpochInput {
                failure: &f,
                evaluation: convex_eval(&ase),
            };
            ase.next(&input, &advisor).unwrap();
            ase.record(Outcome::Failed(f.kind)).unwrap();
        }
        ase.history
    }

    fn kinds(history: &[EpochRecord]) -> Vec<EpochKind> {
        history.iter().map(|r| r.kind).collect()
    }

    #[test]
    fn il_runs_at_once_when_ad_stalls_unless_x_is_empty() {
        use EpochKind::{Ad, Il};
        let ilad = settings(20, 5);
        // Retries failing 0.1 m nearer each time: after two of them AD has stalled (k = 2,
        // 8); k = 5 is in X; right after an IL epoch AD gets two retries again.
        let same_place = [5.0, 5.0, 4.9, 4.9, 4.8, 4.8, 4.7, 4.7, 4.6];
        let h = epochs_failing_at(ilad, neupan(), &same_place);
        assert_eq!(kinds(&h), [Ad, Ad, Il, Ad, Ad, Il, Ad, Ad, Il]);
        let stalled = "[asked at once: AD stalled, its retries keep failing at the same place]";
        assert!(h[2].reason.starts_with("fixed"), "{}", h[2].reason);
        assert!(h[2].reason.ends_with(stalled), "{}", h[2].reason);
        assert!(h[8].reason.ends_with(stalled), "{}", h[8].reason);
        assert!(!h[5].reason.contains("AD stalled"), "{}", h[5].reason);
        // 0.3 m nearer over two retries is progress.
        let nearer = [5.0, 4.85, 4.7, 4.55, 4.4];
        assert_eq!(kinds(&epochs_failing_at(ilad, neupan(), &nearer)), [Ad; 5]);
        // At the loss's minimum AD has no descent: IL at once, even at k = 0.
        let minimum = Tunables {
            q_s: 2.0,
            p_v: 3.0,
            eta: 4.0,
            ..neupan()
        };
        let h = epochs_failing_at(ilad, minimum, &[5.0]);
        assert_eq!(kinds(&h), [Il]);
        assert!(
            h[0].reason.contains("AD stalled, no descent"),
            "{}",
            h[0].reason
        );
        // AD-only (X empty) never asks.
        let ad_only = settings(20, 100);
        assert!(!ad_only.schedules_il());
        assert_eq!(
            kinds(&epochs_failing_at(ad_only, neupan(), &same_place)),
            [Ad; 9]
        );
        assert_eq!(kinds(&epochs_failing_at(ad_only, minimum, &[5.0])), [Ad]);
    }

    #[test]
    fn the_first_verified_epoch_ends_the_loop() {
        let advisor = fixed(Err(AdvisorError("unused".into())));
        let mut ase = Ase::new(neupan(), LossWeights::default(), settings(20, 5)).unwrap();
        let f = failure(FailureKind::Stationary);
        let input = EpochInput {
            failure: &f,
            evaluation: convex_eval(&ase),
        };
        for _ in 0..2 {
            ase.next(&input, &advisor).unwrap();
            assert_eq!(ase.record(Outcome::Failed(f.kind)), Ok(Status::Failed));
        }
        let epoch = ase.next(&input, &advisor).unwrap();
        assert_eq!(ase.next(&input, &advisor), Err(AseError::OutcomePending));
        assert_eq!(
            ase.record(Outcome::Verified),
            Ok(Status::Verified(epoch.params))
        );
        assert_eq!(ase.history().len(), 3);
        assert_eq!(ase.history()[2].outcome, Some(Outcome::Verified));
        assert_eq!(ase.record(Outcome::Verified), Err(AseError::NoRetry));
        assert_eq!(ase.next(&input, &advisor), Err(AseError::Finished));
    }

    #[test]
    fn a_failing_advisor_falls_back_to_ad() {
        let advisor = fixed(Err(AdvisorError("model unreachable".into())));
        let mut ase = Ase::new(neupan(), LossWeights::default(), settings(20, 1)).unwrap();
        fail_every_epoch(&mut ase, &advisor);
        let r = &ase.history()[1];
        assert_eq!(r.kind, EpochKind::Ad);
        assert!(r.reason.contains("model unreachable"), "{}", r.reason);
        let nan = Advice {
            params: Tunables {
                eta: f64::NAN,
                ..neupan()
            },
            weights: LossWeights::default(),
            reason: String::new(),
        };
        let mut ase = Ase::new(neupan(), LossWeights::default(), settings(3, 1)).unwrap();
        fail_every_epoch(&mut ase, &fixed(Ok(nan)));
        assert!(ase.history()[1].reason.contains("NaN"), "refused advice");
        assert!(ase.params().eta.is_finite());
    }

    #[test]
    fn bad_inputs_are_errors() {
        let w = LossWeights::default();
        assert!(Ase::new(neupan(), w, settings(0, 5)).is_err());
        let bad = Tunables {
            d_min: 2.0,
            ..neupan()
        };
        assert!(Ase::new(bad, w, AseSettings::default()).is_err());
        let heavy = LossWeights { gamma: 50.0, ..w };
        assert_eq!(
            Ase::new(neupan(), heavy, AseSettings::default()).err(),
            Some(AseError::Weights)
        );
        let mut ase = Ase::new(neupan(), w, AseSettings::default()).unwrap();
        let f = failure(FailureKind::Collision);
        let mut evaluation = convex_eval(&ase);
        evaluation.at.grad.eta = f64::INFINITY;
        let input = EpochInput {
            failure: &f,
            evaluation,
        };
        let advisor = fixed(Err(AdvisorError("unused".into())));
        assert_eq!(
            ase.next(&input, &advisor),
            Err(AseError::NonFinite("gradient"))
        );
        assert!(ase.history().is_empty());
    }

    #[test]
    fn records_serialise_and_fit_a_statustext() {
        let mut ase = Ase::new(neupan(), LossWeights::default(), settings(20, 5)).unwrap();
        let f = failure(FailureKind::GoalTimeout);
        let mut evaluation = convex_eval(&ase);
        evaluation.at.loss = -123_456.789;
        let input = EpochInput {
            failure: &f,
            evaluation,
        };
        ase.next(&input, &fixed(Err(AdvisorError("unused".into()))))
            .unwrap();
        let r = &ase.history()[0];
        assert!(
            r.status_text().len() <= STATUSTEXT_LEN,
            "{}",
            r.status_text()
        );
        assert!(r.status_text().starts_with("ASE 0 AD q"));
        let json = serde_json::to_value(r).unwrap();
        assert_eq!(json["kind"], "ad");
        assert_eq!(json["failure"], "goal_timeout");
        assert_eq!(json["params"]["eta"], r.params.eta);
        ase.record(Outcome::Failed(FailureKind::Collision)).unwrap();
        let json = serde_json::to_value(&ase.history()[0]).unwrap();
        assert_eq!(json["outcome"]["failed"], "collision");
    }

    #[test]
    fn settings_default_to_the_table() {
        let s = AseSettings::default();
        assert_eq!((s.epochs, s.il_every), (20, 5));
        assert!((1..20).filter(|&k| s.is_il(k)).eq([5, 10, 15]));
        assert!(!s.is_il(0));
    }
}
