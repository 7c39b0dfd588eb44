//! `serpd`: the serp companion daemon.
//!
//! ```text
//! serpd run   [--config /etc/serpd/serpd.toml] [--log-format text|json]
//! serpd check [--config PATH]      validate and print the effective configuration
//! ```
//!
//! Exit codes: 0 after a clean shutdown (SIGINT/SIGTERM) or a passing check; 2 for a bad
//! command line or configuration (the message names the file, line and key); 1 when the
//! daemon could not run (base, sockets) or a task it depends on ended.

use clap::{Parser, Subcommand};
use serpd::config::{self, Config, LogFormat};
use std::path::PathBuf;
use std::process::ExitCode;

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
    /// Validate the configuration and print the effective values.
    Check {
        /// Configuration file.
        #[arg(long, default_value = config::DEFAULT_PATH)]
        config: PathBuf,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Check { config } => check(&config),
        Command::Run { config } => run(&config, cli.log_format),
    }
}

fn load(path: &std::path::Path) -> Result<Config, ExitCode> {
    Config::load(path).map_err(|e| {
        eprintln!("serpd: {e}");
        ExitCode::from(2)
    })
}

fn check(path: &std::path::Path) -> ExitCode {
    match load(path) {
        Ok(config) => {
            print!("{}", config.to_toml());
            ExitCode::SUCCESS
        }
        Err(code) => code,
    }
}

fn run(path: &std::path::Path, log_format: Option<LogFormat>) -> ExitCode {
    let config = match load(path) {
        Ok(c) => c,
        Err(code) => return code,
    };
    serp_hal::logging::init(log_format.unwrap_or(config.log.format) == LogFormat::Json);
    let runtime = match tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("serpd: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(serpd::daemon::run(config)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("{e}");
            eprintln!("serpd: {e}");
            ExitCode::FAILURE
        }
    }
}
