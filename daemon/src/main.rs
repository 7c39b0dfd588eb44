//! `serpd`: the serp companion daemon.
//!
//! ```text
//! serpd run   [--config /etc/serpd/serpd.toml] [--log-format text|json]
//! serpd check [--config PATH]      validate and print the effective configuration, and
//!                                  the values a start takes from [params] state_file
//! serpd status [--config PATH]     the running daemon's status (JSON)
//! serpd goal X Y [YAW] [--wait [--timeout S]] [--config PATH]
//! serpd task "INSTRUCTION" [--wait [--timeout S]] [--config PATH]
//!                                  plan it with the GCOT service ([gcot]), drive it
//! serpd params dump [--format parm|json] [--out FILE] [--config PATH]
//! serpd params load FILE [--no-check] [--config PATH]
//! serpd params save [--config PATH]   the live parameters to [params] state_file
//! serpd keys gen [--passphrase P] [--file F] [--force]   the operator link's signing key
//! serpd keys show [--file F]
//! ```
//!
//! `status`, `goal`, `task` and `params` talk to the running daemon over its control socket (the
//! config's `control_socket`); `params dump` falls back to the config's values when no
//! daemon runs, and says so on stderr. `goal` and `task` return once the daemon took the
//! request; with `--wait` they wait for the outcome (at most `--timeout`, 300 s by default),
//! print its record (JSON) on stdout and what happened on stderr, and exit with the outcome's
//! code ([`serpd::nav_wait`]): 0 reached, 3 refused, 4 abandoned, 5 no perception, 6
//! cancelled, 7 timed out, 1 if the daemon went away.
//!
//! ```text
//! serpd demo  [--scenario PATH] [--gcs URL] [--goal X Y | --no-goal] [--report PATH]
//!             [--timeout SECONDS]  the daemon against serp-sim, with a report and a plot
//! ```
//!
//! The parameter memory (`[ase] memory`, or `--store FILE`), off the robot:
//!
//! ```text
//! serpd memory memorize [--config PATH] [--scenario PATH] [--goal X Y] [--points N] [--store FILE]
//!                       drive a scenario in process with the config's P⁽⁰⁾; at each failure
//!                       sweep N³ (q_s, p_v, η) from there, remember the P that gets through
//! serpd memory import DUMP.json [--store FILE] [--config PATH]
//!                       remember the verified, captioned episodes of a JSON field dump
//! serpd memory list [--store FILE] [--config PATH] [--format text|json]
//! ```
//!
//! Exit codes: 0 after a clean shutdown (SIGINT/SIGTERM), a passing check, a demo that
//! reached its goal without a collision, or a memory command that ran; 2 for a bad command
//! line, configuration, parameter state file, scenario or dump (the message names the file,
//! line and key, or the JSON path); 1 when the daemon could not run (base, sockets), a task
//! it depends on ended, a demo did not reach its goal, or a memory command could not use its
//! store.

use clap::{Parser, Subcommand};
use serp_core::params::PlannerParams;
use serpd::config::{self, Config, LogFormat};
use serpd::control_socket::{self, ClientError, Request};
use serpd::daemon::RunError;
use serpd::demo;
use serpd::dump::{self, DumpInfo, EndCheck};
use serpd::keys_cli::{self, KeysCommand};
use serpd::memory_cli::{self, MemoryCommand};
use serpd::nav_wait;
use serpd::param_state;
use std::path::Path;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::SystemTime;
use tokio::runtime::Runtime;

