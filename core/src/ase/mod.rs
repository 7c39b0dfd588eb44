//! ASE, agentic self-evolution: the paper's local replanning (Section IV-A; the local part of
//! Algorithm 1).
//!
//! - [`failure`]: `verify_plan`, a [`FailureDetector`] fed one sample per control tick that
//!   reports timeouts, stalls, a missing target and (near) collisions with their context.
//! - [`epochs`]: the epoch loop as a state machine the caller drives ([`Ase`]): AD steps
//!   `P ← Π(P − ε·∂L/∂P)` with the exact gradient, IL steps at `k ∈ X` asking an advisor,
//!   verified → done, `Y` epochs → exhausted (global replanning takes over).
//! - [`advisor`]: the [`Advisor`] trait, the rule-based [`OfflineAdvisor`] and
//!   [`validate_advice`](advisor::validate_advice), which keeps any advisor's values in bounds.
//! - [`margin`]: ASE on the global layer, the planner's clearance margin lowered step by step
//!   when no path is found ([`MarginLadder`]); [`Layer`] says which layer an episode changed.
//!
//! Retries belong to the caller (the daemon drives the robot again, experiments re-run the
//! closed loop). Nothing here does I/O.

pub mod advisor;
pub mod episode;
pub mod epochs;
pub mod failure;
pub mod margin;

pub use advisor::{Advice, AdviceError, Advisor, AdvisorContext, AdvisorError, OfflineAdvisor};
pub use epochs::{
    Ase, AseError, AseSettings, Descent, Epoch, EpochInput, EpochKind, EpochRecord, Evaluation,
    Outcome, Status,
};
pub use failure::{Failure, FailureContext, FailureDetector, FailureKind, FailureThresholds};
pub use margin::{Layer, MarginLadder};

use crate::params::{ParamError, ParamId, PlannerParams};
use crate::sensitivity::LossWeights;
use serde::{Deserialize, Serialize};

/// Fraction of a row's maximum below which log-space steps start from that floor instead
/// (a value at 0 could otherwise never move multiplicatively).
const LOG_FLOOR: f64 = 1e-4;

/// The planner parameters ASE evolves: the paper's P = {q_s, p_v, η}, which AD steps, plus
/// the clearance band (d_max, d_min), which only IL changes (see [`epochs`] for why).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tunables {
    /// State-tracking weight q_s [1/m²].
    pub q_s: f64,
    /// Speed-tracking weight p_v [s²/m²].
    pub p_v: f64,
    /// Clearance reward η [1/m].
    pub eta: f64,
    /// Clearance beyond which no reward is given, d_max [m].
    pub d_max: f64,
    /// Minimum clearance of the distance variables, d_min [m].
    pub d_min: f64,
}

impl Tunables {
    /// The table rows of the fields, in [`Tunables::to_array`] order.
    pub const IDS: [ParamId; 5] = [
        ParamId::QS,
        ParamId::PV,
        ParamId::Eta,
        ParamId::DMax,
        ParamId::DMin,
    ];

    /// How many of [`Tunables::IDS`] (the first ones) AD steps: q_s, p_v, η.
    pub const AD_COUNT: usize = 3;

    /// The evolved values of `params`.
    pub fn of(params: &PlannerParams) -> Self {
        Tunables::from_array(Tunables::IDS.map(|id| params.get(id)))
    }

    /// `base` with these values, checked against the table and the cross-parameter rules.
    pub fn apply(&self, base: &PlannerParams) -> Result<PlannerParams, ParamError> {
        let mut next = *base;
        (next.q_s, next.p_v, next.eta) = (self.q_s, self.p_v, self.eta);
        (next.d_max, next.d_min) = (self.d_max, self.d_min);
        next.validate()?;
        Ok(next)
    }

    /// The values in [`Tunables::IDS`] order.
    pub fn to_array(&self) -> [f64; 5] {
        [self.q_s, self.p_v, self.eta, self.d_max, self.d_min]
    }

