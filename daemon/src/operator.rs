//! The operator link: MAVLink 2 to a ground station (QGC, MAVProxy, pymavlink).
//!
//! Identity ([`Identity::for_base`]): with an AgileX base on CAN serpd *is* the vehicle
//! (system 1, component 1, GROUND_ROVER, autopilot GENERIC) so ground stations connect
//! unchanged; behind an ArduPilot flight controller it is the companion computer (component
//! 191, ONBOARD_CONTROLLER).
//!
//! Inbound (one task, so a kill is handled the moment its datagram is parsed):
//! - COMMAND_LONG ARM_DISARM param1 = 0 (forced or not): [`Safety::kill`] — the stop frame goes
//!   on the bus before the COMMAND_ACK ACCEPTED; repeated kills are re-acknowledged.
//!   param1 = 1 arms (only an explicit arm clears the latch). DO_FLIGHTTERMINATION latches
//!   until restart. DO_SET_MODE / SET_MODE: HOLD (4) holds; GUIDED (15) is accepted (the next
//!   goal drives).
//! - SET_POSITION_TARGET_LOCAL_NED in LOCAL_NED with x, y used (e.g. type_mask 3580) sets the
//!   goal (echoed in POSITION_TARGET_LOCAL_NED); refused with a STATUSTEXT while disarmed.
//! - PARAM_* and FILE_TRANSFER_PROTOCOL go to the [`ParamServer`].
//! - HEARTBEATs from a GCS feed the `fs_gcs_timeout` failsafe.
//!
//! Outbound (one task): HEARTBEAT 1 Hz (armed flag, mode, system status from the latch and
//! the base health), SYS_STATUS, LOCAL_POSITION_NED and VFR_HUD at 5 Hz, STATUSTEXT for
//! every event, the paced parameter list.
//!
//! Frames: serp's world frame is x forward/north, y left, θ counter-clockwise; MAVLink's
//! LOCAL_NED is north-east-down: north = x, east = −y, yaw = −θ.

use crate::events::{Event, Severity};
use crate::param_protocol::{ParamEvent, ParamServer};
use crate::safety::{Arming, StopReason};
use crate::state::{Goal, HoldReason, Mode, NavKind, Shared, Status, lock};
use mavlink::dialects::ardupilotmega::{
    COMMAND_ACK_DATA, COMMAND_LONG_DATA, HEARTBEAT_DATA, LOCAL_POSITION_NED_DATA, MavAutopilot,
    MavCmd, MavFrame, MavMessage, MavModeFlag, MavResult, MavSeverity, MavState,
    MavSysStatusSensor, MavType, POSITION_TARGET_LOCAL_NED_DATA, PositionTargetTypemask,
    SET_POSITION_TARGET_LOCAL_NED_DATA, STATUSTEXT_DATA, SYS_STATUS_DATA, VFR_HUD_DATA,
};
use mavlink::error::MessageReadError;
use mavlink::{AsyncConnection, AsyncMavConnection, MavHeader};
use serp_hal::base::{Base, Health};
use std::io;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::mpsc;
use tokio::time::{Instant, MissedTickBehavior, interval};
use tracing::debug;

/// Rover custom mode HOLD.
pub const MODE_HOLD: u32 = 4;
/// Rover custom mode GUIDED.
pub const MODE_GUIDED: u32 = 15;
/// MAV_CMD_COMPONENT_ARM_DISARM param2 that MAVProxy sends for a forced disarm.
pub const FORCE_DISARM: f32 = 21196.0;
/// Telemetry period (5 Hz).
const TELEMETRY_PERIOD: Duration = Duration::from_millis(200);
/// Heartbeat period.
const HEARTBEAT_PERIOD: Duration = Duration::from_secs(1);
/// How often the outbound task looks for STATUSTEXT and parameter-list work.
const SERVICE_PERIOD: Duration = Duration::from_millis(10);
/// Consecutive I/O errors after which the link is given up.
const MAX_IO_ERRORS: u32 = 50;

/// Who serpd is on the operator link.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Identity {
    /// MAVLink system id.
    pub system_id: u8,
    /// MAVLink component id.
    pub component_id: u8,
    /// HEARTBEAT type.
    pub mavtype: MavType,
    /// HEARTBEAT autopilot.
    pub autopilot: MavAutopilot,
}

