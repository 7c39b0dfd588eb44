//! The 11-bit CAN identifiers of the AgileX v2 frames this crate understands.
//!
//! Group 0x1xx are host → base commands, 0x2xx/0x3xx base → host feedback, 0x4xx host → base
//! configuration. The bus runs at 500 kbit/s with standard (11-bit) identifiers.

/// Motion command, host → base, every 20 ms; the base stops after 500 ms without one.
pub const MOTION_COMMAND: u16 = 0x111;
/// Brake lock/release command, host → base, on event.
pub const BRAKE_COMMAND: u16 = 0x131;
/// System state (vehicle state, control mode, battery, error bits), base → host, every 100 ms.
pub const SYSTEM_STATE: u16 = 0x211;
/// Measured motion, same layout as [`MOTION_COMMAND`], base → host, every 20 ms.
pub const MOTION_STATE: u16 = 0x221;
/// Wheel odometry (left/right, mm), base → host, every 20 ms.
pub const ODOMETRY: u16 = 0x311;
/// Control-mode request (standby / CAN), host → base; the base obeys only this frame until it
/// has received "CAN".
pub const CONTROL_MODE_REQUEST: u16 = 0x421;
/// Error clear request, host → base, on event.
pub const ERROR_CLEAR: u16 = 0x441;

/// Every identifier [`super::decode`] accepts, in ascending order.
pub const ALL: [u16; 7] = [
    MOTION_COMMAND,
    BRAKE_COMMAND,
    SYSTEM_STATE,
    MOTION_STATE,
    ODOMETRY,
    CONTROL_MODE_REQUEST,
    ERROR_CLEAR,
];
