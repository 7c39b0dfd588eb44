//! IL advisors: what [`Ase`](super::Ase) asks at the epochs `k ∈ X` for new parameters P and
//! loss weights (α, β, γ, ω), and [`validate_advice`], which holds any advisor to the bounds.
//!
//! The [`OfflineAdvisor`] (the default; the daemon's LLM advisor implements the same trait)
//! reasons from the failure kind, its context and the epoch history:
//!
//! | situation | P | loss weights |
//! |---|---|---|
//! | AD stalled (loss fell < 2 % over the AD epochs since the last IL) *and* the last IL already applied this failure's rule | reset to a distant point | kept |
//! | stationary, held back (clearance ≥ 1.5·d_min: the clearance reward outweighs progress) | η ↓, d_max ↓, p_v ↑ | γ ↓, β ↑, ω ↑ |
//! | stationary, wedged (clearance < 1.5·d_min: tracking pulls into the obstruction, or the passage is narrower than the d_min margin allows) | q_s ↓, p_v ↓, η ↑, d_min ↓ | α ↓, β ↓, γ ↑ |
//! | stationary again after the last IL applied one of those two, not after both | the other one | the other one |
//! | collision or clearance below the minimum | η ↑, d_min ↑, q_s ↓ | γ ↑, α ↓ |
//! | no progress (moving back and forth, not closer) | q_s ↓, p_v ↑, d_min ↓ | α ↓, β ↑, ω ↑ |
//! | goal timeout (moving, not arriving) | p_v ↑, η ↓ | β ↑, ω ↑ |
//! | no global path (reported by the global layer, which lowers its own margin) | — | — |
//! | target missing | q_s ↑ | α ↑, ω ↑ |
//!
//! Each arrow is one factor of [`RULE_FACTOR`] (at most `step_max`). The wedged row is the
//! paper's Fig. 5 observation (IL lowers q_s, p_v, α, β and raises η, γ). The held-back row
//! is this MPC's NeuPAN-weight failure: with η = 10, d_max = 1 m the robot stops about d_max
//! short of a gap because any clearance below d_max costs more reward than progress gains,
//! and raising η there makes it worse.
//!
//! The clearance test between "held back" and "wedged" reads what holds the robot: a robot
//! wedged by the d_min constraint creeps on until its own footprint keeps just d_min (its
//! clearance then is about d_min), while one that stands clearly farther off is held by the
//! reward. At a gate a few centimetres wider than the robot plus 2·d_min that is the case:
//! the reward −η·d turns the plan's last steps across the gap (it keeps the far corner off
//! the nearer jamb), the robot creeps in at full lock and stalls turned, about 2·d_min from
//! the frame. There the old test (clearance below ½·d_max reads wedged) raised η and held
//! it back harder. `core/tests/tight_gates.rs` drives such gates (0.95–1.0 m, the path 0–2 cm
//! off centre, 1.5 cm point noise): the table defaults pass 1 of 18 per split, ASE all of
//! them, in 3.2 epochs on average (4.7 with the old test). The test is still a guess, so when
//! a stall persists after one of the two moves, the next IL epoch tries the other before
//! anything else.
//!
//! Rules come first: a failure's rule is a directed move that usually fixes it at once
//! (experiments: IL-only succeeds in about two epochs), while a reset is a blind jump. The
//! reset is kept for when the rule has been tried for this very failure and AD from there
//! stalled again.
//!
//! The reset is the paper's "bad optima escape": among [`RESET_CANDIDATES`] points drawn
//! within one step cap of P (a tiny xorshift, seeded by the epoch and the loss history, so
//! runs are reproducible) it takes the one farthest, in log space, from every P tried so far.

