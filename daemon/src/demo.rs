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

use crate::config::{BaseConfig, Config, MapConfig};
use crate::daemon::{Daemon, RunError};
use crate::dump::write_atomic;
use crate::perception_feed::Feed;
use crate::safety::Arming;
use crate::state::{Goal, Mode, NavKind, Shared, Status};
use nalgebra::Vector2;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};
use serp_core::footprint::{Footprint, MAX_VERTICES};
use serp_core::kinematics::Pose;
use serp_sim::scenario::{EventQueue, Scenario};
use serp_sim::world::World;
use std::collections::HashSet;
use std::fmt::{self, Write as _};
use std::io::{self, IsTerminal, Write as _};
use std::net::{Ipv4Addr, SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader, Lines};
use tokio::process::{Child, ChildStdout};
use tokio::sync::mpsc;
use tracing::field::{Field, Visit};
use tracing::{Level, info};
use tracing_subscriber::filter::{EnvFilter, Targets};
use tracing_subscriber::layer::{Context, SubscriberExt};
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{Layer, Registry};

/// Where the operator link sends by default: a QGC or MAVProxy listening on 14550.
pub const DEFAULT_GCS: &str = "udpout:127.0.0.1:14550";
/// The built-in scenario.
const BUILT_IN_SCENARIO: &str = include_str!("../../sim-hil/scenarios/corridor.toml");
/// How the built-in scenario is named in messages and the report.
const BUILT_IN_FILE: &str = "sim-hil/scenarios/corridor.toml (built in)";
/// The built-in corridor's goal: past the door, short of the end wall [m].
const BUILT_IN_GOAL: Goal = Goal {
    x: 16.0,
    y: 0.0,
    yaw: None,
};
/// The daemon's configuration for the simulator.
const SIM_CONFIG: &str = include_str!("../../config/sim.toml");
/// How the embedded configuration is named in errors.
const SIM_CONFIG_FILE: &str = "config/sim.toml (built in)";
/// The tracing target of daemon events ([`crate::events`]).
const EVENT_TARGET: &str = "serpd::event";
/// Period of serp-sim's ground-truth lines [s].
const STATE_PERIOD: &str = "0.1";
/// Below this ground-truth speed the vehicle stands still [m/s].
const STOPPED: f64 = 0.01;
/// Allowance past the daemon's goal tolerance for braking after it declared the goal [m].
const BRAKING_MARGIN: f64 = 0.2;
/// Free space kept around the scenario's walls, start and goal in the daemon's map [m].
const MAP_MARGIN: f64 = 2.0;
/// Grid on which perceived points are deduplicated [m].
const CLOUD_CELL: f64 = 0.05;
/// Most perceived points kept for the plot.
const MAX_CLOUD: usize = 20_000;
/// Trajectory points closer than this to the previous one are not kept [m].
const TRACE_STEP: f64 = 0.01;
/// Most events kept for the report (all are printed).
const MAX_EVENTS: usize = 1_000;
/// Events queued between the daemon's tasks and the demo.
const EVENT_QUEUE: usize = 256;
/// Longest `--timeout` [s].
const MAX_TIMEOUT: f64 = 86_400.0;
/// Largest plot [px].
const PLOT_MAX: (f64, f64) = (1600.0, 1000.0);
/// Finest plot scale [px/m].
const PLOT_MAX_SCALE: f64 = 80.0;
/// Free space around the plotted run [m].
const PLOT_MARGIN: f64 = 1.0;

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
    /// Goal position in the scenario's world frame [m]; the built-in corridor's is 16 0. A
    /// scenario file has no goal: give `--goal` or `--no-goal` with `--scenario`.
    #[arg(long, num_args = 2, value_names = ["X", "Y"], allow_negative_numbers = true,
          value_parser = finite)]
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

fn finite(s: &str) -> Result<f64, String> {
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

// ---- logging ------------------------------------------------------------------------------

/// The daemon's events as the demo receives them from the log ([`init_logging`]).
pub struct EventTap(mpsc::Receiver<Logged>);

/// One daemon event taken from the log.
#[derive(Debug)]
struct Logged {
    level: Level,
    text: String,
}

/// A tracing layer that hands the daemon's events to the demo (dropped when it lags).
struct Tap(mpsc::Sender<Logged>);

impl<S: tracing::Subscriber> Layer<S> for Tap {
    fn on_event(&self, event: &tracing::Event<'_>, _: Context<'_, S>) {
        let mut message = Message(String::new());
        event.record(&mut message);
        let _ = self.0.try_send(Logged {
            level: *event.metadata().level(),
            text: message.0,
        });
    }
}

/// Collects an event's `message` field.
struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        }
    }
}

/// Installs the demo's log subscriber: tracing on stderr as for `serpd run` (`RUST_LOG`,
/// default `info`; JSON lines if `json`), plus a tap that hands every daemon event to the
/// demo, whatever `RUST_LOG` says.
pub fn init_logging(json: bool) -> EventTap {
    let (tx, rx) = mpsc::channel(EVENT_QUEUE);
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    let stderr = tracing_subscriber::fmt::layer().with_writer(io::stderr);
    let logs: Box<dyn Layer<Registry> + Send + Sync> = if json {
        stderr.json().boxed()
    } else {
        stderr.with_ansi(io::stderr().is_terminal()).boxed()
    };
    let events = Targets::new().with_target(EVENT_TARGET, Level::INFO);
    let _ = tracing_subscriber::registry()
        .with(logs.with_filter(filter))
        .with(Tap(tx).with_filter(events))
        .try_init();
    EventTap(rx)
}

