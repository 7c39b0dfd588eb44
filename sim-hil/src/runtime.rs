//! The simulator's real-time loop: the vehicle with its AgileX firmware on a CAN transport,
//! the world with its scripted events, the lidar and the perception feed.
//!
//! Each tick (default 200 Hz): host frames are fed to the firmware, the vehicle moves towards
//! the firmware's setpoint, due events change the world, due feedback frames go out on the bus;
//! at the lidar's rate a scan goes out on the perception feed. Ground truth is printed on
//! stdout as one JSON line per `state_period`. Operator-style injections arrive as lines on
//! stdin: `estop on|off`, `rc on|off`, `quit`.

use crate::firmware::Firmware;
use crate::lidar::{Lidar, Scan};
use crate::scenario::{EventQueue, Scenario};
use crate::vehicle::Vehicle;
use crate::world::World;
use nalgebra::Vector2;
use serde::Serialize;
use serp_core::footprint::Footprint;
use serp_hal::agilex::{self, Message};
use serp_hal::can::{self, CanFrame, CanId, CanTransport};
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

/// How to run the simulator.
#[derive(Clone, Debug)]
pub struct Options {
    /// CAN transport spec: `vcan0`, `can0` or `udp://LOCAL,REMOTE`.
    pub bus: String,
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
    /// The perception feed socket could not be opened.
    Feed(String),
    /// The scenario's vehicle or lidar is unusable.
    Setup(String),
}

impl fmt::Display for SimError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SimError::Bus(e) => write!(f, "CAN bus: {e}"),
            SimError::Feed(e) => write!(f, "perception feed: {e}"),
            SimError::Setup(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for SimError {}

/// One ground-truth line on stdout.
#[derive(Serialize)]
struct State<'a> {
    t: f64,
    pose: [f64; 3],
    speed: f64,
    steer: f64,
    odometry: [f64; 2],
    mode: &'a str,
    estop: bool,
    errors: u16,
    collided: bool,
}

/// Injections from stdin.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Command {
    EStop(bool),
    Rc(bool),
    Quit,
}

/// Everything that changes while the simulation runs.
struct Sim {
    vehicle: Vehicle,
    firmware: Firmware,
    world: World,
    events: EventQueue,
    lidar: Lidar,
    scan: Scan,
    points: Vec<Vector2<f64>>,
    footprint: Footprint,
    estop: bool,
    collided: bool,
    outbox: Vec<Message>,
}

