//! ArduPilot Rover as a companion computer sees it over MAVLink: enough of the firmware for
//! serp's MAVLink base driver and the SIL.
//!
//! - System 1, component 1; HEARTBEAT every [`HEARTBEAT_PERIOD`] (type GROUND_ROVER,
//!   autopilot ARDUPILOTMEGA, `custom_mode` = the Rover mode, SAFETY_ARMED while armed).
//! - MAV_CMD_SET_MESSAGE_INTERVAL streams LOCAL_POSITION_NED and ATTITUDE (others are
//!   DENIED); nothing streams until asked.
//! - Modes MANUAL (0), HOLD (4) and GUIDED (15) by MAV_CMD_DO_SET_MODE or SET_MODE; arming and
//!   disarming by MAV_CMD_COMPONENT_ARM_DISARM; every command is answered with COMMAND_ACK.
//! - SET_POSITION_TARGET_LOCAL_NED is obeyed **only** in GUIDED, armed, with an EKF origin,
//!   in MAV_FRAME_BODY_NED with type_mask 1511 (velocity + yaw rate); anything else is counted
//!   as refused and silently ignored, as ArduPilot does without an origin. (The real firmware
//!   takes more frames and masks; the emulator is strict so that driver mistakes show. It
//!   also keeps streaming LOCAL_POSITION_NED without an origin, which ArduPilot would not, so
//!   that the refusal can be tested on its own.)
//! - GUID_TIMEOUT: no accepted target for [`GUID_TIMEOUT`] → stop. Leaving GUIDED or
//!   disarming stops too; MANUAL and HOLD hold still (the sticks are centred).
//! - Injections stand for what happens on the vehicle's side: the pilot's mode switch
//!   ([`ArduRover::pilot_takeover`], [`ArduRover::pilot_release`]), a disarm, and the
//!   emergency stop ([`ArduRover::emergency_stop`]). ArduPilot has no E-stop message: the
//!   emergency stop of a Rover is a disarm, and arming is refused while it is held.
//! - The vehicle follows vx [m/s] and yaw rate: a bicycle steers δ = atan(ω·L/v), clamped to
//!   its limit (kept while v ≈ 0); a diff-drive takes ω directly.
//!
//! Frames: serp's world is x forward, y left, θ counter-clockwise; MAVLink's local frame is
//! north-east-down with yaw clockwise. The emulator reports north = x, east = −y, yaw = −θ.
//!
//! [`ArduRover`] is the pure state machine (time in, messages in and out); [`ArduRoverLink`]
//! runs one on a MAVLink connection string in real time.

use crate::vehicle::{Vehicle, VehicleProfile};
// SET_MODE is deprecated in MAVLink but still sent by GCSs (MAVProxy), so it is honoured.
#[allow(deprecated)]
use mavlink::dialects::ardupilotmega::{
    ATTITUDE_DATA, COMMAND_ACK_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    MavAutopilot, MavCmd, MavMessage, MavModeFlag, MavResult, MavState, MavType, SET_MODE_DATA,
    SET_POSITION_TARGET_LOCAL_NED_DATA,
};
use mavlink::error::MessageReadError;
use mavlink::{AsyncConnection, AsyncMavConnection, MavHeader};
use serp_core::kinematics::{Control, Kinematics, Pose};
use serp_hal::base::mavlink::{BODY_NED, VELOCITY_YAW_RATE_MASK};
use std::f64::consts::PI;
use std::io;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;
use tokio::task::JoinHandle;
use tokio::time::{Instant, MissedTickBehavior, interval, sleep};