/// The report's name of an event's severity (the log level it was written at).
fn severity(level: Level) -> &'static str {
    match level {
        Level::ERROR => "critical",
        Level::WARN => "warning",
        _ => "info",
    }
}

/// Prints one line on stdout; a closed stdout (`serpd demo | head`) is not an error.
fn say(args: fmt::Arguments<'_>) {
    let _ = writeln!(io::stdout().lock(), "{args}");
}

// ---- set-up -------------------------------------------------------------------------------

/// The scenario and goal of a run, resolved from the command line.
struct Setup {
    scenario: Scenario,
    /// The scenario file as named in messages and the report.
    file: String,
    /// The user's file; `None` for the built-in scenario.
    path: Option<PathBuf>,
    /// The goal to set; `None` with `--no-goal`.
    goal: Option<Goal>,
}

impl Setup {
    fn resolve(options: &Options) -> Result<Setup, DemoError> {
        let (scenario, path) = match &options.scenario {
            None => (
                Scenario::from_toml(BUILT_IN_SCENARIO, BUILT_IN_FILE)
                    .map_err(|e| DemoError::Setup(e.to_string()))?,
                None,
            ),
            Some(p) => (
                Scenario::load(p).map_err(|e| DemoError::Usage(e.to_string()))?,
                Some(p.clone()),
            ),
        };
        let file = path
            .as_ref()
            .map_or(BUILT_IN_FILE.to_owned(), |p| p.display().to_string());
        let goal = match (options.goal.as_deref(), options.no_goal, &path) {
            (_, true, _) => None,
            (Some(&[x, y]), false, _) => Some(Goal { x, y, yaw: None }),
            (Some(other), false, _) => {
                return Err(DemoError::Usage(format!("--goal takes X Y, not {other:?}")));
            }
            (None, false, None) => Some(BUILT_IN_GOAL),
            (None, false, Some(_)) => {
                return Err(DemoError::Usage(format!(
                    "{file}: a scenario file has no goal: give --goal X Y or --no-goal"
                )));
            }
        };
        Ok(Setup {
            scenario,
            file,
            path,
            goal,
        })
    }

    /// The scenario file to hand to serp-sim: the user's, or the built-in one written to `dir`.
    fn sim_file(&self, dir: &Path) -> Result<PathBuf, DemoError> {
        if let Some(path) = &self.path {
            return Ok(path.clone());
        }
        let path = dir.join("corridor.toml");
        std::fs::write(&path, BUILT_IN_SCENARIO)
            .map_err(|e| DemoError::Setup(format!("{}: {e}", path.display())))?;
        Ok(path)
    }
}

/// The CAN bus between the daemon and serp-sim.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Bus {
    /// SocketCAN on vcan0, both sides.
    Vcan,
    /// Cannelloni-format UDP on loopback.
    Udp { daemon: SocketAddr, sim: SocketAddr },
}

/// How the daemon and serp-sim are wired.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Wires {
    bus: Bus,
    /// serp-sim sends the perception feed from here…
    feed_sim: SocketAddr,
    /// …to the daemon, here.
    feed_daemon: SocketAddr,
}

/// The virtual CAN interface the demo uses where it exists.
const VCAN: &str = "vcan0";

impl Wires {
    /// vcan0 for the bus if it opens here, else UDP; the feed on free loopback ports.
    async fn choose() -> Result<Wires, DemoError> {
        let no_ports = |e: io::Error| DemoError::Setup(format!("no free loopback UDP port: {e}"));
        let [bus_daemon, bus_sim, feed_sim, feed_daemon] = free_ports().map_err(no_ports)?;
        let bus = match serp_hal::can::open(VCAN).await {
            Ok(_) => Bus::Vcan,
            Err(e) => {
                info!(reason = %e, "CAN over UDP on loopback instead of {VCAN}");
                Bus::Udp {
                    daemon: bus_daemon,
                    sim: bus_sim,
                }
            }
        };
        Ok(Wires {
            bus,
            feed_sim,
            feed_daemon,
        })
    }

    /// The report's name of the CAN transport: `udp` or `vcan0`.
    fn transport(&self) -> &'static str {
        match self.bus {
            Bus::Vcan => VCAN,
            Bus::Udp { .. } => "udp",
        }
    }

    /// The daemon's `base.bus`.
    fn daemon_bus(&self) -> String {
        match self.bus {
            Bus::Vcan => VCAN.into(),
            Bus::Udp { daemon, sim } => format!("udp://{daemon},{sim}"),
        }
    }

    /// serp-sim's `--bus`.
    fn sim_bus(&self) -> String {
        match self.bus {
            Bus::Vcan => VCAN.into(),
            Bus::Udp { daemon, sim } => format!("udp://{sim},{daemon}"),
        }
    }

    /// serp-sim's `--feed`.
    fn sim_feed(&self) -> String {
        format!("udp://{},{}", self.feed_sim, self.feed_daemon)
    }
}

/// `N` distinct free UDP ports on 127.0.0.1 (held together while picked, then released).
fn free_ports<const N: usize>() -> io::Result<[SocketAddr; N]> {
    let mut held = Vec::with_capacity(N);
    let mut ports = [SocketAddr::from((Ipv4Addr::LOCALHOST, 0)); N];
    for port in &mut ports {
        let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0))?;
        *port = socket.local_addr()?;
        held.push(socket);
    }
    Ok(ports)
}

