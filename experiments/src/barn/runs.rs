//! The runs of a `serp-experiments barn` invocation: which worlds, how many runs each, on
//! how many threads ([`crate::parallel`]: the results do not depend on it), and the
//! summaries next to the DWA baseline's.

use super::drive::{self, Outcome, RunSpec};
use super::jackal::JackalProfile;
use super::score::{self, Summary};
use super::{Benchmark, data::Run};
use crate::parallel;
use indicatif::ProgressBar;
use serde::Serialize;
use std::time::Instant;

/// What to run.
#[derive(Clone, Debug)]
pub struct Config {
    /// World indices, sorted.
    pub worlds: Vec<usize>,
    /// Runs per world, ≥ 1.
    pub runs: usize,
    /// Seed of every run's draws (with the world and run index).
    pub seed: u64,
    /// Worker threads.
    pub jobs: usize,
    /// The stack's settings.
    pub profile: JackalProfile,
}

/// Mean score and rates of one method over the runs of a set of worlds.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Side {
    /// serp's runs (none when none were run).
    pub serp: Option<Summary>,
    /// The DWA baseline's runs on those worlds (none when it has none there).
    pub dwa: Option<Summary>,
}

/// Everything a BARN invocation computed.
#[derive(Clone, Debug, Serialize)]
pub struct Results {
    /// World indices run.
    pub worlds: Vec<usize>,
    /// Runs per world.
    pub runs: usize,
    /// Seed.
    pub seed: u64,
    /// Worker threads used.
    pub jobs: usize,
    /// The stack's settings.
    pub profile: JackalProfile,
    /// Over every world run.
    pub all: Side,
    /// Over the test worlds (0, 6, …, 294) among them.
    pub test: Side,
    /// Every run, by world then run index.
    pub outcomes: Vec<Outcome>,
    /// Wall time of all runs [s].
    pub wall_s: f64,
}

impl Results {
    /// The results lines, in run order.
    pub fn lines(&self) -> impl Iterator<Item = &Run> {
        self.outcomes.iter().map(|o| &o.run)
    }
}

/// Runs every world of `config` `config.runs` times on `bench`; `bar` advances per run.
pub fn run(config: &Config, bench: &Benchmark, bar: &ProgressBar) -> Results {
    let began = Instant::now();
    let specs: Vec<RunSpec> = config
        .worlds
        .iter()
        .flat_map(|&world| {
            (0..config.runs).map(move |run| RunSpec {
                world,
                run,
                seed: config.seed,
            })
        })
        .collect();
    let outcomes = parallel::map(&specs, config.jobs, bar, |s| {
        let ot = bench.optimal_times[s.world];
        drive::drive(&bench.grids[s.world], ot, &config.profile, *s)
    });
    let wall_s = began.elapsed().as_secs_f64();
    let runs: Vec<Run> = outcomes.iter().map(|o| o.run).collect();
    let side = |test_only: bool| {
        let keep = |r: &Run| {
            config.worlds.contains(&r.world) && (!test_only || score::is_test_world(r.world))
        };
        Side {
            serp: score::summarise(&runs, &bench.optimal_times, keep),
            dwa: score::summarise(&bench.baseline, &bench.optimal_times, keep),
        }
    };
    Results {
        worlds: config.worlds.clone(),
        runs: config.runs,
        seed: config.seed,
        jobs: config.jobs,
        profile: config.profile,
        all: side(false),
        test: side(true),
        outcomes,
        wall_s,
    }
}
