//! An ArduPilot Rover flight controller as the robot base, over MAVLink 2.
//!
//! The driver is a companion computer on the vehicle's MAVLink link: component 191
//! (`MAV_COMP_ID_ONBOARD_COMPUTER`), type `ONBOARD_CONTROLLER`, autopilot `INVALID`, with its
//! own HEARTBEAT every `heartbeat_period` (1 s) whose system status follows [`Health`].
//!
//! Start-up ([`MavlinkBase::start`]): open the connection string (`udpin:IP:PORT`,
//! `udpout:IP:PORT`, `tcpout:…`, `serial:/dev/ttyACM0:57600`), wait for an autopilot's
//! HEARTBEAT and take its system/component as the target, ask for LOCAL_POSITION_NED and
//! ATTITUDE every `telemetry_period` (MAV_CMD_SET_MESSAGE_INTERVAL), switch to GUIDED (custom
//! mode 15, MAV_CMD_DO_SET_MODE), arm (MAV_CMD_COMPONENT_ARM_DISARM, param1 = 1), then wait
//! until the vehicle's heartbeat reports GUIDED and armed and both telemetry streams flow.
//! Every command waits for its COMMAND_ACK (resent with a rising `confirmation` when none
//! comes); a refusal ends start-up with the vehicle's MAV_RESULT in the error.
//!
//! Running: every `command_period` (50 ms) a SET_POSITION_TARGET_LOCAL_NED in
//! MAV_FRAME_BODY_NED with type_mask 1511 (use vx, vy and yaw rate; vy is always 0) carries
//! the setpoint — far inside ArduPilot's 3 s GUID_TIMEOUT. Frames: MAVLink's body frame is
//! forward-right-down, serp's is forward-left-up, so a left turn (serp yaw rate > 0) goes out
//! as a negative MAVLink yaw rate, and ATTITUDE's `yawspeed` comes back negated.
//!
//! Health: [`Health::Ready`] only while the vehicle's heartbeat (younger than
//! `heartbeat_timeout`) says armed and GUIDED and both telemetry streams are younger than
//! `telemetry_timeout`; stale heartbeat or telemetry is [`Health::FeedbackLost`]; disarmed or
//! any other mode is [`Health::RcTakeover`] (the pilot or a failsafe took the vehicle). Leaving
//! `Ready` zeroes the setpoint and the driver sends zero targets until the caller commands
//! again; it never changes mode or arms after start-up. Messages that do not parse, or that
//! are not from the vehicle or not used, are counted and otherwise ignored.
//!
//! Dropping the driver stops its tasks without a last target: call
//! [`Base::stop_now`] first, or ArduPilot stops on its own after GUID_TIMEOUT.

use super::{Base, BaseError, Feedback, Health};
use ::mavlink::dialects::ardupilotmega::{
    ATTITUDE_DATA, COMMAND_ACK_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA,
    MavAutopilot, MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, MavState, MavType,
    PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA, SYS_STATUS_DATA,
};
use serp_core::kinematics::{Control, Pose};
use serp_mavlink::address::LinkAddress;
use serp_mavlink::connection::{Connection, Incoming};
use serp_mavlink::encode::Sender;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::time::Duration;
use tokio::sync::{broadcast, watch};
use tokio::task::JoinHandle;
use tokio::time::{Instant, MissedTickBehavior, interval, sleep};