/// The daemon's configuration: the embedded `config/sim.toml` with this run's wires, the
/// operator link `gcs`, the control socket `socket`, armed at start, no GCS failsafe, the
/// scenario's vehicle, and a map that covers the scenario. Checked as a file would be.
fn daemon_config(
    setup: &Setup,
    wires: &Wires,
    gcs: &str,
    socket: &Path,
) -> Result<Config, DemoError> {
    let invalid = |e: serp_core::toml_source::SourceError| DemoError::Setup(e.to_string());
    let mut config = Config::parse(SIM_CONFIG, SIM_CONFIG_FILE).map_err(invalid)?;
    if let BaseConfig::Agilex { bus, .. } = &mut config.base {
        *bus = wires.daemon_bus();
    }
    config.perception.listen = wires.feed_daemon;
    config.operator.link = gcs.to_owned();
    config.operator.fs_gcs_timeout = 0.0;
    config.safety.arm_at_start = true;
    config.control_socket = socket.to_owned();
    config.vehicle = setup.scenario.profile;
    config.map = covering(config.map, &setup.scenario, setup.goal);
    Config::parse(&config.to_toml(), "the demo's daemon configuration").map_err(invalid)
}

/// `map` grown to hold the scenario's walls, start and goal with [`MAP_MARGIN`] around them.
fn covering(map: MapConfig, scenario: &Scenario, goal: Option<Goal>) -> MapConfig {
    let (mut lo, mut hi) = (map.origin, [0, 1].map(|i| map.origin[i] + map.size[i]));
    let walls = scenario.world.segments().iter().flat_map(|s| [s.a, s.b]);
    let start = Vector2::new(scenario.start.x, scenario.start.y);
    let goal = goal.map(|g| Vector2::new(g.x, g.y));
    for p in walls.chain([start]).chain(goal) {
        for i in 0..2 {
            lo[i] = lo[i].min(p[i] - MAP_MARGIN);
            hi[i] = hi[i].max(p[i] + MAP_MARGIN);
        }
    }
    MapConfig {
        origin: lo,
        size: [hi[0] - lo[0], hi[1] - lo[1]],
        ..map
    }
}

/// serp-sim: next to this executable, else on `PATH`.
fn find_sim() -> Result<PathBuf, DemoError> {
    let name = format!("serp-sim{}", std::env::consts::EXE_SUFFIX);
    let exe = std::env::current_exe().ok();
    let beside = exe.as_deref().and_then(Path::parent).map(|d| d.join(&name));
    let path = std::env::var_os("PATH").unwrap_or_default();
    let on_path = std::env::split_paths(&path).map(|d| d.join(&name));
    beside
        .into_iter()
        .chain(on_path)
        .find(|p| p.is_file())
        .ok_or_else(|| {
            let dir = exe
                .as_deref()
                .and_then(Path::parent)
                .map_or("this executable's directory".into(), |d| {
                    d.display().to_string()
                });
            DemoError::Setup(format!(
                "serp-sim is not in {dir} nor on PATH: build both binaries with \
             `cargo build --release -p serp-sim -p serpd`, then run ./target/release/serpd demo"
            ))
        })
}

// ---- the simulator process ----------------------------------------------------------------

/// One ground-truth line of serp-sim (other fields are ignored).
#[derive(Clone, Copy, Debug, Deserialize)]
struct Truth {
    /// Sim time [s].
    t: f64,
    /// x, y [m], θ [rad].
    pose: [f64; 3],
    /// [m/s].
    speed: f64,
    collided: bool,
}

impl Truth {
    fn pose(&self) -> Pose {
        Pose::new(self.pose[0], self.pose[1], self.pose[2])
    }

    fn distance_to(&self, goal: Goal) -> f64 {
        (self.pose[0] - goal.x).hypot(self.pose[1] - goal.y)
    }
}

/// serp-sim running as a child (killed when dropped), and its stdout.
struct SimProcess {
    child: Child,
    lines: Lines<BufReader<ChildStdout>>,
}

impl SimProcess {
    fn spawn(binary: &Path, scenario: &Path, wires: &Wires) -> Result<SimProcess, DemoError> {
        let mut command = tokio::process::Command::new(binary);
        command
            .arg("--scenario")
            .arg(scenario)
            .args(["--bus", &wires.sim_bus(), "--feed", &wires.sim_feed()])
            .args(["--state-period", STATE_PERIOD, "--no-stdin"])
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .kill_on_drop(true);
        // Its own process group: Ctrl-C in the terminal reaches the demo only, which then
        // ends the run in order (base stopped, report written) and kills serp-sim itself.
        #[cfg(unix)]
        command.process_group(0);
        let mut child = command
            .spawn()
            .map_err(|e| DemoError::Setup(format!("cannot start {}: {e}", binary.display())))?;
        let stdout = child
            .stdout
            .take()
            .ok_or_else(|| DemoError::Setup("serp-sim's stdout is not piped".into()))?;
        Ok(SimProcess {
            child,
            lines: BufReader::new(stdout).lines(),
        })
    }

    /// Starts the daemon, unless serp-sim exits first.
    async fn start_daemon(&mut self, config: Config) -> Result<Daemon, DemoError> {
        tokio::select! {
            started = Daemon::start(config) => started.map_err(DemoError::Daemon),
            status = self.child.wait() => Err(DemoError::Setup(format!(
                "serp-sim exited before the daemon was up ({}); its log above says why",
                status.map_or_else(|e| e.to_string(), |s| s.to_string())
            ))),
        }
    }

    /// The next ground-truth line; `None` once serp-sim's stdout has closed. Cancel-safe.
    async fn next_truth(&mut self) -> Option<Truth> {
        loop {
            match self.lines.next_line().await {
                Ok(Some(line)) => {
                    if let Ok(truth) = serde_json::from_str(&line) {
                        return Some(truth);
                    }
                }
                Ok(None) | Err(_) => return None,
            }
        }
    }

