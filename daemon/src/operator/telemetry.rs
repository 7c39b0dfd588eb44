//! What serpd tells the ground station, built from the daemon's status.
//!
//! - HEARTBEAT (1 Hz): armed flag, mode (GUIDED while driving, HOLD otherwise), system status
//!   from the latch and the base.
//! - At 5 Hz: SYS_STATUS, LOCAL_POSITION_NED, ATTITUDE, VFR_HUD, and with `[operator] origin`
//!   GLOBAL_POSITION_INT — what QGroundControl and MAVProxy's map place the robot by.
//! - With an origin, every 5 s and on request: HOME_POSITION and GPS_GLOBAL_ORIGIN (both the
//!   origin).
//! - On request: AUTOPILOT_VERSION (capabilities).
//!
//! Frames: serp's world frame is x forward/north, y left (west), θ counter-clockwise; MAVLink's
//! LOCAL_NED is north-east-down: north = x, east = −y, yaw = −θ.

use super::Identity;
use super::authority::{MODE_GUIDED, MODE_HOLD};
use super::geo::{Origin, to_e7};
use crate::safety::{Arming, StopReason};
use crate::state::{Mode, Status};
use mavlink::dialects::ardupilotmega::{
    ATTITUDE_DATA, AUTOPILOT_VERSION_DATA, GLOBAL_POSITION_INT_DATA, GPS_GLOBAL_ORIGIN_DATA,
    HEARTBEAT_DATA, HOME_POSITION_DATA, LOCAL_POSITION_NED_DATA, MavMessage, MavModeFlag,
    MavProtocolCapability, MavState, MavSysStatusSensor, SYS_STATUS_DATA, VFR_HUD_DATA,
};
use serp_hal::base::Health;

/// The HEARTBEAT of a robot in `status`, `arming`, with its base in `health`.
pub fn heartbeat(
    identity: &Identity,
    status: &Status,
    arming: Arming,
    health: Health,
) -> MavMessage {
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
        mavtype: identity.mavtype,
        autopilot: identity.autopilot,
        base_mode,
        system_status: system_status(arming, health),
        mavlink_version: 3,
    })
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

/// What the 5 Hz telemetry needs besides the status.
#[derive(Clone, Copy, Debug)]
pub struct Scales {
    /// Vehicle speed limit [m/s] (VFR_HUD throttle).
    pub max_speed: f64,
    /// Control-loop period [ms] (SYS_STATUS load).
    pub tick_period_ms: f64,
}

/// The 5 Hz messages for `status` at `time_boot_ms`, pushed to `out`.
pub fn periodic(
    status: &Status,
    time_boot_ms: u32,
    scales: Scales,
    origin: Option<&Origin>,
    out: &mut Vec<MavMessage>,
) {
    let s = status;
    out.push(sys_status(s, scales.tick_period_ms));
    let (sin, cos) = s.pose.theta.sin_cos();
    let (north_v, east_v) = (s.speed * cos, -s.speed * sin);
    out.push(MavMessage::LOCAL_POSITION_NED(LOCAL_POSITION_NED_DATA {
        time_boot_ms,
        x: s.pose.x as f32,
        y: -s.pose.y as f32,
        z: 0.0,
        vx: north_v as f32,
        vy: east_v as f32,
        vz: 0.0,
    }));
    out.push(MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms,
        yaw: -s.pose.theta as f32,
        yawspeed: -s.yaw_rate as f32,
        ..Default::default()
    }));
    let heading = (-s.pose.theta).to_degrees().rem_euclid(360.0);
    out.push(MavMessage::VFR_HUD(VFR_HUD_DATA {
        airspeed: s.speed.abs() as f32,
        groundspeed: s.speed.abs() as f32,
        heading: heading.round() as i16 % 360,
        throttle: ((s.command[0].abs() / scales.max_speed) * 100.0).clamp(0.0, 100.0) as u16,
        ..Default::default()
    }));
    if let Some(origin) = origin.filter(|_| s.localised) {
        let (lat, lon) = origin.to_geo(s.pose.x, s.pose.y);
        out.push(MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms,
            lat: to_e7(lat),
            lon: to_e7(lon),
            alt: (origin.alt * 1e3).round() as i32,
            relative_alt: 0,
            vx: centimetres(north_v),
            vy: centimetres(east_v),
            vz: 0,
            hdg: ((heading * 100.0).round() as u16) % 36_000,
        }));
    }
}

fn centimetres(metres_per_second: f64) -> i16 {
    (metres_per_second * 100.0)
        .round()
        .clamp(-32_767.0, 32_767.0) as i16
}

/// HOME_POSITION and GPS_GLOBAL_ORIGIN, both at `origin`.
pub fn origin_messages(origin: &Origin, out: &mut Vec<MavMessage>) {
    let (lat, lon, alt) = (
        to_e7(origin.lat),
        to_e7(origin.lon),
        (origin.alt * 1e3).round() as i32,
    );
    out.push(MavMessage::HOME_POSITION(HOME_POSITION_DATA {
        latitude: lat,
        longitude: lon,
        altitude: alt,
        q: [1.0, 0.0, 0.0, 0.0],
        ..Default::default()
    }));
    out.push(MavMessage::GPS_GLOBAL_ORIGIN(GPS_GLOBAL_ORIGIN_DATA {
        latitude: lat,
        longitude: lon,
        altitude: alt,
    }));
}

/// AUTOPILOT_VERSION: what the link speaks (MAVLink 2, float parameters, COMMAND_INT, guided
/// goals in local and global frames, mission items as INT).
pub fn autopilot_version(identity: &Identity) -> MavMessage {
    #[allow(deprecated)]
    let capabilities = MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_MISSION_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_GLOBAL_INT
        | MavProtocolCapability::MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION;
    MavMessage::AUTOPILOT_VERSION(AUTOPILOT_VERSION_DATA {
        capabilities,
        uid: u64::from(identity.system_id),
        ..Default::default()
    })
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

#[cfg(test)]
mod tests {
    use super::*;
    use serp_core::kinematics::Pose;

    #[test]
    fn the_global_position_is_the_local_pose_placed_at_the_origin() {
        let origin = Origin::new([47.0, 8.0, 420.0]).unwrap();
        let status = Status {
            pose: Pose {
                x: 10.0,
                y: 5.0,
                theta: std::f64::consts::FRAC_PI_2,
            },
            localised: true,
            speed: 1.0,
            ..Status::default()
        };
        let scales = Scales {
            max_speed: 1.5,
            tick_period_ms: 20.0,
        };
        let mut out = Vec::new();
        periodic(&status, 5, scales, Some(&origin), &mut out);
        let Some(MavMessage::GLOBAL_POSITION_INT(g)) = out.last() else {
            panic!("{out:?}");
        };
        let (x, y) = origin.to_world(f64::from(g.lat) * 1e-7, f64::from(g.lon) * 1e-7);
        assert!((x - 10.0).abs() < 0.02 && (y - 5.0).abs() < 0.02, "{x} {y}");
        assert_eq!(g.hdg, 27_000, "facing west (θ = 90°) is heading 270°");
        assert_eq!((g.vx, g.vy), (0, -100), "1 m/s west is −1 m/s east");
        assert_eq!(g.alt, 420_000);
        let mut out = Vec::new();
        let lost = Status {
            localised: false,
            ..status
        };
        periodic(&lost, 5, scales, Some(&origin), &mut out);
        assert!(
            !out.iter()
                .any(|m| matches!(m, MavMessage::GLOBAL_POSITION_INT(_)))
        );
    }
}