/// ArduPilot Rover's GUIDED custom mode.
pub const GUIDED_MODE: u32 = 15;
/// Our component id: MAV_COMP_ID_ONBOARD_COMPUTER.
pub const ONBOARD_COMPUTER_COMPONENT: u8 = 191;
/// SET_POSITION_TARGET_LOCAL_NED type_mask that uses only velocity and yaw rate
/// (ignore position, vz, acceleration and yaw).
pub const VELOCITY_YAW_RATE_MASK: u16 = 1511;
/// MAV_FRAME_BODY_NED (8): deprecated by MAVLink in favour of BODY_FRD (12), but it is the
/// frame ArduPilot Rover's GUIDED velocity targets are documented and tested with.
#[allow(deprecated)]
pub const BODY_NED: MavFrame = MavFrame::MAV_FRAME_BODY_NED;
/// MAVLink message id of ATTITUDE.
const ATTITUDE_ID: u32 = 30;
/// MAVLink message id of LOCAL_POSITION_NED.
const LOCAL_POSITION_NED_ID: u32 = 32;
/// Below this speed [m/s] a car-like rover's steering angle cannot be told from its yaw rate.
const STEER_ESTIMATE_MIN_SPEED: f64 = 0.05;
/// Consecutive read errors after which the link counts as gone.
const MAX_READ_ERRORS: u32 = 50;
/// Pause after a read error before reading again.
const READ_ERROR_PAUSE: Duration = Duration::from_millis(10);
/// How often start-up re-checks what the vehicle reports.
const POLL_PERIOD: Duration = Duration::from_millis(10);

/// How the rover turns, i.e. what the setpoint's `steer` means.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum RoverSteering {
    /// Car-like: `steer` is the centre (bicycle) angle δ [rad]; the target yaw rate is
    /// v·tan(δ)/L.
    Bicycle {
        /// Wheelbase L [m].
        wheelbase: f64,
        /// Largest centre angle sent on [rad]; larger setpoints are clamped.
        max_steer: f64,
    },
    /// Skid-steer or diff-drive: `steer` is the yaw rate [rad/s] itself.
    Skid,
}

impl RoverSteering {
    /// Yaw rate [rad/s, counter-clockwise positive] that `setpoint` asks for.
    pub fn yaw_rate(self, setpoint: Control) -> f64 {
        match self {
            RoverSteering::Bicycle {
                wheelbase,
                max_steer,
            } => setpoint.v * setpoint.steer.clamp(-max_steer, max_steer).tan() / wheelbase,
            RoverSteering::Skid => setpoint.steer,
        }
    }

    /// Steering (as in [`Feedback::steer`]) that explains `yaw_rate` [rad/s] at `speed`
    /// [m/s]; a car-like rover nearly at rest keeps `previous`.
    pub fn steer_of(self, speed: f64, yaw_rate: f64, previous: f64) -> f64 {
        match self {
            RoverSteering::Bicycle { wheelbase, .. } if speed.abs() >= STEER_ESTIMATE_MIN_SPEED => {
                (yaw_rate * wheelbase / speed).atan()
            }
            RoverSteering::Bicycle { .. } => previous,
            RoverSteering::Skid => yaw_rate,
        }
    }
}

/// Identity, timing and geometry of the driver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MavlinkConfig {
    /// What the setpoint's `steer` means.
    pub steering: RoverSteering,
    /// Our MAVLink system id (a companion computer usually shares the vehicle's, 1).
    pub system_id: u8,
    /// Our MAVLink component id (191, MAV_COMP_ID_ONBOARD_COMPUTER).
    pub component_id: u8,
    /// Period of SET_POSITION_TARGET_LOCAL_NED (50 ms = 20 Hz; ArduPilot wants ≥ 2 Hz).
    pub command_period: Duration,
    /// Interval asked for LOCAL_POSITION_NED and ATTITUDE (50 ms = 20 Hz).
    pub telemetry_period: Duration,
    /// Period of our own HEARTBEAT (1 s).
    pub heartbeat_period: Duration,
    /// A vehicle heartbeat older than this is lost feedback (1.5 s).
    pub heartbeat_timeout: Duration,
    /// LOCAL_POSITION_NED or ATTITUDE older than this is lost feedback (300 ms).
    pub telemetry_timeout: Duration,
    /// The whole start-up sequence must finish within this (10 s).
    pub startup_timeout: Duration,
    /// Wait this long for a COMMAND_ACK before resending the command (1 s).
    pub ack_timeout: Duration,
}

