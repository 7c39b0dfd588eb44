//! One MAVLink frame on the wire: where it starts, how long it is, whether its checksum holds.
//!
//! MAVLink 2 (magic `0xFD`):
//!
//! | offset | size | field |
//! |---|---|---|
//! | 0 | 1 | magic `0xFD` |
//! | 1 | 1 | payload length L |
//! | 2 | 1 | incompatibility flags (bit 0: signed; any other bit: not understood → drop) |
//! | 3 | 1 | compatibility flags (ignored) |
//! | 4 | 1 | sequence |
//! | 5 | 1 | system id |
//! | 6 | 1 | component id |
//! | 7 | 3 | message id, little-endian |
//! | 10 | L | payload (trailing zero bytes may be cut off by the sender) |
//! | 10 + L | 2 | CRC-16/MCRF4XX over bytes 1 .. 10 + L, then the message's CRC_EXTRA byte |
//! | 12 + L | 13 | signature, when signed: link id, 48-bit timestamp, 6 bytes of SHA-256 |
//!
//! MAVLink 1 (magic `0xFE`): length, sequence, system, component, message id (one byte),
//! payload, CRC; never signed.
//!
//! A frame is only *valid* when its message id belongs to the dialect and its CRC matches with
//! that message's CRC_EXTRA: the length byte alone proves nothing (one stray `FD FF` would
//! otherwise announce 255 bytes). [`candidate`] says what the bytes at the start of a buffer
//! are; the datagram and stream readers decide what to do with the answer.

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::ParserError;
use mavlink::{MavlinkVersion, Message};

/// First byte of a MAVLink 2 frame.
pub const MAGIC_V2: u8 = 0xFD;
/// First byte of a MAVLink 1 frame.
pub const MAGIC_V1: u8 = 0xFE;
/// Bytes before the payload of a MAVLink 2 frame (magic included).
pub const HEADER_V2: usize = 10;
/// Bytes before the payload of a MAVLink 1 frame (magic included).
pub const HEADER_V1: usize = 6;
/// Checksum bytes after the payload.
pub const CRC_LEN: usize = 2;
/// Signature bytes after the checksum of a signed MAVLink 2 frame.
pub const SIGNATURE_LEN: usize = 13;
/// The longest frame: a signed MAVLink 2 frame with 255 payload bytes.
pub const MAX_FRAME: usize = HEADER_V2 + 255 + CRC_LEN + SIGNATURE_LEN;
/// Incompatibility flag: the frame carries a signature.
pub const IFLAG_SIGNED: u8 = 0x01;

/// Which MAVLink version a frame is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Version {
    /// MAVLink 1 (`0xFE`).
    V1,
    /// MAVLink 2 (`0xFD`).
    V2,
}

impl Version {
    /// The version a frame starting with `byte` has, if `byte` is a magic.
    pub fn of_magic(byte: u8) -> Option<Version> {
        match byte {
            MAGIC_V2 => Some(Version::V2),
            MAGIC_V1 => Some(Version::V1),
            _ => None,
        }
    }

    fn header_len(self) -> usize {
        match self {
            Version::V1 => HEADER_V1,
            Version::V2 => HEADER_V2,
        }
    }
}

/// Why the bytes at a position are not a frame.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Invalid {
    /// The first byte is no magic.
    NoMagic,
    /// Incompatibility flags this reader does not understand (the specification says drop).
    Flags(u8),
    /// A message id the dialect does not know: its CRC cannot be checked.
    UnknownMessage(u32),
    /// The checksum does not match.
    Crc,
}

/// What the bytes at the start of a buffer are.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Candidate<'a> {
    /// A valid frame (checksum checked); the buffer may hold more after it.
    Frame(FrameRef<'a>),
    /// Possibly a frame, but the buffer ends before its announced end; `need` is its length.
    Incomplete {
        /// The whole frame's announced length [bytes].
        need: usize,
    },
    /// Not a frame.
    Invalid(Invalid),
}