    async fn stop(mut self) {
        let _ = self.child.start_kill();
        let _ = self.child.wait().await;
    }
}

// ---- following the run --------------------------------------------------------------------

/// A daemon event in the report.
#[derive(Clone, Debug, Serialize)]
struct EventRecord {
    /// Sim time when the demo saw it [s].
    t: f64,
    severity: &'static str,
    text: String,
}

/// The closest approach of the vehicle's footprint to the scenario's world, with the
/// scenario's events replayed on sim time.
struct Clearance {
    world: World,
    events: EventQueue,
    footprint: Footprint,
    /// Smallest so far [m].
    min: f64,
}

impl Clearance {
    fn new(scenario: &Scenario) -> Result<Clearance, DemoError> {
        let footprint = scenario
            .profile
            .footprint()
            .map_err(|e| DemoError::Setup(format!("scenario vehicle: {e}")))?;
        Ok(Clearance {
            world: scenario.world.clone(),
            events: scenario.event_queue(),
            footprint,
            min: f64::INFINITY,
        })
    }

    fn update(&mut self, t: f64, pose: Pose) {
        self.events.apply_due(t, &mut self.world);
        self.min = self
            .min
            .min(footprint_clearance(&self.world, &self.footprint, pose));
    }
}

/// Distance [m] from `footprint` at `pose` to the nearest solid thing in `world`; 0 when they
/// touch. Exact for a convex footprint: between disjoint convex shapes the closest pair has a
/// vertex of one of them.
fn footprint_clearance(world: &World, footprint: &Footprint, pose: Pose) -> f64 {
    if world.collides_footprint(footprint, pose) {
        return 0.0;
    }
    let mut corners = [Vector2::zeros(); MAX_VERTICES];
    let n = footprint.world_vertices(pose, &mut corners);
    let corners = &corners[..n];
    let segments = world.segments().iter().map(|s| {
        let ends = footprint
            .signed_distance(pose, s.a)
            .min(footprint.signed_distance(pose, s.b));
        corners
            .iter()
            .map(|&c| s.distance_to(c))
            .fold(ends, f64::min)
    });
    let objects = world
        .objects()
        .iter()
        .filter(|o| o.solid)
        .map(|o| footprint.signed_distance(pose, o.position) - o.radius);
    segments
        .chain(objects)
        .fold(f64::INFINITY, f64::min)
        .max(0.0)
}

/// The obstacle points the robot perceived, in the world frame, on a [`CLOUD_CELL`] grid; at
/// most [`MAX_CLOUD`] cells.
#[derive(Default)]
struct Cloud {
    cells: HashSet<(i32, i32)>,
    /// Sequence number of the last frame taken.
    seq: Option<u32>,
    /// The last frame's points (robot frame), copied out of the feed's lock.
    scratch: Vec<[f32; 2]>,
}

impl Cloud {
    /// Adds the feed's latest frame, if it is new and carries a pose.
    fn absorb(&mut self, feed: &Feed) {
        let pose = {
            let snapshot = feed.lock();
            let frame = &snapshot.perception;
            let Some(pose) = frame.pose.filter(|_| Some(frame.seq) != self.seq) else {
                return;
            };
            self.seq = Some(frame.seq);
            self.scratch.clear();
            self.scratch.extend_from_slice(&frame.points);
            pose
        };
        let (s, c) = pose.theta.sin_cos();
        for &[x, y] in &self.scratch {
            if self.cells.len() >= MAX_CLOUD {
                return;
            }
            let (x, y) = (f64::from(x), f64::from(y));
            let world = (pose.x + c * x - s * y, pose.y + s * x + c * y);
            // Saturating casts: a far-off point lands on the grid's edge, harmlessly.
            let cell = (world.0 / CLOUD_CELL).round() as i32;
            self.cells
                .insert((cell, (world.1 / CLOUD_CELL).round() as i32));
        }
    }

    /// The cells' centres [m].
    fn points(&self) -> impl Iterator<Item = (f64, f64)> + '_ {
        self.cells
            .iter()
            .map(|&(i, j)| (f64::from(i) * CLOUD_CELL, f64::from(j) * CLOUD_CELL))
    }
}

/// What the demo learns while following a run.
struct Tracker {
    /// The goal: set by the demo, or the latest the daemon drove to.
    goal: Option<Goal>,
    /// The vehicle is at the goal within this [m].
    reach_radius: f64,
    start: Pose,
    /// Sim time the daemon took the goal [s].
    active_since: Option<f64>,
    /// Sim time the vehicle stood still at the goal [s].
    reached_at: Option<f64>,
    last: Option<Truth>,
    path_length: f64,
    trajectory: Vec<(f64, f64)>,
    clearance: Clearance,
    cloud: Cloud,
    events: Vec<EventRecord>,
    /// Sim time of the next once-a-second line [s].
    next_line: f64,
}

impl Tracker {
    fn new(setup: &Setup, goal_tolerance: f64) -> Result<Tracker, DemoError> {
        Ok(Tracker {
            goal: setup.goal,
            reach_radius: goal_tolerance + BRAKING_MARGIN,
            start: setup.scenario.start,
            active_since: None,
            reached_at: None,
            last: None,
            path_length: 0.0,
            trajectory: Vec::new(),
            clearance: Clearance::new(&setup.scenario)?,
            cloud: Cloud::default(),
            events: Vec::new(),
            next_line: 0.0,
        })
    }