impl MavlinkConfig {
    /// The default timing with `steering`.
    pub fn new(steering: RoverSteering) -> Self {
        MavlinkConfig {
            steering,
            system_id: 1,
            component_id: ONBOARD_COMPUTER_COMPONENT,
            command_period: Duration::from_millis(50),
            telemetry_period: Duration::from_millis(50),
            heartbeat_period: Duration::from_secs(1),
            heartbeat_timeout: Duration::from_millis(1500),
            telemetry_timeout: Duration::from_millis(300),
            startup_timeout: Duration::from_secs(10),
            ack_timeout: Duration::from_secs(1),
        }
    }

    /// A car-like rover with the Hunter 2.0 geometry (wheelbase 0.650 m, centre steering
    /// ±0.461 rad) and the default timing.
    pub fn hunter2() -> Self {
        MavlinkConfig::new(RoverSteering::Bicycle {
            wheelbase: crate::agilex::HUNTER2_WHEELBASE_M,
            max_steer: 0.461,
        })
    }
}

/// What the vehicle's latest heartbeat said.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct VehicleStatus {
    /// The vehicle's MAVLink system id.
    pub system: u8,
    /// The autopilot's component id.
    pub component: u8,
    /// ArduPilot custom mode (Rover: 0 MANUAL, 4 HOLD, 15 GUIDED, …).
    pub custom_mode: u32,
    /// Whether base_mode has MAV_MODE_FLAG_SAFETY_ARMED.
    pub armed: bool,
}

/// What the receiver has learnt about the vehicle.
#[derive(Clone, Copy, Debug, Default)]
struct LinkState {
    status: Option<VehicleStatus>,
    last_heartbeat: Option<Instant>,
    last_attitude: Option<Instant>,
    last_position: Option<Instant>,
    /// Heading from ATTITUDE, NED convention (clockwise from north) [rad].
    yaw_ned: f64,
    pose: Option<Pose>,
}

impl LinkState {
    /// The health these facts imply at `now`.
    fn health(&self, now: Instant, config: &MavlinkConfig) -> Health {
        let fresh = |t: Option<Instant>, limit: Duration| t.is_some_and(|t| now - t <= limit);
        let telemetry = fresh(self.last_attitude, config.telemetry_timeout)
            && fresh(self.last_position, config.telemetry_timeout);
        match self.status {
            _ if !fresh(self.last_heartbeat, config.heartbeat_timeout) || !telemetry => {
                Health::FeedbackLost
            }
            Some(s) if s.armed && s.custom_mode == GUIDED_MODE => Health::Ready,
            _ => Health::RcTakeover,
        }
    }
}

/// State shared by the driver's tasks and its handle.
struct Shared {
    config: MavlinkConfig,
    connection: Connection,
    started: Instant,
    setpoint: Mutex<Control>,
    link: Mutex<LinkState>,
    feedback: watch::Sender<Feedback>,
    health: watch::Sender<Health>,
    acks: broadcast::Sender<COMMAND_ACK_DATA>,
    ignored: AtomicU64,
    malformed: AtomicU64,
}

