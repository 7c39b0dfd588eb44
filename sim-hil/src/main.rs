//! `serp-sim`: the simulated base, world and lidar on the other end of serp's wires — an
//! AgileX base on a CAN bus (`--bus`) or an ArduPilot Rover on a MAVLink link (`--mavlink`);
//! exactly one of the two is required.
//!
//! ```text
//! serp-sim --scenario sim-hil/scenarios/corridor.toml \
//!          (--bus udp://127.0.0.1:20001,127.0.0.1:20000 | --mavlink udpin:127.0.0.1:14560) \
//!          [--vehicle config/hunter2.toml] [--feed udp://127.0.0.1:20011,127.0.0.1:20010] \
//!          [--rate 200] [--duration 30] [--state-period 0.1] [--log-format text|json] [--no-stdin]
//! ```
//!
//! `--vehicle` replaces the scenario's vehicle profile with the `[vehicle]` table of a TOML
//! file (other tables in it are ignored). Ground truth goes to stdout as JSON lines; logs go to
//! stderr. Injections on stdin: `estop on|off`, `rc on|off`, `quit`. On the Rover, `rc on|off`
//! is the pilot's mode switch (MANUAL, back to GUIDED); ArduPilot has no E-stop frame, so
//! `estop on` is the emergency stop of a Rover, a disarm (arming is refused until `estop off`).
//! Exit code 2: bad arguments, scenario or vehicle file (the message names the file, line and
//! field); 1: the bus, the MAVLink link or the feed failed.

use clap::Parser;
use serp_hal::can::TransportSpec;
use serp_sim::runtime::{self, Link, Options};
use serp_sim::scenario::{self, Scenario};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::ExitCode;

/// Command line of serp-sim.
#[derive(Parser, Debug)]
#[command(
    name = "serp-sim",
    version,
    about = "Simulated AgileX base (CAN) or ArduPilot Rover (MAVLink), world and lidar"
)]
struct Args {
    /// Scenario file (TOML).
    #[arg(long)]
    scenario: PathBuf,
    #[command(flatten)]
    link: LinkArgs,
    /// Vehicle file (TOML): its [vehicle] table replaces the scenario's profile.
    #[arg(long, value_name = "PATH")]
    vehicle: Option<PathBuf>,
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

/// The link to the host: exactly one of `--bus` and `--mavlink`.
#[derive(clap::Args, Debug)]
#[group(required = true, multiple = false)]
struct LinkArgs {
    /// AgileX base on a CAN bus: an interface (vcan0, can0) or udp://LOCAL,REMOTE
    /// (cannelloni format). Exactly one of --bus and --mavlink.
    #[arg(long)]
    bus: Option<String>,
    /// ArduPilot Rover on a MAVLink connection string (udpin:IP:PORT, udpout:IP:PORT or
    /// serial:DEVICE:BAUD). Exactly one of --bus and --mavlink.
    #[arg(long, value_name = "ADDRESS")]
    mavlink: Option<String>,
}

fn main() -> ExitCode {
    let args = Args::parse();
    serp_hal::logging::init(args.log_format == "json");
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
    let mut scenario = Scenario::load(&args.scenario).map_err(|e| e.to_string())?;
    if let Some(path) = &args.vehicle {
        scenario.profile = scenario::load_vehicle(path).map_err(|e| e.to_string())?;
    }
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
            link: link(&args.link)?,
            feed,
            rate: args.rate,
            duration: args.duration,
            state_period: args.state_period,
            stdin_commands: !args.no_stdin,
        },
    ))
}

/// The link chosen on the command line; a MAVLink address must name a known protocol.
fn link(args: &LinkArgs) -> Result<Link, String> {
    match (&args.bus, &args.mavlink) {
        (Some(bus), None) => Ok(Link::Can(bus.clone())),
        (None, Some(address)) => match mavlink::ConnectionAddress::parse_address(address) {
            Ok(_) => Ok(Link::Mavlink(address.clone())),
            Err(e) => Err(format!("--mavlink {address}: {e}")),
        },
        _ => Err("exactly one of --bus and --mavlink is required".into()),
    }
}

fn feed_addresses(spec: &str) -> Result<(SocketAddr, SocketAddr), String> {
    match TransportSpec::parse(spec) {
        Ok(TransportSpec::Udp { local, remote }) => Ok((local, remote)),
        Ok(_) => Err(format!("--feed {spec}: must be udp://LOCAL,REMOTE")),
        Err(e) => Err(format!("--feed: {e}")),
    }
}
