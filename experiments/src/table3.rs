//! Table III: the open and the almost-closed door with 2, 4 and 6 extra boxes, driven from
//! P⁽⁰⁾ = the table defaults with ASE (SERP: the default settings and the offline advisor)
//! and without (frozen). The motion figures are those of the last drive: the verified one
//! with ASE, or the one that failed last.

use crate::scenarios::{self, Door, thresholds};
use serde::Serialize;
use serp_core::ase::episode::{self, EpisodeError, Motion};
use serp_core::ase::{AseSettings, FailureDetector, OfflineAdvisor, Tunables};
use serp_core::sensitivity::LossWeights;

/// One Table III cell's spec.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Cell {
    /// The door.
    pub door: Door,
    /// Extra boxes.
    pub extras: usize,
    /// With ASE (else frozen).
    pub ase: bool,
}

/// One Table III cell's result.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    /// What was run.
    pub cell: Cell,
    /// Scenario name.
    pub scenario: String,
    /// Passed `verify_plan` (with ASE: within Y epochs).
    pub success: bool,
    /// Epochs used (0 without ASE or if P⁽⁰⁾ passed).
    pub epochs: usize,
    /// The last drive's motion.
    pub motion: Motion,
    /// The last drive's failure, in words.
    pub failure: Option<String>,
    /// Why the run could not be carried out.
    pub error: Option<String>,
    /// Wall time [s].
    pub wall_s: f64,
}

/// Every cell for `extras` counts, in table order (door, extras, with ASE first).
pub fn cells(extras: &[usize]) -> Vec<Cell> {
    Door::ALL
        .iter()
        .flat_map(|&door| {
            extras
                .iter()
                .flat_map(move |&extras| [true, false].map(|ase| Cell { door, extras, ase }))
        })
        .collect()
}

/// Runs one cell.
pub fn run(cell: Cell) -> Row {
    let began = std::time::Instant::now();
    let named = scenarios::table3(cell.door, cell.extras);
    let mut row = Row {
        cell,
        scenario: named.name.clone(),
        success: false,
        epochs: 0,
        motion: Motion::default(),
        failure: None,
        error: None,
        wall_s: 0.0,
    };
    let result = FailureDetector::new(thresholds(), 50)
        .map_err(EpisodeError::Detector)
        .and_then(|mut detector| {
            if cell.ase {
                episode::run_episode(
                    &named.scenario,
                    Tunables::default(),
                    LossWeights::default(),
                    AseSettings::default(),
                    &mut detector,
                    &OfflineAdvisor,
                )
                .map(|e| (e.epochs(), e.last))
            } else {
                episode::attempt(&named.scenario, &mut detector).map(|a| (0, a))
            }
        });
    match result {
        Ok((epochs, last)) => {
            row.success = last.verified();
            row.epochs = epochs;
            row.motion = last.motion;
            row.failure = last.failure.map(|f| f.summary());
        }
        Err(e) => row.error = Some(e.to_string()),
    }
    row.wall_s = began.elapsed().as_secs_f64();
    row
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_cover_both_doors_each_count_with_and_without_ase() {
        let c = cells(&scenarios::EXTRA_OBSTACLES);
        assert_eq!(c.len(), 12);
        assert_eq!(
            c[0],
            Cell {
                door: Door::Open,
                extras: 2,
                ase: true
            }
        );
        assert_eq!(
            c[11],
            Cell {
                door: Door::AlmostClosed,
                extras: 6,
                ase: false
            }
        );
    }
}