impl Shared {
    fn setpoint(&self) -> Control {
        *self.setpoint.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn set_setpoint(&self, c: Control) {
        *self.setpoint.lock().unwrap_or_else(PoisonError::into_inner) = c;
    }

    fn link(&self) -> LinkState {
        *self.link.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn update_link<R>(&self, f: impl FnOnce(&mut LinkState) -> R) -> R {
        f(&mut self.link.lock().unwrap_or_else(PoisonError::into_inner))
    }

    /// Moves health to `next`; leaving `Ready` zeroes the setpoint so that nothing resumes
    /// by itself when the vehicle comes back.
    fn set_health(&self, next: Health) {
        if next != Health::Ready {
            self.set_setpoint(Control::default());
        }
        super::publish(&self.health, next);
    }

    fn health(&self) -> Health {
        *self.health.borrow()
    }

    /// Re-derives health from the link state (not during start-up, which sets it once).
    fn refresh_health(&self) {
        if self.health() != Health::Starting {
            self.set_health(self.link().health(Instant::now(), &self.config));
        }
    }

    async fn send(&self, message: &MavMessage) -> Result<(), BaseError> {
        self.connection
            .send(message)
            .await
            .map_err(|e| BaseError::Link(e.to_string()))
    }

    /// Milliseconds since the driver started, for `time_boot_ms` fields (wraps).
    fn time_ms(&self) -> u32 {
        (self.started.elapsed().as_millis() % (1u128 << 32)) as u32
    }

    /// The velocity + yaw-rate target for `setpoint` (zero before the vehicle is known).
    fn target(&self, setpoint: Control) -> MavMessage {
        let (system, component) = self
            .link()
            .status
            .map_or((0, 0), |s| (s.system, s.component));
        let yaw_rate = self.config.steering.yaw_rate(setpoint);
        MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
            time_boot_ms: self.time_ms(),
            vx: setpoint.v as f32,
            // MAVLink body frame is forward-right-down: positive yaw rate turns right.
            yaw_rate: -yaw_rate as f32,
            type_mask: PositionTargetTypemask::from_bits_retain(VELOCITY_YAW_RATE_MASK),
            target_system: system,
            target_component: component,
            coordinate_frame: BODY_NED,
            ..SET_POSITION_TARGET_LOCAL_NED_DATA::DEFAULT
        })
    }

    /// Our heartbeat, its system status following health.
    fn heartbeat(&self) -> MavMessage {
        let system_status = match self.health() {
            Health::Starting => MavState::MAV_STATE_BOOT,
            Health::Ready => MavState::MAV_STATE_ACTIVE,
            Health::RcTakeover => MavState::MAV_STATE_STANDBY,
            Health::EStop => MavState::MAV_STATE_EMERGENCY,
            Health::FeedbackLost | Health::Fault(_) | Health::Disconnected => {
                MavState::MAV_STATE_CRITICAL
            }
        };
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: 0,
            mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
            autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            base_mode: MavModeFlag::empty(),
            system_status,
            mavlink_version: 3,
        })
    }
}

/// A running ArduPilot Rover base driver. Dropping it stops its tasks (ArduPilot then stops
/// the vehicle after GUID_TIMEOUT, 3 s).
pub struct MavlinkBase {
    shared: Arc<Shared>,
    tasks: Vec<JoinHandle<()>>,
}

impl Drop for MavlinkBase {
    fn drop(&mut self) {
        self.tasks.iter().for_each(JoinHandle::abort);
    }
}

impl MavlinkBase {
    /// Connects to `address` (a MAVLink connection string), runs the start-up sequence
    /// (vehicle heartbeat, telemetry rates, GUIDED, arm) and starts sending targets. Fails
    /// with [`BaseError::Link`] if the address cannot be opened and with
    /// [`BaseError::Refused`] if the vehicle refuses the mode change or arming (with its
    /// COMMAND_ACK result), and with [`BaseError::StartupTimeout`] (saying which step and what
    /// the vehicle last reported) if start-up does not complete within
    /// `config.startup_timeout`.
    pub async fn start(address: &str, config: MavlinkConfig) -> Result<Self, BaseError> {
        let link = LinkAddress::parse(address).map_err(BaseError::Link)?;
        let sender = Sender {
            system_id: config.system_id,
            component_id: config.component_id,
        };
        let connection = Connection::open(&link, sender)
            .await
            .map_err(|e| BaseError::Link(format!("cannot open {address}: {e}")))?;
        let shared = Arc::new(Shared {
            config,
            connection,
            started: Instant::now(),
            setpoint: Mutex::new(Control::default()),
            link: Mutex::new(LinkState::default()),
            feedback: watch::channel(Feedback::default()).0,
            health: watch::channel(Health::Starting).0,
            acks: broadcast::channel(16).0,
            ignored: AtomicU64::new(0),
            malformed: AtomicU64::new(0),
        });
        let mut base = MavlinkBase {
            tasks: vec![
                tokio::spawn(receive(shared.clone())),
                tokio::spawn(heartbeat_loop(shared.clone())),
            ],
            shared,
        };
        base.start_up(Instant::now() + config.startup_timeout)
            .await?;
        base.tasks
            .push(tokio::spawn(command_loop(base.shared.clone())));
        Ok(base)
    }