    /// Takes one ground-truth line; returns how the run ended, if it did.
    fn on_truth(&mut self, truth: Truth, shared: &Shared) -> Option<Outcome> {
        self.trace(&truth);
        self.cloud.absorb(&shared.feed);
        let status = shared.status();
        self.watch_goal(truth.t, &status);
        // Sim time accumulates rounding error: 1.9999999 s is the line for 2 s.
        let t = truth.t + 1e-6;
        if t >= self.next_line {
            self.next_line = t.floor() + 1.0;
            self.print_line(&truth, &status, shared.safety.arming());
        }
        self.last = Some(truth);
        if truth.collided {
            return Some(Outcome::Collision);
        }
        if self.at_goal(&truth, &status) {
            self.reached_at = Some(truth.t);
            return Some(Outcome::Reached);
        }
        None
    }

    /// Path length, trajectory and clearance.
    fn trace(&mut self, truth: &Truth) {
        let p = (truth.pose[0], truth.pose[1]);
        if let Some(prev) = &self.last {
            self.path_length += (p.0 - prev.pose[0]).hypot(p.1 - prev.pose[1]);
        }
        let moved = |q: &(f64, f64)| (p.0 - q.0).hypot(p.1 - q.1) >= TRACE_STEP;
        if self.trajectory.last().is_none_or(moved) {
            self.trajectory.push(p);
        }
        self.clearance.update(truth.t, truth.pose());
    }

    /// Notes when the daemon takes a goal (ours, or a new one from the operator).
    fn watch_goal(&mut self, t: f64, status: &Status) {
        if let Some(goal) = status.goal
            && (self.active_since.is_none() || self.goal != Some(goal))
        {
            self.goal = Some(goal);
            self.active_since = Some(t);
        }
    }

    /// The daemon took a goal and let it go, and the vehicle stands still at it.
    fn at_goal(&self, truth: &Truth, status: &Status) -> bool {
        let near = self
            .goal
            .is_some_and(|g| truth.distance_to(g) <= self.reach_radius);
        self.active_since.is_some()
            && status.mode == Mode::Hold
            && near
            && truth.speed.abs() < STOPPED
    }

    fn print_line(&self, truth: &Truth, status: &Status, arming: Arming) {
        let left = if status.mode == Mode::Navigate && status.remaining > 0.0 {
            Some(status.remaining)
        } else {
            self.goal.map(|g| truth.distance_to(g))
        };
        let left = left.map_or("     -".into(), |d| format!("{d:6.2}"));
        let mode = match (arming, status.mode) {
            (Arming::Latched(why), _) => format!("stopped ({why})"),
            (Arming::Armed, Mode::Navigate) => "navigate".into(),
            (Arming::Armed, Mode::Hold) => "hold".into(),
        };
        say(format_args!(
            "t={:6.1} s  x={:6.2} m  y={:6.2} m  v={:5.2} m/s  left={left} m  {mode}",
            truth.t, truth.pose[0], truth.pose[1], truth.speed
        ));
    }

    fn on_event(&mut self, logged: Logged) {
        let t = milli(self.last.map_or(0.0, |l| l.t));
        let severity = severity(logged.level);
        say(format_args!(
            "t={t:6.1} s  event [{severity}] {}",
            logged.text
        ));
        if self.events.len() < MAX_EVENTS {
            self.events.push(EventRecord {
                t,
                severity,
                text: logged.text,
            });
        }
    }

    /// Time from the daemon taking the goal to the vehicle standing at it [s].
    fn time_to_goal(&self) -> Option<f64> {
        Some(self.reached_at? - self.active_since?)
    }

    fn min_clearance(&self) -> Option<f64> {
        Some(self.clearance.min).filter(|m| m.is_finite())
    }
}

/// Follows the run until it ends (see [`Outcome`]; a daemon task ending is seen by
/// [`Daemon::run_until`]).
async fn follow(
    sim: &mut SimProcess,
    shared: &Shared,
    tap: &mut EventTap,
    tracker: &mut Tracker,
    timeout: f64,
) -> Outcome {
    let deadline = tokio::time::sleep(Duration::from_secs_f64(timeout));
    let interrupt = tokio::signal::ctrl_c();
    tokio::pin!(deadline, interrupt);
    loop {
        tokio::select! {
            truth = sim.next_truth() => match truth {
                Some(truth) => {
                    if let Some(outcome) = tracker.on_truth(truth, shared) {
                        return outcome;
                    }
                }
                None => return Outcome::SimExited,
            },
            Some(logged) = tap.0.recv() => tracker.on_event(logged),
            () = &mut deadline => return Outcome::Timeout(timeout),
            _ = &mut interrupt => return Outcome::Interrupted,
        }
    }
}

// ---- the run ------------------------------------------------------------------------------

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
        &shared.status(),
        &plot_path,
    );
    write_outputs(&options.report, &plot_path, &report, &tracker)?;
    summary(&report, &options.report, &plot_path);
    Ok(outcome)
}

/// Creates the report's directory; returns the plot's path (the report's, with `.png`).
fn prepare_report(report: &Path) -> Result<PathBuf, DemoError> {
    let plot = report.with_extension("png");
    if plot == report {
        return Err(DemoError::Usage(format!(
            "--report {}: the plot goes there; name the report *.json",
            report.display()
        )));
    }
    match report.parent().filter(|d| !d.as_os_str().is_empty()) {
        Some(dir) => std::fs::create_dir_all(dir)
            .map(|()| plot)
            .map_err(|e| DemoError::Usage(format!("--report {}: {e}", report.display()))),
        None => Ok(plot),
    }
}

