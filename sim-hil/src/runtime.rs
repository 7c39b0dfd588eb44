//! The simulator's real-time loop: a plant — the vehicle behind its AgileX firmware on a CAN
//! transport, or behind an emulated ArduPilot Rover on a MAVLink link — in the world with its
//! scripted events, the lidar and the perception feed.
//!
//! Each tick (default 200 Hz): the host's messages are handed to the plant's firmware, the
//! vehicle moves towards the firmware's setpoint and the feedback due goes out on the plant's
//! link; due events change the world and the body is checked for collisions. At the lidar's
//! rate a scan goes out on the perception feed. Ground truth is printed on stdout as one JSON
//! line per `state_period`: `t` [s], `pose` [m, m, rad], `speed` [m/s], `steer` (centre angle
//! [rad] or yaw rate [rad/s]), `odometry` (left, right wheel travel [m]), `collided`, `estop`,
//! and the plant's own fields —
//!
//! - AgileX: `mode` (the firmware's control mode, e.g. `"Standby"`, `"Can"`) and `errors`
//!   (0x211 error bits);
//! - Rover: `mode` (`"MANUAL"`, `"HOLD"`, `"GUIDED"`), `armed`, `targets` (GUIDED targets
//!   obeyed, refused) and `guid_timeouts`.
//!
//! Operator-style injections arrive as lines on stdin: `estop on|off`, `rc on|off`, `quit`.
//! On the AgileX base they press/release the physical E-stop and start/end an RC takeover.
//! On the Rover, `rc on` is the pilot flipping the mode switch to MANUAL and `rc off` back to
//! GUIDED. ArduPilot has no E-stop frame — the emergency stop of a Rover is a disarm: `estop
//! on` disarms it and refuses arming while held, `estop off` allows arming again (the rover
//! stays disarmed until armed).

use crate::ardupilot::{self, ArduRover};
use crate::firmware::Firmware;
use crate::lidar::{Lidar, Scan};
use crate::scenario::{EventQueue, Scenario};
use crate::vehicle::Vehicle;
use crate::world::World;
use mavlink::dialects::ardupilotmega::MavMessage;
use nalgebra::Vector2;
use serde::Serialize;
use serp_core::footprint::Footprint;
use serp_hal::agilex::{self, Message};
use serp_hal::can::{self, AnyTransport, CanFrame, CanId, CanTransport};
use serp_hal::perception::{self, Perception};
use std::fmt;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::io::{AsyncBufReadExt, BufReader};
use tokio::net::UdpSocket;
use tokio::sync::mpsc;
use tokio::time::{Instant, MissedTickBehavior, interval};
use tracing::{info, warn};

/// Slack for deadline comparisons [s]: periods accumulate rounding error.
const EPS: f64 = 1e-9;

/// The vehicle's link to the host, which also chooses its firmware.
#[derive(Clone, Debug, PartialEq)]
pub enum Link {
    /// AgileX firmware on a CAN transport: `vcan0`, `can0` or `udp://LOCAL,REMOTE`.
    Can(String),
    /// ArduPilot Rover on a MAVLink connection string, e.g. `udpin:127.0.0.1:14560`.
    Mavlink(String),
}

/// How to run the simulator.
#[derive(Clone, Debug)]
pub struct Options {
    /// The link to the host, and with it the firmware.
    pub link: Link,
    /// Perception feed: send scans from LOCAL to REMOTE, if set.
    pub feed: Option<(SocketAddr, SocketAddr)>,
    /// Simulation rate [Hz] (≥ 100).
    pub rate: f64,
    /// Stop after this much simulated time [s], if set.
    pub duration: Option<f64>,
    /// Period of the ground-truth lines on stdout [s].
    pub state_period: f64,
    /// Read `estop`/`rc`/`quit` commands from stdin.
    pub stdin_commands: bool,
}

/// Why the simulator stopped with an error.
#[derive(Debug)]
pub enum SimError {
    /// The CAN transport could not be opened or failed.
    Bus(String),
    /// The MAVLink connection could not be opened or failed.
    Mavlink(String),
    /// The perception feed socket could not be opened.
    Feed(String),
    /// The scenario's vehicle or lidar is unusable.
    Setup(String),
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::Bus(e) => write!(f, "CAN bus: {e}"),
            SimError::Mavlink(e) => write!(f, "MAVLink: {e}"),
            SimError::Feed(e) => write!(f, "perception feed: {e}"),
            SimError::Setup(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SimError {}

/// One ground-truth line on stdout.
#[derive(Serialize)]
struct State<P> {
    t: f64,
    pose: [f64; 3],
    speed: f64,
    steer: f64,
    odometry: [f64; 2],
    collided: bool,
    #[serde(flatten)]
    plant: P,
}

/// What the operator does to the vehicle.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Injection {
    EStop(bool),
    Rc(bool),
}

/// A line from stdin.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Command {
    Inject(Injection),
    Quit,
}