/// Rover custom mode MANUAL.
pub const MANUAL: u32 = 0;
/// Rover custom mode HOLD.
pub const HOLD: u32 = 4;
/// Rover custom mode GUIDED.
pub const GUIDED: u32 = 15;
/// The emulated vehicle's MAVLink system id.
pub const SYSTEM_ID: u8 = 1;
/// The autopilot's component id (MAV_COMP_ID_AUTOPILOT1).
pub const COMPONENT_ID: u8 = 1;
/// Heartbeat period [s].
pub const HEARTBEAT_PERIOD: f64 = 1.0;
/// ArduPilot Rover's GUID_TIMEOUT [s]: a GUIDED target older than this stops the vehicle.
pub const GUID_TIMEOUT: f64 = 3.0;
/// Period at which [`ArduRoverLink`] integrates the vehicle (200 Hz).
pub const STEP_PERIOD: Duration = Duration::from_millis(5);
/// Below this speed [m/s] a bicycle keeps its steering angle (ω says nothing about δ).
const MIN_STEER_SPEED: f64 = 0.05;
/// Shortest stream interval honoured [s].
const MIN_INTERVAL: f64 = 0.005;
/// Largest integration step taken after a stall of the real-time loop [s].
const MAX_DT: f64 = 0.05;
/// Slack for deadline comparisons [s]: periods accumulate rounding error.
const EPS: f64 = 1e-9;
/// Consecutive read errors after which the link is given up.
const MAX_READ_ERRORS: u32 = 50;

/// A telemetry stream that SET_MESSAGE_INTERVAL can switch on.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Stream {
    id: u32,
    period: Option<f64>,
    next: f64,
}

/// The last accepted GUIDED target, serp's convention (yaw rate counter-clockwise).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Target {
    speed: f64,
    yaw_rate: f64,
    at: f64,
}

/// Emulated ArduPilot Rover firmware driving a simulated [`Vehicle`].
#[derive(Clone, Debug)]
pub struct ArduRover {
    vehicle: Vehicle,
    mode: u32,
    armed: bool,
    origin_set: bool,
    arming_allowed: bool,
    estop: bool,
    heartbeat_muted: bool,
    target: Option<Target>,
    steer: f64,
    streams: [Stream; 2],
    next_heartbeat: f64,
    accepted: u64,
    refused: u64,
    timeouts: u64,
}

impl ArduRover {
    /// A disarmed rover in MANUAL with an EKF origin, its vehicle at rest at `pose`.
    pub fn new(profile: VehicleProfile, pose: Pose) -> Self {
        let stream = |id| Stream {
            id,
            period: None,
            next: 0.0,
        };
        ArduRover {
            vehicle: Vehicle::new(profile, pose),
            mode: MANUAL,
            armed: false,
            origin_set: true,
            arming_allowed: true,
            estop: false,
            heartbeat_muted: false,
            target: None,
            steer: 0.0,
            streams: [stream(30), stream(32)],
            next_heartbeat: 0.0,
            accepted: 0,
            refused: 0,
            timeouts: 0,
        }
    }

    /// A Hunter 2.0 ([`VehicleProfile::hunter2`]) at the origin.
    pub fn hunter2() -> Self {
        ArduRover::new(VehicleProfile::hunter2(), Pose::default())
    }

