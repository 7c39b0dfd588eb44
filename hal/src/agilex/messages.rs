//! Typed contents of the AgileX v2 frames.

use super::fixed::{Decivolts, Milli, ScaleError};

/// Body motion, the payload of both the 0x111 motion command and the 0x221 motion state.
///
/// Which fields a base uses depends on its kinematics: a differential-drive base (Scout) uses
/// `linear` and `angular`; an Ackermann base (Hunter) uses `linear` and `steering`; `lateral` is
/// for omnidirectional bases. Unused fields are sent as zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Motion {
    /// Forward speed, 0.001 m/s.
    pub linear: Milli,
    /// Yaw rate, 0.001 rad/s, positive counter-clockwise.
    pub angular: Milli,
    /// Sideways speed, 0.001 m/s.
    pub lateral: Milli,
    /// Steering angle of the **inner** front wheel, 0.001 rad (Hunter: ±0.576 rad). Convert a
    /// planner's centre (bicycle) angle with [`super::inner_from_centre`].
    pub steering: Milli,
}

impl Motion {
    /// All zero: stand still, wheels straight.
    pub const ZERO: Motion = Motion {
        linear: Milli::ZERO,
        angular: Milli::ZERO,
        lateral: Milli::ZERO,
        steering: Milli::ZERO,
    };

    /// Scales physical values (m/s, rad/s, m/s, inner-wheel rad) with the protocol's rule
    /// (truncation toward zero, saturation; see [`super::fixed`]). Fails, naming the field, if
    /// any value is not finite.
    pub fn new(
        linear_mps: f64,
        angular_radps: f64,
        lateral_mps: f64,
        steering_rad: f64,
    ) -> Result<Motion, ScaleError> {
        Ok(Motion {
            linear: Milli::scale("linear", linear_mps)?,
            angular: Milli::scale("angular", angular_radps)?,
            lateral: Milli::scale("lateral", lateral_mps)?,
            steering: Milli::scale("steering", steering_rad)?,
        })
    }
}

/// Brake command (0x131).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Brake {
    /// Release the brake (byte 0 = 0): required before the base will move.
    Release,
    /// Lock the brake (byte 0 = 1).
    Lock,
}

/// Vehicle state reported in 0x211 byte 0.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum VehicleState {
    /// 0: normal operation.
    Normal,
    /// 1: the physical emergency stop is pressed; the daemon must stop its output.
    EStop,
    /// 2: the base reports an exception (see the error bits).
    Exception,
    /// Any other value, kept raw. Never holds 0, 1 or 2 when produced by [`super::decode`].
    Unknown(u8),
}

impl VehicleState {
    /// Interprets the raw byte.
    pub const fn from_raw(raw: u8) -> VehicleState {
        match raw {
            0 => VehicleState::Normal,
            1 => VehicleState::EStop,
            2 => VehicleState::Exception,
            other => VehicleState::Unknown(other),
        }
    }

    /// The raw byte.
    pub const fn raw(self) -> u8 {
        match self {
            VehicleState::Normal => 0,
            VehicleState::EStop => 1,
            VehicleState::Exception => 2,
            VehicleState::Unknown(raw) => raw,
        }
    }
}

/// Control mode reported in 0x211 byte 1: who the base is obeying.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControlMode {
    /// 0: standby, obeying nobody (the state after boot).
    Standby,
    /// 1: obeying CAN commands — the only mode in which the daemon may drive.
    Can,
    /// Any other value (remote control or another source has taken over), kept raw. Never holds
    /// 0 or 1 when produced by [`super::decode`]; the daemon must stop its output.
    Remote(u8),
}

impl ControlMode {
    /// Interprets the raw byte.
    pub const fn from_raw(raw: u8) -> ControlMode {
        match raw {
            0 => ControlMode::Standby,
            1 => ControlMode::Can,
            other => ControlMode::Remote(other),
        }
    }

    /// The raw byte.
    pub const fn raw(self) -> u8 {
        match self {
            ControlMode::Standby => 0,
            ControlMode::Can => 1,
            ControlMode::Remote(raw) => raw,
        }
    }
}

/// The 16 error bits of 0x211 bytes 4-5 (big-endian), kept raw.
///
/// The project's protocol facts do not yet name the individual bits, so none are named here:
/// test bits with [`ErrorBits::is_set`] and log the value in hex. Zero means no error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ErrorBits(u16);

impl ErrorBits {
    /// No error bit set.
    pub const NONE: ErrorBits = ErrorBits(0);

    /// Wraps the raw 16-bit value.
    pub const fn from_bits(bits: u16) -> ErrorBits {
        ErrorBits(bits)
    }

    /// The raw 16-bit value.
    pub const fn bits(self) -> u16 {
        self.0
    }

    /// True if no error bit is set.
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// True if bit `bit` (0 = least significant, up to 15) is set; false for `bit` ≥ 16.
    pub const fn is_set(self, bit: u32) -> bool {
        bit < 16 && self.0 & (1 << bit) != 0
    }

    /// True if every bit set in `mask` is also set here.
    pub const fn contains(self, mask: ErrorBits) -> bool {
        self.0 & mask.0 == mask.0
    }
}

/// System state (0x211), reported by the base every 100 ms.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct SystemState {
    /// Byte 0: normal, E-stop or exception.
    pub vehicle_state: VehicleState,
    /// Byte 1: standby, CAN or another controller.
    pub control_mode: ControlMode,
    /// Bytes 2-3: battery voltage, 0.1 V.
    pub battery: Decivolts,
    /// Bytes 4-5: error bits.
    pub errors: ErrorBits,
    /// Byte 7: rolling frame counter (byte 6 is reserved and sent as zero).
    pub count: u8,
}

impl SystemState {
    /// True when the daemon may command motion: no E-stop and the base obeys CAN.
    pub fn allows_can_motion(&self) -> bool {
        self.vehicle_state != VehicleState::EStop && self.control_mode == ControlMode::Can
    }
}

/// Wheel odometry (0x311): distance travelled by each side since power-on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct Odometry {
    /// Left wheel, mm (signed, wraps as i32 on the base).
    pub left_mm: i32,
    /// Right wheel, mm (signed, wraps as i32 on the base).
    pub right_mm: i32,
}

/// Control-mode request (0x421).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControlModeRequest {
    /// 0x00: go to standby (stop obeying CAN motion commands).
    Standby,
    /// 0x01: obey CAN commands. Sent repeatedly at start-up until 0x211 reports CAN.
    Can,
}

/// Error clear request (0x441).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ErrorClear {
    /// The error code to clear; [`ErrorClear::ALL_NON_CRITICAL`] (0xFF) clears every
    /// non-critical error.
    pub code: u8,
}

impl ErrorClear {
    /// The code that clears every non-critical error.
    pub const ALL_NON_CRITICAL: u8 = 0xFF;
}