    /// Values in [`Tunables::IDS`] order.
    pub fn from_array(v: [f64; 5]) -> Self {
        Tunables {
            q_s: v[0],
            p_v: v[1],
            eta: v[2],
            d_max: v[3],
            d_min: v[4],
        }
    }
}

impl Default for Tunables {
    /// The table defaults.
    fn default() -> Self {
        Tunables::of(&PlannerParams::default())
    }
}

/// Names of the loss weights, in [`weights_to_array`] order.
pub const WEIGHT_NAMES: [&str; 4] = ["alpha", "beta", "gamma", "omega"];

/// Bounds every loss weight is kept in: a decade either way of the paper's default 1. The
/// weights only matter relative to each other, and a floor above 0 keeps every term of the
/// loss alive (a zero weight cannot be scaled back up multiplicatively).
pub const WEIGHT_BOUNDS: (f64, f64) = (0.1, 10.0);

/// (α, β, γ, ω) as an array.
pub fn weights_to_array(w: &LossWeights) -> [f64; 4] {
    [w.alpha, w.beta, w.gamma, w.omega]
}

/// (α, β, γ, ω) from an array.
pub fn weights_from_array(v: [f64; 4]) -> LossWeights {
    LossWeights {
        alpha: v[0],
        beta: v[1],
        gamma: v[2],
        omega: v[3],
    }
}

/// Bounds of one evolved value, and the floor its multiplicative steps start from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Range {
    min: f64,
    max: f64,
    floor: f64,
}

impl Range {
    /// The table row's bounds.
    pub(crate) fn of(id: ParamId) -> Range {
        let s = id.spec();
        Range {
            min: s.min,
            max: s.max,
            floor: (s.max * LOG_FLOOR).max(s.min),
        }
    }

    /// [`WEIGHT_BOUNDS`].
    pub(crate) fn weight() -> Range {
        let (min, max) = WEIGHT_BOUNDS;
        Range {
            min,
            max,
            floor: min,
        }
    }

    /// `x` clipped into the bounds.
    pub(crate) fn clip(&self, x: f64) -> f64 {
        x.clamp(self.min, self.max)
    }

    /// `x` multiplied by `e^log_step` (from the floor if `x` is below it), within the bounds.
    pub(crate) fn scale(&self, x: f64, log_step: f64) -> f64 {
        self.clip(x.max(self.floor) * log_step.exp())
    }

    /// `to` limited to within a factor `factor` of `from` (measured from the floor), within
    /// the bounds.
    pub(crate) fn cap(&self, from: f64, to: f64, factor: f64) -> f64 {
        let base = from.max(self.floor);
        self.clip(to.clamp(base / factor, base * factor))
    }

    /// Natural log of `x` measured from the floor: the coordinate multiplicative steps are
    /// even in.
    pub(crate) fn log(&self, x: f64) -> f64 {
        x.max(self.floor).ln()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tunables_round_trip_through_planner_params() {
        let mut p = PlannerParams::default();
        p.set(ParamId::Eta, 10.0).unwrap();
        let t = Tunables::of(&p);
        assert_eq!(t.eta, 10.0);
        assert_eq!(Tunables::from_array(t.to_array()), t);
        let back = t.apply(&PlannerParams::default()).unwrap();
        assert_eq!(back, p);
        let bad = Tunables { d_min: 0.9, ..t };
        assert!(bad.apply(&p).is_err());
    }

    #[test]
    fn ranges_scale_multiplicatively_and_clip() {
        let r = Range::of(ParamId::QS);
        assert!((r.scale(2.0, 2f64.ln()) - 4.0).abs() < 1e-12);
        assert_eq!(r.scale(80.0, 1.0), 100.0);
        // From zero, steps start at the floor.
        assert!((r.scale(0.0, 0.0) - 0.01).abs() < 1e-12);
        assert_eq!(r.cap(1.0, 5.0, 2.0), 2.0);
        assert_eq!(r.cap(1.0, 0.1, 2.0), 0.5);
        assert_eq!(Range::weight().clip(100.0), 10.0);
    }
}
