//! The candidates of one memorize sweep and the choice among them.
//!
//! **Grid.** `n` values per axis of (q_s, p_v, η), log-spaced over [`SPAN_DECADES`] either
//! side of the P in force — `c · 10^(SPAN · (2j/(n−1) − 1))` for j = 0 … n−1 — and clipped
//! into the parameter table's bounds (values that clipping makes equal are kept once). A
//! centre at 0 counts from [`LOG_FLOOR`] of the row's maximum. An odd `n` holds the centre
//! itself. d_max and d_min stay as they are.
//!
//! **Choice.** Among the verified candidates other than the P in force (which just failed
//! there), the most robust: the most verified grid neighbours (the cells one step away along
//! one axis, at most six), then the soonest at the local goal, then the largest clearance,
//! then the first in grid order. A cell whose neighbours also pass sits in a region that
//! passes, not on a knife edge (see the README's note on the experiments' P*).

use serp_core::ase::Tunables;
use serp_core::params::ParamId;

/// Decades the grid spans either side of its centre.
pub const SPAN_DECADES: f64 = 1.0;

/// Fraction of a row's maximum that a centre at 0 is moved to (a log grid needs a positive
/// centre).
pub const LOG_FLOOR: f64 = 1e-4;

/// A log grid of (q_s, p_v, η) — the first three of [`Tunables::IDS`], those AD steps —
/// around a P.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid {
    centre: Tunables,
    /// The values of q_s, p_v and η.
    axes: [Vec<f64>; 3],
}

/// How one candidate did on the local leg.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trial {
    /// Arrived at the local goal without a failure.
    pub verified: bool,
    /// Time driven, to the local goal or the failure [s].
    pub time: f64,
    /// Smallest footprint clearance on the way [m].
    pub clearance: f64,
}

/// The chosen candidate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Choice {
    /// Its position in [`Grid::candidates`].
    pub index: usize,
    /// Its P.
    pub params: Tunables,
    /// How many of its grid neighbours verified.
    pub neighbours_verified: usize,
    /// How many grid neighbours it has.
    pub neighbours: usize,
    /// Its time to the local goal [s].
    pub time: f64,
}

impl Grid {
    /// `n` values per axis around `centre` (see the module doc).
    pub fn around(centre: Tunables, n: usize) -> Grid {
        let values = centre.to_array();
        Grid {
            centre,
            axes: [0, 1, 2].map(|i| axis(Tunables::IDS[i], values[i], n)),
        }
    }

    /// Every candidate P, q_s slowest and η fastest.
    pub fn candidates(&self) -> Vec<Tunables> {
        (0..self.len())
            .map(|i| {
                let [q, v, e] = self.cell(i);
                Tunables {
                    q_s: self.axes[0][q],
                    p_v: self.axes[1][v],
                    eta: self.axes[2][e],
                    ..self.centre
                }
            })
            .collect()
    }

    /// Number of candidates.
    pub fn len(&self) -> usize {
        self.axes.iter().map(Vec::len).product()
    }

    /// Whether there are none (never: every axis has a value).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The axis indices of candidate `i`.
    fn cell(&self, i: usize) -> [usize; 3] {
        let (n1, n2) = (self.axes[1].len(), self.axes[2].len());
        [i / (n1 * n2), i / n2 % n1, i % n2]
    }

    /// The candidates one step from `i` along one axis.
    fn neighbours(&self, i: usize) -> Vec<usize> {
        let cell = self.cell(i);
        let n2 = self.axes[2].len();
        let strides = [self.axes[1].len() * n2, n2, 1];
        (0..3)
            .flat_map(|a| {
                let below = (cell[a] > 0).then(|| i - strides[a]);
                let above = (cell[a] + 1 < self.axes[a].len()).then(|| i + strides[a]);
                below.into_iter().chain(above)
            })
            .collect()
    }