    /// Handles one message received at `now` [s]; replies (COMMAND_ACK) go to `out`.
    /// Messages for another system or component are ignored.
    #[allow(deprecated)]
    pub fn on_message(&mut self, now: f64, message: &MavMessage, out: &mut Vec<MavMessage>) {
        match message {
            MavMessage::COMMAND_LONG(c) if addressed(c.target_system, c.target_component) => {
                let result = self.on_command(now, c);
                out.push(ack(c.command, result));
            }
            MavMessage::SET_MODE(m) if addressed(m.target_system, COMPONENT_ID) => {
                out.push(ack(MavCmd::MAV_CMD_DO_SET_MODE, self.on_set_mode(m)));
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(t) => self.on_target(now, t),
            _ => {}
        }
    }

    fn on_command(&mut self, now: f64, c: &COMMAND_LONG_DATA) -> MavResult {
        match c.command {
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL => self.set_interval(now, c.param1, c.param2),
            MavCmd::MAV_CMD_DO_SET_MODE => {
                let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits();
                if (c.param1 as u8) & custom == 0 {
                    return MavResult::MAV_RESULT_DENIED;
                }
                self.request_mode(c.param2)
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM => self.arm_disarm(c.param1),
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    #[allow(deprecated)]
    fn on_set_mode(&mut self, m: &SET_MODE_DATA) -> MavResult {
        if !m
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
        {
            return MavResult::MAV_RESULT_DENIED;
        }
        self.request_mode(m.custom_mode as f32)
    }

    /// Switches to a supported mode given as a float parameter.
    fn request_mode(&mut self, mode: f32) -> MavResult {
        match mode {
            m if m == MANUAL as f32 => self.set_mode(MANUAL),
            m if m == HOLD as f32 => self.set_mode(HOLD),
            m if m == GUIDED as f32 => self.set_mode(GUIDED),
            _ => return MavResult::MAV_RESULT_FAILED,
        }
        MavResult::MAV_RESULT_ACCEPTED
    }

    /// Every mode change drops the GUIDED target: entering GUIDED starts at rest.
    fn set_mode(&mut self, mode: u32) {
        self.mode = mode;
        self.target = None;
    }

    fn arm_disarm(&mut self, param1: f32) -> MavResult {
        if param1 == 1.0 && (!self.arming_allowed || self.estop) {
            return MavResult::MAV_RESULT_FAILED;
        }
        if param1 == 1.0 || param1 == 0.0 {
            self.armed = param1 == 1.0;
            self.target = None;
            return MavResult::MAV_RESULT_ACCEPTED;
        }
        MavResult::MAV_RESULT_DENIED
    }

    /// SET_MESSAGE_INTERVAL: `interval_us` −1 stops the stream, 0 restores the default
    /// (off here), > 0 sets the period; the first message goes out at once.
    fn set_interval(&mut self, now: f64, id: f32, interval_us: f32) -> MavResult {
        let Some(stream) = self.streams.iter_mut().find(|s| s.id as f32 == id) else {
            return MavResult::MAV_RESULT_DENIED;
        };
        stream.period =
            (interval_us > 0.0).then(|| (f64::from(interval_us) / 1e6).max(MIN_INTERVAL));
        stream.next = now;
        MavResult::MAV_RESULT_ACCEPTED
    }

    fn on_target(&mut self, now: f64, t: &SET_POSITION_TARGET_LOCAL_NED_DATA) {
        let obeyed = addressed(t.target_system, t.target_component)
            && self.mode == GUIDED
            && self.armed
            && self.origin_set
            && t.coordinate_frame == BODY_NED
            && t.type_mask.bits() == VELOCITY_YAW_RATE_MASK
            && t.vx.is_finite()
            && t.yaw_rate.is_finite();
        if !obeyed {
            self.refused += 1;
            return;
        }
        self.accepted += 1;
        self.target = Some(Target {
            speed: f64::from(t.vx),
            // MAVLink yaw rate is clockwise-positive.
            yaw_rate: -f64::from(t.yaw_rate),
            at: now,
        });
    }

    /// The actuator setpoint at `now`: the GUIDED target while fresh, zero otherwise (a
    /// stale target is dropped and counted as a GUID_TIMEOUT).
    pub fn setpoint(&mut self, now: f64) -> Control {
        if self.target.is_some_and(|t| now - t.at > GUID_TIMEOUT) {
            self.target = None;
            self.timeouts += 1;
        }
        let driving = self.mode == GUIDED && self.armed;
        let Some(target) = self.target.filter(|_| driving) else {
            return Control {
                v: 0.0,
                steer: self.steer_at_rest(),
            };
        };
        let steer = match self.vehicle.profile().kinematics {
            Kinematics::Bicycle { wheelbase } if target.speed.abs() >= MIN_STEER_SPEED => {
                let limit = self.vehicle.profile().max_steer;
                (target.yaw_rate * wheelbase / target.speed)
                    .atan()
                    .clamp(-limit, limit)
            }
            Kinematics::Bicycle { .. } => self.steer,
            Kinematics::DiffDrive => target.yaw_rate,
        };
        self.steer = steer;
        Control {
            v: target.speed,
            steer,
        }
    }

    /// Steering while stopped: a bicycle keeps its angle, a diff-drive stops turning.
    fn steer_at_rest(&self) -> f64 {
        match self.vehicle.profile().kinematics {
            Kinematics::Bicycle { .. } => self.steer,
            Kinematics::DiffDrive => 0.0,
        }
    }

    /// Integrates the vehicle over `dt` [s] ending at `now` [s].
    pub fn step(&mut self, now: f64, dt: f64) {
        let setpoint = self.setpoint(now);
        self.vehicle.step(setpoint, dt);
    }

    /// Appends the heartbeat and telemetry due at `now` [s] to `out`.
    pub fn due_messages(&mut self, now: f64, out: &mut Vec<MavMessage>) {
        if now + EPS >= self.next_heartbeat {
            self.next_heartbeat = next_due(self.next_heartbeat, now, HEARTBEAT_PERIOD);
            if !self.heartbeat_muted {
                out.push(self.heartbeat());
            }
        }
        for i in 0..self.streams.len() {
            let s = self.streams[i];
            let Some(period) = s.period.filter(|_| now + EPS >= s.next) else {
                continue;
            };
            self.streams[i].next = next_due(s.next, now, period);
            out.push(self.telemetry(s.id, now));
        }
    }

    /// Makes the heartbeat due again at once (the link had nowhere to send the last one).
    pub fn resend_heartbeat(&mut self) {
        self.next_heartbeat = 0.0;
    }

    /// The HEARTBEAT describing mode and arming state.
    pub fn heartbeat(&self) -> MavMessage {
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        base_mode.set(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED, self.armed);
        base_mode.set(
            MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED,
            self.mode == GUIDED,
        );
        base_mode.set(
            MavModeFlag::MAV_MODE_FLAG_MANUAL_INPUT_ENABLED,
            self.mode == MANUAL,
        );
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: self.mode,
            mavtype: MavType::MAV_TYPE_GROUND_ROVER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
            base_mode,
            system_status: if self.armed {
                MavState::MAV_STATE_ACTIVE
            } else {
                MavState::MAV_STATE_STANDBY
            },
            mavlink_version: 3,
        })
    }

    fn telemetry(&self, id: u32, now: f64) -> MavMessage {
        let time_boot_ms = (now * 1e3) as u32;
        let pose = self.vehicle.pose();
        let v = self.vehicle.actual().v;
        if id == 30 {
            return MavMessage::ATTITUDE(ATTITUDE_DATA {
                time_boot_ms,
                yaw: wrap(-pose.theta) as f32,
                yawspeed: -self.vehicle.yaw_rate() as f32,
                ..ATTITUDE_DATA::DEFAULT
            });
        }
        MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms,
            x: pose.x as f32,
            y: -pose.y as f32,
            z: 0.0,
            vx: (v * pose.theta.cos()) as f32,
            vy: (-v * pose.theta.sin()) as f32,
            vz: 0.0,
        })
    }

