//! `serp-experiments`: runs the SIL experiments and writes `results.md`, `results.json`
//! and `heatmap.png` into `--out`. P* of a scenario is taken from an earlier
//! `results.json` there when its grid matches (`--regrid` searches again).
//!
//! `serp-experiments barn …` runs the BARN benchmark instead (see [`BarnArgs`]).

use clap::{Parser, Subcommand};
use serde::Deserialize;
use serp_experiments::barn::{self, Benchmark, Files, jackal::JackalProfile, selection};
use serp_experiments::grid::PStar;
use serp_experiments::scenarios::{self, EXTRA_OBSTACLES};
use serp_experiments::trials::{Bin, Method};
use serp_experiments::{Config, report, run};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Command line: the SIL experiments, or a subcommand.
#[derive(Parser, Debug)]
#[command(
    about = "SERP SIL experiments: Table II (SR/MAEC), Table III (doors), Fig. 5d (heatmap); `barn`: the BARN benchmark",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    tables: Args,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
enum Command {
    /// The BARN benchmark driven by the navigation stack (writes results.txt, traj/,
    /// summary.md, summary.json and barn.png into --out).
    Barn(BarnArgs),
}

/// `serp-experiments barn`.
#[derive(clap::Args, Debug)]
struct BarnArgs {
    /// Worlds file (default: the shipped experiments/data/barn/grids_30x30.txt).
    #[arg(long)]
    grids: Option<PathBuf>,
    /// Reference paths file (default: the shipped paths.txt).
    #[arg(long)]
    paths: Option<PathBuf>,
    /// Baseline runs to compare with (default: the shipped dwa_results.txt).
    #[arg(long)]
    dwa: Option<PathBuf>,
    /// Worlds to run: indices and inclusive ranges, e.g. 0-299 or 0,6,12.
    #[arg(long, default_value = "0-299")]
    worlds: String,
    /// Runs per world (each with its own start jitter and lidar noise).
    #[arg(long, default_value_t = 1)]
    runs: usize,
    /// Worker threads (default: available cores); results do not depend on it.
    #[arg(long)]
    jobs: Option<usize>,
    /// Seed of the runs' draws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Output folder.
    #[arg(long, default_value = "barn-out")]
    out: PathBuf,
}

/// The SIL experiments' options.
#[derive(clap::Args, Debug)]
struct Args {
    /// Output folder.
    #[arg(long, default_value = "experiments-out")]
    out: PathBuf,
    /// Trials per scenario and deviation bin.
    #[arg(long, default_value_t = 50)]
    trials: usize,
    /// Seed of the P⁽⁰⁾ draws.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Worker threads (default: available cores); results do not depend on it.
    #[arg(long)]
    jobs: Option<usize>,
    /// Grid values per axis for P*.
    #[arg(long, default_value_t = 6)]
    grid_points: usize,
    /// Smoke run: the door scenario only, 3 trials, a 4³ grid, Table III with 2 boxes.
    #[arg(long)]
    quick: bool,
    /// Search P* again even if the output folder has it.
    #[arg(long)]
    regrid: bool,
}

/// The part of an earlier `results.json` that is reused.
#[derive(Deserialize)]
struct Cached {
    pstar: Vec<PStar>,
}

/// P* searches of an earlier run in `dir`, none if there is none or it does not parse.
fn cached(dir: &Path) -> Vec<PStar> {
    std::fs::read_to_string(report::json_path(dir))
        .ok()
        .and_then(|text| serde_json::from_str::<Cached>(&text).ok())
        .map_or_else(Vec::new, |c| c.pstar)
}

/// `--jobs`, or the available cores.
fn jobs(given: Option<usize>) -> usize {
    given.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    })
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Some(Command::Barn(args)) => run_barn(&args),
        None => run_tables(cli.tables),
    }
}

/// `serp-experiments barn`: exit 0 after the runs whatever their outcome, 2 for bad
/// arguments or data files, 1 if the outputs cannot be written.
fn run_barn(args: &BarnArgs) -> ExitCode {
    let worlds = match selection::parse(&args.worlds) {
        Ok(w) => w,
        Err(e) => return usage(&e.to_string()),
    };
    if args.runs == 0 {
        return usage("--runs must be at least 1");
    }
    let shipped = Files::default();
    let files = Files {
        grids: args.grids.clone().unwrap_or(shipped.grids),
        paths: args.paths.clone().unwrap_or(shipped.paths),
        baseline: args.dwa.clone().unwrap_or(shipped.baseline),
    };
    let bench = match Benchmark::load(&files) {
        Ok(b) => b,
        Err(e) => return usage(&e.to_string()),
    };
    let config = barn::runs::Config {
        worlds,
        runs: args.runs,
        seed: args.seed,
        jobs: jobs(args.jobs),
        profile: JackalProfile::default(),
    };
    let bar = serp_experiments::bar(config.worlds.len() * config.runs, "BARN");
    let results = barn::runs::run(&config, &bench, &bar);
    bar.finish_and_clear();
    written(barn::output::write(&results, &bench, &args.out), &args.out)
}

/// Prints the markdown `written` returned for `out`, or says why it was not written.
fn written<E: std::fmt::Display>(written: Result<String, E>, out: &Path) -> ExitCode {
    match written {
        Ok(md) => {
            println!("{md}");
            eprintln!("written to {}", out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("writing {}: {e}", out.display());
            ExitCode::FAILURE
        }
    }
}

fn usage(message: &str) -> ExitCode {
    eprintln!("serp-experiments barn: {message}");
    ExitCode::from(2)
}

/// The SIL experiments (Tables II and III, Fig. 5d).
fn run_tables(args: Args) -> ExitCode {
    let jobs = jobs(args.jobs);
    let mut config = Config {
        trials: args.trials,
        seed: args.seed,
        jobs,
        grid_points: args.grid_points,
        scenarios: scenarios::table2(),
        bins: Bin::TABLE2.to_vec(),
        methods: Method::ALL.to_vec(),
        table3_extras: EXTRA_OBSTACLES.to_vec(),
        cache: if args.regrid {
            Vec::new()
        } else {
            cached(&args.out)
        },
    };
    if args.quick {
        config.trials = 3;
        config.grid_points = 4;
        config.scenarios.truncate(1);
        config.table3_extras = vec![EXTRA_OBSTACLES[0]];
    }
    let results = run(&config);
    written(report::write(&results, &args.out), &args.out)
}