use super::epochs::{EpochKind, EpochRecord};
use super::failure::{Failure, FailureKind};
use super::{Range, Tunables, WEIGHT_NAMES, weights_from_array, weights_to_array};
use crate::sensitivity::{LossGradient, LossWeights};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Factor by which one rule moves a value (capped at the context's `step_max`).
pub const RULE_FACTOR: f64 = 1.5;

/// AD has stalled when its loss fell by less than this fraction over the AD epochs since the
/// last IL epoch.
pub const AD_STALL_FRACTION: f64 = 0.02;

/// A stall with clearance at least this multiple of d_min is "held back" by the clearance
/// reward; below it the robot is wedged (module doc).
pub const HELD_BACK_FACTOR: f64 = 1.5;

/// Points drawn for a reset.
pub const RESET_CANDIDATES: usize = 16;

/// Advice may move a tuned value at most this factor away from P⁽⁰⁾ (either way): ASE
/// post-tunes a retrieved P⁽⁰⁾, it does not replace it (IL alone blows η up; paper Table 0).
pub const DRIFT_MAX: f64 = 10.0;

/// Least gap kept between d_min and d_max [m].
pub const BAND_GAP: f64 = 0.05;

/// Longest reason text kept, in bytes.
pub const REASON_LEN: usize = 400;

/// What an advisor is told at an IL epoch.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct AdvisorContext<'a> {
    /// Epoch index k.
    pub epoch: usize,
    /// The failure of the last attempt.
    pub failure: &'a Failure,
    /// P of the last attempt.
    pub params: Tunables,
    /// Loss weights in force.
    pub weights: LossWeights,
    /// P⁽⁰⁾, where the episode started.
    pub initial: Tunables,
    /// Loss and gradient at the failing tick.
    pub evaluation: LossGradient,
    /// Largest factor advice may change any value by.
    pub step_max: f64,
    /// The epochs so far, oldest first.
    pub history: &'a [EpochRecord],
}

/// An advisor's answer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Advice {
    /// New P.
    pub params: Tunables,
    /// New loss weights.
    pub weights: LossWeights,
    /// Why, in words (logged and dumped).
    pub reason: String,
}

/// The advisor could not answer (unreachable model, unparsable reply …).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AdvisorError(pub String);

impl fmt::Display for AdvisorError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "advisor: {}", self.0)
    }
}

impl std::error::Error for AdvisorError {}

/// Proposes P and loss weights at IL epochs.
pub trait Advisor {
    /// Advice for the situation in `ctx`. [`Ase`](super::Ase) validates it with
    /// [`validate_advice`].
    fn advise(&self, ctx: &AdvisorContext) -> Result<Advice, AdvisorError>;
}

/// Which limit changed an advised value.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Limit {
    /// The table bounds ([`super::WEIGHT_BOUNDS`] for weights).
    Bounds,
    /// Within [`DRIFT_MAX`] of P⁽⁰⁾.
    Drift,
    /// Within `step_max` of the current value.
    StepCap,
    /// d_min at least [`BAND_GAP`] below d_max.
    Band,
}

/// One value changed by [`validate_advice`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Adjustment {
    /// MAVLink name of the parameter, or the weight's name.
    pub name: &'static str,
    /// Value before this limit.
    pub given: f64,
    /// Value after it.
    pub used: f64,
    /// The limit.
    pub limit: Limit,
}

/// Advice that passed [`validate_advice`], with what was changed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Validated {
    /// The advice as it will be used.
    pub advice: Advice,
    /// The values that were clipped, in the order the limits applied.
    pub adjustments: Vec<Adjustment>,
}

impl Validated {
    /// The reason followed by the clipping, for the epoch record.
    pub fn describe(&self) -> String {
        let mut text = self.advice.reason.clone();
        for a in &self.adjustments {
            text.push_str(&format!(
                "; {} {:.4} -> {:.4} ({:?})",
                a.name, a.given, a.used, a.limit
            ));
        }
        text
    }
}

/// Advice refused as a whole.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AdviceError {
    /// A NaN or infinite value: the advisor's output is broken, none of it is trusted.
    NonFinite {
        /// Parameter or weight name.
        name: &'static str,
        /// The value.
        value: f64,
    },
}

impl fmt::Display for AdviceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            AdviceError::NonFinite { name, value } => write!(f, "advice {name} = {value}"),
        }
    }
}

impl std::error::Error for AdviceError {}

