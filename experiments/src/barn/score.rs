//! The benchmark's score (the BARN Challenge's later editions):
//!
//! ```text
//! score = success · OT / clip(AT, 2·OT, 8·OT)        OT = L / 2 m/s
//! ```
//!
//! AT is the time the run took [s] and L the length of the polyline from the start through
//! the centres of the world's reference path cells to the goal [m]. A run that reaches the
//! goal in 2·OT or less scores 0.5, one that takes 8·OT or more 0.125, a failed run 0.

use super::data::{Run, cell_centre};
use nalgebra::Vector2;
use serde::Serialize;

/// Speed the optimal time assumes [m/s] (the Jackal's top speed).
pub const OT_SPEED: f64 = 2.0;
/// Start of every world [m].
pub const START: Vector2<f64> = Vector2::new(-2.0, 3.0);
/// Heading at the start [rad] (+y).
pub const START_HEADING: f64 = 1.57;
/// Goal of every world [m].
pub const GOAL: Vector2<f64> = Vector2::new(-2.0, 13.0);
/// Worlds of the test protocol: every sixth (0, 6, …, 294).
pub const TEST_STRIDE: usize = 6;

/// Optimal time [s] of a world with reference path `cells` (row, column).
pub fn optimal_time(cells: &[(usize, usize)]) -> f64 {
    let points = std::iter::once(START)
        .chain(cells.iter().map(|&(i, j)| cell_centre(i, j)))
        .chain(std::iter::once(GOAL));
    let mut length = 0.0;
    let mut last: Option<Vector2<f64>> = None;
    for p in points {
        if let Some(q) = last {
            length += (p - q).norm();
        }
        last = Some(p);
    }
    length / OT_SPEED
}

/// Score of one run taking `time_s` on a world of optimal time `ot` [s].
pub fn score(success: bool, time_s: f64, ot: f64) -> f64 {
    if !success {
        return 0.0;
    }
    ot / time_s.clamp(2.0 * ot, 8.0 * ot)
}

/// Rates and mean score over a set of runs.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Summary {
    /// Runs counted.
    pub runs: usize,
    /// Mean score.
    pub score: f64,
    /// Success rate (0..1).
    pub success: f64,
    /// Collision rate (0..1).
    pub collision: f64,
    /// Timeout rate (0..1).
    pub timeout: f64,
}

/// Summary of the runs of `runs` that `keep` selects, scored with the optimal times `ot`
/// (by world index). None when nothing is selected.
pub fn summarise(runs: &[Run], ot: &[f64], keep: impl Fn(&Run) -> bool) -> Option<Summary> {
    let chosen: Vec<&Run> = runs.iter().filter(|r| keep(r)).collect();
    if chosen.is_empty() {
        return None;
    }
    let n = chosen.len() as f64;
    let rate = |f: fn(&Run) -> bool| chosen.iter().filter(|r| f(r)).count() as f64 / n;
    let total: f64 = chosen
        .iter()
        .map(|r| score(r.success, r.time_s, ot[r.world]))
        .sum();
    Some(Summary {
        runs: chosen.len(),
        score: total / n,
        success: rate(|r| r.success),
        collision: rate(|r| r.collided),
        timeout: rate(|r| r.timeout),
    })
}

/// Whether `world` is one of the test protocol's 50 worlds.
pub fn is_test_world(world: usize) -> bool {
    world.is_multiple_of(TEST_STRIDE)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_score_is_clipped_between_two_and_eight_optimal_times() {
        assert_eq!(score(true, 1.0, 5.0), 0.5);
        assert_eq!(score(true, 10.0, 5.0), 0.5);
        assert_eq!(score(true, 20.0, 5.0), 0.25);
        assert_eq!(score(true, 99.0, 5.0), 0.125);
        assert_eq!(score(false, 10.0, 5.0), 0.0);
    }

    #[test]
    fn a_straight_path_gives_its_length_over_two_metres_a_second() {
        // Cells on the line x = −2.025 (row 17): start (−2, 3) → cells → goal (−2, 13).
        let cells: Vec<_> = (0..30).map(|j| (17, j)).collect();
        let first = cell_centre(17, 0);
        let last = cell_centre(17, 29);
        let expected = (first - START).norm() + (last - first).norm() + (GOAL - last).norm();
        assert!((optimal_time(&cells) - expected / 2.0).abs() < 1e-12);
    }

    #[test]
    fn rates_count_each_outcome_over_the_chosen_runs() {
        let run = |world, success, collided, timeout, time_s| Run {
            world,
            success,
            collided,
            timeout,
            time_s,
            metric: 0.0,
        };
        let runs = [
            run(0, true, false, false, 10.0),
            run(1, false, true, false, 3.0),
            run(6, false, false, true, 100.0),
            run(6, true, false, false, 40.0),
        ];
        let ot = vec![5.0; 300];
        let all = summarise(&runs, &ot, |_| true).unwrap();
        assert_eq!(all.runs, 4);
        assert!((all.score - (0.5 + 0.125) / 4.0).abs() < 1e-12);
        assert_eq!((all.success, all.collision, all.timeout), (0.5, 0.25, 0.25));
        let test = summarise(&runs, &ot, |r| is_test_world(r.world)).unwrap();
        assert_eq!(test.runs, 3);
        assert!(summarise(&runs, &ot, |r| r.world == 2).is_none());
    }
}