    /// The start-up sequence; ends with health `Ready`.
    async fn start_up(&self, deadline: Instant) -> Result<(), BaseError> {
        self.wait_for(deadline, "no HEARTBEAT from an autopilot", |l| {
            l.status.is_some()
        })
        .await?;
        let interval_us = self.shared.config.telemetry_period.as_micros() as f32;
        for id in [LOCAL_POSITION_NED_ID, ATTITUDE_ID] {
            let params = [id as f32, interval_us, 0.0, 0.0, 0.0, 0.0, 0.0];
            self.command_long(MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL, params, deadline)
                .await?;
        }
        let custom = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED.bits();
        let guided = [
            f32::from(custom),
            GUIDED_MODE as f32,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
        ];
        self.command_long(MavCmd::MAV_CMD_DO_SET_MODE, guided, deadline)
            .await?;
        let arm = [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
        self.command_long(MavCmd::MAV_CMD_COMPONENT_ARM_DISARM, arm, deadline)
            .await?;
        self.wait_for(deadline, "heartbeat never reported GUIDED and armed", |l| {
            l.status
                .is_some_and(|s| s.armed && s.custom_mode == GUIDED_MODE)
        })
        .await?;
        let config = self.shared.config;
        self.wait_for(
            deadline,
            "LOCAL_POSITION_NED/ATTITUDE not streaming (EKF origin?)",
            |l| l.health(Instant::now(), &config) == Health::Ready,
        )
        .await?;
        self.shared.set_health(Health::Ready);
        Ok(())
    }

    /// Polls the link state until `done` holds; past `deadline` fails with `what` and the
    /// last heartbeat seen.
    async fn wait_for(
        &self,
        deadline: Instant,
        what: &str,
        done: impl Fn(&LinkState) -> bool,
    ) -> Result<(), BaseError> {
        loop {
            let link = self.shared.link();
            if done(&link) {
                return Ok(());
            }
            if self.shared.health() == Health::Disconnected {
                return Err(BaseError::Link("link closed during start-up".into()));
            }
            if Instant::now() >= deadline {
                return Err(BaseError::StartupTimeout(format!(
                    "{what}; last vehicle heartbeat: {:?}",
                    link.status
                )));
            }
            sleep(POLL_PERIOD).await;
        }
    }

    /// Sends a COMMAND_LONG to the vehicle until it is ACKed; a refusal or no ACK before
    /// `deadline` fails start-up.
    async fn command_long(
        &self,
        command: MavCmd,
        params: [f32; 7],
        deadline: Instant,
    ) -> Result<(), BaseError> {
        let mut acks = self.shared.acks.subscribe();
        let mut confirmation = 0u8;
        let mut last = None;
        while Instant::now() < deadline {
            let message = self.command_message(command, params, confirmation);
            self.shared.send(&message).await?;
            let attempt_end = deadline.min(Instant::now() + self.shared.config.ack_timeout);
            last = wait_ack(&mut acks, command, attempt_end).await.or(last);
            match last {
                Some(MavResult::MAV_RESULT_ACCEPTED) => return Ok(()),
                Some(MavResult::MAV_RESULT_TEMPORARILY_REJECTED) | None => {}
                Some(refused) => {
                    return Err(BaseError::Refused(format!("{command:?}: {refused:?}")));
                }
            }
            tokio::time::sleep_until(attempt_end).await;
            confirmation = confirmation.wrapping_add(1);
        }
        Err(BaseError::StartupTimeout(format!(
            "{command:?} not accepted in time; last COMMAND_ACK result: {last:?}"
        )))
    }

    fn command_message(&self, command: MavCmd, p: [f32; 7], confirmation: u8) -> MavMessage {
        let (system, component) = self
            .shared
            .link()
            .status
            .map_or((0, 0), |s| (s.system, s.component));
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            param5: p[4],
            param6: p[5],
            param7: p[6],
            command,
            target_system: system,
            target_component: component,
            confirmation,
        })
    }

    /// The vehicle's identity, mode and arming state from its latest heartbeat.
    pub fn vehicle(&self) -> Option<VehicleStatus> {
        self.shared.link().status
    }

    /// The vehicle's pose in its local frame in serp's convention: x = north [m], y = west
    /// [m], theta counter-clockwise from north [rad], wrapped to (−π, π]. `None` until
    /// LOCAL_POSITION_NED arrives.
    pub fn pose(&self) -> Option<Pose> {
        self.shared.link().pose
    }

    /// Messages that parsed but were ignored: from another system/component, or a kind the
    /// driver does not use.
    pub fn ignored_messages(&self) -> u64 {
        self.shared.ignored.load(Ordering::Relaxed)
    }

    /// Datagrams or reads with bytes that were no valid frame (garbage, a wrong CRC, an
    /// unknown message id), frames that did not decode (a bad enum value), and read errors.
    pub fn malformed_messages(&self) -> u64 {
        self.shared.malformed.load(Ordering::Relaxed) + self.shared.connection.malformed()
    }
}