impl Identity {
    /// The vehicle itself (AgileX on CAN: nothing else speaks MAVLink for it) or the
    /// companion computer behind a flight controller.
    pub fn for_base(system_id: u8, is_vehicle: bool) -> Self {
        if is_vehicle {
            Identity {
                system_id,
                component_id: 1,
                mavtype: MavType::MAV_TYPE_GROUND_ROVER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_GENERIC,
            }
        } else {
            Identity {
                system_id,
                component_id: 191,
                mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
                autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
            }
        }
    }

    fn header(&self) -> MavHeader {
        MavHeader {
            system_id: u32::from(self.system_id),
            component_id: self.component_id,
            sequence: 0,
        }
    }

    fn addressed(&self, system: u8, component: u8) -> bool {
        (system == self.system_id || system == 0)
            && (component == self.component_id || component == 0)
    }
}

/// The ground-station heartbeat watch behind `fs_gcs_timeout`.
#[derive(Debug, Default)]
struct GcsWatch {
    last: Option<Instant>,
    lost: bool,
}

/// How to run the link.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkConfig {
    /// MAVLink connection string (`udpin:0.0.0.0:14550`, `udpout:…`, `serial:…`).
    pub address: String,
    /// Who we are.
    pub identity: Identity,
    /// GCS heartbeat lost this long → hold [s]; 0 switches the failsafe off.
    pub fs_gcs_timeout: f64,
    /// Vehicle speed limit [m/s] (VFR_HUD throttle scale).
    pub max_speed: f64,
    /// Control-loop period [ms] (SYS_STATUS load scale).
    pub tick_period_ms: f64,
}

/// One operator link; run with [`run`].
pub struct Link<B: Base> {
    shared: Arc<Shared>,
    base: Arc<B>,
    connection: AsyncConnection<MavMessage>,
    config: LinkConfig,
    identity: Identity,
    params: Mutex<ParamServer>,
    gcs: Mutex<GcsWatch>,
    fs_gcs_timeout: Option<Duration>,
    boot: Instant,
}

impl<B: Base> Link<B> {
    /// Opens the link's connection.
    pub async fn open(config: LinkConfig, shared: Arc<Shared>, base: Arc<B>) -> io::Result<Self> {
        let mut connection = mavlink::connect_async::<MavMessage>(&config.address).await?;
        connection.set_allow_recv_any_version(true);
        let fs = config.fs_gcs_timeout;
        let identity = config.identity;
        Ok(Link {
            shared,
            base,
            connection,
            params: Mutex::new(ParamServer::new((
                identity.system_id,
                identity.component_id,
            ))),
            gcs: Mutex::new(GcsWatch::default()),
            fs_gcs_timeout: (fs > 0.0).then(|| Duration::from_secs_f64(fs)),
            boot: Instant::now(),
            identity,
            config,
        })
    }
}

/// Runs the link's inbound and outbound tasks until the link fails.
pub async fn run<B: Base + 'static>(
    link: Arc<Link<B>>,
    events: mpsc::Receiver<Event>,
) -> io::Result<()> {
    tokio::select! {
        r = inbound(link.clone()) => r,
        r = outbound(link, events) => r,
    }
}

async fn inbound<B: Base>(link: Arc<Link<B>>) -> io::Result<()> {
    let mut errors = 0u32;
    loop {
        match link.connection.try_recv().await {
            Ok((header, message)) => {
                errors = 0;
                link.handle(&header, &message, Instant::now()).await?;
            }
            Err(MessageReadError::Parse(e)) => debug!(error = %e, "unparsable MAVLink input"),
            Err(MessageReadError::Io(e)) => {
                errors += 1;
                if errors >= MAX_IO_ERRORS {
                    return Err(e);
                }
                tokio::time::sleep(Duration::from_millis(10)).await;
            }
        }
    }
}

async fn outbound<B: Base>(
    link: Arc<Link<B>>,
    mut events: mpsc::Receiver<Event>,
) -> io::Result<()> {
    let mut heartbeat = interval(HEARTBEAT_PERIOD);
    let mut telemetry = interval(TELEMETRY_PERIOD);
    let mut service = interval(SERVICE_PERIOD);
    for t in [&mut heartbeat, &mut telemetry, &mut service] {
        t.set_missed_tick_behavior(MissedTickBehavior::Skip);
    }
    let mut out = Vec::new();
    loop {
        tokio::select! {
            _ = heartbeat.tick() => {
                link.check_gcs();
                out.push(link.heartbeat());
            }
            _ = telemetry.tick() => link.telemetry(&mut out),
            _ = service.tick() => link.poll_params(&mut out),
            Some(event) = events.recv() => out.push(statustext(&event)),
        }
        link.send_all(&out).await?;
        out.clear();
    }
}

