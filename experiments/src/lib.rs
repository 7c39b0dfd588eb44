//! serp-experiments: the paper's SIL experiments on the in-process closed loop of serp-core.
//!
//! - Table II: for each scenario ([`scenarios`]) P* by grid search ([`grid`]), then per
//!   deviation bin and trial a deviated P⁽⁰⁾ adapted by SERP (ILAD), AD-only, IL-only and
//!   frozen ([`trials`]): SR and MAEC.
//! - Table III: the open and almost-closed door with 2, 4, 6 extra boxes, with and without
//!   ASE ([`table3`]).
//! - Fig. 5d: the parameters over the epochs of one representative SERP episode
//!   ([`heatmap`]).
//!
//! [`run`] computes everything (no I/O but the progress bars on stderr); [`report`] writes
//! the markdown, the JSON and the PNG.

pub mod barn;
pub mod grid;
pub mod heatmap;
pub mod parallel;
pub mod report;
pub mod rng;
pub mod scenarios;
pub mod table3;
pub mod trials;

use grid::PStar;
use indicatif::{ProgressBar, ProgressStyle};
use scenarios::Named;
use serde::Serialize;
use serp_core::ase::{AseSettings, FailureThresholds};
use std::time::Instant;
use trials::{Bin, Job, Method, Rates, Trial};

/// What to run.
#[derive(Clone, Debug)]
pub struct Config {
    /// Trials per scenario and bin.
    pub trials: usize,
    /// Seed of the P⁽⁰⁾ draws.
    pub seed: u64,
    /// Worker threads (results do not depend on it).
    pub jobs: usize,
    /// Grid values per axis for P*.
    pub grid_points: usize,
    /// Table II's scenarios.
    pub scenarios: Vec<Named>,
    /// Deviation bins.
    pub bins: Vec<Bin>,
    /// Methods compared.
    pub methods: Vec<Method>,
    /// Table III's extra-box counts (empty: no Table III).
    pub table3_extras: Vec<usize>,
    /// Earlier grid searches to reuse (matched by scenario name and axis).
    pub cache: Vec<PStar>,
}

/// The settings that, with the code, determine the results.
#[derive(Clone, Debug, Serialize)]
pub struct Settings {
    /// Trials per scenario and bin.
    pub trials: usize,
    /// Seed of the P⁽⁰⁾ draws.
    pub seed: u64,
    /// Grid values per axis.
    pub grid_points: usize,
    /// Scenario names.
    pub scenarios: Vec<String>,
    /// Deviation bins.
    pub bins: Vec<Bin>,
    /// Methods.
    pub methods: Vec<Method>,
    /// SERP's epoch settings (the other methods change `il_every` only).
    pub ase: AseSettings,
    /// Failure thresholds of every drive.
    pub thresholds: FailureThresholds,
    /// Table III's extra-box counts.
    pub table3_extras: Vec<usize>,
}

/// One Table II cell.
#[derive(Clone, Debug, Serialize)]
pub struct Table2Row {
    /// Scenario name.
    pub scenario: String,
    /// Bin label.
    pub bin: String,
    /// Method.
    pub method: Method,
    /// SR and MAEC.
    pub rates: Rates,
}

/// Wall times [s].
#[derive(Clone, Copy, Debug, Default, Serialize)]
pub struct Timings {
    /// Grid searches (0 for cached ones).
    pub grid_s: f64,
    /// Mean wall time of one drive in the grid searches (none if all were cached).
    pub attempt_mean_s: Option<f64>,
    /// Table II's trials.
    pub table2_s: f64,
    /// Table III.
    pub table3_s: f64,
    /// Everything.
    pub total_s: f64,
    /// Worker threads used.
    pub jobs: usize,
}

/// Everything a run computed.
#[derive(Clone, Debug, Serialize)]
pub struct Results {
    /// What was run.
    pub settings: Settings,
    /// P* per scenario.
    pub pstar: Vec<PStar>,
    /// Table II: rates per scenario, bin and method.
    pub table2: Vec<Table2Row>,
    /// Table III.
    pub table3: Vec<table3::Row>,
    /// Every Table II trial.
    pub trials: Vec<Trial>,
    /// Wall times.
    pub timings: Timings,
}

