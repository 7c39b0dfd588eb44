//! serp-hal: vehicle and sensor I/O behind traits.
//!
//! - [`can`]: the CAN frame type, the async transport trait and its transports (SocketCAN on
//!   `can0`/`vcan0`; cannelloni-format UDP where no kernel CAN exists).
//! - [`agilex`]: the AgileX v2 CAN protocol (Hunter, Scout): frame codecs and steering-angle
//!   conversion.
//! - [`base`]: the robot base behind the [`base::Base`] trait, and its AgileX driver.
//! - [`perception`]: the perception feed's datagram format (pose, scan points, objects in
//!   view) between the simulator or the robot's perception and the daemon.

pub mod agilex;
pub mod base;
pub mod can;
pub mod logging;
pub mod perception;
