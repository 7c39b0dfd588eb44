//! `serpd demo`: the daemon against the simulator on this machine — what a new user runs
//! first.
//!
//! It starts `serp-sim` as a child process (found next to this executable, else on `PATH`)
//! and runs the daemon in this process, built from the embedded `config/sim.toml`: armed at
//! start, no GCS failsafe, telemetry to `--gcs`. The two are wired on free loopback UDP ports
//! (CAN as cannelloni over UDP, and the perception feed), or on `vcan0` for the CAN bus when
//! this machine has it. The demo sets the goal (unless `--no-goal`) and follows the run on the
//! simulator's ground truth.
//!
//! stdout: one line a second (t, x, y, speed, distance left, mode) and every daemon event;
//! stderr: the logs. The run ends when the vehicle stands still at the goal, on a collision,
//! on `--timeout`, on Ctrl-C, or when serp-sim or a daemon task ends. Then the daemon stops
//! the base, the simulator is killed, and the demo writes a JSON report and a PNG of the
//! trajectory with the obstacle points the robot perceived.

mod events;
mod plot;
mod report;
mod setup;
mod sim;
mod track;
mod wiring;

pub use events::{EventTap, init_logging};
pub(crate) use setup::Setup;
#[cfg(test)]
pub(crate) use wiring::SIM_CONFIG;

use crate::daemon::RunError;
use crate::state::{NavKind, Shared};
use report::{Report, banner, prepare_report, summary, write_outputs};
use sim::{SimProcess, find_sim};
use std::fmt;
use std::io::{self, Write as _};
use std::path::PathBuf;
use std::time::Duration;
use track::{Tracker, follow};
use wiring::{Wires, daemon_config};

/// Where the operator link sends by default: a QGC or MAVProxy listening on 14550.
pub const DEFAULT_GCS: &str = "udpout:127.0.0.1:14550";
/// Longest `--timeout` [s].
const MAX_TIMEOUT: f64 = 86_400.0;

/// Command line of `serpd demo`.
#[derive(clap::Args, Debug, Clone)]
pub struct Options {
    /// Scenario for serp-sim (TOML, `sim-hil/scenarios/`); default: the built-in corridor.
    #[arg(long, value_name = "PATH")]
    pub scenario: Option<PathBuf>,
    /// Operator link (MAVLink connection string): the daemon's telemetry goes there, so a
    /// ground station listening on it can watch the run and kill.
    #[arg(long, value_name = "URL", default_value = DEFAULT_GCS, value_parser = mavlink_address)]
    pub gcs: String,
    /// Set no goal: wait for one over MAVLink (SET_POSITION_TARGET_LOCAL_NED).
    #[arg(long, conflicts_with = "goal")]
    pub no_goal: bool,
    /// Goal position in the scenario's world frame [m], and optionally the heading to end
    /// with [rad]; the built-in corridor's is 16 0. A scenario file has no goal: give
    /// `--goal` or `--no-goal` with `--scenario`.
    #[arg(long, num_args = 2..=3, value_names = ["X", "Y", "YAW"],
          allow_negative_numbers = true, value_parser = finite)]
    pub goal: Option<Vec<f64>>,
    /// The JSON report; the PNG of the run goes next to it, with `.png`.
    #[arg(long, value_name = "PATH", default_value = "demo-report.json")]
    pub report: PathBuf,
    /// Give up after this long [s].
    #[arg(long, value_name = "SECONDS", default_value_t = 90.0, value_parser = timeout)]
    pub timeout: f64,
}

fn mavlink_address(s: &str) -> Result<String, String> {
    mavlink::ConnectionAddress::parse_address(s)
        .map(|_| s.to_owned())
        .map_err(|e| e.to_string())
}

/// A command-line number that must be finite.
pub(crate) fn finite(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("{s:?} is not a finite number")),
    }
}

fn timeout(s: &str) -> Result<f64, String> {
    match finite(s)? {
        v if v > 0.0 && v <= MAX_TIMEOUT => Ok(v),
        v => Err(format!("{v} s is outside (0, {MAX_TIMEOUT}]")),
    }
}

/// Why the demo could not run.
#[derive(Debug)]
pub enum DemoError {
    /// A bad command line or scenario file: exit code 2.
    Usage(String),
    /// serp-sim missing or failed to start, no sockets, no temporary directory.
    Setup(String),
    /// The daemon could not start.
    Daemon(RunError),
    /// The report or the plot could not be written.
    Report(String),
}

impl DemoError {
    /// The process exit code: 2 for [`DemoError::Usage`], else 1.
    pub fn exit_code(&self) -> u8 {
        match self {
            DemoError::Usage(_) => 2,
            _ => 1,
        }
    }
}

impl fmt::Display for DemoError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            DemoError::Usage(e) | DemoError::Setup(e) | DemoError::Report(e) => f.write_str(e),
            DemoError::Daemon(e) => write!(f, "the daemon did not start: {e}"),
        }
    }
}