/// A progress bar on stderr for `len` items labelled `what`.
pub fn bar(len: usize, what: &str) -> ProgressBar {
    let style = ProgressStyle::with_template("{msg:>10} [{bar:40}] {pos}/{len} {elapsed}/{eta}")
        .map(|s| s.progress_chars("=> "))
        .unwrap_or_else(|_| ProgressStyle::default_bar());
    ProgressBar::new(len as u64)
        .with_style(style)
        .with_message(what.to_owned())
}

/// Runs the configured experiments.
pub fn run(config: &Config) -> Results {
    let began = Instant::now();
    let mut timings = Timings {
        jobs: config.jobs,
        ..Timings::default()
    };
    let axis = grid::axis(config.grid_points);
    let (mut drives, mut drive_s) = (0usize, 0.0);
    let pstar: Vec<PStar> = config
        .scenarios
        .iter()
        .map(|named| {
            let cached = config
                .cache
                .iter()
                .find(|c| c.scenario == named.name && c.axis == axis);
            if let Some(c) = cached {
                return PStar {
                    wall_s: 0.0,
                    ..c.clone()
                };
            }
            let b = bar(axis.len().pow(3), &format!("P* {}", named.name));
            let found = grid::search(named, config.grid_points, config.jobs, &b);
            b.finish_and_clear();
            timings.grid_s += found.wall_s;
            drives += found.cells.len();
            drive_s += found.cells.iter().map(|c| c.wall_s).sum::<f64>();
            found
        })
        .collect();
    timings.attempt_mean_s = (drives > 0).then(|| drive_s / drives as f64);

    let t2 = Instant::now();
    let jobs = table2_jobs(config, &pstar);
    let b = bar(jobs.len(), "Table II");
    let trials = parallel::map(&jobs, config.jobs, &b, |job| {
        trials::run(job, &config.scenarios[job.scenario], config.bins[job.bin])
    });
    b.finish_and_clear();
    timings.table2_s = t2.elapsed().as_secs_f64();
    let table2 = table2_rows(config, &trials);

    let t3 = Instant::now();
    let cells = table3::cells(&config.table3_extras);
    let b = bar(cells.len(), "Table III");
    let table3 = parallel::map(&cells, config.jobs, &b, |&c| table3::run(c));
    b.finish_and_clear();
    timings.table3_s = t3.elapsed().as_secs_f64();
    timings.total_s = began.elapsed().as_secs_f64();

    Results {
        settings: Settings {
            trials: config.trials,
            seed: config.seed,
            grid_points: config.grid_points,
            scenarios: config.scenarios.iter().map(|n| n.name.clone()).collect(),
            bins: config.bins.clone(),
            methods: config.methods.clone(),
            ase: AseSettings::default(),
            thresholds: scenarios::thresholds(),
            table3_extras: config.table3_extras.clone(),
        },
        pstar,
        table2,
        table3,
        trials,
        timings,
    }
}

/// Every trial of every method, for the scenarios that have a P*; ordered by scenario,
/// bin, trial, method.
fn table2_jobs(config: &Config, pstar: &[PStar]) -> Vec<Job> {
    let mut jobs = Vec::new();
    for (si, ps) in pstar.iter().enumerate() {
        let Some(best) = ps.best else { continue };
        for (bi, &bin) in config.bins.iter().enumerate() {
            for trial in 0..config.trials {
                let keys = [config.seed, si as u64, bi as u64, trial as u64];
                let p0 = trials::deviate(best.p, bin, keys);
                jobs.extend(config.methods.iter().map(|&method| Job {
                    scenario: si,
                    bin: bi,
                    trial,
                    method,
                    p0,
                }));
            }
        }
    }
    jobs
}

/// Rates per scenario, bin and method, in that order.
fn table2_rows(config: &Config, trials: &[Trial]) -> Vec<Table2Row> {
    let mut rows = Vec::new();
    for named in &config.scenarios {
        for bin in &config.bins {
            let label = bin.label();
            for &method in &config.methods {
                let of = trials
                    .iter()
                    .filter(|t| t.scenario == named.name && t.bin == label && t.method == method);
                rows.push(Table2Row {
                    scenario: named.name.clone(),
                    bin: label.clone(),
                    method,
                    rates: Rates::of(of),
                });
            }
        }
    }
    rows
}