impl Base for MavlinkBase {
    fn command(&self, setpoint: Control) -> Result<(), BaseError> {
        let accepted = super::accept(self.shared.health(), setpoint)?;
        self.shared.set_setpoint(accepted);
        Ok(())
    }

    async fn stop_now(&self) -> Result<(), BaseError> {
        self.shared.set_setpoint(Control::default());
        let zero = self.shared.target(Control::default());
        self.shared.send(&zero).await
    }

    fn feedback(&self) -> watch::Receiver<Feedback> {
        self.shared.feedback.subscribe()
    }

    fn health(&self) -> watch::Receiver<Health> {
        self.shared.health.subscribe()
    }
}

/// Waits until `until` for an ACK of `command`; IN_PROGRESS keeps waiting.
async fn wait_ack(
    acks: &mut broadcast::Receiver<COMMAND_ACK_DATA>,
    command: MavCmd,
    until: Instant,
) -> Option<MavResult> {
    loop {
        let ack = tokio::time::timeout_at(until, acks.recv()).await.ok()?;
        match ack {
            Ok(a) if a.command == command && a.result != MavResult::MAV_RESULT_IN_PROGRESS => {
                return Some(a.result);
            }
            Ok(_) | Err(broadcast::error::RecvError::Lagged(_)) => {}
            Err(broadcast::error::RecvError::Closed) => return None,
        }
    }
}

/// Our heartbeat every `heartbeat_period`, the first at once so that a `udpin` peer learns
/// where to answer.
async fn heartbeat_loop(shared: Arc<Shared>) {
    let mut tick = interval(shared.config.heartbeat_period);
    tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        if shared.health() == Health::Disconnected {
            return;
        }
        if shared.send(&shared.heartbeat()).await.is_err() {
            shared.set_health(Health::Disconnected);
            return;
        }
    }
}

/// Every `command_period`: re-derive health (ages), then send the setpoint (zero unless
/// Ready).
async fn command_loop(shared: Arc<Shared>) {
    let mut tick = interval(shared.config.command_period);
    tick.set_missed_tick_behavior(MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        shared.refresh_health();
        let setpoint = match shared.health() {
            Health::Ready => shared.setpoint(),
            Health::Disconnected => return,
            _ => Control::default(),
        };
        if shared.send(&shared.target(setpoint)).await.is_err() {
            shared.set_health(Health::Disconnected);
            return;
        }
    }
}