    /// The module doc's choice given every candidate's `trials` (in candidate order).
    pub fn choose(&self, trials: &[Trial]) -> Option<Choice> {
        let candidates = self.candidates();
        candidates
            .iter()
            .zip(trials)
            .enumerate()
            .filter(|(_, (p, t))| t.verified && **p != self.centre)
            .map(|(index, (params, t))| {
                let around = self.neighbours(index);
                let choice = Choice {
                    index,
                    params: *params,
                    neighbours_verified: around.iter().filter(|&&j| trials[j].verified).count(),
                    neighbours: around.len(),
                    time: t.time,
                };
                (choice, t.clearance)
            })
            .min_by(|(a, ca), (b, cb)| {
                b.neighbours_verified
                    .cmp(&a.neighbours_verified)
                    .then(a.time.total_cmp(&b.time))
                    .then(cb.total_cmp(ca))
                    .then(a.index.cmp(&b.index))
            })
            .map(|(choice, _)| choice)
    }
}

/// `n` values of row `id` around `centre` (see the module doc).
fn axis(id: ParamId, centre: f64, n: usize) -> Vec<f64> {
    let spec = id.spec();
    let base = centre.max(spec.max * LOG_FLOOR);
    let mut values: Vec<f64> = (0..n.max(1))
        .map(|j| {
            let t = if n < 2 {
                0.0
            } else {
                2.0 * j as f64 / (n - 1) as f64 - 1.0
            };
            (base * 10f64.powf(SPAN_DECADES * t)).clamp(spec.min, spec.max)
        })
        .collect();
    values.dedup();
    values
}

#[cfg(test)]
mod tests {
    use super::*;

    fn neupan() -> Tunables {
        Tunables {
            eta: 10.0,
            d_max: 1.0,
            ..Tunables::default()
        }
    }

    #[test]
    fn axes_are_log_spaced_around_the_centre_within_the_table() {
        let grid = Grid::around(neupan(), 5);
        let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x / y - 1.0).abs() < 1e-9);
        assert!(close(
            &grid.axes[0],
            &[0.1, 0.316_227_766, 1.0, 3.162_277_66, 10.0]
        ));
        assert!(close(
            &grid.axes[2],
            &[1.0, 3.162_277_66, 10.0, 31.622_776_6, 100.0]
        ));
        assert_eq!(grid.len(), 125);
        let candidates = grid.candidates();
        assert!(candidates.contains(&neupan()), "an odd n holds the centre");
        assert!(candidates.iter().all(|p| p.d_max == 1.0 && p.d_min == 0.1));
        // Clipped at the table's 100, merged; a centre at 0 starts from the floor.
        let high = Grid::around(
            Tunables {
                eta: 50.0,
                ..neupan()
            },
            5,
        );
        assert_eq!(high.axes[2].len(), 4);
        assert_eq!(high.axes[2].last(), Some(&100.0));
        let zero = Grid::around(
            Tunables {
                p_v: 0.0,
                ..neupan()
            },
            3,
        );
        assert!(close(&zero.axes[1], &[0.001, 0.01, 0.1]));
    }

    #[test]
    fn neighbours_are_one_step_along_one_axis() {
        let grid = Grid::around(neupan(), 3);
        let mut corner = grid.neighbours(0);
        corner.sort();
        assert_eq!(corner, [1, 3, 9]);
        assert_eq!(grid.neighbours(13).len(), 6, "the centre of 3 × 3 × 3");
        assert_eq!(grid.cell(13), [1, 1, 1]);
    }

    #[test]
    fn the_choice_is_verified_robust_then_fast_and_never_the_centre() {
        let grid = Grid::around(neupan(), 3);
        let fail = Trial {
            verified: false,
            time: 1.0,
            clearance: 1.0,
        };
        let pass = |time| Trial {
            verified: true,
            time,
            clearance: 0.3,
        };
        let mut trials = vec![fail; 27];
        assert_eq!(grid.choose(&trials), None);
        trials[13] = pass(1.0);
        assert_eq!(
            grid.choose(&trials),
            None,
            "the centre just failed on the route"
        );
        // 0 is fastest but alone; 10 (cell 1 0 1) has 9, 11, 13 and 19 verified beside it.
        trials[0] = pass(2.0);
        for i in [9, 10, 11, 19] {
            trials[i] = pass(6.0);
        }
        let choice = grid.choose(&trials).unwrap();
        assert_eq!((choice.index, choice.neighbours_verified), (10, 4));
        assert_eq!(choice.neighbours, 5);
        assert_eq!(choice.params, grid.candidates()[10]);
        trials[12] = pass(5.0); // 12 has 9 and 13: fewer neighbours, faster: not chosen
        assert_eq!(grid.choose(&trials).unwrap().index, 10);
    }
}