impl<B: Base> Link<B> {
    async fn send_all(&self, messages: &[MavMessage]) -> io::Result<()> {
        for m in messages {
            match self.connection.send(&self.identity.header(), m).await {
                Ok(_) => {}
                // No peer yet (udpin before the first datagram): nothing to tell.
                Err(mavlink::error::MessageWriteError::Io(e))
                    if e.kind() == io::ErrorKind::NotConnected => {}
                Err(e) => return Err(io::Error::other(e.to_string())),
            }
        }
        Ok(())
    }

    /// Handles one message that arrived at `received`.
    async fn handle(
        &self,
        from: &MavHeader,
        message: &MavMessage,
        received: Instant,
    ) -> io::Result<()> {
        let mut out = Vec::new();
        match message {
            MavMessage::COMMAND_LONG(c)
                if self.identity.addressed(c.target_system, c.target_component) =>
            {
                let result = self.command(c, received).await;
                out.push(MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                    command: c.command,
                    result,
                }));
            }
            MavMessage::SET_POSITION_TARGET_LOCAL_NED(t)
                if self.identity.addressed(t.target_system, t.target_component) =>
            {
                out.extend(self.goal(t));
            }
            #[allow(deprecated)]
            MavMessage::SET_MODE(m) if m.target_system == self.identity.system_id => {
                self.set_mode(m.custom_mode);
            }
            MavMessage::HEARTBEAT(h) if h.mavtype == MavType::MAV_TYPE_GCS => self.gcs_seen(),
            other => self.param_message(from, other, &mut out),
        }
        self.send_all(&out).await
    }

    /// Runs one COMMAND_LONG addressed to us and says how it went.
    async fn command(&self, c: &COMMAND_LONG_DATA, received: Instant) -> MavResult {
        match c.command {
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if c.param1 == 0.0 => {
                self.kill(StopReason::OperatorKill, c.param2 == FORCE_DISARM, received)
                    .await;
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM if c.param1 == 1.0 => self.arm(),
            MavCmd::MAV_CMD_DO_FLIGHTTERMINATION if c.param1 > 0.5 => {
                self.kill(StopReason::Terminated, false, received).await;
                MavResult::MAV_RESULT_ACCEPTED
            }
            MavCmd::MAV_CMD_DO_SET_MODE if c.param2.is_finite() => self.set_mode(c.param2 as u32),
            MavCmd::MAV_CMD_COMPONENT_ARM_DISARM | MavCmd::MAV_CMD_DO_FLIGHTTERMINATION => {
                self.shared.events.emit(
                    Severity::Warning,
                    format_args!("{:?} param1 {} refused", c.command, c.param1),
                );
                MavResult::MAV_RESULT_DENIED
            }
            _ => MavResult::MAV_RESULT_UNSUPPORTED,
        }
    }

    /// Latches and stops; records the latency from the datagram's arrival to the stop frame.
    async fn kill(&self, reason: StopReason, forced: bool, received: Instant) {
        let (newly, sent) = self.shared.safety.kill(&*self.base, reason).await;
        let us = received.elapsed().as_secs_f64() * 1e6;
        self.shared.kill_latency.record(us);
        let events = &self.shared.events;
        if let Err(e) = &sent {
            events.emit(Severity::Critical, format_args!("stop frame failed: {e}"));
        }
        let again = if newly { "" } else { " (again)" };
        let force = if forced { " forced" } else { "" };
        events.emit(
            Severity::Critical,
            format_args!("KILL{force}: {reason}{again}"),
        );
    }

    fn arm(&self) -> MavResult {
        let health = *self.base.health().borrow();
        match self.shared.safety.arm(health) {
            Ok(()) => {
                self.shared.events.emit(
                    Severity::Notice,
                    format_args!("armed: send a goal to drive"),
                );
                MavResult::MAV_RESULT_ACCEPTED
            }
            Err(why) => {
                self.shared
                    .events
                    .emit(Severity::Warning, format_args!("arm refused: {why}"));
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED
            }
        }
    }

    fn set_mode(&self, custom_mode: u32) -> MavResult {
        match custom_mode {
            MODE_HOLD => {
                self.shared.request(NavKind::Hold(HoldReason::Operator));
                MavResult::MAV_RESULT_ACCEPTED
            }
            MODE_GUIDED => MavResult::MAV_RESULT_ACCEPTED,
            other => {
                self.shared
                    .events
                    .emit(Severity::Warning, format_args!("mode {other} unsupported"));
                MavResult::MAV_RESULT_UNSUPPORTED
            }
        }
    }

    /// A position target in LOCAL_NED becomes the goal; the echo confirms it.
    fn goal(&self, t: &SET_POSITION_TARGET_LOCAL_NED_DATA) -> Option<MavMessage> {
        let ignore = PositionTargetTypemask::POSITION_TARGET_TYPEMASK_X_IGNORE
            | PositionTargetTypemask::POSITION_TARGET_TYPEMASK_Y_IGNORE;
        let events = &self.shared.events;
        if t.coordinate_frame != MavFrame::MAV_FRAME_LOCAL_NED || t.type_mask.intersects(ignore) {
            events.emit(
                Severity::Warning,
                format_args!("target refused: need LOCAL_NED x,y"),
            );
            return None;
        }
        if !(t.x.is_finite() && t.y.is_finite()) {
            events.emit(
                Severity::Warning,
                format_args!("target refused: not finite"),
            );
            return None;
        }
        if !self.shared.safety.arming().is_armed() {
            events.emit(Severity::Warning, format_args!("goal refused: not armed"));
            return None;
        }
        let yaw_used = !t
            .type_mask
            .contains(PositionTargetTypemask::POSITION_TARGET_TYPEMASK_YAW_IGNORE);
        // `+ 0.0` turns the −0.0 of a negated zero into 0.0 (it shows in STATUSTEXT).
        let goal = Goal {
            x: f64::from(t.x),
            y: -f64::from(t.y) + 0.0,
            yaw: (yaw_used && t.yaw.is_finite()).then(|| -f64::from(t.yaw)),
        };
        self.shared.request(NavKind::Goal(goal));
        events.emit(
            Severity::Info,
            format_args!("goal {:.2} {:.2} accepted", goal.x, goal.y),
        );
        Some(MavMessage::POSITION_TARGET_LOCAL_NED(
            POSITION_TARGET_LOCAL_NED_DATA {
                time_boot_ms: self.boot_ms(),
                x: t.x,
                y: t.y,
                z: t.z,
                yaw: t.yaw,
                type_mask: t.type_mask,
                coordinate_frame: t.coordinate_frame,
                ..Default::default()
            },
        ))
    }

    fn param_message(&self, from: &MavHeader, message: &MavMessage, out: &mut Vec<MavMessage>) {
        let mut params = self.shared.params.get();
        let event =
            lock(&self.params).handle(from, message, std::time::Instant::now(), &mut params, out);
        let events = &self.shared.events;
        match event {
            Some(ParamEvent::Applied { id, value }) => {
                match self.shared.params.update(|p| p.set(id, value)) {
                    Ok(()) => events.emit(
                        Severity::Notice,
                        format_args!("{} = {value} applied", id.spec().name),
                    ),
                    Err(e) => events.emit(Severity::Warning, format_args!("{e}")),
                }
            }
            Some(ParamEvent::Rejected(why)) => {
                events.emit(Severity::Warning, format_args!("{why}"));
            }
            None => {}
        }
    }

    fn poll_params(&self, out: &mut Vec<MavMessage>) {
        let params = self.shared.params.get();
        lock(&self.params).poll(std::time::Instant::now(), &params, out);
    }

    fn gcs_seen(&self) {
        let mut gcs = lock(&self.gcs);
        gcs.last = Some(Instant::now());
        if gcs.lost {
            gcs.lost = false;
            self.shared.events.emit(
                Severity::Notice,
                format_args!("GCS heartbeat back; still holding"),
            );
        }
    }

    /// Holds once when a GCS that was heard goes silent for `fs_gcs_timeout`.
    fn check_gcs(&self) {
        let Some(timeout) = self.fs_gcs_timeout else {
            return;
        };
        let mut gcs = lock(&self.gcs);
        let silent = gcs.last.is_some_and(|t| t.elapsed() > timeout);
        if silent && !gcs.lost {
            gcs.lost = true;
            self.shared.request(NavKind::Hold(HoldReason::GcsLost));
            self.shared.events.emit(
                Severity::Critical,
                format_args!("GCS lost {:.1} s: HOLD", timeout.as_secs_f64()),
            );
        }
    }

    fn boot_ms(&self) -> u32 {
        u32::try_from(self.boot.elapsed().as_millis()).unwrap_or(u32::MAX)
    }

    fn heartbeat(&self) -> MavMessage {
        let status = self.shared.status();
        let arming = self.shared.safety.arming();
        let health = *self.base.health().borrow();
        let mut base_mode = MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
        if arming.is_armed() {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED;
        }
        if status.mode == Mode::Navigate {
            base_mode |= MavModeFlag::MAV_MODE_FLAG_GUIDED_ENABLED;
        }
        MavMessage::HEARTBEAT(HEARTBEAT_DATA {
            custom_mode: match status.mode {
                Mode::Navigate => MODE_GUIDED,
                Mode::Hold => MODE_HOLD,
            },
            mavtype: self.identity.mavtype,
            autopilot: self.identity.autopilot,
            base_mode,
            system_status: system_status(arming, health),
            mavlink_version: 3,
        })
    }

    fn telemetry(&self, out: &mut Vec<MavMessage>) {
        let s = self.shared.status();
        out.push(sys_status(&s, self.config.tick_period_ms));
        let (sin, cos) = s.pose.theta.sin_cos();
        out.push(MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
            time_boot_ms: self.boot_ms(),
            x: s.pose.x as f32,
            y: -s.pose.y as f32,
            z: 0.0,
            vx: (s.speed * cos) as f32,
            vy: (-s.speed * sin) as f32,
            vz: 0.0,
        }));
        let heading = (-s.pose.theta).to_degrees().rem_euclid(360.0);
        out.push(MavMessage::VFR_HUD(VFR_HUD_DATA {
            airspeed: s.speed.abs() as f32,
            groundspeed: s.speed.abs() as f32,
            alt: 0.0,
            climb: 0.0,
            heading: heading.round() as i16 % 360,
            throttle: ((s.command[0].abs() / self.config.max_speed) * 100.0).clamp(0.0, 100.0)
                as u16,
        }));
    }
}