/// How many bytes to drop from the front of `buf` to give up the candidate there: its first
/// byte and everything up to the next magic byte (all of `buf` if there is none).
pub fn skip_candidate(buf: &[u8]) -> usize {
    let after = buf.get(1..).unwrap_or_default();
    1 + after
        .iter()
        .position(|&b| Version::of_magic(b).is_some())
        .unwrap_or(after.len())
}

/// What the bytes at the start of `buf` are (`buf` must not be empty).
pub fn candidate(buf: &[u8]) -> Candidate<'_> {
    let Some(version) = buf.first().copied().and_then(Version::of_magic) else {
        return Candidate::Invalid(Invalid::NoMagic);
    };
    let header = version.header_len();
    if buf.len() < header {
        // Not even the header: wait for it (a stream) or drop it (a datagram).
        return Candidate::Incomplete { need: header };
    }
    let flags = if version == Version::V2 { buf[2] } else { 0 };
    if flags & !IFLAG_SIGNED != 0 {
        return Candidate::Invalid(Invalid::Flags(flags));
    }
    let payload_len = usize::from(buf[1]);
    let signature = if flags & IFLAG_SIGNED != 0 {
        SIGNATURE_LEN
    } else {
        0
    };
    let len = header + payload_len + CRC_LEN + signature;
    if buf.len() < len {
        return Candidate::Incomplete { need: len };
    }
    let frame = FrameRef {
        bytes: &buf[..len],
        version,
    };
    match frame.check_crc() {
        Ok(()) => Candidate::Frame(frame),
        Err(why) => Candidate::Invalid(why),
    }
}

/// A frame whose checksum holds, borrowed from the buffer it arrived in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FrameRef<'a> {
    bytes: &'a [u8],
    version: Version,
}

/// A frame's signature trailer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Signature {
    /// The sender's link id.
    pub link_id: u8,
    /// 48-bit timestamp [10 µs since 2015-01-01 00:00:00 UTC].
    pub timestamp: u64,
    /// The first 6 bytes of the SHA-256 over key, frame and the two fields above.
    pub value: [u8; 6],
}

impl<'a> FrameRef<'a> {
    /// A frame of `version` whose bytes [`candidate`] has already found valid.
    pub(crate) fn checked(bytes: &'a [u8], version: Version) -> Self {
        FrameRef { bytes, version }
    }

    /// The whole frame, magic to the last signature byte.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// MAVLink 1 or 2.
    pub fn version(&self) -> Version {
        self.version
    }

    /// The sender's sequence number.
    pub fn sequence(&self) -> u8 {
        match self.version {
            Version::V1 => self.bytes[2],
            Version::V2 => self.bytes[4],
        }
    }

    /// The sender's system id.
    pub fn system_id(&self) -> u8 {
        match self.version {
            Version::V1 => self.bytes[3],
            Version::V2 => self.bytes[5],
        }
    }

    /// The sender's component id.
    pub fn component_id(&self) -> u8 {
        match self.version {
            Version::V1 => self.bytes[4],
            Version::V2 => self.bytes[6],
        }
    }

    /// The message id.
    pub fn message_id(&self) -> u32 {
        message_id(self.version, self.bytes)
    }

