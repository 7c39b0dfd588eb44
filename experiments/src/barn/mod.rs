//! BARN, the Benchmark for Autonomous Robot Navigation (Perille et al. 2020; the BARN
//! Challenge at ICRA): 300 worlds of 30 × 30 cells of 0.15 m filled with posts, a Jackal
//! (diff-drive, 0.508 × 0.430 m, 2 m/s) to be driven from (−2, 3) to (−2, 13) within 100 s
//! without touching a post; success needs the goal within 1 m. [`data`] reads the worlds,
//! their reference paths and runs; [`score`] is the benchmark's score.
//!
//! `serp-experiments barn` drives the benchmark with serp's navigation stack: [`posts`]
//! builds each world in serp-sim, [`drive`] runs the stack on it in simulated time (with
//! [`recovery`], ASE as serpd runs it) with the settings of [`jackal`], [`runs`] spreads
//! the runs of the worlds [`selection`] names over threads and summarises them, and
//! [`output`] writes the results files and [`plot`] the figure.
//!
//! The data ship with the crate (`experiments/data/barn/`, MIT licence, see its README).

pub mod data;
pub mod drive;
pub mod jackal;
pub mod output;
pub mod plot;
pub mod posts;
pub mod recovery;
pub mod runs;
pub mod score;
pub mod selection;

use data::{DataError, Grid, Run};
use std::path::{Path, PathBuf};

/// The benchmark's files.
#[derive(Clone, Debug)]
pub struct Files {
    /// Worlds, one grid per line.
    pub grids: PathBuf,
    /// Reference paths, one per world.
    pub paths: PathBuf,
    /// Baseline runs to compare with.
    pub baseline: PathBuf,
}

impl Default for Files {
    /// The copies shipped in `experiments/data/barn/`.
    fn default() -> Self {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/barn");
        Files {
            grids: dir.join("grids_30x30.txt"),
            paths: dir.join("paths.txt"),
            baseline: dir.join("dwa_results.txt"),
        }
    }
}

/// The loaded benchmark.
#[derive(Clone, Debug)]
pub struct Benchmark {
    /// Worlds by index.
    pub grids: Vec<Grid>,
    /// Reference path cells (row, column) by world index.
    pub paths: Vec<Vec<(usize, usize)>>,
    /// Optimal time of each world [s].
    pub optimal_times: Vec<f64>,
    /// The baseline's runs.
    pub baseline: Vec<Run>,
}

impl Benchmark {
    /// Reads and checks the three files.
    pub fn load(files: &Files) -> Result<Self, DataError> {
        let name = |p: &Path| p.display().to_string();
        let grids = data::parse_grids(&name(&files.grids), &data::read(&files.grids)?)?;
        let paths = data::parse_paths(&name(&files.paths), &data::read(&files.paths)?)?;
        let baseline = data::parse_runs(&name(&files.baseline), &data::read(&files.baseline)?)?;
        let optimal_times = paths.iter().map(|p| score::optimal_time(p)).collect();
        Ok(Benchmark {
            grids,
            paths,
            optimal_times,
            baseline,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_data_load_and_every_reference_path_is_free() {
        let b = Benchmark::load(&Files::default()).unwrap();
        assert_eq!((b.grids.len(), b.paths.len()), (300, 300));
        for (w, (grid, path)) in b.grids.iter().zip(&b.paths).enumerate() {
            assert!(path.iter().all(|&(i, j)| !grid.occupied(i, j)), "world {w}");
        }
        // 10.0–13.9 m of path at 2 m/s.
        let (lo, hi) = b
            .optimal_times
            .iter()
            .fold((f64::MAX, 0.0f64), |(lo, hi), &t| (lo.min(t), hi.max(t)));
        assert!(lo >= 5.0 && hi <= 7.0, "{lo} … {hi}");
    }

    #[test]
    fn the_published_dwa_runs_score_as_recomputed_by_hand() {
        // 500 runs, 10 on each test world; recomputed with the 2·OT floor: score ≈ 0.159,
        // success 85 % (the benchmark's README quotes 0.169 / 88 % for a faster DWA setting).
        let b = Benchmark::load(&Files::default()).unwrap();
        assert_eq!(b.baseline.len(), 500);
        assert!(b.baseline.iter().all(|r| score::is_test_world(r.world)));
        let s = score::summarise(&b.baseline, &b.optimal_times, |_| true).unwrap();
        assert!((s.score - 0.159).abs() < 0.0005, "{s:?}");
        assert!((s.success - 0.85).abs() < 0.005, "{s:?}");
        assert!(
            (s.success + s.collision + s.timeout - 1.0).abs() < 0.02,
            "{s:?}"
        );
    }
}