/// Checks advice against `ctx`: refuses non-finite values; clips every tuned value to the
/// table bounds, to within [`DRIFT_MAX`] of P⁽⁰⁾ and to within `step_max` of the current
/// value, keeps d_min [`BAND_GAP`] below d_max, clips weights to
/// [`super::WEIGHT_BOUNDS`] and within `step_max`; shortens the reason to [`REASON_LEN`].
pub fn validate_advice(advice: &Advice, ctx: &AdvisorContext) -> Result<Validated, AdviceError> {
    let mut adjustments = Vec::new();
    let names = Tunables::IDS.map(|id| id.spec().name);
    let (given, current) = (advice.params.to_array(), ctx.params.to_array());
    let initial = ctx.initial.to_array();
    let mut params = [0.0; 5];
    for i in 0..params.len() {
        let range = Range::of(Tunables::IDS[i]);
        let mut limited = Limited::new(names[i], given[i], &mut adjustments)?;
        limited.apply(Limit::Bounds, |x| range.clip(x));
        limited.apply(Limit::Drift, |x| range.cap(initial[i], x, DRIFT_MAX));
        limited.apply(Limit::StepCap, |x| range.cap(current[i], x, ctx.step_max));
        params[i] = limited.value;
    }
    let mut p = Tunables::from_array(params);
    let mut band = Limited::new(names[4], p.d_min, &mut adjustments)?;
    band.apply(Limit::Band, |x| x.min(p.d_max - BAND_GAP));
    p.d_min = band.value;
    let (given, current) = (
        weights_to_array(&advice.weights),
        weights_to_array(&ctx.weights),
    );
    let mut weights = [0.0; 4];
    for i in 0..weights.len() {
        let range = Range::weight();
        let mut limited = Limited::new(WEIGHT_NAMES[i], given[i], &mut adjustments)?;
        limited.apply(Limit::Bounds, |x| range.clip(x));
        limited.apply(Limit::StepCap, |x| range.cap(current[i], x, ctx.step_max));
        weights[i] = limited.value;
    }
    Ok(Validated {
        advice: Advice {
            params: p,
            weights: weights_from_array(weights),
            reason: shorten(&advice.reason),
        },
        adjustments,
    })
}

/// One value passing through the limits, noting each one that changes it.
struct Limited<'a> {
    name: &'static str,
    value: f64,
    log: &'a mut Vec<Adjustment>,
}

impl<'a> Limited<'a> {
    fn new(
        name: &'static str,
        value: f64,
        log: &'a mut Vec<Adjustment>,
    ) -> Result<Self, AdviceError> {
        if !value.is_finite() {
            return Err(AdviceError::NonFinite { name, value });
        }
        Ok(Limited { name, value, log })
    }

    fn apply(&mut self, limit: Limit, f: impl Fn(f64) -> f64) {
        let used = f(self.value);
        if used != self.value {
            self.log.push(Adjustment {
                name: self.name,
                given: self.value,
                used,
                limit,
            });
            self.value = used;
        }
    }
}

/// `text` cut to at most [`REASON_LEN`] bytes at a character boundary.
fn shorten(text: &str) -> String {
    let mut end = text.len().min(REASON_LEN);
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    text[..end].to_string()
}

/// The rule-based advisor of the module doc; deterministic.
#[derive(Clone, Copy, Debug, Default)]
pub struct OfflineAdvisor;

impl Advisor for OfflineAdvisor {
    fn advise(&self, ctx: &AdvisorContext) -> Result<Advice, AdvisorError> {
        if let Some(other) = other_stall_hypothesis(ctx) {
            return Ok(apply_moves(ctx, &other));
        }
        match ad_stalled(ctx) {
            Some(drop) if rule_tried(ctx) => Ok(reset(ctx, drop)),
            _ => Ok(rule(ctx)),
        }
    }
}

/// Start of the reason of a reset (how [`rule_tried`] tells resets from rules).
const RESET_REASON: &str = "AD stalled";

/// Whether the last IL epoch applied a rule (not a reset) for the failure at hand.
fn rule_tried(ctx: &AdvisorContext) -> bool {
    ctx.history
        .iter()
        .rev()
        .find(|r| r.kind == EpochKind::Il)
        .is_some_and(|r| r.failure == ctx.failure.kind && !r.reason.starts_with(RESET_REASON))
}

/// Relative loss decrease over the AD epochs since the last IL epoch (the current evaluation
/// included), when it is below [`AD_STALL_FRACTION`]; `None` with fewer than two AD losses.
fn ad_stalled(ctx: &AdvisorContext) -> Option<f64> {
    let since_il = ctx
        .history
        .iter()
        .rposition(|r| r.kind == EpochKind::Il)
        .map_or(0, |i| i + 1);
    let first = ctx.history.get(since_il)?.loss;
    let last = ctx.evaluation.loss;
    let drop = (first - last) / first.abs().max(1e-9);
    (drop < AD_STALL_FRACTION).then_some(drop)
}