/// MAV_STATE from the latch and the base.
fn system_status(arming: Arming, health: Health) -> MavState {
    match (arming, health) {
        (Arming::Latched(StopReason::Terminated), _) => MavState::MAV_STATE_FLIGHT_TERMINATION,
        (_, Health::Starting) => MavState::MAV_STATE_BOOT,
        (_, Health::FeedbackLost | Health::Fault(_) | Health::Disconnected) => {
            MavState::MAV_STATE_CRITICAL
        }
        (_, Health::EStop) => MavState::MAV_STATE_EMERGENCY,
        (Arming::Armed, Health::Ready) => MavState::MAV_STATE_ACTIVE,
        _ => MavState::MAV_STATE_STANDBY,
    }
}

fn sys_status(s: &Status, period_ms: f64) -> MavMessage {
    let sensors = MavSysStatusSensor::MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS;
    // No geofence: report it healthy (not breached), as ArduPilot does; MAVProxy announces a
    // "fence breach" otherwise.
    let health = sensors | MavSysStatusSensor::MAV_SYS_STATUS_GEOFENCE;
    let load = (s.tick_p99_ms / period_ms * 1000.0).clamp(0.0, 1000.0) as u16;
    MavMessage::SYS_STATUS(SYS_STATUS_DATA {
        onboard_control_sensors_present: sensors,
        onboard_control_sensors_enabled: sensors,
        onboard_control_sensors_health: health,
        load,
        voltage_battery: (s.battery_v * 1000.0).clamp(0.0, 65_534.0) as u16,
        current_battery: -1,
        battery_remaining: -1,
        ..Default::default()
    })
}

fn statustext(event: &Event) -> MavMessage {
    let severity = match event.severity {
        Severity::Info => MavSeverity::MAV_SEVERITY_INFO,
        Severity::Notice => MavSeverity::MAV_SEVERITY_NOTICE,
        Severity::Warning => MavSeverity::MAV_SEVERITY_WARNING,
        Severity::Critical => MavSeverity::MAV_SEVERITY_CRITICAL,
    };
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: event.statustext().into(),
    })
}
