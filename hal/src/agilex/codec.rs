//! Byte-level encoding and decoding of AgileX v2 frames (all multi-byte fields big-endian).

use std::fmt;

use super::fixed::{Decivolts, Milli};
use super::ids;
use super::messages::{
    Brake, ControlMode, ControlModeRequest, ErrorBits, ErrorClear, Motion, Odometry, SystemState,
    VehicleState,
};

/// Length of the periodic and motion frames (0x111, 0x211, 0x221, 0x311).
const FULL_LEN: usize = 8;
/// Length of the event frames (0x131, 0x421, 0x441) as sent by [`encode`]: byte 0 carries the
/// value, the rest is zero padding, as the vendor SDK sends 0x421 and 0x441 (firmware that
/// checks the DLC expects 8). [`decode`] accepts any length from 1 (e.g. the cannelloni test
/// vector's `len 1, data 01`) and reads byte 0 only.
const EVENT_LEN: usize = 8;
/// Shortest event frame [`decode`] accepts.
const EVENT_MIN_LEN: usize = 1;
/// Largest classic CAN payload.
const MAX_LEN: usize = 8;

/// One decoded AgileX v2 frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Message {
    /// 0x111, host → base: drive command.
    MotionCommand(Motion),
    /// 0x131, host → base: brake lock/release.
    Brake(Brake),
    /// 0x211, base → host: state, mode, battery, errors.
    SystemState(SystemState),
    /// 0x221, base → host: measured motion.
    MotionState(Motion),
    /// 0x311, base → host: wheel odometry.
    Odometry(Odometry),
    /// 0x421, host → base: standby / CAN control request.
    ControlModeRequest(ControlModeRequest),
    /// 0x441, host → base: clear errors.
    ErrorClear(ErrorClear),
}

impl Message {
    /// The CAN identifier this message travels under.
    pub const fn id(&self) -> u16 {
        match self {
            Message::MotionCommand(_) => ids::MOTION_COMMAND,
            Message::Brake(_) => ids::BRAKE_COMMAND,
            Message::SystemState(_) => ids::SYSTEM_STATE,
            Message::MotionState(_) => ids::MOTION_STATE,
            Message::Odometry(_) => ids::ODOMETRY,
            Message::ControlModeRequest(_) => ids::CONTROL_MODE_REQUEST,
            Message::ErrorClear(_) => ids::ERROR_CLEAR,
        }
    }
}

/// An encoded classic CAN frame, independent of any transport's frame type: identifier, the
/// first `len` bytes of `data` are the payload, the rest are zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Frame8 {
    /// 11-bit standard identifier.
    pub id: u16,
    /// Payload, zero-padded to 8 bytes.
    pub data: [u8; 8],
    /// Payload length (DLC), 1 … 8.
    pub len: usize,
}

impl Frame8 {
    /// The payload: the first `len` bytes of `data`.
    pub fn payload(&self) -> &[u8] {
        &self.data[..self.len.min(MAX_LEN)]
    }
}

/// Why a frame could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DecodeError {
    /// The identifier is not one of [`ids::ALL`].
    UnknownId {
        /// The identifier received.
        id: u16,
    },
    /// The payload is shorter than the message's layout needs.
    ShortFrame {
        /// The identifier received.
        id: u16,
        /// Minimum payload length for this identifier.
        expected: usize,
        /// Payload length received.
        actual: usize,
    },
    /// The payload is longer than a classic CAN frame (8 bytes).
    LongFrame {
        /// The identifier received.
        id: u16,
        /// Payload length received.
        actual: usize,
    },
    /// A byte holds a value the message does not define (e.g. brake byte 7).
    InvalidValue {
        /// The identifier received.
        id: u16,
        /// Index of the byte in the payload.
        byte: usize,
        /// The value found.
        value: u8,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            DecodeError::UnknownId { id } => {
                write!(f, "AgileX frame id {id:#05x} is not a known v2 message")
            }
            DecodeError::ShortFrame {
                id,
                expected,
                actual,
            } => write!(
                f,
                "AgileX frame {id:#05x} has {actual} data bytes, needs at least {expected}"
            ),
            DecodeError::LongFrame { id, actual } => write!(
                f,
                "AgileX frame {id:#05x} has {actual} data bytes, more than classic CAN's 8"
            ),
            DecodeError::InvalidValue { id, byte, value } => write!(
                f,
                "AgileX frame {id:#05x} byte {byte} holds undefined value {value:#04x}"
            ),
        }
    }
}

impl std::error::Error for DecodeError {}

/// Decodes one frame's payload. Never panics: unknown identifiers, payloads that are too short
/// or longer than 8 bytes, and undefined enum values in command frames are errors. Reserved
/// bytes are ignored.
pub fn decode(id: u16, data: &[u8]) -> Result<Message, DecodeError> {
    if !ids::ALL.contains(&id) {
        return Err(DecodeError::UnknownId { id });
    }
    if data.len() > MAX_LEN {
        return Err(DecodeError::LongFrame {
            id,
            actual: data.len(),
        });
    }
    match id {
        ids::MOTION_COMMAND => full(id, data).map(|b| Message::MotionCommand(motion_from(&b))),
        ids::MOTION_STATE => full(id, data).map(|b| Message::MotionState(motion_from(&b))),
        ids::SYSTEM_STATE => full(id, data).map(|b| Message::SystemState(system_from(&b))),
        ids::ODOMETRY => full(id, data).map(|b| Message::Odometry(odometry_from(&b))),
        ids::BRAKE_COMMAND => first(id, data).and_then(|v| brake_from(id, v)),
        ids::CONTROL_MODE_REQUEST => first(id, data).and_then(|v| mode_request_from(id, v)),
        _ => first(id, data).map(|code| Message::ErrorClear(ErrorClear { code })),
    }
}

