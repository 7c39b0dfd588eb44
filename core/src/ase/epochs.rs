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
//! **Verified** means: the caller retried the task with the epoch's P and its
//! [`FailureDetector`](super::FailureDetector) reported nothing until the local goal was
//! reached (no collision, no clearance below `clear_min`, no stall, within `goal_time`, and
//! the target seen where the caller checks it).
//!
//! # Step scaling
//!
//! q_s [1/m²], p_v [s²/m²] and η [1/m] have different units, and their useful values span
//! decades (NeuPAN's η = 10 against q_s = 1). A plain step `x − ε·∂L/∂x` would need one
//! learning rate per parameter and per scene. AD therefore steps in log space:
//!
//! ```text
//! ln x ← ln x − clamp(ε · x·∂L/∂x, ±ln step_max),   x ← Π(x)
//! ```
//!
//! `x·∂L/∂x = ∂L/∂ln x` is the loss change per *relative* change of x: unit-free in x, so one
//! ε serves all three, and the step is a relative one (weights of a cost act through their
//! ratios, which a relative step changes evenly). The clamp is a trust region: no epoch
//! changes a value by more than the factor `step_max` however steep the gradient (the same
//! cap the advisor's advice is held to). In x the step is `−ε·x²·∂L/∂x` to first order: the
//! gradient scaled by a positive diagonal, hence a descent direction, so small steps descend
//! monotonically on a convex loss. Π clips to the table bounds; below a small floor (1e-4 of
//! a row's maximum) steps start from the floor, and a coordinate whose step would move
//! against its gradient (possible only from below the floor) is left unchanged.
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

/// Longest STATUSTEXT a MAVLink message carries, in characters.
pub const STATUSTEXT_LEN: usize = 50;

/// The loop's settings; defaults are the parameter table's ASE rows.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct AseSettings {
    /// Most epochs Y before global replanning.
    pub epochs: usize,
    /// AD learning rate ε (log-space step per unit of x·∂L/∂x).
    pub lr: f64,
    /// IL at the positive multiples of this (X); AD at the other epochs.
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
}

/// How an epoch computed its P.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EpochKind {
    /// Gradient step on the loss.
    Ad,
    /// Advice (new P and loss weights).
    Il,
}

/// What the caller learned from the failed attempt: the failure and the loss with its
/// gradient at the failing tick under the current P and weights (see [`Ase::evaluate`]).
#[derive(Clone, Copy, Debug)]
pub struct EpochInput<'a> {
    /// The failure of the attempt.
    pub failure: &'a Failure,
    /// L and ∂L/∂(q_s, p_v, η, d_max) at the failing tick.
    pub evaluation: LossGradient,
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

