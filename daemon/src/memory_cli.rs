//! `serpd memory …`: filling and inspecting the parameter memory off the robot.
//!
//! ```text
//! serpd memory memorize [--config PATH] [--scenario PATH] [--goal X Y] [--points N] [--store FILE]
//! serpd memory import DUMP.json [--store FILE] [--config PATH]   # embeds with the config's embedder
//! serpd memory list [--store FILE] [--config PATH] [--format text|json]
//! ```
//!
//! [`crate::memorize`], [`crate::memory_import`] and [`crate::memory_list`] say what each
//! does. The store is `--store FILE`, else the config's `[ase] memory`; the config is read
//! only when needed (memorize always: the robot, P⁽⁰⁾ and thresholds). Memorize and import
//! lock the store as the daemon does, so they refuse a store a running serpd holds; list
//! reads it beside one.

use crate::config::{self, Config};
use crate::course::Course;
use crate::demo::{Setup, finite, say};
use crate::memorize::memorize;
use crate::memory_import::{ImportError, import};
use crate::memory_list::Format;
use crate::param_memory::{ParamMemory, embedder};
use std::fmt;
use std::path::{Path, PathBuf};

/// The `serpd memory` subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum MemoryCommand {
    /// Drive a scenario in process with the config's P⁽⁰⁾; at each failure sweep a log grid
    /// of (q_s, p_v, η) from there and remember the most robust P that gets through.
    Memorize(MemorizeOptions),
    /// Remember the verified episodes of a JSON field dump (`serpd params dump --format
    /// json`) that have a scene caption; entries already there are skipped.
    Import {
        /// The JSON dump.
        dump: PathBuf,
        #[command(flatten)]
        at: StoreArgs,
    },
    /// Print the entries (time, source, outcome, P, caption) and any damaged records.
    List {
        #[command(flatten)]
        at: StoreArgs,
        /// `text` (one line per entry) or `json`.
        #[arg(long, value_enum, default_value_t = Format::Text)]
        format: Format,
    },
}

/// Where the memory is.
#[derive(clap::Args, Debug)]
pub struct StoreArgs {
    /// The memory's file; default: the config's `[ase] memory`.
    #[arg(long, value_name = "FILE")]
    store: Option<PathBuf>,
    /// Configuration file.
    #[arg(long, value_name = "PATH", default_value = config::DEFAULT_PATH)]
    config: PathBuf,
}

/// Command line of `serpd memory memorize`.
#[derive(clap::Args, Debug)]
pub struct MemorizeOptions {
    #[command(flatten)]
    at: StoreArgs,
    /// Scenario (serp-sim TOML, `sim-hil/scenarios/`; needs `--goal`); default: the demo's
    /// built-in corridor.
    #[arg(long, value_name = "PATH", requires = "goal")]
    scenario: Option<PathBuf>,
    /// Goal in the scenario's world frame [m]; the built-in corridor's is 16 0.
    #[arg(long, num_args = 2, value_names = ["X", "Y"], allow_negative_numbers = true,
          value_parser = finite)]
    goal: Option<Vec<f64>>,
    /// Grid values per axis of (q_s, p_v, η): points³ drives per failure.
    #[arg(long, value_name = "N", default_value_t = 5,
          value_parser = clap::value_parser!(u8).range(2..=9))]
    points: u8,
}

/// Why a `serpd memory` command failed.
#[derive(Debug, PartialEq)]
pub enum MemoryError {
    /// A bad command line, config, scenario or dump: exit code 2.
    Usage(String),
    /// The store, or a drive that could not run: exit code 1.
    Failed(String),
}

impl MemoryError {
    /// The process exit code.
    pub fn exit_code(&self) -> u8 {
        match self {
            MemoryError::Usage(_) => 2,
            MemoryError::Failed(_) => 1,
        }
    }
}

impl fmt::Display for MemoryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MemoryError::Usage(e) | MemoryError::Failed(e) => f.write_str(e),
        }
    }
}

/// Runs `command`, printing on stdout.
pub fn run(command: MemoryCommand) -> Result<(), MemoryError> {
    match command {
        MemoryCommand::Memorize(options) => run_memorize(&options),
        MemoryCommand::Import { dump, at } => {
            let config = config_if_any(&at)?;
            let store = store_path(&at, config.as_ref())?;
            let ase = config.map(|c| c.ase).unwrap_or_default();
            let embedder = embedder(&ase).map_err(MemoryError::Usage)?;
            let done = import(&dump, &store, &embedder).map_err(|e| match e {
                ImportError::Dump(e) => MemoryError::Usage(e),
                ImportError::Store(e) => MemoryError::Failed(e),
            })?;
            say(format_args!("{done}"));
            Ok(())
        }
        MemoryCommand::List { at, format } => {
            let store = store_path(&at, None)?;
            let text = crate::memory_list::list(&store, format).map_err(MemoryError::Failed)?;
            say(format_args!("{}", text.trim_end()));
            Ok(())
        }
    }
}