fn banner(setup: &Setup, wires: &Wires, gcs: &str) {
    let name = &setup.scenario.name;
    say(format_args!(
        "serpd demo: scenario {name:?} from {}",
        setup.file
    ));
    let bus = match wires.bus {
        Bus::Vcan => format!("SocketCAN on {VCAN}"),
        Bus::Udp { daemon, sim } => format!("cannelloni over UDP, daemon {daemon} <-> sim {sim}"),
    };
    info!(transport = wires.transport(), "CAN bus: {bus}");
    say(format_args!(
        "CAN bus: {bus}; perception feed {} -> {}",
        wires.feed_sim, wires.feed_daemon
    ));
    say(format_args!(
        "operator link: {gcs} (a ground station there can watch and kill)"
    ));
    match setup.goal {
        Some(g) => say(format_args!("goal: ({:.2}, {:.2}) m", g.x, g.y)),
        None => say(format_args!(
            "goal: none yet; send one over MAVLink (SET_POSITION_TARGET_LOCAL_NED)"
        )),
    }
}

fn summary(report: &Report, path: &Path, plot: &Path) {
    let time = report
        .time_to_goal_s
        .map_or(String::new(), |t| format!(" in {t:.1} s"));
    let clearance = report
        .min_clearance_m
        .map_or(String::new(), |c| format!(", min clearance {c:.2} m"));
    let collided = if report.collided {
        "collided"
    } else {
        "no collision"
    };
    say(format_args!(
        "result: {}{time}; {:.1} m driven{clearance}; {collided}",
        report.outcome, report.path_length_m
    ));
    say(format_args!(
        "wrote {} and {}",
        path.display(),
        plot.display()
    ));
}

// ---- the report ---------------------------------------------------------------------------

/// `demo-report.json`.
#[derive(Debug, Serialize)]
struct Report {
    scenario: ScenarioInfo,
    /// CAN transport: `udp` or `vcan0`.
    transport: &'static str,
    /// [x, y] [m]; `null` if no goal was ever set.
    goal: Option<[f64; 2]>,
    /// How the run ended ([`Outcome`]'s text).
    outcome: String,
    reached: bool,
    collided: bool,
    /// From the daemon taking the goal to the vehicle standing at it [s].
    #[serde(skip_serializing_if = "Option::is_none")]
    time_to_goal_s: Option<f64>,
    /// Sim time at the end [s].
    duration_s: f64,
    /// Driven, from the ground truth [m].
    path_length_m: f64,
    /// Closest approach of the footprint to the world [m].
    #[serde(skip_serializing_if = "Option::is_none")]
    min_clearance_m: Option<f64>,
    /// Ground truth at the end: x, y [m], θ [rad].
    final_pose: Option<[f64; 3]>,
    daemon: DaemonFigures,
    events: Vec<EventRecord>,
    /// The PNG of the run.
    plot: String,
}

#[derive(Debug, Serialize)]
struct ScenarioInfo {
    name: String,
    file: String,
}

/// The daemon's status figures at the end.
#[derive(Debug, Serialize)]
struct DaemonFigures {
    ticks: u64,
    overruns: u64,
    failed_solves: u64,
    tick_p99_ms: f64,
    jitter_p99_ms: f64,
}

impl Report {
    fn new(
        setup: &Setup,
        wires: &Wires,
        tracker: &Tracker,
        outcome: &Outcome,
        status: &Status,
        plot: &Path,
    ) -> Report {
        Report {
            scenario: ScenarioInfo {
                name: setup.scenario.name.clone(),
                file: setup.file.clone(),
            },
            transport: wires.transport(),
            goal: tracker.goal.map(|g| [g.x, g.y]),
            outcome: outcome.to_string(),
            reached: *outcome == Outcome::Reached,
            collided: tracker.last.is_some_and(|l| l.collided),
            time_to_goal_s: tracker.time_to_goal().map(milli),
            duration_s: milli(tracker.last.map_or(0.0, |l| l.t)),
            path_length_m: milli(tracker.path_length),
            min_clearance_m: tracker.min_clearance().map(milli),
            final_pose: tracker.last.map(|l| l.pose.map(milli)),
            daemon: DaemonFigures {
                ticks: status.ticks,
                overruns: status.overruns,
                failed_solves: status.failed_solves,
                tick_p99_ms: milli(status.tick_p99_ms),
                jitter_p99_ms: milli(status.late_p99_ms),
            },
            events: tracker.events.clone(),
            plot: plot.display().to_string(),
        }
    }
}

/// `v` rounded to 3 decimals: ms and mm are all a report's reader needs.
fn milli(v: f64) -> f64 {
    (v * 1e3).round() / 1e3
}

fn write_outputs(
    path: &Path,
    plot_path: &Path,
    report: &Report,
    tracker: &Tracker,
) -> Result<(), DemoError> {
    let failed = |e: &dyn fmt::Display| DemoError::Report(e.to_string());
    let json = serde_json::to_vec_pretty(report).map_err(|e| failed(&e))?;
    write_atomic(path, &json).map_err(|e| failed(&e))?;
    let png = plot(tracker, report.collided).map_err(|e| failed(&e))?;
    write_atomic(plot_path, &png).map_err(|e| failed(&e))
}

// ---- the plot -----------------------------------------------------------------------------

const GRID: RGBColor = RGBColor(225, 225, 225);
const PERCEIVED: RGBColor = RGBColor(70, 70, 70);
const TRAJECTORY: RGBColor = RGBColor(31, 119, 180);
const START: RGBColor = RGBColor(44, 160, 44);
const GOAL: RGBColor = RGBColor(214, 39, 40);

/// The world rectangle a plot shows and its scale.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Frame {
    x: (f64, f64),
    y: (f64, f64),
    /// [px/m].
    scale: f64,
}