/// One AD step from `p` (module doc: log-space, trust region `step_max`, projected onto the
/// table bounds); d_max and d_min are kept. [`Ase`] checks its inputs; here a non-finite
/// gradient component leaves its value unchanged.
pub fn ad_step(p: &Tunables, grad: &ParamGradient, lr: f64, step_max: f64) -> Tunables {
    let g = [grad.q_s, grad.p_v, grad.eta];
    let limit = step_max.ln();
    let mut v = p.to_array();
    for (i, (x, g)) in v.iter_mut().zip(g).enumerate() {
        let range = Range::of(Tunables::IDS[i]);
        let log_step = (-lr * x.max(range.floor) * g).clamp(-limit, limit);
        let next = range.scale(*x, log_step);
        if (next - *x) * g <= 0.0 {
            *x = next;
        }
    }
    Tunables::from_array(v)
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

    /// Loss and gradient of the current P and weights on the MPC's failing tick: the
    /// [`EpochInput::evaluation`] for [`Ase::next`]. See [`evaluate`].
    pub fn evaluate(
        &self,
        mpc: &mut Mpc,
        sens: &mut Sensitivity,
        goal: Pose,
    ) -> Result<LossGradient, EvalError> {
        evaluate(mpc, sens, &self.params, &self.weights, goal)
    }

    /// Runs epoch k after a failed attempt (AD or IL) and asks for a retry with its P.
    pub fn next(&mut self, input: &EpochInput, advisor: &dyn Advisor) -> Result<Epoch, AseError> {
        match self.phase {
            Phase::Retrying => return Err(AseError::OutcomePending),
            Phase::Over => return Err(AseError::Finished),
            Phase::Failed => {}
        }
        check_evaluation(&input.evaluation)?;
        let k = self.history.len();
        let (kind, params, weights, reason) = if self.settings.is_il(k) {
            self.il_step(k, input, advisor)
        } else {
            self.ad(&input.evaluation, "AD step".into())
        };
        self.history.push(EpochRecord {
            k,
            kind,
            failure: input.failure.kind,
            loss: input.evaluation.loss,
            gradient: input.evaluation.grad,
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

    fn ad(
        &self,
        evaluation: &LossGradient,
        reason: String,
    ) -> (EpochKind, Tunables, LossWeights, String) {
        let s = &self.settings;
        let params = ad_step(&self.params, &evaluation.grad, s.lr, s.step_max);
        (EpochKind::Ad, params, self.weights, reason)
    }

    /// IL: the advisor's advice, validated; an AD step if the advisor fails or its advice is
    /// refused.
    fn il_step(
        &self,
        k: usize,
        input: &EpochInput,
        advisor: &dyn Advisor,
    ) -> (EpochKind, Tunables, LossWeights, String) {
        let ctx = AdvisorContext {
            epoch: k,
            failure: input.failure,
            params: self.params,
            weights: self.weights,
            initial: self.initial,
            evaluation: input.evaluation,
            step_max: self.settings.step_max,
            history: &self.history,
        };
        let advice = advisor
            .advise(&ctx)
            .map_err(|e| e.to_string())
            .and_then(|a| validate_advice(&a, &ctx).map_err(|e| e.to_string()));
        match advice {
            Ok(v) => {
                let reason = v.describe();
                (EpochKind::Il, v.advice.params, v.advice.weights, reason)
            }
            Err(e) => self.ad(&input.evaluation, format!("advisor failed ({e}); AD step")),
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
            },
        }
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

    /// Runs failing epochs with `loss` until the loop ends; the statuses.
    fn fail_every_epoch(
        ase: &mut Ase,
        advisor: &dyn Advisor,
        loss: impl Fn(&Tunables) -> LossGradient,
    ) -> Vec<Status> {
        let f = failure(FailureKind::Stationary);
        let mut statuses = Vec::new();
        loop {
            let input = EpochInput {
                failure: &f,
                evaluation: loss(ase.params()),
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
        let s = AseSettings {
            lr: 0.005,
            ..settings(100, 100)
        };
        let mut ase = Ase::new(neupan(), LossWeights::default(), s).unwrap();
        fail_every_epoch(&mut ase, &fixed(Err(AdvisorError("unused".into()))), convex);
        let losses: Vec<f64> = ase.history().iter().map(|r| r.loss).collect();
        assert!(losses.windows(2).all(|w| w[1] < w[0]), "{losses:?}");
        assert!(
            convex(ase.params()).loss < 1e-3 * losses[0],
            "{:?}",
            ase.params()
        );
        assert!(ase.history().iter().all(|r| r.kind == EpochKind::Ad));
    }

    #[test]
    fn ad_steps_are_relative_capped_and_leave_the_band_alone() {
        let p = neupan();
        let g = ParamGradient {
            q_s: 1.0,
            p_v: -1e9,
            eta: 0.0,
            d_max: -5.0,
        };
        let next = ad_step(&p, &g, 0.01, 2.0);
        assert!((next.q_s - (-0.01f64).exp()).abs() < 1e-12, "relative step");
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
        };
        let mut p = zero;
        for _ in 0..50 {
            p = ad_step(&p, &up, 1.0, 10.0);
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
        let statuses = fail_every_epoch(&mut ase, &advisor, convex);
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
            evaluation: convex(ase.params()),
        };
        assert_eq!(ase.next(&input, &advisor), Err(AseError::Finished));
    }

    #[test]
    fn the_first_verified_epoch_ends_the_loop() {
        let advisor = fixed(Err(AdvisorError("unused".into())));
        let mut ase = Ase::new(neupan(), LossWeights::default(), settings(20, 5)).unwrap();
        let f = failure(FailureKind::Stationary);
        let input = EpochInput {
            failure: &f,
            evaluation: convex(&neupan()),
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
        fail_every_epoch(&mut ase, &advisor, convex);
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
        fail_every_epoch(&mut ase, &fixed(Ok(nan)), convex);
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
        let mut evaluation = convex(&neupan());
        evaluation.grad.eta = f64::INFINITY;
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
        let mut evaluation = convex(&neupan());
        evaluation.loss = -123_456.789;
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
