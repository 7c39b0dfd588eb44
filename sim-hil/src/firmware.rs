//! The AgileX base firmware as the host sees it over CAN (protocol v2).
//!
//! - Boots in **standby**: only 0x421 is obeyed until it asks for CAN control (`01`).
//! - In CAN mode, 0x111 motion commands drive the vehicle; the brake (0x131) must be released.
//! - **Watchdog**: no 0x111 for 500 ms → the setpoint drops to zero and the
//!   [`COMMS_LOSS`] error bit is set (cleared by the next command or by 0x441).
//! - **E-stop** and **RC takeover** are injected by the simulation: E-stop reports vehicle
//!   state 1 and stops the vehicle; RC takeover reports a non-CAN control mode and ignores the
//!   host until 0x421 is sent again after the takeover ends.
//! - Feedback: 0x221 motion state and 0x311 odometry every 20 ms, 0x211 system state every
//!   100 ms, each with the vehicle's actual values.
//!
//! Pure state machine: time is passed in, frames go in and out as [`Message`]s.

use crate::vehicle::Vehicle;
use serp_core::kinematics::{Control, Kinematics};
use serp_hal::agilex::{
    self, Brake, ControlMode, ControlModeRequest, Decivolts, ErrorBits, Message, Motion, Odometry,
    SystemState, VehicleState,
};

/// Error bit set when the host's motion commands stop (SDK: "high-level communication loss").
pub const COMMS_LOSS: u16 = 0x0200;
/// Motion-command watchdog [s].
pub const WATCHDOG: f64 = 0.5;
/// Period of 0x221 and 0x311 [s].
pub const MOTION_PERIOD: f64 = 0.02;
/// Period of 0x211 [s].
pub const SYSTEM_PERIOD: f64 = 0.1;
/// Slack for deadline comparisons [s]: periods accumulate rounding error.
const EPS: f64 = 1e-9;
/// Control-mode code reported while the RC transmitter has control.
const RC_MODE: u8 = 3;

/// Emulated firmware state.
#[derive(Clone, Debug)]
pub struct Firmware {
    mode: ControlMode,
    estop: bool,
    rc_takeover: bool,
    brake_locked: bool,
    command: Motion,
    last_command_at: Option<f64>,
    errors: u16,
    count: u8,
    next_motion: f64,
    next_system: f64,
    track: f64,
    battery: Decivolts,
}

impl Firmware {
    /// Firmware of a base with wheel separation `track` [m], booted at time 0 in standby
    /// with the brake locked.
    pub fn new(track: f64) -> Self {
        Firmware {
            mode: ControlMode::Standby,
            estop: false,
            rc_takeover: false,
            brake_locked: true,
            command: Motion::ZERO,
            last_command_at: None,
            errors: 0,
            count: 0,
            next_motion: 0.0,
            next_system: 0.0,
            track,
            battery: Decivolts::from_raw(252),
        }
    }

    /// Handles one host frame received at `now` [s].
    pub fn on_message(&mut self, now: f64, message: &Message) {
        match *message {
            Message::ControlModeRequest(ControlModeRequest::Can) if !self.rc_takeover => {
                self.mode = ControlMode::Can;
            }
            Message::ControlModeRequest(ControlModeRequest::Standby) if !self.rc_takeover => {
                self.mode = ControlMode::Standby;
            }
            Message::Brake(b) if self.mode == ControlMode::Can => {
                self.brake_locked = b == Brake::Lock;
            }
            Message::MotionCommand(m) if self.mode == ControlMode::Can => {
                self.command = m;
                self.last_command_at = Some(now);
                self.errors &= !COMMS_LOSS;
            }
            Message::ErrorClear(_) => self.errors = 0,
            _ => {}
        }
    }

    /// Presses (`true`) or releases the physical E-stop.
    pub fn set_estop(&mut self, pressed: bool) {
        self.estop = pressed;
    }

    /// Starts or ends an RC takeover; after it ends the base stays out of CAN mode until the
    /// host asks again with 0x421.
    pub fn set_rc_takeover(&mut self, active: bool) {
        self.rc_takeover = active;
        self.mode = if active {
            ControlMode::Remote(RC_MODE)
        } else {
            ControlMode::Standby
        };
    }

    /// Control mode as reported in 0x211.
    pub fn mode(&self) -> ControlMode {
        self.mode
    }

    /// Error bits as reported in 0x211.
    pub fn errors(&self) -> u16 {
        self.errors
    }

    /// The actuator setpoint for `vehicle` at `now`: the host's command while in CAN mode,
    /// brake released, no E-stop and the watchdog fed; zero otherwise.
    pub fn setpoint(&mut self, now: f64, kinematics: Kinematics) -> Control {
        let fresh = self.last_command_at.is_some_and(|t| now - t <= WATCHDOG);
        if self.last_command_at.is_some() && !fresh {
            self.errors |= COMMS_LOSS;
        }
        let drive = self.mode == ControlMode::Can && fresh && !self.estop && !self.brake_locked;
        if !drive {
            return Control::default();
        }
        let m = self.command;
        let steer = match kinematics {
            Kinematics::Bicycle { wheelbase } => {
                agilex::centre_from_inner(m.steering.to_f64(), wheelbase, self.track)
            }
            Kinematics::DiffDrive => m.angular.to_f64(),
        };
        Control {
            v: m.linear.to_f64(),
            steer,
        }
    }