/// Command line of serpd.
#[derive(Parser, Debug)]
#[command(name = "serpd", version, about = "serp companion daemon")]
struct Cli {
    /// Log line format on stderr (default: the config's `log.format`).
    #[arg(long, global = true, value_enum)]
    log_format: Option<LogFormat>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the daemon.
    Run {
        /// Configuration file.
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
    /// Validate the configuration and print the effective values (and which parameters a
    /// start takes from `[params] state_file`).
    Check {
        /// Configuration file.
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
    /// Print the running daemon's status.
    Status {
        /// Configuration file (for the control socket's path).
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
    /// Send a navigation goal (world frame) to the running daemon.
    Goal {
        /// x [m].
        #[arg(allow_hyphen_values = true)]
        x: f64,
        /// y [m].
        #[arg(allow_hyphen_values = true)]
        y: f64,
        /// Final heading [rad].
        #[arg(allow_hyphen_values = true)]
        yaw: Option<f64>,
        #[command(flatten)]
        wait: WaitArgs,
        /// Configuration file (for the control socket's path).
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
    /// Give the running daemon a task in words; it asks the GCOT service (`[gcot]`) for a
    /// plan, holding meanwhile, then drives it (the robot must be armed).
    Task {
        /// The instruction, e.g. "wash your hands, then go to bed".
        instruction: String,
        #[command(flatten)]
        wait: WaitArgs,
        /// Configuration file (for the control socket's path).
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
    /// Dump, load or save planner parameters.
    Params {
        #[command(subcommand)]
        action: ParamsAction,
    },
    /// Run the daemon against serp-sim: set a goal, follow the run, write a JSON report and
    /// a PNG of it. Exit code 0 if the goal was reached without a collision.
    Demo(demo::Options),
    /// Fill or inspect the parameter memory (`[ase] memory`).
    Memory {
        #[command(subcommand)]
        action: MemoryCommand,
    },
    /// The operator link's MAVLink 2 signing key (`[operator] signing_key`).
    Keys {
        #[command(subcommand)]
        action: KeysCommand,
    },
}

#[derive(Subcommand, Debug)]
enum ParamsAction {
    /// Write the parameters in force (running daemon, else the config) to a file or stdout.
    Dump {
        /// `parm` (MAVProxy/QGC-loadable) or `json` (with units, bounds, robot id, time).
        #[arg(long, value_enum, default_value_t = DumpFormat::Parm)]
        format: DumpFormat,
        /// Output file, written atomically; stdout if absent.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Configuration file.
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
    /// Make the running daemon write its live parameters to `[params] state_file`, which it
    /// reads at its next start.
    Save {
        /// Configuration file (for the control socket's path).
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
    /// Validate every value of a dump, then apply them all to the running daemon.
    Load {
        /// A `.parm` or JSON dump.
        file: PathBuf,
        /// Load a `.parm` without serpd's end line (`# end crc32 …`), or whose checksum no
        /// longer matches: one saved by MAVProxy, or edited by hand.
        #[arg(long)]
        no_check: bool,
        /// Configuration file (for the control socket's path).
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
}

/// `--wait` and its time limit.
#[derive(clap::Args, Debug)]
struct WaitArgs {
    /// Wait for the outcome; the exit code tells it (0 reached, 3 refused, 4 abandoned, 5 no
    /// perception, 6 cancelled, 7 timed out, 1 the daemon went away).
    #[arg(long)]
    wait: bool,
    /// With --wait: give up waiting after this long [s] (the goal goes on).
    #[arg(long, requires = "wait", default_value_t = nav_wait::DEFAULT_TIMEOUT_S)]
    timeout: f64,
}

/// Field dump format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum DumpFormat {
    Parm,
    Json,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Check { config } => check(&config),
        Command::Run { config } => run(&config, cli.log_format),
        Command::Status { config } => client(&config, |path| async move {
            let reply = control_socket::request(&path, &Request::Status).await?;
            println!(
                "{}",
                serde_json::to_string_pretty(&reply).unwrap_or_default()
            );
            Ok(())
        }),
        Command::Goal {
            x,
            y,
            yaw,
            wait,
            config,
        } if wait.wait => waiting(&config, wait.timeout, |path, limit| async move {
            nav_wait::goal(&path, &Request::Goal { x, y, yaw }, limit).await
        }),
        Command::Goal {
            x, y, yaw, config, ..
        } => client(&config, |path| async move {
            let reply = control_socket::request(&path, &Request::Goal { x, y, yaw }).await?;
            eprintln!("serpd: goal #{} ({x}, {y}) sent", reply["id"]);
            Ok(())
        }),
        Command::Task {
            instruction,
            wait,
            config,
        } if wait.wait => waiting(&config, wait.timeout, |path, limit| async move {
            nav_wait::task(&path, instruction, limit).await
        }),
        Command::Task {
            instruction,
            config,
            ..
        } => client(&config, |path| async move {
            let reply = control_socket::request(&path, &Request::Task { instruction }).await?;
            println!("{reply}");
            Ok(())
        }),
        Command::Params { action } => params(action),
        Command::Demo(options) => run_demo(options, cli.log_format),
        Command::Keys { action } => match keys_cli::run(action) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("serpd keys: {e}");
                ExitCode::FAILURE
            }
        },
        Command::Memory { action } => {
            serp_hal::logging::init(cli.log_format == Some(LogFormat::Json));
            match memory_cli::run(action) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => {
                    eprintln!("serpd memory: {e}");
                    ExitCode::from(e.exit_code())
                }
            }
        }
    }
}

/// Runs `f` with the control socket path of the config at `config`.
fn client<F, Fut>(config: &Path, f: F) -> ExitCode
where
    F: FnOnce(PathBuf) -> Fut,
    Fut: std::future::Future<Output = Result<(), Box<dyn std::error::Error>>>,
{
    let config = match load(config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    block_on(false, f(config.control_socket.clone()), |_| 1)
}

/// Runs the wait `f` makes for the control socket of the config at `config` and a time limit
/// of `timeout_s`; prints its record on stdout and its message on stderr; its exit code.
fn waiting<F, Fut>(config: &Path, timeout_s: f64, f: F) -> ExitCode
where
    F: FnOnce(PathBuf, std::time::Duration) -> Fut,
    Fut: std::future::Future<Output = nav_wait::Ending>,
{
    let config = match load(config) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let limit = match nav_wait::limit(timeout_s) {
        Ok(limit) => limit,
        Err(e) => {
            eprintln!("serpd: {e}");
            return ExitCode::from(2);
        }
    };
    let runtime = match runtime(false) {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    let ending = runtime.block_on(f(config.control_socket.clone(), limit));
    if !ending.record.is_null() {
        println!("{}", ending.record);
    }
    eprintln!("serpd: {}", ending.message);
    ExitCode::from(ending.code)
}

/// A runtime: two workers (as many as the robot's computer has cores to spare) if `multi`,
/// else one thread.
fn runtime(multi: bool) -> Result<Runtime, ExitCode> {
    let mut builder = if multi {
        let mut b = tokio::runtime::Builder::new_multi_thread();
        b.worker_threads(2);
        b
    } else {
        tokio::runtime::Builder::new_current_thread()
    };
    builder.enable_all().build().map_err(|e| {
        eprintln!("serpd: cannot start the runtime: {e}");
        ExitCode::FAILURE
    })
}

/// Runs `future` on a fresh runtime (two workers if `multi`, else one thread); if it fails,
/// the error goes to stderr (and the log) and the exit code is `exit_code` of it.
fn block_on<E: std::fmt::Display>(
    multi: bool,
    future: impl std::future::Future<Output = Result<(), E>>,
    exit_code: impl FnOnce(&E) -> u8,
) -> ExitCode {
    let runtime = match runtime(multi) {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    match runtime.block_on(future) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            eprintln!("serpd: {e}");
            ExitCode::from(exit_code(&e))
        }
    }
}

fn params(action: ParamsAction) -> ExitCode {
    match action {
        ParamsAction::Dump {
            format,
            out,
            config,
        } => {
            let Ok(cfg) = load(&config) else {
                return ExitCode::from(2);
            };
            client(&config, |path| async move {
                let (params, robot_id, hash, history) = current_params(&path, &cfg).await?;
                let info = DumpInfo {
                    robot_id: &robot_id,
                    time: SystemTime::now(),
                    config_hash: hash,
                    ase_history: &history,
                };
                let text = match format {
                    DumpFormat::Parm => dump::to_parm(&params, &info),
                    DumpFormat::Json => dump::to_json(&params, &info),
                };
                match out {
                    Some(file) => dump::write_atomic(&file, text.as_bytes())?,
                    None => print!("{text}"),
                }
                Ok(())
            })
        }
        ParamsAction::Load {
            file,
            no_check,
            config,
        } => client(&config, |path| async move {
            let reply = control_socket::request(&path, &Request::Params).await?;
            let running: PlannerParams = serde_json::from_value(reply["params"].clone())?;
            let check = if no_check {
                EndCheck::Skip
            } else {
                EndCheck::Required
            };
            let values = dump::load(&file, &running, check)?;
            let values = values
                .iter()
                .map(|(id, v)| (id.spec().name.to_string(), *v))
                .collect();
            control_socket::request(&path, &Request::SetParams { values }).await?;
            eprintln!("serpd: {} applied", file.display());
            Ok(())
        }),
        ParamsAction::Save { config } => client(&config, |path| async move {
            let reply = control_socket::request(&path, &Request::SaveParams).await?;
            let file = reply["file"].as_str().unwrap_or("the state file");
            eprintln!("serpd: parameters v{} saved to {file}", reply["version"]);
            Ok(())
        }),
    }
}

/// The parameters in force and the ASE history: the running daemon's, else the config's
/// (said on stderr) with no history.
async fn current_params(
    path: &Path,
    config: &Config,
) -> Result<(PlannerParams, String, u64, serde_json::Value), Box<dyn std::error::Error>> {
    match control_socket::request(path, &Request::Params).await {
        Ok(mut reply) => {
            let params = serde_json::from_value(reply["params"].take())?;
            let hash = reply["config_hash"].as_u64().unwrap_or(0);
            let history = reply["ase_history"].take();
            Ok((params, config.robot_id.clone(), hash, history))
        }
        Err(ClientError::NotRunning(_, e)) => {
            eprintln!("serpd: no daemon running ({e}); dumping the config's values");
            let none = serde_json::Value::Array(Vec::new());
            Ok((config.mpc, config.robot_id.clone(), config.hash(), none))
        }
        Err(e) => Err(e.into()),
    }
}

fn load(path: &Path) -> Result<Config, ExitCode> {
    Config::load(path).map_err(|e| {
        eprintln!("serpd: {e}");
        ExitCode::from(2)
    })
}

/// Prints the effective configuration, then which parameters a start would take from the
/// state file (`[params] state_file`); exit code 2 if either is bad.
fn check(path: &Path) -> ExitCode {
    let config = match load(path) {
        Ok(config) => config,
        Err(code) => return code,
    };
    print!("{}", config.to_toml());
    match param_state::restore(&config) {
        Ok(restored) => {
            print!("{}", restored.describe());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("serpd: {e}");
            ExitCode::from(2)
        }
    }
}

fn run(path: &Path, log_format: Option<LogFormat>) -> ExitCode {
    let config = match load(path) {
        Ok(c) => c,
        Err(code) => return code,
    };
    serp_hal::logging::init(log_format.unwrap_or(config.log.format) == LogFormat::Json);
    block_on(true, serpd::daemon::run(config), RunError::exit_code)
}

fn run_demo(options: demo::Options, log_format: Option<LogFormat>) -> ExitCode {
    let tap = demo::init_logging(log_format == Some(LogFormat::Json));
    let runtime = match runtime(true) {
        Ok(rt) => rt,
        Err(code) => return code,
    };
    match runtime.block_on(demo::run(options, tap)) {
        Ok(outcome) if outcome.is_success() => ExitCode::SUCCESS,
        Ok(_) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("serpd demo: {e}");
            ExitCode::from(e.exit_code())
        }
    }
}