/// Encodes a message. Infallible: every field type already holds an in-range bus value.
/// Periodic and motion frames are 8 bytes; 0x131, 0x421 and 0x441 are 1 byte.
pub fn encode(message: &Message) -> Frame8 {
    let id = message.id();
    match message {
        Message::MotionCommand(m) | Message::MotionState(m) => frame(id, motion_bytes(m)),
        Message::SystemState(s) => frame(id, system_bytes(s)),
        Message::Odometry(o) => frame(id, odometry_bytes(o)),
        Message::Brake(b) => event(id, brake_byte(*b)),
        Message::ControlModeRequest(r) => event(id, mode_request_byte(*r)),
        Message::ErrorClear(e) => event(id, e.code),
    }
}

/// The 8 payload bytes of a full-length frame, or a `ShortFrame` error.
fn full(id: u16, data: &[u8]) -> Result<[u8; FULL_LEN], DecodeError> {
    data.first_chunk::<FULL_LEN>()
        .copied()
        .ok_or(DecodeError::ShortFrame {
            id,
            expected: FULL_LEN,
            actual: data.len(),
        })
}

/// Byte 0 of an event frame, or a `ShortFrame` error.
fn first(id: u16, data: &[u8]) -> Result<u8, DecodeError> {
    data.first().copied().ok_or(DecodeError::ShortFrame {
        id,
        expected: EVENT_MIN_LEN,
        actual: data.len(),
    })
}

fn be_milli(hi: u8, lo: u8) -> Milli {
    Milli::from_raw(i16::from_be_bytes([hi, lo]))
}

fn motion_from(b: &[u8; 8]) -> Motion {
    Motion {
        linear: be_milli(b[0], b[1]),
        angular: be_milli(b[2], b[3]),
        lateral: be_milli(b[4], b[5]),
        steering: be_milli(b[6], b[7]),
    }
}

fn system_from(b: &[u8; 8]) -> SystemState {
    SystemState {
        vehicle_state: VehicleState::from_raw(b[0]),
        control_mode: ControlMode::from_raw(b[1]),
        battery: Decivolts::from_raw(u16::from_be_bytes([b[2], b[3]])),
        errors: ErrorBits::from_bits(u16::from_be_bytes([b[4], b[5]])),
        count: b[7],
    }
}

fn odometry_from(b: &[u8; 8]) -> Odometry {
    Odometry {
        left_mm: i32::from_be_bytes([b[0], b[1], b[2], b[3]]),
        right_mm: i32::from_be_bytes([b[4], b[5], b[6], b[7]]),
    }
}

fn brake_from(id: u16, value: u8) -> Result<Message, DecodeError> {
    match value {
        0 => Ok(Message::Brake(Brake::Release)),
        1 => Ok(Message::Brake(Brake::Lock)),
        _ => Err(DecodeError::InvalidValue { id, byte: 0, value }),
    }
}

fn mode_request_from(id: u16, value: u8) -> Result<Message, DecodeError> {
    match value {
        0 => Ok(Message::ControlModeRequest(ControlModeRequest::Standby)),
        1 => Ok(Message::ControlModeRequest(ControlModeRequest::Can)),
        _ => Err(DecodeError::InvalidValue { id, byte: 0, value }),
    }
}

fn frame(id: u16, data: [u8; 8]) -> Frame8 {
    Frame8 {
        id,
        data,
        len: FULL_LEN,
    }
}

fn event(id: u16, byte0: u8) -> Frame8 {
    let mut data = [0; 8];
    data[0] = byte0;
    Frame8 {
        id,
        data,
        len: EVENT_LEN,
    }
}

fn motion_bytes(m: &Motion) -> [u8; 8] {
    let [a, b] = m.linear.raw().to_be_bytes();
    let [c, d] = m.angular.raw().to_be_bytes();
    let [e, f] = m.lateral.raw().to_be_bytes();
    let [g, h] = m.steering.raw().to_be_bytes();
    [a, b, c, d, e, f, g, h]
}

fn system_bytes(s: &SystemState) -> [u8; 8] {
    let [v_hi, v_lo] = s.battery.raw().to_be_bytes();
    let [e_hi, e_lo] = s.errors.bits().to_be_bytes();
    let (state, mode) = (s.vehicle_state.raw(), s.control_mode.raw());
    [state, mode, v_hi, v_lo, e_hi, e_lo, 0, s.count]
}

fn odometry_bytes(o: &Odometry) -> [u8; 8] {
    let [a, b, c, d] = o.left_mm.to_be_bytes();
    let [e, f, g, h] = o.right_mm.to_be_bytes();
    [a, b, c, d, e, f, g, h]
}

fn brake_byte(b: Brake) -> u8 {
    match b {
        Brake::Release => 0,
        Brake::Lock => 1,
    }
}

fn mode_request_byte(r: ControlModeRequest) -> u8 {
    match r {
        ControlModeRequest::Standby => 0,
        ControlModeRequest::Can => 1,
    }
}