/// Runs `scenario` until `duration`, `quit` on stdin, or a transport failure.
pub async fn run(scenario: Scenario, options: Options) -> Result<(), SimError> {
    let bus = Arc::new(
        can::open(&options.bus)
            .await
            .map_err(|e| SimError::Bus(e.to_string()))?,
    );
    let feed = open_feed(options.feed).await?;
    let mut sim = Sim::new(scenario)?;
    info!(bus = %bus.name(), rate = options.rate, "simulator running");
    let (host_tx, mut host_rx) = mpsc::channel(4096);
    tokio::spawn(receive_host(bus.clone(), host_tx));
    let (cmd_tx, mut cmd_rx) = mpsc::channel(16);
    if options.stdin_commands {
        tokio::spawn(read_commands(cmd_tx));
    }
    let dt = 1.0 / options.rate;
    let mut tick = interval(Duration::from_secs_f64(dt));
    tick.set_missed_tick_behavior(MissedTickBehavior::Burst);
    let (mut now, mut next_state, mut next_scan) = (0.0, 0.0, 0.0);
    let started = Instant::now();
    let mut datagram = Vec::new();
    let mut perception = Perception::default();
    loop {
        tick.tick().await;
        while let Ok(message) = host_rx.try_recv() {
            sim.firmware.on_message(now, &message);
        }
        while let Ok(command) = cmd_rx.try_recv() {
            if command == Command::Quit {
                info!("quit requested");
                return Ok(());
            }
            sim.inject(command);
        }
        sim.advance(now, dt);
        send_feedback(&*bus, &sim.outbox).await?;
        if now + 1e-9 >= next_scan {
            next_scan += sim.lidar.config().period();
            if let Some((socket, to)) = &feed {
                sim.perceive(now, &mut perception);
                send_scan(socket, *to, &perception, &mut datagram).await;
            }
        }
        if now + 1e-9 >= next_state {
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

impl Sim {
    fn new(s: Scenario) -> Result<Self, SimError> {
        let footprint = s
            .profile
            .footprint()
            .map_err(|e| SimError::Setup(e.to_string()))?;
        let lidar = Lidar::new(s.lidar).map_err(|e| SimError::Setup(e.to_string()))?;
        Ok(Sim {
            vehicle: Vehicle::new(s.profile, s.start),
            firmware: Firmware::new(s.profile.track),
            events: s.event_queue(),
            world: s.world,
            scan: lidar.new_scan(),
            lidar,
            points: Vec::new(),
            footprint,
            estop: false,
            collided: false,
            outbox: Vec::new(),
        })
    }

    fn inject(&mut self, command: Command) {
        info!(?command, "injected");
        match command {
            Command::EStop(on) => {
                self.estop = on;
                self.firmware.set_estop(on);
            }
            Command::Rc(on) => self.firmware.set_rc_takeover(on),
            Command::Quit => {}
        }
    }

    /// One tick of physics, events, collision and feedback.
    fn advance(&mut self, now: f64, dt: f64) {
        let kinematics = self.vehicle.profile().kinematics;
        let setpoint = self.firmware.setpoint(now, kinematics);
        self.vehicle.step(setpoint, dt);
        for applied in self.events.apply_due(now, &mut self.world) {
            info!(event = %applied, "scenario event");
        }
        let hit = self
            .world
            .collides_footprint(&self.footprint, self.vehicle.pose());
        if hit && !self.collided {
            warn!(pose = ?self.vehicle.pose(), "collision");
        }
        self.collided = hit;
        self.outbox.clear();
        self.firmware
            .due_feedback(now, &self.vehicle, &mut self.outbox);
    }

    /// A scan and the objects in view, as the perception feed carries them.
    fn perceive(&mut self, now: f64, out: &mut Perception) {
        let pose = self.vehicle.pose();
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

    fn print_state(&self, now: f64) {
        let pose = self.vehicle.pose();
        let actual = self.vehicle.actual();
        let mode = format!("{:?}", self.firmware.mode());
        let state = State {
            t: now,
            pose: [pose.x, pose.y, pose.theta],
            speed: actual.v,
            steer: actual.steer,
            odometry: self.vehicle.odometry(),
            mode: &mode,
            estop: self.estop,
            errors: self.firmware.errors(),
            collided: self.collided,
        };
        if let Ok(line) = serde_json::to_string(&state) {
            println!("{line}");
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

async fn open_feed(
    feed: Option<(SocketAddr, SocketAddr)>,
) -> Result<Option<(UdpSocket, SocketAddr)>, SimError> {
    let Some((local, remote)) = feed else {
        return Ok(None);
    };
    let socket = UdpSocket::bind(local)
        .await
        .map_err(|e| SimError::Feed(format!("cannot bind {local}: {e}")))?;
    Ok(Some((socket, remote)))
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

async fn send_scan(socket: &UdpSocket, to: SocketAddr, p: &Perception, buf: &mut Vec<u8>) {
    if let Err(e) = p.encode(buf) {
        warn!(error = %e, "scan not encodable");
        return;
    }
    if let Err(e) = socket.send_to(buf, to).await {
        warn!(error = %e, %to, "perception feed send failed");
    }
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
    match line {
        "estop on" => Some(Command::EStop(true)),
        "estop off" => Some(Command::EStop(false)),
        "rc on" => Some(Command::Rc(true)),
        "rc off" => Some(Command::Rc(false)),
        "quit" => Some(Command::Quit),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_parse_and_names_are_cut_at_the_limit() {
        assert_eq!(parse_command("estop on"), Some(Command::EStop(true)));
        assert_eq!(parse_command("rc off"), Some(Command::Rc(false)));
        assert_eq!(parse_command("launch"), None);
        let long = "é".repeat(40);
        let cut = short_name(&long);
        assert_eq!(cut.chars().count(), 16, "16 two-byte chars fit in 32 bytes");
    }
}