    /// Injection: the pilot flips the mode switch to MANUAL.
    pub fn pilot_takeover(&mut self) {
        self.set_mode(MANUAL);
    }

    /// Injection: the pilot flips the mode switch back to GUIDED (the vehicle waits at rest
    /// for a new target).
    pub fn pilot_release(&mut self) {
        self.set_mode(GUIDED);
    }

    /// Injection: the vehicle disarms (pilot, failsafe or safety switch).
    pub fn disarm(&mut self) {
        self.armed = false;
        self.target = None;
    }

    /// Injection: the emergency stop is pressed (`true`: the rover disarms and refuses to
    /// arm) or released (`false`: arming is allowed again; the rover stays disarmed until it
    /// is armed).
    pub fn emergency_stop(&mut self, held: bool) {
        self.estop = held;
        if held {
            self.disarm();
        }
    }

    /// Whether the emergency stop is held.
    pub fn emergency_stop_held(&self) -> bool {
        self.estop
    }

    /// Whether the EKF has an origin; without one GUIDED targets are ignored.
    pub fn set_origin(&mut self, set: bool) {
        self.origin_set = set;
    }

    /// Whether arming checks pass; if not, arming is answered MAV_RESULT_FAILED.
    pub fn set_arming_allowed(&mut self, allowed: bool) {
        self.arming_allowed = allowed;
    }

    /// Stops (`true`) or resumes heartbeats while telemetry keeps flowing.
    pub fn mute_heartbeat(&mut self, muted: bool) {
        self.heartbeat_muted = muted;
    }

    /// The simulated vehicle.
    pub fn vehicle(&self) -> &Vehicle {
        &self.vehicle
    }

    /// The current Rover custom mode.
    pub fn mode(&self) -> u32 {
        self.mode
    }

