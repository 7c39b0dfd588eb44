//! MAVLink on the wire, for the links where safety depends on it: the operator's ground
//! station (kill, arm, goals, parameters) and the flight controller.
//!
//! - [`frame`]: what the bytes at a position are — a valid frame (magic, length, known message
//!   id, CRC with its CRC_EXTRA) or why not.
//! - [`datagram`]: the frames of one UDP datagram; nothing is carried over to the next, so a
//!   stray partial header cannot hold back a kill that follows it.
//! - [`stream`]: frames of a serial byte stream, resynchronised on the next magic byte.
//! - [`encode`]: MAVLink 2 frames with sequence numbers and, with a key, signatures.
//! - [`signing`]: MAVLink 2 message signing (SHA-256, 48-bit timestamps, per-stream replay
//!   protection); [`key_file`]: the 32-byte key on disk, mode 0600.
//! - [`socket`]: a UDP socket that reports each datagram's kernel arrival time.
//! - [`address`]: connection strings (`udpin:`, `udpout:`, `tcpout:`, `serial:`);
//!   [`connection`]: a link to one peer (a flight controller) over any of them.
//!
//! Message payloads are (de)serialised by the `mavlink` crate's ardupilotmega dialect (which
//! includes common); everything between the payload and the socket is here.

pub mod address;
pub mod connection;
pub mod datagram;
pub mod encode;
pub mod frame;
pub mod key_file;
pub mod signing;
pub mod socket;
pub mod stream;

pub use datagram::{Frames, Leftovers, frames};
pub use encode::{Encoder, FrameBuf, Sender};
pub use frame::{FrameRef, Version};
pub use signing::{Check, SecretKey, Signer, Verifier};
pub use socket::{DatagramSocket, Received};
pub use stream::StreamDecoder;