impl Frame {
    /// Everything in `points` with [`PLOT_MARGIN`] around, at the finest scale that fits.
    fn around(points: impl Iterator<Item = (f64, f64)>) -> Frame {
        let (mut x, mut y) = (
            (f64::INFINITY, -f64::INFINITY),
            (f64::INFINITY, -f64::INFINITY),
        );
        for (px, py) in points {
            x = (x.0.min(px), x.1.max(px));
            y = (y.0.min(py), y.1.max(py));
        }
        let x = (x.0 - PLOT_MARGIN, x.1 + PLOT_MARGIN);
        let y = (y.0 - PLOT_MARGIN, y.1 + PLOT_MARGIN);
        let scale = (PLOT_MAX.0 / (x.1 - x.0))
            .min(PLOT_MAX.1 / (y.1 - y.0))
            .min(PLOT_MAX_SCALE);
        Frame { x, y, scale }
    }

    /// Width and height [px].
    fn pixels(&self) -> (u32, u32) {
        let px = |span: (f64, f64)| ((span.1 - span.0) * self.scale).round().max(1.0) as u32;
        (px(self.x), px(self.y))
    }

    /// Lines every metre across the frame.
    fn grid(&self) -> impl Iterator<Item = Vec<(f64, f64)>> + '_ {
        let metres =
            |(lo, hi): (f64, f64)| (lo.ceil() as i64..=hi.floor() as i64).map(|m| m as f64);
        let verticals = metres(self.x).map(|x| vec![(x, self.y.0), (x, self.y.1)]);
        let horizontals = metres(self.y).map(|y| vec![(self.x.0, y), (self.x.1, y)]);
        verticals.chain(horizontals)
    }
}

/// The PNG of a run: a 1 m grid, the perceived obstacle points, the ground-truth trajectory,
/// the start (green dot), the goal (red cross in a circle of the reach radius) and the end
/// (blue dot; a red cross on a collision). No text: no fonts needed.
fn plot(tracker: &Tracker, collided: bool) -> Result<Vec<u8>, String> {
    let start = (tracker.start.x, tracker.start.y);
    let goal = tracker.goal.map(|g| (g.x, g.y));
    let end = tracker.trajectory.last().copied().unwrap_or(start);
    let everything = tracker
        .cloud
        .points()
        .chain(tracker.trajectory.iter().copied());
    let frame = Frame::around(everything.chain([start]).chain(goal));
    let (w, h) = frame.pixels();
    let mut rgb = vec![0u8; 3 * w as usize * h as usize];
    draw(&mut rgb, frame, tracker, (start, goal, end, collided)).map_err(|e| e.to_string())?;
    encode_png(&rgb, w, h).map_err(|e| e.to_string())
}

type Marks = ((f64, f64), Option<(f64, f64)>, (f64, f64), bool);

fn draw(
    rgb: &mut [u8],
    frame: Frame,
    tracker: &Tracker,
    (start, goal, end, collided): Marks,
) -> Result<(), Box<dyn std::error::Error>> {
    let root = BitMapBackend::with_buffer(rgb, frame.pixels()).into_drawing_area();
    root.fill(&WHITE)?;
    let mut chart =
        ChartBuilder::on(&root).build_cartesian_2d(frame.x.0..frame.x.1, frame.y.0..frame.y.1)?;
    chart.draw_series(frame.grid().map(|line| PathElement::new(line, GRID)))?;
    let dot = ((CLOUD_CELL * frame.scale / 2.0).round() as i32).max(1);
    chart.draw_series(
        tracker
            .cloud
            .points()
            .map(|p| Circle::new(p, dot, PERCEIVED.filled())),
    )?;
    let line = TRAJECTORY.stroke_width(3);
    chart.draw_series(LineSeries::new(tracker.trajectory.iter().copied(), line))?;
    chart.draw_series([Circle::new(start, 7, START.filled())])?;
    if let Some(goal) = goal {
        let radius = (tracker.reach_radius * frame.scale).round() as i32;
        chart.draw_series([Circle::new(goal, radius, GOAL.stroke_width(2))])?;
        chart.draw_series([Cross::new(goal, 8, GOAL.stroke_width(3))])?;
    }
    chart.draw_series([Circle::new(end, 5, TRAJECTORY.filled())])?;
    if collided {
        chart.draw_series([Cross::new(end, 12, GOAL.stroke_width(4))])?;
    }
    root.present()?;
    Ok(())
}