/// The vehicle behind its firmware, on its link to the host: what the tick loop drives.
trait Plant {
    /// The plant's own fields of a ground-truth line.
    type State: Serialize;

    /// Where the host reaches the plant, for the log.
    fn link_name(&self) -> String;

    /// The simulated vehicle.
    fn vehicle(&self) -> &Vehicle;

    /// One tick: the host's messages received since the last one, a step of `dt` [s] ending
    /// at `now` [s], then the feedback due goes out.
    async fn tick(&mut self, now: f64, dt: f64) -> Result<(), SimError>;

    /// Applies an operator injection.
    fn inject(&mut self, injection: Injection);

    /// The plant's fields of the ground-truth line.
    fn state(&self) -> Self::State;
}

/// Everything that changes while the simulation runs, around the plant.
struct Sim<P> {
    plant: P,
    world: World,
    events: EventQueue,
    lidar: Lidar,
    scan: Scan,
    points: Vec<Vector2<f64>>,
    footprint: Footprint,
    collided: bool,
}

/// The perception feed's socket, destination and reused buffers.
struct Feed {
    socket: UdpSocket,
    to: SocketAddr,
    message: Perception,
    datagram: Vec<u8>,
}

/// Runs `scenario` until `duration`, `quit` on stdin, or a link failure.
pub async fn run(scenario: Scenario, options: Options) -> Result<(), SimError> {
    match &options.link {
        Link::Can(spec) => {
            let plant = AgileX::open(spec, &scenario).await?;
            run_plant(plant, scenario, &options).await
        }
        Link::Mavlink(address) => {
            let plant = Rover::open(address, &scenario).await?;
            run_plant(plant, scenario, &options).await
        }
    }
}

/// The tick loop around `plant`.
async fn run_plant<P: Plant>(
    plant: P,
    scenario: Scenario,
    options: &Options,
) -> Result<(), SimError> {
    let mut feed = open_feed(options.feed).await?;
    let mut sim = Sim::new(plant, scenario)?;
    info!(link = %sim.plant.link_name(), rate = options.rate, "simulator running");
    let (cmd_tx, mut cmd_rx) = mpsc::channel(16);
    if options.stdin_commands {
        tokio::spawn(read_commands(cmd_tx));
    }
    let dt = 1.0 / options.rate;
    let mut tick = interval(Duration::from_secs_f64(dt));
    tick.set_missed_tick_behavior(MissedTickBehavior::Burst);
    let (mut now, mut next_state, mut next_scan) = (0.0, 0.0, 0.0);
    let started = Instant::now();
    loop {
        tick.tick().await;
        while let Ok(command) = cmd_rx.try_recv() {
            match command {
                Command::Inject(injection) => sim.inject(injection),
                Command::Quit => {
                    info!("quit requested");
                    return Ok(());
                }
            }
        }
        sim.advance(now, dt).await?;
        if now + EPS >= next_scan {
            next_scan += sim.lidar.config().period();
            if let Some(feed) = &mut feed {
                sim.perceive(now, &mut feed.message);
                feed.send().await;
            }
        }
        if now + EPS >= next_state {
            next_state += options.state_period;
            sim.print_state(now);
        }
        now += dt;
        if options.duration.is_some_and(|d| now > d) {
            info!(wall_s = started.elapsed().as_secs_f64(), "duration reached");
            return Ok(());
        }
    }
}

impl<P: Plant> Sim<P> {
    fn new(plant: P, s: Scenario) -> Result<Self, SimError> {
        let footprint = plant
            .vehicle()
            .profile()
            .footprint()
            .map_err(|e| SimError::Setup(e.to_string()))?;
        let lidar = Lidar::new(s.lidar).map_err(|e| SimError::Setup(e.to_string()))?;
        Ok(Sim {
            plant,
            events: s.event_queue(),
            world: s.world,
            scan: lidar.new_scan(),
            lidar,
            points: Vec::new(),
            footprint,
            collided: false,
        })
    }

