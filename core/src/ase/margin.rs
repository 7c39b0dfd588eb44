//! ASE on the global layer: when the footprint-aware planner finds no way to the goal with the
//! clearance margin in force, the margin is lowered step by step, each step one factor of
//! [`RULE_FACTOR`](super::advisor::RULE_FACTOR), down to the table's floor for
//! [`ParamId::PlanMargin`] (1 cm: the robot must still fit, with that much to spare on every
//! side), and the goal is planned again. The path found with the lowest margin tried is the
//! one driven; the MPC then keeps its own clearance d_min (local layer) along it.
//!
//! [`MarginLadder`] is the sequence of margins; the caller (the daemon's navigator, the BARN
//! harness) plans with each until one works and reports the episode with [`Layer::Global`].

use super::advisor::RULE_FACTOR;
use crate::params::ParamId;
use serde::{Deserialize, Serialize};

/// Which planning layer an ASE episode changed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Layer {
    /// The MPC's parameters P (and the loss weights): the paper's local replanning.
    #[default]
    Local,
    /// The global planner's clearance margin.
    Global,
}

/// The margins to try after `from` [m] failed: `from / RULE_FACTOR^k` while a further step
/// would stay above the floor, then the floor itself; empty when `from` is at the floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MarginLadder {
    next: f64,
    floor: f64,
    done: bool,
}

impl MarginLadder {
    /// The ladder down from `from` [m] to the table floor of [`ParamId::PlanMargin`].
    pub fn below(from: f64) -> Self {
        let floor = ParamId::PlanMargin.spec().min;
        MarginLadder {
            next: from / RULE_FACTOR,
            floor,
            done: from.is_nan() || from <= floor,
        }
    }
}

impl Iterator for MarginLadder {
    type Item = f64;

    fn next(&mut self) -> Option<f64> {
        if self.done {
            return None;
        }
        if self.next / RULE_FACTOR < self.floor {
            self.done = true;
            return Some(self.floor);
        }
        let margin = self.next;
        self.next /= RULE_FACTOR;
        Some(margin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_ladder_steps_down_by_the_rule_factor_and_ends_at_the_floor() {
        let floor = ParamId::PlanMargin.spec().min;
        let steps: Vec<f64> = MarginLadder::below(0.08).collect();
        assert_eq!(steps.last(), Some(&floor));
        assert!(steps.windows(2).all(|w| w[1] < w[0]));
        assert!((steps[0] - 0.08 / RULE_FACTOR).abs() < 1e-12);
        // 0.08 → 0.053 → 0.036 → 0.024 → 0.016 → 0.01.
        assert_eq!(steps.len(), 5, "{steps:?}");
        assert_eq!(MarginLadder::below(floor).count(), 0);
        assert_eq!(MarginLadder::below(0.012).collect::<Vec<_>>(), vec![floor]);
        assert_eq!(MarginLadder::below(f64::NAN).count(), 0);
    }
}
