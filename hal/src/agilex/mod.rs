//! AgileX v2 protocol (Hunter, Scout): a pure codec for its CAN frames and the Ackermann
//! steering-angle conversion. No I/O and no dependency on a CAN frame type: [`decode`] takes
//! `(id, payload)` and [`encode`] returns a [`Frame8`] (id, 8 data bytes, length); an adapter
//! to the crate's CAN frame type lives elsewhere.
//!
//! Protocol summary (500 kbit/s, 11-bit ids, big-endian fields):
//!
//! | id | direction | message | payload |
//! |---|---|---|---|
//! | 0x111 | host → base | [`Message::MotionCommand`] | 4 × i16: linear 0.001 m/s, angular 0.001 rad/s, lateral 0.001 m/s, inner steering 0.001 rad |
//! | 0x131 | host → base | [`Message::Brake`] | byte 0: 0 release, 1 lock (1 byte) |
//! | 0x211 | base → host | [`Message::SystemState`] | state, mode, battery u16 0.1 V, error bits u16, reserved, count |
//! | 0x221 | base → host | [`Message::MotionState`] | as 0x111 |
//! | 0x311 | base → host | [`Message::Odometry`] | 2 × i32: left, right, mm |
//! | 0x421 | host → base | [`Message::ControlModeRequest`] | byte 0: 0 standby, 1 CAN (1 byte) |
//! | 0x441 | host → base | [`Message::ErrorClear`] | byte 0: code, 0xFF all non-critical (1 byte) |
//!
//! Physical values are scaled by truncation toward zero, as the vendor SDK does, but saturate
//! instead of wrapping and reject NaN/∞ (see [`fixed`]). The file `hal/dbc/agilex_v2.dbc`
//! describes the same frames; a test checks it against this codec with cantools.
//!
//! ```
//! use serp_hal::agilex::{self, Message, Motion};
//!
//! let cmd = Message::MotionCommand(Motion::new(0.15, 0.0, 0.0, 0.0)?);
//! let frame = agilex::encode(&cmd);
//! assert_eq!((frame.id, frame.payload()), (0x111, &[0x00, 0x96, 0, 0, 0, 0, 0, 0][..]));
//! assert_eq!(agilex::decode(frame.id, frame.payload()), Ok(cmd));
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod codec;
pub mod fixed;
pub mod ids;
mod messages;
mod steering;

pub use codec::{DecodeError, Frame8, Message, decode, encode};
pub use fixed::{Decivolts, Milli, ScaleError};
pub use messages::{
    Brake, ControlMode, ControlModeRequest, ErrorBits, ErrorClear, Motion, Odometry, SystemState,
    VehicleState,
};
pub use steering::{
    HUNTER_MAX_INNER_STEER_RAD, HUNTER2_TRACK_M, HUNTER2_WHEELBASE_M, centre_from_inner,
    inner_from_centre,
};

#[cfg(test)]
mod tests;