    /// The current mode's name as ArduPilot spells it ("MANUAL", "HOLD", "GUIDED").
    pub fn mode_name(&self) -> &'static str {
        match self.mode {
            MANUAL => "MANUAL",
            HOLD => "HOLD",
            GUIDED => "GUIDED",
            _ => "UNKNOWN",
        }
    }

    /// Whether armed.
    pub fn armed(&self) -> bool {
        self.armed
    }

    /// GUIDED targets obeyed so far.
    pub fn targets_accepted(&self) -> u64 {
        self.accepted
    }

    /// GUIDED targets ignored so far (wrong mode, disarmed, no origin, frame or mask).
    pub fn targets_refused(&self) -> u64 {
        self.refused
    }

    /// How often GUID_TIMEOUT stopped the vehicle.
    pub fn guid_timeouts(&self) -> u64 {
        self.timeouts
    }
}

/// Whether a message's target is this autopilot (0 = broadcast).
fn addressed(system: u8, component: u8) -> bool {
    (system == SYSTEM_ID || system == 0) && (component == COMPONENT_ID || component == 0)
}

fn ack(command: MavCmd, result: MavResult) -> MavMessage {
    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA { command, result })
}

/// The deadline after `previous` (+`period`), restarting from `now` after a stall.
fn next_due(previous: f64, now: f64, period: f64) -> f64 {
    let next = previous + period;
    if next <= now + EPS {
        now + period
    } else {
        next
    }
}

/// `a` wrapped to (−π, π].
fn wrap(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w == -PI { PI } else { w }
}

/// An [`ArduRover`] running in real time on a MAVLink connection: the vehicle integrates
/// every [`STEP_PERIOD`], telemetry goes out when due, replies at once. Dropping it stops
/// the emulator.
pub struct ArduRoverLink {
    rover: Arc<Mutex<ArduRover>>,
    task: JoinHandle<io::Result<()>>,
}

impl Drop for ArduRoverLink {
    fn drop(&mut self) {
        self.task.abort();
    }
}

impl ArduRoverLink {
    /// Opens `address` (a MAVLink connection string, e.g. `udpin:127.0.0.1:14550`) and runs
    /// `rover` on it.
    pub async fn spawn(address: &str, rover: ArduRover) -> io::Result<Self> {
        let connection = connect(address).await?;
        let rover = Arc::new(Mutex::new(rover));
        let task = tokio::spawn(serve(connection, rover.clone()));
        Ok(ArduRoverLink { rover, task })
    }

    /// Runs `f` on the emulator under its lock: read the vehicle or inject events. (A
    /// closure rather than a guard, so that two uses in one expression cannot deadlock.)
    pub fn with<R>(&self, f: impl FnOnce(&mut ArduRover) -> R) -> R {
        f(&mut lock(&self.rover))
    }

    /// Whether the emulator's loops have ended (the link failed).
    pub fn is_finished(&self) -> bool {
        self.task.is_finished()
    }
}

/// Opens `address` and runs `rover` on it until the link fails.
pub async fn run(address: &str, rover: Arc<Mutex<ArduRover>>) -> io::Result<()> {
    serve(connect(address).await?, rover).await
}

/// Opens the MAVLink connection string `address` (MAVLink 1 and 2 are both received).
pub(crate) async fn connect(address: &str) -> io::Result<Link> {
    let mut connection = mavlink::connect_async::<MavMessage>(address).await?;
    connection.set_allow_recv_any_version(true);
    Ok(Arc::new(connection))
}

/// The autopilot's end of a MAVLink connection.
pub(crate) type Link = Arc<AsyncConnection<MavMessage>>;

async fn serve(connection: Link, rover: Arc<Mutex<ArduRover>>) -> io::Result<()> {
    let start = Instant::now();
    tokio::select! {
        r = receive_loop(connection.clone(), rover.clone(), start) => r,
        r = step_loop(connection, rover, start) => r,
    }
}

fn lock(rover: &Mutex<ArduRover>) -> MutexGuard<'_, ArduRover> {
    rover.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Sends `messages` as the autopilot; `Ok(false)` if the link had no peer to send to yet.
pub(crate) async fn send_all(connection: &Link, messages: &[MavMessage]) -> io::Result<bool> {
    let header = MavHeader {
        system_id: u32::from(SYSTEM_ID),
        component_id: COMPONENT_ID,
        sequence: 0,
    };
    let mut delivered = true;
    for m in messages {
        let written = connection
            .send(&header, m)
            .await
            .map_err(|e| io::Error::other(e.to_string()))?;
        delivered &= written > 0;
    }
    Ok(delivered)
}