/// Reason of the "held back" stall rule.
const HELD_BACK: &str = "stationary with clearance to spare: the clearance reward holds the \
                         robot back; lower eta and d_max, raise p_v (loss: gamma down, beta \
                         and omega up)";

/// Reason of the "wedged" stall rule.
const WEDGED: &str = "stationary, wedged at an obstruction: loosen tracking (q_s, p_v down), \
                      reward clearance (eta up) and narrow the d_min margin (loss: alpha, beta \
                      down, gamma up)";

/// The stall rule: held back or wedged.
fn stall_moves(held_back: bool) -> Moves {
    match held_back {
        true => Moves {
            params: [0.0, 1.0, -1.0, -1.0, 0.0],
            weights: [0.0, 1.0, -1.0, 1.0],
            reason: HELD_BACK,
        },
        false => Moves {
            params: [-1.0, -1.0, 1.0, 0.0, -1.0],
            weights: [-1.0, -1.0, 1.0, 0.0],
            reason: WEDGED,
        },
    }
}

/// For a stall after an IL epoch that applied one stall rule (and the one before it did
/// not apply the other), the other rule (module doc).
fn other_stall_hypothesis(ctx: &AdvisorContext) -> Option<Moves> {
    if ctx.failure.kind != FailureKind::Stationary {
        return None;
    }
    let mut il = ctx.history.iter().rev().filter(|r| r.kind == EpochKind::Il);
    let last = il.next().filter(|r| r.failure == FailureKind::Stationary)?;
    let held_back = [HELD_BACK, WEDGED]
        .iter()
        .position(|r| last.reason.starts_with(r))?
        == 0;
    let switched = il.next().is_some_and(|r| {
        let other = if held_back { WEDGED } else { HELD_BACK };
        r.reason.starts_with(other)
    });
    (!switched).then(|| stall_moves(!held_back))
}

/// Multiplicative moves of the tuned values and weights, as exponents of the rule factor:
/// `+1` raises by one factor, `−1` lowers.
struct Moves {
    params: [f64; 5],
    weights: [f64; 4],
    reason: &'static str,
}

/// The rule for the failure kind (module doc table).
fn rule(ctx: &AdvisorContext) -> Advice {
    let c = &ctx.failure.context;
    let moves = match ctx.failure.kind {
        FailureKind::Stationary => stall_moves(c.clearance >= HELD_BACK_FACTOR * ctx.params.d_min),
        FailureKind::Collision | FailureKind::Clearance => Moves {
            params: [-1.0, 0.0, 1.0, 0.0, 1.0],
            weights: [-1.0, 0.0, 1.0, 0.0],
            reason: "too close to an obstacle: raise eta and the d_min margin, lower q_s \
                     (loss: gamma up, alpha down)",
        },
        FailureKind::NoProgress => Moves {
            params: [-1.0, 1.0, 0.0, 0.0, -1.0],
            weights: [-1.0, 1.0, 0.0, 1.0],
            reason: "moving without getting closer (oscillating before a passage): lower q_s \
                     and the d_min margin, raise p_v (loss: alpha down, beta and omega up)",
        },
        FailureKind::NoGlobalPath => Moves {
            params: [0.0; 5],
            weights: [0.0; 4],
            reason: "no global path: the MPC's weights cannot help; the global layer lowers \
                     its clearance margin",
        },
        FailureKind::GoalTimeout => Moves {
            params: [0.0, 1.0, -1.0, 0.0, 0.0],
            weights: [0.0, 1.0, 0.0, 1.0],
            reason: "moving but not arriving: raise p_v, lower eta (loss: beta, omega up)",
        },
        FailureKind::TargetMissing => Moves {
            params: [1.0, 0.0, 0.0, 0.0, 0.0],
            weights: [1.0, 0.0, 0.0, 1.0],
            reason: "target not at the planned position: track the path closely to reach the \
                     planned view (q_s up; loss: alpha, omega up); if it persists the target \
                     moved and global replanning must find it",
        },
    };
    apply_moves(ctx, &moves)
}