/// Reads every message from the link; too many read errors in a row end the link.
async fn receive(shared: Arc<Shared>) {
    let mut errors = 0u32;
    loop {
        match shared.connection.recv().await {
            Ok(incoming) => {
                errors = 0;
                apply(&shared, &incoming);
            }
            Err(_) => {
                shared.malformed.fetch_add(1, Ordering::Relaxed);
                errors += 1;
                if errors >= MAX_READ_ERRORS {
                    shared.set_health(Health::Disconnected);
                    return;
                }
                sleep(READ_ERROR_PAUSE).await;
            }
        }
    }
}

/// Folds one message into link state, feedback and health.
fn apply(shared: &Shared, incoming: &Incoming) {
    let from = (incoming.system_id, incoming.component_id);
    let message = &incoming.message;
    let vehicle = shared.link().status.map(|s| (s.system, s.component));
    let used = match message {
        MavMessage::HEARTBEAT(hb) => on_heartbeat(shared, from, vehicle, hb),
        _ if vehicle != Some(from) => false,
        MavMessage::ATTITUDE(a) => on_attitude(shared, a),
        MavMessage::LOCAL_POSITION_NED(p) => on_position(shared, p),
        MavMessage::SYS_STATUS(s) => on_sys_status(shared, s),
        MavMessage::COMMAND_ACK(ack) => {
            // No receiver outside start-up is fine.
            let _ = shared.acks.send(ack.clone());
            true
        }
        _ => false,
    };
    if !used {
        shared.ignored.fetch_add(1, Ordering::Relaxed);
    }
}

/// An autopilot's heartbeat: the first one picks the vehicle; the vehicle's update mode and
/// arming state. Heartbeats of GCSs, companions and other vehicles are not used.
fn on_heartbeat(
    shared: &Shared,
    from: (u8, u8),
    vehicle: Option<(u8, u8)>,
    hb: &HEARTBEAT_DATA,
) -> bool {
    let is_autopilot = hb.autopilot != MavAutopilot::MAV_AUTOPILOT_INVALID
        && hb.mavtype != MavType::MAV_TYPE_GCS
        && hb.mavtype != MavType::MAV_TYPE_ONBOARD_CONTROLLER;
    if !is_autopilot || vehicle.is_some_and(|v| v != from) {
        return false;
    }
    let status = VehicleStatus {
        system: from.0,
        component: from.1,
        custom_mode: hb.custom_mode,
        armed: hb
            .base_mode
            .contains(MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED),
    };
    shared.update_link(|l| {
        l.status = Some(status);
        l.last_heartbeat = Some(Instant::now());
    });
    shared.refresh_health();
    true
}

fn on_attitude(shared: &Shared, a: &ATTITUDE_DATA) -> bool {
    if !(a.yaw.is_finite() && a.yawspeed.is_finite()) {
        return false;
    }
    shared.update_link(|l| {
        l.yaw_ned = f64::from(a.yaw);
        l.last_attitude = Some(Instant::now());
    });
    let yaw_rate = -f64::from(a.yawspeed);
    let steering = shared.config.steering;
    shared.feedback.send_modify(|f| {
        f.yaw_rate = yaw_rate;
        f.steer = steering.steer_of(f.speed, yaw_rate, f.steer);
        f.frames += 1;
    });
    true
}

fn on_position(shared: &Shared, p: &LOCAL_POSITION_NED_DATA) -> bool {
    let values = [p.x, p.y, p.vx, p.vy];
    if !values.iter().all(|v| v.is_finite()) {
        return false;
    }
    let speed = shared.update_link(|l| {
        l.last_position = Some(Instant::now());
        l.pose = Some(Pose::new(f64::from(p.x), -f64::from(p.y), -l.yaw_ned));
        forward_speed(f64::from(p.vx), f64::from(p.vy), l.yaw_ned)
    });
    shared.feedback.send_modify(|f| {
        f.speed = speed;
        f.frames += 1;
    });
    true
}

fn on_sys_status(shared: &Shared, s: &SYS_STATUS_DATA) -> bool {
    if s.voltage_battery == u16::MAX {
        return false;
    }
    shared.feedback.send_modify(|f| {
        f.battery_v = f64::from(s.voltage_battery) / 1e3;
        f.frames += 1;
    });
    true
}