    /// The payload as sent (MAVLink 2 senders cut trailing zero bytes).
    pub fn payload(&self) -> &'a [u8] {
        let start = self.version.header_len();
        &self.bytes[start..start + usize::from(self.bytes[1])]
    }

    /// Whether the frame carries a signature.
    pub fn is_signed(&self) -> bool {
        self.version == Version::V2 && self.bytes[2] & IFLAG_SIGNED != 0
    }

    /// The signature trailer, if signed.
    pub fn signature(&self) -> Option<Signature> {
        if !self.is_signed() {
            return None;
        }
        let s = &self.bytes[self.bytes.len() - SIGNATURE_LEN..];
        let mut stamp = [0u8; 8];
        stamp[..6].copy_from_slice(&s[1..7]);
        let mut value = [0u8; 6];
        value.copy_from_slice(&s[7..13]);
        Some(Signature {
            link_id: s[0],
            timestamp: u64::from_le_bytes(stamp),
            value,
        })
    }

    /// The bytes a signature covers after the key: the frame up to and including the
    /// signature's link id and timestamp (everything but the 6 signature bytes).
    pub fn signed_part(&self) -> &'a [u8] {
        &self.bytes[..self.bytes.len() - 6]
    }

    /// Decodes the payload into a message of the ardupilotmega dialect (which includes
    /// common). Fails on enum values the dialect does not know.
    pub fn decode(&self) -> Result<MavMessage, ParserError> {
        let version = match self.version {
            Version::V1 => MavlinkVersion::V1,
            Version::V2 => MavlinkVersion::V2,
        };
        MavMessage::parse(version, self.message_id(), self.payload())
    }

    fn check_crc(&self) -> Result<(), Invalid> {
        let id = self.message_id();
        let Some(extra) = crc_extra(id) else {
            return Err(Invalid::UnknownMessage(id));
        };
        let end = self.version.header_len() + usize::from(self.bytes[1]);
        let sent = u16::from_le_bytes([self.bytes[end], self.bytes[end + 1]]);
        if mavlink::calculate_crc(&self.bytes[1..end], extra) == sent {
            Ok(())
        } else {
            Err(Invalid::Crc)
        }
    }
}

/// The message id in the header of a frame of `version` (at least its header long).
fn message_id(version: Version, bytes: &[u8]) -> u32 {
    match version {
        Version::V1 => u32::from(bytes[5]),
        Version::V2 => u32::from_le_bytes([bytes[7], bytes[8], bytes[9], 0]),
    }
}

/// The CRC_EXTRA byte of message `id`, if the dialect knows it.
pub fn crc_extra(id: u32) -> Option<u8> {
    MavMessage::default_message_from_id(id).map(|_| MavMessage::extra_crc(id))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode::{Encoder, Sender};
    use mavlink::dialects::ardupilotmega::HEARTBEAT_DATA;

    fn heartbeat() -> Vec<u8> {
        let mut encoder = Encoder::new(Sender {
            system_id: 1,
            component_id: 1,
        });
        encoder
            .encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
            .to_vec()
    }

    #[test]
    fn a_valid_frame_is_found_and_its_fields_read() {
        let bytes = heartbeat();
        let Candidate::Frame(frame) = candidate(&bytes) else {
            panic!("{:?}", candidate(&bytes));
        };
        assert_eq!(frame.bytes().len(), bytes.len());
        assert_eq!((frame.system_id(), frame.component_id()), (1, 1));
        assert_eq!(frame.message_id(), 0);
        assert!(!frame.is_signed() && frame.signature().is_none());
        assert!(matches!(frame.decode(), Ok(MavMessage::HEARTBEAT(_))));
    }

    #[test]
    fn a_header_announcing_more_than_is_there_is_incomplete() {
        assert_eq!(
            candidate(&[0xFD, 0xFF, 0x00]),
            Candidate::Incomplete { need: HEADER_V2 }
        );
        let mut bytes = heartbeat();
        bytes.truncate(bytes.len() - 1);
        assert!(matches!(candidate(&bytes), Candidate::Incomplete { .. }));
    }

    #[test]
    fn a_wrong_checksum_unknown_id_or_flag_is_invalid() {
        let mut bytes = heartbeat();
        let last = bytes.len() - 1;
        bytes[last] ^= 1;
        assert_eq!(candidate(&bytes), Candidate::Invalid(Invalid::Crc));
        let mut bytes = heartbeat();
        bytes[2] = 0x02;
        assert_eq!(candidate(&bytes), Candidate::Invalid(Invalid::Flags(2)));
        let mut bytes = heartbeat();
        bytes[9] = 0x7F;
        assert!(matches!(
            candidate(&bytes),
            Candidate::Invalid(Invalid::UnknownMessage(_))
        ));
        assert_eq!(candidate(&[0x55]), Candidate::Invalid(Invalid::NoMagic));
    }
}