fn apply_moves(ctx: &AdvisorContext, m: &Moves) -> Advice {
    let step = RULE_FACTOR.min(ctx.step_max).ln();
    let mut params = ctx.params.to_array();
    for (i, (x, e)) in params.iter_mut().zip(m.params).enumerate() {
        *x = Range::of(Tunables::IDS[i]).scale(*x, e * step);
    }
    let mut weights = weights_to_array(&ctx.weights);
    for (x, e) in weights.iter_mut().zip(m.weights) {
        *x = Range::weight().scale(*x, e * step);
    }
    Advice {
        params: Tunables::from_array(params),
        weights: weights_from_array(weights),
        reason: m.reason.to_string(),
    }
}

/// The bad-optima escape (module doc): the farthest of [`RESET_CANDIDATES`] points drawn
/// within one step cap of the current P.
fn reset(ctx: &AdvisorContext, drop: f64) -> Advice {
    let mut rng = XorShift::seeded(ctx);
    let limit = ctx.step_max.ln();
    let visited: Vec<Tunables> = ctx
        .history
        .iter()
        .map(|r| r.params)
        .chain([ctx.initial, ctx.params])
        .collect();
    let mut best = (f64::NEG_INFINITY, ctx.params);
    for _ in 0..RESET_CANDIDATES {
        let mut v = ctx.params.to_array();
        for (i, x) in v.iter_mut().enumerate().take(Tunables::AD_COUNT) {
            *x = Range::of(Tunables::IDS[i]).scale(*x, rng.symmetric() * limit);
        }
        let candidate = Tunables::from_array(v);
        let spread = visited
            .iter()
            .map(|p| log_distance(p, &candidate))
            .fold(f64::INFINITY, f64::min);
        if spread > best.0 {
            best = (spread, candidate);
        }
    }
    Advice {
        params: best.1,
        weights: ctx.weights,
        reason: format!(
            "{RESET_REASON} (loss fell {:.1} % since the last IL, whose rule did not help): \
             reset q_s, p_v, eta to a distant point",
            100.0 * drop
        ),
    }
}

/// Euclidean distance of the AD coordinates in log space.
fn log_distance(a: &Tunables, b: &Tunables) -> f64 {
    let (a, b) = (a.to_array(), b.to_array());
    (0..Tunables::AD_COUNT)
        .map(|i| {
            let r = Range::of(Tunables::IDS[i]);
            (r.log(a[i]) - r.log(b[i])).powi(2)
        })
        .sum::<f64>()
        .sqrt()
}

/// Marsaglia's xorshift64: enough to scatter a handful of reset candidates reproducibly.
struct XorShift(u64);

impl XorShift {
    /// Seeded by the epoch and the bits of every loss in the history.
    fn seeded(ctx: &AdvisorContext) -> Self {
        let seed = ctx
            .history
            .iter()
            .fold(0x9E37_79B9_7F4A_7C15 ^ ctx.epoch as u64, |s, r| {
                s.rotate_left(7) ^ r.loss.to_bits()
            });
        XorShift(seed.max(1))
    }

