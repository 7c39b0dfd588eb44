//! P*, the reference parameters of a scenario: an exhaustive search over a log-spaced grid of
//! (q_s, p_v, η), each cell driven once from the start with the other parameters at the
//! table defaults.
//!
//! The grid has `n` values per axis, `10^(-1 + 2.5·i/(n−1))` for i = 0 … n−1: from 0.1 to
//! about 31.6, inside the table bounds [0, 100] of all three, with room for a +90 %
//! deviation above the largest. P* is the verified cell (arrived, no failure) that arrives
//! soonest among those keeping a margin — a minimum clearance of at least
//! [`MARGIN_FACTOR`]·`clear_min` — (all verified cells if none keeps it); ties go to the
//! larger clearance, then to the first cell in (q_s, p_v, η) order.

use crate::parallel;
use crate::scenarios::{Named, thresholds};
use indicatif::ProgressBar;
use serde::{Deserialize, Serialize};
use serp_core::ase::{FailureDetector, episode};

/// A verified cell keeps a margin if its minimum clearance is at least this many times the
/// detector's `clear_min`.
pub const MARGIN_FACTOR: f64 = 2.0;

/// Lowest grid value of each axis.
const GRID_LO: f64 = 0.1;

/// Decades the grid spans above [`GRID_LO`].
const GRID_DECADES: f64 = 2.5;

/// The `n` log-spaced values of each axis (see the module doc); just [`GRID_LO`] for n < 2.
pub fn axis(n: usize) -> Vec<f64> {
    if n < 2 {
        return vec![GRID_LO];
    }
    (0..n)
        .map(|i| GRID_LO * 10f64.powf(GRID_DECADES * i as f64 / (n - 1) as f64))
        .collect()
}

/// One driven cell.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// (q_s [1/m²], p_v [s²/m²], η [1/m]).
    pub p: [f64; 3],
    /// Passed `verify_plan`.
    pub verified: bool,
    /// Time to arrival, or to the failure [s].
    pub time: f64,
    /// Minimum clearance over the drive [m].
    pub clearance: f64,
    /// Wall time of the drive [s].
    pub wall_s: f64,
}

/// A scenario's grid search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PStar {
    /// Scenario name.
    pub scenario: String,
    /// The axis values searched (the same for all three).
    pub axis: Vec<f64>,
    /// The chosen cell, if any verified.
    pub best: Option<Cell>,
    /// How many cells verified.
    pub verified_cells: usize,
    /// Every cell, in (q_s, p_v, η) order, η fastest.
    pub cells: Vec<Cell>,
    /// Wall time of the search [s] (0 when taken from a cache).
    pub wall_s: f64,
}

/// Drives `(q_s, p_v, η)` once on `named` with the table's other parameters. A drive that
/// cannot be carried out counts as not verified, with time and clearance 0.
pub fn drive(named: &Named, p: [f64; 3]) -> Cell {
    let began = std::time::Instant::now();
    let mut s = named.scenario.clone();
    (s.params.q_s, s.params.p_v, s.params.eta) = (p[0], p[1], p[2]);
    let result = FailureDetector::new(thresholds(), 50)
        .map_err(|e| e.to_string())
        .and_then(|mut d| episode::attempt(&s, &mut d).map_err(|e| e.to_string()));
    match result {
        Ok(a) => Cell {
            p,
            verified: a.verified(),
            time: a.motion.time,
            clearance: a.summary.min_clearance,
            wall_s: began.elapsed().as_secs_f64(),
        },
        Err(_) => Cell {
            p,
            verified: false,
            time: 0.0,
            clearance: 0.0,
            wall_s: began.elapsed().as_secs_f64(),
        },
    }
}

/// The grid search of `named` with `n` values per axis on `jobs` threads.
pub fn search(named: &Named, n: usize, jobs: usize, bar: &ProgressBar) -> PStar {
    let began = std::time::Instant::now();
    let axis = axis(n);
    let mut points = Vec::with_capacity(axis.len().pow(3));
    for &q in &axis {
        for &v in &axis {
            points.extend(axis.iter().map(|&e| [q, v, e]));
        }
    }
    let cells = parallel::map(&points, jobs, bar, |&p| drive(named, p));
    PStar {
        scenario: named.name.clone(),
        best: best(&cells),
        verified_cells: cells.iter().filter(|c| c.verified).count(),
        axis,
        cells,
        wall_s: began.elapsed().as_secs_f64(),
    }
}

/// The module doc's choice among `cells`.
pub fn best(cells: &[Cell]) -> Option<Cell> {
    let margin = MARGIN_FACTOR * thresholds().clear_min;
    let ok: Vec<&Cell> = cells.iter().filter(|c| c.verified).collect();
    let with_margin: Vec<&Cell> = ok
        .iter()
        .copied()
        .filter(|c| c.clearance >= margin)
        .collect();
    let pool = if with_margin.is_empty() {
        ok
    } else {
        with_margin
    };
    pool.into_iter()
        .min_by(|a, b| {
            a.time
                .total_cmp(&b.time)
                .then(b.clearance.total_cmp(&a.clearance))
        })
        .copied()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cell(verified: bool, time: f64, clearance: f64) -> Cell {
        Cell {
            p: [time, clearance, 0.0],
            verified,
            time,
            clearance,
            wall_s: 0.0,
        }
    }

    #[test]
    fn axis_is_log_spaced_from_a_tenth() {
        let a = axis(6);
        assert_eq!(a.len(), 6);
        assert!((a[0] - 0.1).abs() < 1e-12 && (a[2] - 1.0).abs() < 1e-12);
        assert!((a[5] - 10f64.powf(1.5)).abs() < 1e-9);
        assert_eq!(axis(1), vec![0.1]);
    }

    #[test]
    fn best_is_the_fastest_verified_cell_with_a_margin() {
        let cells = [
            cell(false, 5.0, 0.5),
            cell(true, 6.0, 0.05),
            cell(true, 7.0, 0.3),
            cell(true, 7.0, 0.4),
        ];
        assert_eq!(best(&cells), Some(cells[3]));
        assert_eq!(best(&cells[..2]), Some(cells[1]));
        assert_eq!(best(&cells[..1]), None);
    }
}