    fn inject(&mut self, injection: Injection) {
        info!(?injection, "injected");
        self.plant.inject(injection);
    }

    /// One tick of the plant, events and collision.
    async fn advance(&mut self, now: f64, dt: f64) -> Result<(), SimError> {
        self.plant.tick(now, dt).await?;
        for applied in self.events.apply_due(now, &mut self.world) {
            info!(event = %applied, "scenario event");
        }
        let pose = self.plant.vehicle().pose();
        let hit = self.world.collides_footprint(&self.footprint, pose);
        if hit && !self.collided {
            warn!(?pose, "collision");
        }
        self.collided = hit;
        Ok(())
    }

    /// A scan and the objects in view, as the perception feed carries them.
    fn perceive(&mut self, now: f64, out: &mut Perception) {
        let pose = self.plant.vehicle().pose();
        self.lidar.scan(&self.world, pose, &mut self.scan);
        self.lidar.points(&self.scan, &mut self.points);
        out.seq = out.seq.wrapping_add(1);
        out.stamp_us = (now * 1e6) as u64;
        out.pose = Some(pose);
        out.points.clear();
        let keep = self.points.len().min(perception::MAX_POINTS);
        out.points
            .extend(self.points[..keep].iter().map(|p| [p.x as f32, p.y as f32]));
        out.objects.clear();
        let range = self.lidar.config().range_max;
        let fov = self.lidar.config().fov;
        for seen in self
            .world
            .visible_objects(pose, range, fov)
            .take(perception::MAX_OBJECTS)
        {
            let (s, c) = seen.bearing.sin_cos();
            out.objects.push(perception::Object {
                id: short_name(&seen.object.id),
                tag: short_name(&seen.object.tag),
                at: [(seen.range * c) as f32, (seen.range * s) as f32],
            });
        }
    }

    /// The ground truth at `now` [s].
    fn state(&self, now: f64) -> State<P::State> {
        let vehicle = self.plant.vehicle();
        let pose = vehicle.pose();
        let actual = vehicle.actual();
        State {
            t: now,
            pose: [pose.x, pose.y, pose.theta],
            speed: actual.v,
            steer: actual.steer,
            odometry: vehicle.odometry(),
            collided: self.collided,
            plant: self.plant.state(),
        }
    }

    fn print_state(&self, now: f64) {
        if let Ok(line) = serde_json::to_string(&self.state(now)) {
            println!("{line}");
        }
    }
}

/// The AgileX firmware driving the vehicle, on a CAN transport.
struct AgileX {
    vehicle: Vehicle,
    firmware: Firmware,
    bus: Arc<AnyTransport>,
    host: mpsc::Receiver<Message>,
    outbox: Vec<Message>,
    estop: bool,
}

/// The AgileX plant's fields of a ground-truth line.
#[derive(Serialize)]
struct AgileXState {
    mode: String,
    estop: bool,
    errors: u16,
}

impl AgileX {
    /// Opens the CAN transport `spec` and boots the firmware with the scenario's vehicle.
    async fn open(spec: &str, s: &Scenario) -> Result<Self, SimError> {
        let bus = can::open(spec)
            .await
            .map_err(|e| SimError::Bus(e.to_string()))?;
        let bus = Arc::new(bus);
        let (host_tx, host) = mpsc::channel(4096);
        tokio::spawn(receive_host(bus.clone(), host_tx));
        Ok(AgileX {
            vehicle: Vehicle::new(s.profile, s.start),
            firmware: Firmware::new(s.profile.track),
            bus,
            host,
            outbox: Vec::new(),
            estop: false,
        })
    }
}

impl Plant for AgileX {
    type State = AgileXState;

    fn link_name(&self) -> String {
        format!("CAN {}", self.bus.name())
    }

    fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    async fn tick(&mut self, now: f64, dt: f64) -> Result<(), SimError> {
        while let Ok(message) = self.host.try_recv() {
            self.firmware.on_message(now, &message);
        }
        let kinematics = self.vehicle.profile().kinematics;
        let setpoint = self.firmware.setpoint(now, kinematics);
        self.vehicle.step(setpoint, dt);
        self.outbox.clear();
        self.firmware
            .due_feedback(now, &self.vehicle, &mut self.outbox);
        send_feedback(&*self.bus, &self.outbox).await
    }

    fn inject(&mut self, injection: Injection) {
        match injection {
            Injection::EStop(on) => {
                self.estop = on;
                self.firmware.set_estop(on);
            }
            Injection::Rc(on) => self.firmware.set_rc_takeover(on),
        }
    }