    /// Uniform in [−1, 1).
    fn symmetric(&mut self) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        (self.0 >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ase::WEIGHT_BOUNDS;
    use crate::ase::epochs::Outcome;
    use crate::ase::failure::FailureContext;
    use crate::sensitivity::ParamGradient;
    use crate::test_rng::Rng;

    fn failure(kind: FailureKind, clearance: f64) -> Failure {
        Failure {
            kind,
            context: FailureContext {
                clearance,
                ..FailureContext::default()
            },
        }
    }

    fn neupan() -> Tunables {
        Tunables {
            eta: 10.0,
            d_max: 1.0,
            ..Tunables::default()
        }
    }

    fn context<'a>(f: &'a Failure, history: &'a [EpochRecord], loss: f64) -> AdvisorContext<'a> {
        AdvisorContext {
            epoch: history.len(),
            failure: f,
            params: neupan(),
            weights: LossWeights::default(),
            initial: neupan(),
            evaluation: LossGradient {
                loss,
                grad: ParamGradient::default(),
            },
            step_max: 2.0,
            history,
        }
    }

    /// AD epochs with these losses.
    fn ad_history(losses: &[f64]) -> Vec<EpochRecord> {
        losses
            .iter()
            .enumerate()
            .map(|(k, &loss)| EpochRecord {
                k,
                kind: EpochKind::Ad,
                failure: FailureKind::Stationary,
                loss,
                gradient: ParamGradient::default(),
                params: neupan(),
                weights: LossWeights::default(),
                outcome: Some(Outcome::Failed(FailureKind::Stationary)),
                reason: String::new(),
            })
            .collect()
    }

    /// The offline advice for `kind` at `clearance` after a well-descending AD run.
    fn advise(kind: FailureKind, clearance: f64) -> Advice {
        let f = failure(kind, clearance);
        let history = ad_history(&[10.0, 9.0, 8.0]);
        OfflineAdvisor.advise(&context(&f, &history, 7.0)).unwrap()
    }

    #[test]
    fn rules_fire_by_failure_kind() {
        let p = neupan();
        let held = advise(FailureKind::Stationary, 0.8);
        assert!(held.params.eta < p.eta && held.params.d_max < p.d_max);
        assert!(held.params.p_v > p.p_v && held.weights.gamma < 1.0);
        assert!(held.weights.beta > 1.0 && held.weights.omega > 1.0);
        // d_min 0.1 m: a stall 0.12 m off is wedged, 0.2 m off (a gate's frame) held back.
        let wedged = advise(FailureKind::Stationary, 0.12);
        assert_eq!(advise(FailureKind::Stationary, 0.2), held);
        assert!(wedged.params.q_s < p.q_s && wedged.params.p_v < p.p_v);
        assert!(wedged.params.eta > p.eta && wedged.weights.gamma > 1.0);
        assert!(wedged.weights.alpha < 1.0 && wedged.weights.beta < 1.0);
        for kind in [FailureKind::Collision, FailureKind::Clearance] {
            let close = advise(kind, 0.01);
            assert!(close.params.eta > p.eta && close.params.d_min > p.d_min);
            assert!(close.weights.gamma > 1.0, "{kind:?}");
        }
        let late = advise(FailureKind::GoalTimeout, 1.0);
        assert!(late.params.p_v > p.p_v && late.params.eta < p.eta);
        let missing = advise(FailureKind::TargetMissing, 1.0);
        assert!(missing.params.q_s > p.q_s && missing.weights.omega > 1.0);
        assert!(missing.reason.contains("global replanning"));
    }

    /// AD epochs with these losses after an IL epoch that applied the stationary rule.
    fn after_rule(losses: &[f64]) -> Vec<EpochRecord> {
        let mut history = ad_history(&[0.0]);
        (history[0].kind, history[0].reason) = (EpochKind::Il, "stationary rule".into());
        history.extend(ad_history(losses));
        history
    }

    #[test]
    fn a_stall_that_persists_after_one_stall_rule_gets_the_other_once() {
        // Clearance 0.12 with d_min 0.1 reads "wedged"; the wedged rule was applied and failed.
        let f = failure(FailureKind::Stationary, 0.12);
        let mut history = after_rule(&[10.0, 9.0]);
        history[0].reason = WEDGED.into();
        let a = OfflineAdvisor.advise(&context(&f, &history, 8.0)).unwrap();
        assert_eq!(a, advise(FailureKind::Stationary, 0.8), "{}", a.reason);
        // Both tried (wedged, then held back): back to the rule the clearance asks for.
        let mut both = history.clone();
        both.extend(after_rule(&[8.0, 7.0]));
        both[3].reason = HELD_BACK.into();
        let a = OfflineAdvisor.advise(&context(&f, &both, 6.0)).unwrap();
        assert_eq!(a, advise(FailureKind::Stationary, 0.12), "{}", a.reason);
        // Another failure kind now: its own rule.
        let c = failure(FailureKind::Collision, 0.0);
        let a = OfflineAdvisor.advise(&context(&c, &history, 8.0)).unwrap();
        assert_eq!(a, advise(FailureKind::Collision, 0.0), "{}", a.reason);
    }

    #[test]
    fn a_stalled_ad_run_first_gets_the_rule() {
        let f = failure(FailureKind::Stationary, 0.8);
        let stalled = ad_history(&[10.0, 9.95, 9.93, 9.92, 9.91]);
        let a = OfflineAdvisor.advise(&context(&f, &stalled, 9.9)).unwrap();
        assert_eq!(a, advise(FailureKind::Stationary, 0.8), "{}", a.reason);
        // After a rule for another failure, too.
        let mut other = after_rule(&[10.0, 9.95]);
        other[0].failure = FailureKind::Collision;
        let a = OfflineAdvisor.advise(&context(&f, &other, 9.9)).unwrap();
        assert!(!a.reason.starts_with(RESET_REASON), "{}", a.reason);
    }

    #[test]
    fn a_stalled_ad_run_after_its_rule_resets_to_a_distant_point_reproducibly() {
        let f = failure(FailureKind::Stationary, 0.8);
        let history = after_rule(&[10.0, 9.95, 9.93, 9.92, 9.91]);
        let ctx = context(&f, &history, 9.9);
        let a = OfflineAdvisor.advise(&ctx).unwrap();
        assert!(a.reason.contains("reset"), "{}", a.reason);
        assert_eq!(a, OfflineAdvisor.advise(&ctx).unwrap(), "deterministic");
        assert!(log_distance(&a.params, &ctx.params) > 0.5, "{:?}", a.params);
        let checked = validate_advice(&a, &ctx).unwrap();
        assert!(checked.adjustments.is_empty(), "{:?}", checked.adjustments);
        // A rising loss is a stall too; a falling one is not.
        let rising = after_rule(&[10.0, 11.0]);
        assert!(
            OfflineAdvisor
                .advise(&context(&f, &rising, 12.0))
                .unwrap()
                .reason
                .contains("reset")
        );
        let falling = after_rule(&[10.0, 9.0]);
        let rule = OfflineAdvisor.advise(&context(&f, &falling, 8.0)).unwrap();
        assert!(!rule.reason.contains("reset"));
    }

    #[test]
    fn the_stall_test_only_looks_at_ad_epochs_since_the_last_il() {
        let f = failure(FailureKind::Stationary, 0.8);
        let mut history = ad_history(&[10.0, 5.0, 1.0, 1.0]);
        history[2].kind = EpochKind::Il;
        // Since the IL epoch: 1.0 → 0.999, a stall; over the whole history it fell 90 %.
        let a = OfflineAdvisor
            .advise(&context(&f, &history, 0.999))
            .unwrap();
        assert!(a.reason.contains("reset"));
    }

    #[test]
    fn advice_always_validates_into_bounds() {
        let kinds = [
            FailureKind::Collision,
            FailureKind::Clearance,
            FailureKind::TargetMissing,
            FailureKind::Stationary,
            FailureKind::GoalTimeout,
        ];
        let mut rng = Rng(7);
        for i in 0..500 {
            let f = failure(kinds[i % kinds.len()], rng.uniform(0.0, 2.0));
            let losses: Vec<f64> = (0..(i % 6)).map(|_| rng.uniform(-50.0, 50.0)).collect();
            let history = ad_history(&losses);
            let mut ctx = context(&f, &history, rng.uniform(-50.0, 50.0));
            let extreme = |rng: &mut Rng, id: crate::params::ParamId| {
                let s = id.spec();
                if rng.uniform(0.0, 1.0) < 0.3 {
                    s.max
                } else {
                    rng.uniform(s.min, s.max)
                }
            };
            let mut v = ctx.params.to_array();
            for (x, id) in v.iter_mut().zip(Tunables::IDS) {
                *x = extreme(&mut rng, id);
            }
            v[4] = v[4].min(v[3] - BAND_GAP);
            ctx.params = Tunables::from_array(v);
            ctx.initial = ctx.params;
            ctx.step_max = rng.uniform(1.05, 10.0);
            let advice = OfflineAdvisor.advise(&ctx).unwrap();
            let used = validate_advice(&advice, &ctx).unwrap().advice;
            assert_in_bounds(&used, &ctx);
        }
    }

    fn assert_in_bounds(a: &Advice, ctx: &AdvisorContext) {
        let (now, before) = (a.params.to_array(), ctx.params.to_array());
        for (i, id) in Tunables::IDS.iter().enumerate() {
            let s = id.spec();
            let r = Range::of(*id);
            assert!(
                s.min <= now[i] && now[i] <= s.max,
                "{} = {}",
                s.name,
                now[i]
            );
            let ratio = (r.log(now[i]) - r.log(before[i])).abs();
            // d_min may fall further to stay below d_max.
            assert!(
                ratio <= ctx.step_max.ln() + 1e-9 || i == 4,
                "{}: {ratio}",
                s.name
            );
        }
        assert!(a.params.d_min < a.params.d_max);
        for w in weights_to_array(&a.weights) {
            assert!((WEIGHT_BOUNDS.0..=WEIGHT_BOUNDS.1).contains(&w), "{w}");
        }
    }

    #[test]
    fn a_hundred_il_steps_cannot_blow_eta_up() {
        let f = failure(FailureKind::Collision, 0.0);
        let mut ctx = context(&f, &[], 1.0);
        for _ in 0..100 {
            let advice = OfflineAdvisor.advise(&ctx).unwrap();
            let used = validate_advice(&advice, &ctx).unwrap().advice;
            assert_in_bounds(&used, &ctx);
            (ctx.params, ctx.weights) = (used.params, used.weights);
        }
        assert!(
            ctx.params.eta <= DRIFT_MAX * ctx.initial.eta,
            "{:?}",
            ctx.params
        );
        assert!(ctx.params.d_min < ctx.params.d_max);
        assert_eq!(ctx.weights.gamma, WEIGHT_BOUNDS.1);
    }

    #[test]
    fn validate_advice_clips_reports_and_refuses() {
        let f = failure(FailureKind::Stationary, 0.8);
        let mut ctx = context(&f, &[], 1.0);
        ctx.params.d_min = 0.3;
        let advice = |params: Tunables, weights: LossWeights| Advice {
            params,
            weights,
            reason: "é".repeat(REASON_LEN),
        };
        let w = LossWeights::default();
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let a = advice(
                Tunables {
                    eta: bad,
                    ..neupan()
                },
                w,
            );
            assert!(matches!(
                validate_advice(&a, &ctx),
                Err(AdviceError::NonFinite {
                    name: "MPC_ETA",
                    ..
                })
            ));
            let a = advice(neupan(), LossWeights { omega: bad, ..w });
            assert!(matches!(
                validate_advice(&a, &ctx),
                Err(AdviceError::NonFinite { name: "omega", .. })
            ));
        }
        let wild = Tunables {
            q_s: -3.0,
            p_v: 1.5,
            eta: 1e4,
            d_max: 0.5,
            d_min: 0.9,
        };
        let v = validate_advice(&advice(wild, LossWeights { gamma: 0.0, ..w }), &ctx).unwrap();
        let found = |name: &str, limit: Limit| {
            v.adjustments
                .iter()
                .any(|a| a.name == name && a.limit == limit)
        };
        assert!(found("MPC_Q_S", Limit::Bounds) && found("MPC_Q_S", Limit::StepCap));
        assert!(found("MPC_ETA", Limit::Bounds) && found("MPC_ETA", Limit::StepCap));
        assert!(found("MPC_D_MIN", Limit::Band) && found("gamma", Limit::Bounds));
        assert!(
            !v.adjustments.iter().any(|a| a.name == "MPC_P_V"),
            "in bounds"
        );
        let p = v.advice.params;
        assert_eq!((p.q_s, p.p_v, p.eta), (0.5, 1.5, 20.0));
        assert!((p.d_min - (0.5 - BAND_GAP)).abs() < 1e-12);
        assert_eq!(v.advice.weights.gamma, 0.5);
        assert!(v.advice.reason.len() <= REASON_LEN);
        assert!(
            v.describe()
                .contains("MPC_ETA 10000.0000 -> 100.0000 (Bounds)")
        );
        let mut far = ctx;
        far.step_max = 10.0;
        let eta_99 = advice(
            Tunables {
                eta: 99.0,
                ..neupan()
            },
            w,
        );
        let v = validate_advice(&eta_99, &far).unwrap();
        assert_eq!(v.advice.params.eta, 99.0, "within DRIFT_MAX of P(0) = 10");
        far.initial.eta = 1.0;
        let v = validate_advice(&eta_99, &far).unwrap();
        assert!(v.adjustments.iter().any(|a| a.limit == Limit::Drift));
        assert_eq!(v.advice.params.eta, 10.0);
    }
}