/// The next message that parses (others are skipped); fails after [`MAX_READ_ERRORS`]
/// read errors in a row.
pub(crate) async fn receive_message(connection: &Link) -> io::Result<MavMessage> {
    let mut errors = 0u32;
    loop {
        match connection.try_recv().await {
            Ok((_, message)) => return Ok(message),
            Err(MessageReadError::Parse(_)) => {}
            Err(MessageReadError::Io(e)) => {
                errors += 1;
                if errors >= MAX_READ_ERRORS {
                    return Err(e);
                }
                sleep(Duration::from_millis(10)).await;
            }
        }
    }
}

async fn receive_loop(
    connection: Link,
    rover: Arc<Mutex<ArduRover>>,
    start: Instant,
) -> io::Result<()> {
    let mut replies = Vec::new();
    loop {
        let message = receive_message(&connection).await?;
        let now = start.elapsed().as_secs_f64();
        lock(&rover).on_message(now, &message, &mut replies);
        send_all(&connection, &replies).await?;
        replies.clear();
    }
}

async fn step_loop(
    connection: Link,
    rover: Arc<Mutex<ArduRover>>,
    start: Instant,
) -> io::Result<()> {
    let mut tick = interval(STEP_PERIOD);
    tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
    let mut last = 0.0;
    let mut out = Vec::new();
    loop {
        tick.tick().await;
        let now = start.elapsed().as_secs_f64();
        {
            let mut r = lock(&rover);
            r.step(now, (now - last).min(MAX_DT));
            r.due_messages(now, &mut out);
        }
        last = now;
        if !send_all(&connection, &out).await? {
            lock(&rover).resend_heartbeat();
        }
        out.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serp_hal::base::mavlink::GUIDED_MODE;

    const DT: f64 = 0.005;

    fn command(command: MavCmd, param1: f32, param2: f32) -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1,
            param2,
            command,
            target_system: SYSTEM_ID,
            target_component: COMPONENT_ID,
            ..COMMAND_LONG_DATA::DEFAULT
        })
    }

    fn target(vx: f32, yaw_rate_ned: f32) -> MavMessage {
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            vx,
            yaw_rate: yaw_rate_ned,
            type_mask: mavlink::dialects::ardupilotmega::PositionTargetTypemask::from_bits_retain(
                VELOCITY_YAW_RATE_MASK,
            ),
            target_system: SYSTEM_ID,
            target_component: COMPONENT_ID,
            coordinate_frame: BODY_NED,
            ..SET_POSITION_TARGET_LOCAL_NED_DATA::DEFAULT
        })
    }

    fn results(out: &[MavMessage]) -> Vec<MavResult> {
        out.iter()
            .filter_map(|m| match m {
                MavMessage::COMMAND_ACK(a) => Some(a.result),
                _ => None,
            })
            .collect()
    }

    fn guided_and_armed() -> ArduRover {
        let mut r = ArduRover::hunter2();
        let mut out = Vec::new();
        let custom = f32::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits());
        r.on_message(
            0.0,
            &command(MavCmd::MAV_CMD_DO_SET_MODE, custom, 15.0),
            &mut out,
        );
        r.on_message(
            0.0,
            &command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
            &mut out,
        );
        assert_eq!(results(&out), [MavResult::MAV_RESULT_ACCEPTED; 2]);
        assert_eq!((r.mode(), r.armed()), (GUIDED_MODE, true));
        r
    }

    fn drive(r: &mut ArduRover, from: f64, seconds: f64) -> f64 {
        let steps = (seconds / DT).round() as usize;
        for i in 1..=steps {
            r.step(from + i as f64 * DT, DT);
        }
        from + steps as f64 * DT
    }

    #[test]
    fn a_right_turn_target_drives_forward_and_turns_clockwise() {
        let mut r = guided_and_armed();
        r.on_message(0.0, &target(1.0, 0.5), &mut Vec::new());
        drive(&mut r, 0.0, 2.0);
        let pose = r.vehicle().pose();
        assert!(pose.x > 0.8, "{pose:?}");
        assert!(
            pose.theta < -0.2,
            "NED yaw rate > 0 is a right turn: {pose:?}"
        );
        assert_eq!(r.targets_accepted(), 1);
    }

    #[test]
    fn targets_are_refused_without_origin_guided_or_arming() {
        let mut r = guided_and_armed();
        r.set_origin(false);
        r.on_message(0.0, &target(1.0, 0.0), &mut Vec::new());
        r.set_origin(true);
        r.pilot_takeover();
        r.on_message(0.0, &target(1.0, 0.0), &mut Vec::new());
        drive(&mut r, 0.0, 1.0);
        assert_eq!((r.targets_accepted(), r.targets_refused()), (0, 2));
        assert_eq!(r.vehicle().pose().x, 0.0);
    }

    #[test]
    fn guid_timeout_stops_after_three_seconds() {
        let mut r = guided_and_armed();
        r.on_message(0.0, &target(1.0, 0.0), &mut Vec::new());
        let t = drive(&mut r, 0.0, 2.9);
        assert!(r.vehicle().actual().v > 0.99);
        drive(&mut r, t, 1.2);
        assert_eq!(r.vehicle().actual().v, 0.0);
        assert_eq!(r.guid_timeouts(), 1);
    }

    #[test]
    fn streams_follow_the_requested_interval_and_heartbeat_reports_mode() {
        let mut r = guided_and_armed();
        let mut out = Vec::new();
        r.on_message(
            0.0,
            &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 50_000.0),
            &mut out,
        );
        r.on_message(
            0.0,
            &command(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, 1.0, 50_000.0),
            &mut out,
        );
        assert_eq!(
            results(&out),
            [MavResult::MAV_RESULT_ACCEPTED, MavResult::MAV_RESULT_DENIED]
        );
        out.clear();
        for i in 0..200 {
            r.due_messages(i as f64 * DT, &mut out);
        }
        let attitude = out
            .iter()
            .filter(|m| matches!(m, MavMessage::ATTITUDE(_)))
            .count();
        let heartbeats: Vec<_> = out
            .iter()
            .filter_map(|m| match m {
                MavMessage::HEARTBEAT(h) => Some(h),
                _ => None,
            })
            .collect();
        assert_eq!(attitude, 20, "20 Hz for 1 s");
        assert_eq!(heartbeats.len(), 1);
        assert_eq!(heartbeats[0].custom_mode, GUIDED);
        assert!(
            heartbeats[0]
                .base_mode
                .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED)
        );
        assert!(
            !out.iter()
                .any(|m| matches!(m, MavMessage::LOCAL_POSITION_NED(_)))
        );
    }

    #[test]
    fn refused_arming_and_unknown_modes_are_acked_as_failures() {
        let mut r = ArduRover::hunter2();
        r.set_arming_allowed(false);
        let mut out = Vec::new();
        let custom = f32::from(MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits());
        r.on_message(
            0.0,
            &command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0),
            &mut out,
        );
        r.on_message(
            0.0,
            &command(MavCmd::MAV_CMD_DO_SET_MODE, custom, 10.0),
            &mut out,
        );
        assert_eq!(results(&out), [MavResult::MAV_RESULT_FAILED; 2]);
        assert_eq!((r.mode(), r.armed()), (MANUAL, false));
    }

    #[test]
    fn the_emergency_stop_disarms_and_refuses_arming_until_released() {
        let mut r = guided_and_armed();
        assert_eq!(r.mode_name(), "GUIDED");
        r.emergency_stop(true);
        assert!(!r.armed() && r.emergency_stop_held());
        let mut out = Vec::new();
        let arm = command(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0);
        r.on_message(0.0, &arm, &mut out);
        r.emergency_stop(false);
        assert!(!r.armed(), "releasing does not arm");
        r.on_message(0.0, &arm, &mut out);
        assert_eq!(
            results(&out),
            [MavResult::MAV_RESULT_FAILED, MavResult::MAV_RESULT_ACCEPTED]
        );
        assert!(r.armed());
        r.pilot_takeover();
        assert_eq!(r.mode_name(), "MANUAL");
    }

    #[test]
    fn wrap_keeps_angles_in_range() {
        assert!((wrap(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert_eq!(wrap(-PI), PI);
        assert!((wrap(0.3) - 0.3).abs() < 1e-12);
    }
}