impl std::error::Error for DemoError {}

/// How a run ended.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// The vehicle stands still at the goal, without a collision.
    Reached,
    /// The simulator reported a collision.
    Collision,
    /// `--timeout` [s] ran out.
    Timeout(f64),
    /// serp-sim exited (its log on stderr says why).
    SimExited,
    /// A daemon task that safety depends on ended; carries why.
    DaemonEnded(String),
    /// Ctrl-C.
    Interrupted,
}

impl Outcome {
    /// Whether the demo succeeded: goal reached without a collision (exit code 0).
    pub fn is_success(&self) -> bool {
        *self == Outcome::Reached
    }
}

impl fmt::Display for Outcome {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Outcome::Reached => write!(f, "goal reached"),
            Outcome::Collision => write!(f, "collision"),
            Outcome::Timeout(s) => write!(f, "timeout after {s} s"),
            Outcome::SimExited => write!(f, "serp-sim exited"),
            Outcome::DaemonEnded(why) => write!(f, "daemon stopped: {why}"),
            Outcome::Interrupted => write!(f, "interrupted"),
        }
    }
}

/// Prints one line on stdout; a closed stdout (`serpd demo | head`) is not an error.
pub(crate) fn say(args: fmt::Arguments<'_>) {
    let _ = writeln!(io::stdout().lock(), "{args}");
}

/// How long the demo waits for the first pose from serp-sim's perception feed.
const LOCALISE_TIMEOUT: Duration = Duration::from_secs(15);

/// Waits until the daemon is localised (a goal is refused before), at most
/// [`LOCALISE_TIMEOUT`].
async fn localised(shared: &Shared) -> Result<(), DemoError> {
    let deadline = tokio::time::Instant::now() + LOCALISE_TIMEOUT;
    while !shared.status().localised {
        if tokio::time::Instant::now() >= deadline {
            return Err(DemoError::Setup(format!(
                "no pose from serp-sim's perception feed within {} s",
                LOCALISE_TIMEOUT.as_secs()
            )));
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    Ok(())
}

/// Runs the demo (see the module doc) and returns how the run ended; `tap` comes from
/// [`init_logging`].
pub async fn run(options: Options, mut tap: EventTap) -> Result<Outcome, DemoError> {
    let setup = Setup::resolve(&options)?;
    let plot_path = prepare_report(&options.report)?;
    let sim_binary = find_sim()?;
    let wires = Wires::choose().await?;
    let dir = tempfile::Builder::new()
        .prefix("serpd-demo-")
        .tempdir()
        .map_err(|e| DemoError::Setup(format!("no temporary directory: {e}")))?;
    let config = daemon_config(&setup, &wires, &options.gcs, &dir.path().join("serpd.sock"))?;
    let mut tracker = Tracker::new(&setup, config.control.goal_tolerance)?;
    banner(&setup, &wires, &options.gcs);
    let mut sim = SimProcess::spawn(&sim_binary, &setup.sim_file(dir.path())?, &wires)?;
    let daemon = sim.start_daemon(config).await?;
    let shared = daemon.shared().clone();
    if let Some(goal) = setup.goal {
        localised(&shared).await?;
        shared.request(NavKind::Goal(goal));
    }
    let mut outcome = None;
    let ended = daemon
        .run_until(async {
            let run = follow(&mut sim, &shared, &mut tap, &mut tracker, options.timeout);
            outcome = Some(run.await);
        })
        .await;
    sim.stop().await;
    while let Ok(logged) = tap.0.try_recv() {
        tracker.on_event(logged);
    }
    let outcome = outcome.unwrap_or_else(|| {
        Outcome::DaemonEnded(ended.map_or_else(|e| e.to_string(), |()| "stopped".into()))
    });
    let report = Report::new(
        &setup,
        &wires,
        &tracker,
        &outcome,
        (&shared.status(), shared.feed.counters()),
        &plot_path,
    );
    write_outputs(&options.report, &plot_path, &report, &tracker)?;
    summary(&report, &options.report, &plot_path);
    Ok(outcome)
}

#[cfg(test)]
mod testing {
    //! Command lines and set-ups for the submodules' tests.

    use super::Options;
    use super::setup::Setup;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        options: Options,
    }

    /// `serpd demo` with `args`, parsed as clap does.
    pub(super) fn options(args: &[&str]) -> Result<Options, clap::Error> {
        let argv = std::iter::once("demo").chain(args.iter().copied());
        Cli::try_parse_from(argv).map(|c| c.options)
    }

    /// The set-up of a valid `serpd demo` command line (the built-in corridor without
    /// `--scenario`).
    pub(super) fn corridor(args: &[&str]) -> Setup {
        Setup::resolve(&options(args).unwrap()).unwrap()
    }
}