/// NED ground velocity (north, east) [m/s] projected on the heading `yaw_ned` (clockwise
/// from north) [rad]: the forward speed, negative when reversing.
pub fn forward_speed(v_north: f64, v_east: f64, yaw_ned: f64) -> f64 {
    let (s, c) = yaw_ned.sin_cos();
    v_north * c + v_east * s
}

#[cfg(test)]
mod tests {
    use super::*;

    const BICYCLE: RoverSteering = RoverSteering::Bicycle {
        wheelbase: 0.65,
        max_steer: 0.461,
    };

    #[test]
    fn bicycle_yaw_rate_is_v_tan_delta_over_l_and_clamped() {
        let w = BICYCLE.yaw_rate(Control { v: 1.0, steer: 0.3 });
        assert!((w - 0.3f64.tan() / 0.65).abs() < 1e-12);
        let clamped = BICYCLE.yaw_rate(Control { v: 1.0, steer: 1.4 });
        assert!((clamped - 0.461f64.tan() / 0.65).abs() < 1e-12);
        assert_eq!(
            RoverSteering::Skid.yaw_rate(Control { v: 1.0, steer: 0.7 }),
            0.7
        );
    }

    #[test]
    fn steering_estimate_inverts_the_yaw_rate_and_holds_at_rest() {
        let w = BICYCLE.yaw_rate(Control {
            v: 0.8,
            steer: -0.2,
        });
        assert!((BICYCLE.steer_of(0.8, w, 0.0) + 0.2).abs() < 1e-12);
        assert_eq!(BICYCLE.steer_of(0.0, 0.5, 0.25), 0.25);
        assert_eq!(RoverSteering::Skid.steer_of(0.0, 0.5, 0.25), 0.5);
    }

    #[test]
    fn forward_speed_projects_on_the_heading() {
        let yaw = 0.7;
        let (vn, ve) = (1.2 * f64::cos(yaw), 1.2 * f64::sin(yaw));
        assert!((forward_speed(vn, ve, yaw) - 1.2).abs() < 1e-12);
        assert!((forward_speed(-vn, -ve, yaw) + 1.2).abs() < 1e-12);
        assert!(
            forward_speed(-ve, vn, yaw).abs() < 1e-12,
            "sideways is not forward"
        );
    }

    #[test]
    fn health_needs_fresh_heartbeat_telemetry_guided_and_armed() {
        let config = MavlinkConfig::hunter2();
        let now = Instant::now();
        let status = VehicleStatus {
            system: 1,
            component: 1,
            custom_mode: GUIDED_MODE,
            armed: true,
        };
        let mut l = LinkState {
            status: Some(status),
            last_heartbeat: Some(now),
            last_attitude: Some(now),
            last_position: Some(now),
            ..LinkState::default()
        };
        assert_eq!(l.health(now, &config), Health::Ready);
        assert_eq!(
            l.health(now + Duration::from_millis(400), &config),
            Health::FeedbackLost,
            "telemetry 300 ms"
        );
        l.status = Some(VehicleStatus {
            custom_mode: 0,
            ..status
        });
        assert_eq!(l.health(now, &config), Health::RcTakeover);
        l.status = Some(VehicleStatus {
            armed: false,
            ..status
        });
        assert_eq!(l.health(now, &config), Health::RcTakeover);
        l.last_position = None;
        assert_eq!(l.health(now, &config), Health::FeedbackLost);
    }

    #[test]
    fn the_type_mask_uses_exactly_velocity_and_yaw_rate() {
        let m = PositionTargetTypemask::from_bits_retain(VELOCITY_YAW_RATE_MASK);
        assert!(!m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_VX_IGNORE));
        assert!(!m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE));
        assert!(m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE));
        assert!(m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE));
        assert!(m.contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_AX_IGNORE));
    }
}
