//! `serp-experiments`: runs the SIL experiments and writes `results.md`, `results.json`
//! and `heatmap.png` into `--out`. P* of a scenario is taken from an earlier
//! `results.json` there when its grid matches (`--regrid` searches again).

use clap::Parser;
use serde::Deserialize;
use serp_experiments::grid::PStar;
use serp_experiments::scenarios::{self, EXTRA_OBSTACLES};
use serp_experiments::trials::{Bin, Method};
use serp_experiments::{Config, report, run};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Command line.
#[derive(Parser, Debug)]
#[command(about = "SERP SIL experiments: Table II (SR/MAEC), Table III (doors), Fig. 5d (heatmap)")]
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

fn main() -> ExitCode {
    let args = Args::parse();
    let jobs = args.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism().map_or(1, std::num::NonZeroUsize::get)
    });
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
    match report::write(&results, &args.out) {
        Ok(md) => {
            println!("{md}");
            eprintln!("written to {}", args.out.display());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("writing {}: {e}", args.out.display());
            ExitCode::FAILURE
        }
    }
}