    fn state(&self) -> AgileXState {
        AgileXState {
            mode: format!("{:?}", self.firmware.mode()),
            estop: self.estop,
            errors: self.firmware.errors(),
        }
    }
}

/// The emulated ArduPilot Rover (with its vehicle), on a MAVLink link.
struct Rover {
    rover: ArduRover,
    link: ardupilot::Link,
    address: String,
    host: mpsc::Receiver<MavMessage>,
    outbox: Vec<MavMessage>,
}

/// The Rover plant's fields of a ground-truth line.
#[derive(Serialize)]
struct RoverState {
    mode: &'static str,
    armed: bool,
    estop: bool,
    targets: [u64; 2],
    guid_timeouts: u64,
}

impl Rover {
    /// Opens the MAVLink connection string `address` with a disarmed rover in MANUAL.
    async fn open(address: &str, s: &Scenario) -> Result<Self, SimError> {
        let link = ardupilot::connect(address)
            .await
            .map_err(|e| SimError::Mavlink(format!("cannot open {address}: {e}")))?;
        let (host_tx, host) = mpsc::channel(256);
        tokio::spawn(receive_mavlink(link.clone(), host_tx));
        Ok(Rover {
            rover: ArduRover::new(s.profile, s.start),
            link,
            address: address.to_owned(),
            host,
            outbox: Vec::new(),
        })
    }
}

impl Plant for Rover {
    type State = RoverState;

    fn link_name(&self) -> String {
        format!("MAVLink {}", self.address)
    }

    fn vehicle(&self) -> &Vehicle {
        self.rover.vehicle()
    }

    async fn tick(&mut self, now: f64, dt: f64) -> Result<(), SimError> {
        while let Ok(message) = self.host.try_recv() {
            self.rover.on_message(now, &message, &mut self.outbox);
        }
        self.rover.step(now, dt);
        self.rover.due_messages(now, &mut self.outbox);
        let delivered = ardupilot::send_all(&self.link, &self.outbox)
            .await
            .map_err(|e| SimError::Mavlink(e.to_string()))?;
        if !delivered {
            self.rover.resend_heartbeat();
        }
        self.outbox.clear();
        Ok(())
    }

    fn inject(&mut self, injection: Injection) {
        match injection {
            Injection::EStop(on) => self.rover.emergency_stop(on),
            Injection::Rc(true) => self.rover.pilot_takeover(),
            Injection::Rc(false) => self.rover.pilot_release(),
        }
    }

    fn state(&self) -> RoverState {
        let r = &self.rover;
        RoverState {
            mode: r.mode_name(),
            armed: r.armed(),
            estop: r.emergency_stop_held(),
            targets: [r.targets_accepted(), r.targets_refused()],
            guid_timeouts: r.guid_timeouts(),
        }
    }
}

/// An id or tag cut to the feed's name limit (at a character boundary).
fn short_name(s: &str) -> heapless::String<{ perception::MAX_NAME }> {
    let mut out = heapless::String::new();
    for ch in s.chars() {
        if out.push(ch).is_err() {
            break;
        }
    }
    out
}

async fn open_feed(feed: Option<(SocketAddr, SocketAddr)>) -> Result<Option<Feed>, SimError> {
    let Some((local, to)) = feed else {
        return Ok(None);
    };
    let socket = UdpSocket::bind(local)
        .await
        .map_err(|e| SimError::Feed(format!("cannot bind {local}: {e}")))?;
    Ok(Some(Feed {
        socket,
        to,
        message: Perception::default(),
        datagram: Vec::new(),
    }))
}

impl Feed {
    /// Sends the current message; failures are logged, not fatal.
    async fn send(&mut self) {
        if let Err(e) = self.message.encode(&mut self.datagram) {
            warn!(error = %e, "scan not encodable");
            return;
        }
        if let Err(e) = self.socket.send_to(&self.datagram, self.to).await {
            warn!(error = %e, to = %self.to, "perception feed send failed");
        }
    }
}

/// Decodes host frames into firmware messages; unknown or malformed frames are skipped.
async fn receive_host<T: CanTransport>(bus: Arc<T>, out: mpsc::Sender<Message>) {
    loop {
        let frame = match bus.recv().await {
            Ok(frame) => frame,
            Err(e) => {
                warn!(error = %e, "CAN receive failed; the firmware hears nothing more");
                return;
            }
        };
        let CanId::Standard(id) = frame.id() else {
            continue;
        };
        match agilex::decode(id, frame.data()) {
            Ok(message) => {
                if out.send(message).await.is_err() {
                    return;
                }
            }
            Err(e) => warn!(error = %e, "malformed AgileX frame from the host"),
        }
    }
}

