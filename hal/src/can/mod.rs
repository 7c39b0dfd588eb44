//! CAN frames and transports.
//!
//! - [`CanFrame`] / [`CanId`]: checked, fixed-size, `Copy` frames (classic, remote, CAN FD) that
//!   print like `candump`.
//! - [`CanTransport`]: the async link trait (`&self` methods, so one `Arc`'d transport serves a
//!   sending and a receiving task), with [`SocketCanTransport`] (kernel `can0`/`vcan0`) and
//!   [`UdpTransport`] (cannelloni-format UDP, for machines without kernel CAN and for remote
//!   hardware-in-the-loop through a `cannelloni` peer).
//! - [`open`]: picks a transport from a spec string: `vcan0` or
//!   `udp://LOCAL_IP:PORT,REMOTE_IP:PORT`.
//! - [`cannelloni`]: the UDP packet codec on its own (for tools, fuzzing and tests).

pub mod cannelloni;
pub mod frame;
pub mod socketcan;
pub mod transport;
pub mod udp;

pub use self::frame::{CanFrame, CanId, FrameError, FrameKind};
pub use self::socketcan::SocketCanTransport;
pub use self::transport::{
    AnyTransport, CanError, CanTransport, TransportSpec, TransportStats, open,
};
pub use self::udp::UdpTransport;