    /// Appends the feedback frames due at `now` to `out`, describing `vehicle`.
    pub fn due_feedback(&mut self, now: f64, vehicle: &Vehicle, out: &mut Vec<Message>) {
        if now + EPS >= self.next_motion {
            self.next_motion = next_due(self.next_motion, now, MOTION_PERIOD);
            out.push(Message::MotionState(self.motion_state(vehicle)));
            let [left, right] = vehicle.odometry();
            out.push(Message::Odometry(Odometry {
                left_mm: millimetres(left),
                right_mm: millimetres(right),
            }));
        }
        if now + EPS >= self.next_system {
            self.next_system = next_due(self.next_system, now, SYSTEM_PERIOD);
            self.count = self.count.wrapping_add(1);
            out.push(Message::SystemState(self.system_state()));
        }
    }

    fn system_state(&self) -> SystemState {
        SystemState {
            vehicle_state: if self.estop {
                VehicleState::EStop
            } else {
                VehicleState::Normal
            },
            control_mode: self.mode,
            battery: self.battery,
            errors: ErrorBits::from_bits(self.errors),
            count: self.count,
        }
    }

    fn motion_state(&self, vehicle: &Vehicle) -> Motion {
        let actual = vehicle.actual();
        let (angular, inner) = match vehicle.profile().kinematics {
            Kinematics::Bicycle { wheelbase } => (
                vehicle.yaw_rate(),
                agilex::inner_from_centre(actual.steer, wheelbase, self.track),
            ),
            Kinematics::DiffDrive => (actual.steer, 0.0),
        };
        Motion::new(actual.v, angular, 0.0, inner).unwrap_or(Motion::ZERO)
    }
}

/// The next deadline after `now` on the grid `previous + k·period` (no burst after a stall).
fn next_due(previous: f64, now: f64, period: f64) -> f64 {
    let behind = ((now + EPS - previous) / period).floor() + 1.0;
    previous + behind.max(1.0) * period
}

/// Metres to whole millimetres, saturating at the i32 range.
fn millimetres(m: f64) -> i32 {
    (m * 1e3).clamp(i32::MIN as f64, i32::MAX as f64) as i32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vehicle::VehicleProfile;
    use serp_core::kinematics::Pose;

    const HUNTER: Kinematics = Kinematics::Bicycle { wheelbase: 0.65 };

    fn drive_command(v: f64) -> Message {
        Message::MotionCommand(Motion::new(v, 0.0, 0.0, 0.1).unwrap())
    }

    #[test]
    fn standby_ignores_motion_until_can_mode_is_requested() {
        let mut fw = Firmware::new(0.605);
        fw.on_message(0.0, &drive_command(1.0));
        assert_eq!(fw.setpoint(0.01, HUNTER), Control::default());
        fw.on_message(0.02, &Message::ControlModeRequest(ControlModeRequest::Can));
        fw.on_message(0.03, &Message::Brake(Brake::Release));
        fw.on_message(0.04, &drive_command(1.0));
        let sp = fw.setpoint(0.05, HUNTER);
        assert_eq!(sp.v, 1.0);
        let centre = agilex::centre_from_inner(0.1, 0.65, 0.605);
        assert!((sp.steer - centre).abs() < 1e-12 && sp.steer < 0.1);
    }

    #[test]
    fn the_watchdog_stops_after_500_ms_and_sets_the_error_bit() {
        let mut fw = Firmware::new(0.605);
        fw.on_message(0.0, &Message::ControlModeRequest(ControlModeRequest::Can));
        fw.on_message(0.0, &Message::Brake(Brake::Release));
        fw.on_message(1.0, &drive_command(0.5));
        assert_eq!(fw.setpoint(1.49, HUNTER).v, 0.5);
        assert_eq!(fw.errors() & COMMS_LOSS, 0);
        assert_eq!(fw.setpoint(1.51, HUNTER).v, 0.0);
        assert_eq!(fw.errors() & COMMS_LOSS, COMMS_LOSS);
        fw.on_message(1.6, &drive_command(0.5));
        assert_eq!(fw.errors() & COMMS_LOSS, 0, "a new command clears it");
    }

    #[test]
    fn e_stop_and_rc_takeover_stop_and_are_reported() {
        let vehicle = Vehicle::new(VehicleProfile::hunter2(), Pose::default());
        let mut fw = Firmware::new(0.605);
        fw.on_message(0.0, &Message::ControlModeRequest(ControlModeRequest::Can));
        fw.on_message(0.0, &Message::Brake(Brake::Release));
        fw.on_message(0.1, &drive_command(0.5));
        fw.set_estop(true);
        assert_eq!(fw.setpoint(0.11, HUNTER).v, 0.0);
        let mut out = Vec::new();
        fw.due_feedback(0.2, &vehicle, &mut out);
        let state = out.iter().find_map(|m| match m {
            Message::SystemState(s) => Some(*s),
            _ => None,
        });
        assert_eq!(state.unwrap().vehicle_state, VehicleState::EStop);
        fw.set_estop(false);
        fw.set_rc_takeover(true);
        fw.on_message(0.3, &Message::ControlModeRequest(ControlModeRequest::Can));
        fw.on_message(0.3, &drive_command(0.5));
        assert_eq!(fw.setpoint(0.31, HUNTER).v, 0.0, "RC has control");
        fw.set_rc_takeover(false);
        assert_eq!(fw.mode(), ControlMode::Standby, "host must ask again");
    }

    #[test]
    fn feedback_goes_out_at_the_documented_periods() {
        let vehicle = Vehicle::new(VehicleProfile::hunter2(), Pose::default());
        let mut fw = Firmware::new(0.605);
        let mut out = Vec::new();
        for i in 0..=200 {
            fw.due_feedback(i as f64 * 0.005, &vehicle, &mut out);
        }
        let count = |id: u16| out.iter().filter(|m| m.id() == id).count();
        assert_eq!(count(0x221), 51, "every 20 ms over 1 s, both ends");
        assert_eq!(count(0x311), 51);
        assert_eq!(count(0x211), 11);
    }
}