/// Forwards the host's MAVLink messages to the rover until the link fails.
async fn receive_mavlink(link: ardupilot::Link, out: mpsc::Sender<MavMessage>) {
    loop {
        match ardupilot::receive_message(&link).await {
            Ok(message) => {
                if out.send(message).await.is_err() {
                    return;
                }
            }
            Err(e) => {
                warn!(error = %e, "MAVLink receive failed; the autopilot hears nothing more");
                return;
            }
        }
    }
}

async fn send_feedback<T: CanTransport>(bus: &T, outbox: &[Message]) -> Result<(), SimError> {
    let mut frames: heapless::Vec<CanFrame, 4> = heapless::Vec::new();
    for message in outbox {
        let f = agilex::encode(message);
        let frame = CanId::standard(f.id)
            .and_then(|id| CanFrame::new(id, f.payload()))
            .map_err(|e| SimError::Bus(e.to_string()))?;
        if frames.push(frame).is_err() {
            warn!("more feedback frames due in one tick than expected; extra dropped");
        }
    }
    if frames.is_empty() {
        return Ok(());
    }
    bus.send_batch(&frames)
        .await
        .map_err(|e| SimError::Bus(e.to_string()))
}

/// Reads injection commands from stdin until it closes.
async fn read_commands(out: mpsc::Sender<Command>) {
    let mut lines = BufReader::new(tokio::io::stdin()).lines();
    while let Ok(Some(line)) = lines.next_line().await {
        match parse_command(line.trim()) {
            Some(command) => {
                if out.send(command).await.is_err() {
                    return;
                }
            }
            None if line.trim().is_empty() => {}
            None => warn!(%line, "unknown command (estop on|off, rc on|off, quit)"),
        }
    }
}

fn parse_command(line: &str) -> Option<Command> {
    let inject = |i| Some(Command::Inject(i));
    match line {
        "estop on" => inject(Injection::EStop(true)),
        "estop off" => inject(Injection::EStop(false)),
        "rc on" => inject(Injection::Rc(true)),
        "rc off" => inject(Injection::Rc(false)),
        "quit" => Some(Command::Quit),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_parse_and_names_are_cut_at_the_limit() {
        assert_eq!(
            parse_command("estop on"),
            Some(Command::Inject(Injection::EStop(true)))
        );
        assert_eq!(
            parse_command("rc off"),
            Some(Command::Inject(Injection::Rc(false)))
        );
        assert_eq!(parse_command("quit"), Some(Command::Quit));
        assert_eq!(parse_command("launch"), None);
        let long = "é".repeat(40);
        let cut = short_name(&long);
        assert_eq!(cut.chars().count(), 16, "16 two-byte chars fit in 32 bytes");
    }

    #[tokio::test]
    async fn rover_injections_flip_the_mode_switch_and_the_estop_disarms() {
        let text = "name = \"t\"\n[robot]\nprofile = \"hunter2\"\nstart = [1.0, 2.0, 0.5]\n";
        let scenario = Scenario::from_toml(text, "t.toml").expect("valid");
        let plant = Rover::open("udpin:127.0.0.1:0", &scenario)
            .await
            .expect("binds an ephemeral port");
        let mut sim = Sim::new(plant, scenario).expect("valid");
        let line = |sim: &Sim<Rover>| serde_json::to_value(sim.state(0.5)).expect("serialises");
        assert_eq!(line(&sim)["mode"], "MANUAL", "ArduPilot boots in MANUAL");
        sim.inject(Injection::Rc(false));
        assert_eq!(line(&sim)["mode"], "GUIDED", "the pilot hands back");
        sim.inject(Injection::Rc(true));
        assert_eq!(line(&sim)["mode"], "MANUAL", "the pilot takes over");
        sim.inject(Injection::EStop(true));
        let v = line(&sim);
        assert_eq!(
            (v["estop"].as_bool(), v["armed"].as_bool()),
            (Some(true), Some(false))
        );
        assert_eq!(v["pose"], serde_json::json!([1.0, 2.0, 0.5]));
        assert_eq!(v["targets"], serde_json::json!([0, 0]));
        sim.inject(Injection::EStop(false));
        assert_eq!(line(&sim)["estop"], false);
    }
}
