//! `serp-sim`: the simulated AgileX base, world and lidar on the other end of a CAN bus.
//!
//! ```text
//! serp-sim --scenario sim-hil/scenarios/corridor.toml --bus udp://127.0.0.1:20001,127.0.0.1:20000 \
//!          [--feed udp://127.0.0.1:20011,127.0.0.1:20010] [--rate 200] [--duration 30] \
//!          [--log-format text|json] [--no-stdin]
//! ```
//!
//! Ground truth goes to stdout as JSON lines; logs go to stderr. Exit code 2: bad arguments or
//! scenario (the message names the file and line); 1: the bus or feed failed.

use clap::Parser;
use serp_hal::can::TransportSpec;
use serp_sim::runtime::{self, Options};
use serp_sim::scenario::Scenario;
use std::io::IsTerminal;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

/// Command line of serp-sim.
#[derive(Parser, Debug)]
#[command(
    name = "serp-sim",
    version,
    about = "Simulated AgileX base, world and lidar"
)]
struct Args {
    /// Scenario file (TOML).
    #[arg(long)]
    scenario: PathBuf,
    /// CAN bus: an interface (vcan0, can0) or udp://LOCAL,REMOTE (cannelloni format).
    #[arg(long)]
    bus: String,
    /// Perception feed: udp://LOCAL,REMOTE.
    #[arg(long)]
    feed: Option<String>,
    /// Simulation rate [Hz].
    #[arg(long, default_value_t = 200.0)]
    rate: f64,
    /// Stop after this much simulated time [s].
    #[arg(long)]
    duration: Option<f64>,
    /// Period of the ground-truth lines on stdout [s].
    #[arg(long, default_value_t = 0.1)]
    state_period: f64,
    /// Log format on stderr.
    #[arg(long, default_value = "text", value_parser = ["text", "json"])]
    log_format: String,
    /// Do not read injection commands (estop on|off, rc on|off, quit) from stdin.
    #[arg(long)]
    no_stdin: bool,
}

fn main() -> ExitCode {
    let args = Args::parse();
    init_logging(&args.log_format);
    let (scenario, options) = match setup(&args) {
        Ok(ok) => ok,
        Err(message) => {
            eprintln!("serp-sim: {message}");
            return ExitCode::from(2);
        }
    };
    let runtime = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("serp-sim: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match runtime.block_on(runtime::run(scenario, options)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("serp-sim: {e}");
            ExitCode::FAILURE
        }
    }
}

fn setup(args: &Args) -> Result<(Scenario, Options), String> {
    let scenario = Scenario::load(&args.scenario).map_err(|e| e.to_string())?;
    if !(args.rate.is_finite() && args.rate >= 100.0) {
        return Err(format!("--rate {} must be at least 100 Hz", args.rate));
    }
    if !(args.state_period.is_finite() && args.state_period > 0.0) {
        return Err(format!(
            "--state-period {} must be positive",
            args.state_period
        ));
    }
    let feed = args.feed.as_deref().map(feed_addresses).transpose()?;
    Ok((
        scenario,
        Options {
            bus: args.bus.clone(),
            feed,
            rate: args.rate,
            duration: args.duration,
            state_period: args.state_period,
            stdin_commands: !args.no_stdin,
        },
    ))
}

fn feed_addresses(spec: &str) -> Result<(SocketAddr, SocketAddr), String> {
    match TransportSpec::parse(spec) {
        Ok(TransportSpec::Udp { local, remote }) => Ok((local, remote)),
        Ok(_) => Err(format!("--feed {spec}: must be udp://LOCAL,REMOTE")),
        Err(e) => Err(format!("--feed: {e}")),
    }
}

fn init_logging(format: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr);
    if format == "json" {
        builder.json().init();
    } else {
        builder.init();
    }
}