fn run_memorize(options: &MemorizeOptions) -> Result<(), MemoryError> {
    let config = load(&options.at.config)?;
    let store = store_path(&options.at, Some(&config))?;
    let setup = Setup::new(options.scenario.as_deref(), options.goal.as_deref(), false)
        .map_err(|e| MemoryError::Usage(e.to_string()))?;
    let goal = setup
        .goal
        .ok_or_else(|| MemoryError::Usage("memorize needs a goal".into()))?;
    let mut course =
        Course::new(&setup.scenario, &setup.file, &config, goal).map_err(MemoryError::Usage)?;
    let memory = ParamMemory::configured(
        &store,
        &config.robot_id,
        &config.ase,
        &course.robot().footprint,
    )
    .map_err(MemoryError::Failed)?;
    say(format_args!(
        "memorize: {} to ({}, {}) into {}",
        setup.file,
        goal.x,
        goal.y,
        store.display()
    ));
    let points = usize::from(options.points);
    let done = memorize(&config, &mut course, goal, points, &memory, &mut |r| {
        say(format_args!("{r}"))
    })
    .map_err(MemoryError::Failed)?;
    say(format_args!("{done}"));
    Ok(())
}

/// `--store`, else the `[ase] memory` of `config` (read from `--config` if not given).
fn store_path(at: &StoreArgs, config: Option<&Config>) -> Result<PathBuf, MemoryError> {
    if let Some(store) = &at.store {
        return Ok(store.clone());
    }
    let loaded;
    let config = match config {
        Some(c) => c,
        None => {
            loaded = load(&at.config)?;
            &loaded
        }
    };
    config.ase.memory.clone().ok_or_else(|| {
        MemoryError::Usage(format!(
            "no parameter memory: give --store FILE or set [ase] memory in {}",
            at.config.display()
        ))
    })
}

/// The config at `--config`; none when that is the default path and nothing is there (a
/// store given by `--store` then embeds with the default embedder).
fn config_if_any(at: &StoreArgs) -> Result<Option<Config>, MemoryError> {
    if at.config == Path::new(config::DEFAULT_PATH) && !at.config.exists() {
        return Ok(None);
    }
    load(&at.config).map(Some)
}

fn load(path: &Path) -> Result<Config, MemoryError> {
    Config::load(path).map_err(|e| MemoryError::Usage(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(subcommand)]
        command: MemoryCommand,
    }

    fn parse(args: &[&str]) -> Result<MemoryCommand, clap::Error> {
        let argv = std::iter::once("memory").chain(args.iter().copied());
        Cli::try_parse_from(argv).map(|c| c.command)
    }

    #[test]
    fn the_store_is_the_flag_else_the_config_s_memory_else_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let config = dir.path().join("serpd.toml");
        let sim = crate::demo::SIM_CONFIG;
        std::fs::write(
            &config,
            format!("{sim}\n[ase]\nmemory = \"/var/lib/p.mem\"\n"),
        )
        .unwrap();
        let at = |args: &[&str]| match parse(&[&["list"], args].concat()).unwrap() {
            MemoryCommand::List { at, .. } => at,
            other => panic!("{other:?}"),
        };
        let with = |store: &str| at(&["--store", store, "--config", "/nowhere.toml"]);
        assert_eq!(store_path(&with("m.mem"), None), Ok("m.mem".into()));
        let config_arg = config.to_str().unwrap();
        let from_config = store_path(&at(&["--config", config_arg]), None);
        assert_eq!(from_config, Ok("/var/lib/p.mem".into()));
        std::fs::write(&config, sim).unwrap();
        let Err(MemoryError::Usage(e)) = store_path(&at(&["--config", config_arg]), None) else {
            panic!("a config without [ase] memory and no --store");
        };
        assert!(e.contains("--store") && e.contains("serpd.toml"), "{e}");
        let missing = store_path(&at(&["--config", "/nowhere.toml"]), None).unwrap_err();
        assert_eq!(missing.exit_code(), 2);
    }

    #[test]
    fn memorize_takes_a_goal_with_a_scenario_and_2_to_9_points() {
        let Ok(MemoryCommand::Memorize(m)) = parse(&["memorize", "--goal", "8", "-0.5"]) else {
            panic!("memorize with a goal");
        };
        assert_eq!((m.goal, m.points), (Some(vec![8.0, -0.5]), 5));
        assert!(
            parse(&["memorize", "--scenario", "x.toml"]).is_err(),
            "no goal"
        );
        assert!(parse(&["memorize", "--scenario", "x.toml", "--goal", "1", "2"]).is_ok());
        for points in ["1", "10"] {
            assert!(
                parse(&["memorize", "--points", points]).is_err(),
                "{points}"
            );
        }
        assert!(parse(&["memorize", "--goal", "1", "nan"]).is_err());
        assert!(parse(&["list", "--format", "yaml"]).is_err());
    }
}