fn encode_png(rgb: &[u8], w: u32, h: u32) -> Result<Vec<u8>, png::EncodingError> {
    let mut out = Vec::new();
    let mut encoder = png::Encoder::new(&mut out, w, h);
    encoder.set_color(png::ColorType::Rgb);
    encoder.set_depth(png::BitDepth::Eight);
    let mut writer = encoder.write_header()?;
    writer.write_image_data(rgb)?;
    writer.finish()?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        options: Options,
    }

    fn options(args: &[&str]) -> Result<Options, clap::Error> {
        let argv = std::iter::once("demo").chain(args.iter().copied());
        Cli::try_parse_from(argv).map(|c| c.options)
    }

    fn corridor(args: &[&str]) -> Setup {
        Setup::resolve(&options(args).unwrap()).unwrap()
    }

    #[test]
    fn the_goal_comes_from_the_command_line_or_the_built_in_corridor() {
        assert_eq!(corridor(&[]).goal, Some(BUILT_IN_GOAL));
        assert_eq!(corridor(&["--no-goal"]).goal, None);
        let goal = corridor(&["--goal", "8", "-0.5"]).goal.unwrap();
        assert_eq!((goal.x, goal.y), (8.0, -0.5));
        assert!(options(&["--goal", "8", "nan"]).is_err());
        assert!(options(&["--goal", "1", "2", "--no-goal"]).is_err());
        assert!(options(&["--timeout", "0"]).is_err());
        assert!(options(&["--gcs", "carrier-pigeon"]).is_err());

        let file = format!(
            "{}/../sim-hil/scenarios/two_rooms.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        let no_goal = Setup::resolve(&options(&["--scenario", &file]).unwrap());
        let Err(e) = no_goal else {
            panic!("a scenario file needs --goal or --no-goal")
        };
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("two_rooms.toml") && e.to_string().contains("--goal"));
        let setup = corridor(&["--scenario", &file, "--goal", "8", "0"]);
        assert_eq!(setup.scenario.name, "two rooms");
    }

    #[test]
    fn a_missing_scenario_file_is_a_usage_error_naming_it() {
        let e = Setup::resolve(&options(&["--scenario", "/nowhere/x.toml"]).unwrap())
            .err()
            .unwrap();
        assert_eq!(e.exit_code(), 2);
        assert!(e.to_string().contains("/nowhere/x.toml"), "{e}");
    }

    #[test]
    fn the_daemon_config_is_sim_toml_with_the_run_s_wires() {
        let setup = corridor(&[]);
        let at = |port| SocketAddr::from((Ipv4Addr::LOCALHOST, port));
        let wires = Wires {
            bus: Bus::Udp {
                daemon: at(4000),
                sim: at(4001),
            },
            feed_sim: at(4002),
            feed_daemon: at(4003),
        };
        let socket = Path::new("/tmp/x/serpd.sock");
        let c = daemon_config(&setup, &wires, "udpout:127.0.0.1:9999", socket).unwrap();
        let BaseConfig::Agilex { bus, .. } = &c.base else {
            panic!("{:?}", c.base)
        };
        assert_eq!(bus, "udp://127.0.0.1:4000,127.0.0.1:4001");
        assert_eq!(wires.sim_bus(), "udp://127.0.0.1:4001,127.0.0.1:4000");
        assert_eq!(wires.sim_feed(), "udp://127.0.0.1:4002,127.0.0.1:4003");
        assert_eq!(c.perception.listen, at(4003));
        assert_eq!(c.operator.link, "udpout:127.0.0.1:9999");
        assert_eq!(c.operator.fs_gcs_timeout, 0.0);
        assert!(c.safety.arm_at_start);
        assert_eq!(c.control_socket, socket);
        let sim = Config::parse(SIM_CONFIG, "sim.toml").unwrap();
        assert_eq!(
            c.vehicle, sim.vehicle,
            "the corridor's Hunter 2.0 is sim.toml's"
        );
        assert_eq!(c.map, sim.map, "sim.toml's map already covers the corridor");
        let far = covering(
            sim.map,
            &setup.scenario,
            Some(Goal {
                x: 40.0,
                y: -15.0,
                yaw: None,
            }),
        );
        assert_eq!((far.origin, far.size), ([-5.0, -17.0], [47.0, 27.0]));
    }

    #[test]
    fn clearance_is_the_gap_between_footprint_and_walls() {
        let setup = corridor(&[]);
        let mut clearance = Clearance::new(&setup.scenario).unwrap();
        // Mid-corridor, heading +x, before the box at x = 6 m: the side walls are nearest.
        clearance.update(0.0, Pose::new(2.0, 0.0, 0.0));
        let side = 1.2 - 0.5 * setup.scenario.profile.width;
        assert!((clearance.min - side).abs() < 1e-9, "{}", clearance.min);
        clearance.update(0.1, Pose::new(4.5, 0.0, 0.0));
        assert!(clearance.min < side, "the box is nearer: {}", clearance.min);
        clearance.update(0.2, Pose::new(2.0, 1.0, 0.0));
        assert_eq!(clearance.min, 0.0, "through the wall");
    }

    #[test]
    fn the_cloud_keeps_one_point_per_cell_in_the_world_frame_and_is_bounded() {
        let feed = Feed::default();
        let mut cloud = Cloud::default();
        {
            let mut s = feed.lock();
            s.perception.seq = 1;
            s.perception.pose = Some(Pose::new(1.0, 2.0, std::f64::consts::FRAC_PI_2));
            s.perception.points = vec![[1.0, 0.0], [1.01, 0.0], [0.0, 1.0]];
        }
        cloud.absorb(&feed);
        cloud.absorb(&feed);
        let mut points: Vec<_> = cloud.points().collect();
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        assert_eq!(points.len(), 2, "{points:?}");
        assert!((points[0].0 - 0.0).abs() < 1e-9 && (points[0].1 - 2.0).abs() < 1e-9);
        assert!((points[1].0 - 1.0).abs() < 1e-9 && (points[1].1 - 3.0).abs() < 1e-9);
        {
            let mut s = feed.lock();
            s.perception.seq = 2;
            s.perception.points = (0..30_000).map(|i| [i as f32 * 0.1, 0.0]).collect();
        }
        cloud.absorb(&feed);
        assert_eq!(cloud.cells.len(), MAX_CLOUD);
    }

    #[test]
    fn the_plot_is_a_png_sized_to_the_run() {
        let setup = corridor(&[]);
        let mut tracker = Tracker::new(&setup, 0.3).unwrap();
        tracker.trajectory = (0..150).map(|i| (1.0 + 0.1 * f64::from(i), 0.0)).collect();
        tracker.cloud.cells = (0..400).map(|i| (i, 24)).collect();
        let png = plot(&tracker, false).unwrap();
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"));
        let frame = Frame::around([(0.0, -1.0), (20.0, 1.0)].into_iter());
        assert_eq!(frame.pixels(), (1600, 291));
    }
}
