//! Codec of the cannelloni UDP format, version 2 (CAN frames tunnelled over UDP).
//!
//! Written from the format description only. A packet is a 5-byte header followed by `count`
//! frames; everything is big-endian:
//!
//! | bytes | field | notes |
//! |---|---|---|
//! | 1 | version | always 2 |
//! | 1 | opcode | 0 DATA, 1 ACK, 2 NACK |
//! | 1 | seq | sequence number, +1 (mod 256) per packet |
//! | 2 | count | number of frames that follow |
//!
//! Each frame: `can_id` u32 (Linux layout: EFF `0x8000_0000`, RTR `0x4000_0000`, ERR
//! `0x2000_0000` above the 11/29-bit identifier), `len` u8 (bit `0x80` set = CAN FD, then one
//! FD flags byte: BRS `0x01`, ESI `0x02`), then the data bytes. A classic remote frame carries its
//! DLC in `len` and no data bytes.
//!
//! Decoding treats packets as untrusted: every inconsistency is a [`DecodeError`] naming the
//! byte offset, never a panic, and a packet either decodes completely or yields no frame.

use std::fmt;

use super::frame::{CLASSIC_MAX_LEN, CanFrame, CanId, FrameKind, STANDARD_ID_MAX, is_valid_fd_len};

/// Protocol version this codec speaks.
pub const VERSION: u8 = 2;
/// Header length in bytes.
pub const HEADER_LEN: usize = 5;
/// Largest encoded frame (CAN FD with 64 bytes): id 4 + len 1 + flags 1 + data 64, in bytes.
pub const MAX_FRAME_LEN: usize = 70;
/// Default datagram size limit in bytes: a 1500-byte Ethernet MTU minus IPv4 and UDP headers.
pub const DEFAULT_MAX_PACKET: usize = 1472;
/// Largest UDP payload over IPv4, in bytes: the upper bound for [`PacketWriter`].
pub const MAX_UDP_PAYLOAD: usize = 65_507;
/// Smallest packet limit that still fits any single frame, in bytes.
pub const MIN_PACKET_LEN: usize = HEADER_LEN + MAX_FRAME_LEN;

/// `can_id` flag: extended (29-bit) frame format.
pub const EFF_FLAG: u32 = 0x8000_0000;
/// `can_id` flag: remote transmission request.
pub const RTR_FLAG: u32 = 0x4000_0000;
/// `can_id` flag: error frame (never forwarded by this codec).
pub const ERR_FLAG: u32 = 0x2000_0000;
/// Mask of the 29 identifier bits.
pub const EFF_MASK: u32 = 0x1FFF_FFFF;
/// `len` bit marking a CAN FD frame (a flags byte follows).
pub const FD_LEN_FLAG: u8 = 0x80;
/// FD flags bit: bit rate switch.
pub const FD_BRS: u8 = 0x01;
/// FD flags bit: error state indicator.
pub const FD_ESI: u8 = 0x02;
/// FD flags bit: "this is an FD frame" (newer Linux kernels set it); accepted and ignored.
pub const FD_FDF: u8 = 0x04;

/// Packet type.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Opcode {
    /// CAN frames.
    Data = 0,
    /// Acknowledgement (reliable-transport extension; not sent by this crate).
    Ack = 1,
    /// Negative acknowledgement (reliable-transport extension; not sent by this crate).
    Nack = 2,
}

impl Opcode {
    /// The opcode for a wire byte, if known.
    pub const fn from_byte(byte: u8) -> Option<Self> {
        match byte {
            0 => Some(Self::Data),
            1 => Some(Self::Ack),
            2 => Some(Self::Nack),
            _ => None,
        }
    }
}

/// A decoded packet header.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct Header {
    /// Packet type.
    pub opcode: Opcode,
    /// Sequence number.
    pub seq: u8,
    /// Number of frames that follow.
    pub count: u16,
}

impl Header {
    /// The 5 header bytes.
    pub fn to_bytes(&self) -> [u8; HEADER_LEN] {
        let [hi, lo] = self.count.to_be_bytes();
        [VERSION, self.opcode as u8, self.seq, hi, lo]
    }
}

/// A fully decoded packet.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Packet {
    /// Its header.
    pub header: Header,
    /// Its frames, in wire order.
    pub frames: Vec<CanFrame>,
}

/// Why a packet was rejected. Offsets are byte positions from the start of the packet; `index`
/// is the 0-based frame number.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DecodeError {
    /// Fewer than 5 bytes: no complete header.
    TruncatedHeader {
        /// Packet length in bytes.
        len: usize,
    },
    /// Version byte (offset 0) is not 2.
    BadVersion {
        /// Version found.
        found: u8,
    },
    /// Opcode byte (offset 1) is not 0, 1 or 2.
    UnknownOpcode {
        /// Opcode found.
        found: u8,
    },
    /// The packet ends inside a frame.
    TruncatedFrame {
        /// Frame number.
        index: u16,
        /// Offset where the frame starts.
        offset: usize,
        /// Packet length in bytes.
        end: usize,
    },
    /// The packet ends cleanly after fewer frames than the header's count.
    CountMismatch {
        /// Frames announced in the header.
        declared: u16,
        /// Complete frames found.
        found: u16,
    },
    /// A classic frame with `len` above 8.
    ClassicTooLong {
        /// Frame number.
        index: u16,
        /// Offset of the `len` byte.
        offset: usize,
        /// Length found.
        len: u8,
    },
    /// A CAN FD frame with a length no DLC encodes (valid: 0–8, 12, 16, 20, 24, 32, 48, 64).
    InvalidFdLength {
        /// Frame number.
        index: u16,
        /// Offset of the `len` byte.
        offset: usize,
        /// Length found (FD bit removed).
        len: u8,
    },
    /// FD flags with bits other than BRS, ESI and FDF.
    UnknownFdFlags {
        /// Frame number.
        index: u16,
        /// Offset of the flags byte.
        offset: usize,
        /// Flags found.
        flags: u8,
    },
    /// A `can_id` with the ERR flag: error frames are not forwarded.
    ErrorFrame {
        /// Frame number.
        index: u16,
        /// Offset of the `can_id`.
        offset: usize,
    },
    /// A CAN FD frame with the RTR flag (FD has no remote frames).
    RemoteFd {
        /// Frame number.
        index: u16,
        /// Offset of the `can_id`.
        offset: usize,
    },
    /// A standard-format `can_id` above `0x7FF`.
    StandardIdOutOfRange {
        /// Frame number.
        index: u16,
        /// Offset of the `can_id`.
        offset: usize,
        /// Identifier found (flags removed).
        raw: u32,
    },
    /// Bytes left after the announced frames.
    TrailingBytes {
        /// Offset of the first extra byte.
        offset: usize,
        /// Number of extra bytes.
        extra: usize,
    },
}

impl fmt::Display for DecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Self::TruncatedHeader { len } => {
                write!(f, "packet of {len} bytes is shorter than the 5-byte header")
            }
            Self::BadVersion { found } => {
                write!(f, "byte 0: protocol version {found}, expected {VERSION}")
            }
            Self::UnknownOpcode { found } => write!(f, "byte 1: unknown opcode {found}"),
            Self::TruncatedFrame { index, offset, end } => write!(
                f,
                "frame {index} at byte {offset} is cut off by the end of the packet at byte {end}"
            ),
            Self::CountMismatch { declared, found } => write!(
                f,
                "header announces {declared} frames but the packet holds {found}"
            ),
            Self::ClassicTooLong { index, offset, len } => write!(
                f,
                "frame {index}, byte {offset}: classic CAN length {len} exceeds 8"
            ),
            Self::InvalidFdLength { index, offset, len } => write!(
                f,
                "frame {index}, byte {offset}: {len} is not a CAN FD length"
            ),
            Self::UnknownFdFlags {
                index,
                offset,
                flags,
            } => write!(
                f,
                "frame {index}, byte {offset}: unknown CAN FD flags {flags:#04X}"
            ),
            Self::ErrorFrame { index, offset } => write!(
                f,
                "frame {index}, byte {offset}: CAN error frames are not forwarded"
            ),
            Self::RemoteFd { index, offset } => write!(
                f,
                "frame {index}, byte {offset}: CAN FD frame with the RTR flag"
            ),
            Self::StandardIdOutOfRange { index, offset, raw } => write!(
                f,
                "frame {index}, byte {offset}: standard id {raw:#X} exceeds 0x7FF"
            ),
            Self::TrailingBytes { offset, extra } => write!(
                f,
                "{extra} unexpected bytes after the last frame, from byte {offset}"
            ),
        }
    }
}

impl std::error::Error for DecodeError {}

/// A bounds-checked cursor over an untrusted packet.
struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Reader<'a> {
    /// The next `n` bytes, or `None` (and no movement) if fewer remain.
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let bytes = self.buf.get(self.pos..end)?;
        self.pos = end;
        Some(bytes)
    }

    /// The next byte.
    fn u8(&mut self) -> Option<u8> {
        self.take(1).map(|b| b[0])
    }

    /// The next big-endian u32.
    fn u32(&mut self) -> Option<u32> {
        let bytes = self.take(4)?;
        Some(u32::from_be_bytes([bytes[0], bytes[1], bytes[2], bytes[3]]))
    }

    /// Bytes not yet read.
    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }
}

/// Decodes and checks the 5-byte header.
pub fn decode_header(packet: &[u8]) -> Result<Header, DecodeError> {
    let [version, opcode, seq, hi, lo, ..] = *packet else {
        return Err(DecodeError::TruncatedHeader { len: packet.len() });
    };
    if version != VERSION {
        return Err(DecodeError::BadVersion { found: version });
    }
    let opcode = Opcode::from_byte(opcode).ok_or(DecodeError::UnknownOpcode { found: opcode })?;
    Ok(Header {
        opcode,
        seq,
        count: u16::from_be_bytes([hi, lo]),
    })
}

/// Decodes a whole packet, appending its frames to `out`. On error `out` is left exactly as it
/// was, so a bad packet never delivers part of its frames.
pub fn decode_into(packet: &[u8], out: &mut Vec<CanFrame>) -> Result<Header, DecodeError> {
    let header = decode_header(packet)?;
    let start_len = out.len();
    let result = decode_frames(packet, header.count, out);
    if result.is_err() {
        out.truncate(start_len);
    }
    result.map(|()| header)
}

/// Decodes a whole packet into a new [`Packet`].
pub fn decode(packet: &[u8]) -> Result<Packet, DecodeError> {
    let mut frames = Vec::new();
    let header = decode_into(packet, &mut frames)?;
    Ok(Packet { header, frames })
}

/// Decodes `count` frames after the header and checks nothing follows them.
fn decode_frames(packet: &[u8], count: u16, out: &mut Vec<CanFrame>) -> Result<(), DecodeError> {
    let mut reader = Reader {
        buf: packet,
        pos: HEADER_LEN,
    };
    for index in 0..count {
        if reader.remaining() == 0 {
            return Err(DecodeError::CountMismatch {
                declared: count,
                found: index,
            });
        }
        out.push(decode_frame(&mut reader, index)?);
    }
    match reader.remaining() {
        0 => Ok(()),
        extra => Err(DecodeError::TrailingBytes {
            offset: reader.pos,
            extra,
        }),
    }
}

/// Decodes one frame at the reader's position.
fn decode_frame(reader: &mut Reader<'_>, index: u16) -> Result<CanFrame, DecodeError> {
    let offset = reader.pos;
    let truncated = DecodeError::TruncatedFrame {
        index,
        offset,
        end: reader.buf.len(),
    };
    let word = reader.u32().ok_or(truncated)?;
    let (id, rtr) = decode_id(word, index, offset)?;
    let len_offset = reader.pos;
    let len = reader.u8().ok_or(truncated)?;
    if len & FD_LEN_FLAG == 0 {
        return decode_classic(reader, id, rtr, len, (index, len_offset), truncated);
    }
    if rtr {
        return Err(DecodeError::RemoteFd { index, offset });
    }
    let flags_offset = reader.pos;
    let flags = reader.u8().ok_or(truncated)?;
    if flags & !(FD_BRS | FD_ESI | FD_FDF) != 0 {
        return Err(DecodeError::UnknownFdFlags {
            index,
            offset: flags_offset,
            flags,
        });
    }
    let len = len & !FD_LEN_FLAG;
    if !is_valid_fd_len(usize::from(len)) {
        return Err(DecodeError::InvalidFdLength {
            index,
            offset: len_offset,
            len,
        });
    }
    let data = reader.take(usize::from(len)).ok_or(truncated)?;
    CanFrame::new_fd(id, data, flags & FD_BRS != 0, flags & FD_ESI != 0).map_err(|_| truncated)
}

/// Decodes the rest of a classic frame (`len` already read at `at.1`).
fn decode_classic(
    reader: &mut Reader<'_>,
    id: CanId,
    rtr: bool,
    len: u8,
    at: (u16, usize),
    truncated: DecodeError,
) -> Result<CanFrame, DecodeError> {
    let (index, offset) = at;
    let too_long = DecodeError::ClassicTooLong { index, offset, len };
    if usize::from(len) > CLASSIC_MAX_LEN {
        return Err(too_long);
    }
    if rtr {
        return CanFrame::new_remote(id, len).map_err(|_| too_long);
    }
    let data = reader.take(usize::from(len)).ok_or(truncated)?;
    CanFrame::new(id, data).map_err(|_| too_long)
}

/// Splits a Linux `can_id` word into identifier and RTR flag, rejecting error frames and
/// out-of-range standard identifiers.
fn decode_id(word: u32, index: u16, offset: usize) -> Result<(CanId, bool), DecodeError> {
    if word & ERR_FLAG != 0 {
        return Err(DecodeError::ErrorFrame { index, offset });
    }
    let raw = word & EFF_MASK;
    let id = if word & EFF_FLAG != 0 {
        CanId::Extended(raw)
    } else if raw <= u32::from(STANDARD_ID_MAX) {
        // Checked just above, so the narrowing keeps every bit.
        CanId::Standard(raw as u16)
    } else {
        return Err(DecodeError::StandardIdOutOfRange { index, offset, raw });
    };
    Ok((id, word & RTR_FLAG != 0))
}

/// Bytes `frame` takes in a packet.
pub fn encoded_len(frame: &CanFrame) -> usize {
    let flags = usize::from(frame.is_fd());
    4 + 1 + flags + frame.len()
}

/// The Linux `can_id` word of a frame (identifier plus EFF/RTR flags).
pub fn can_id_word(frame: &CanFrame) -> u32 {
    let id = frame.id();
    let eff = if id.is_extended() { EFF_FLAG } else { 0 };
    let rtr = if frame.is_remote() { RTR_FLAG } else { 0 };
    id.raw() | eff | rtr
}

/// Appends one encoded frame to `out`.
pub fn encode_frame(frame: &CanFrame, out: &mut Vec<u8>) {
    out.extend_from_slice(&can_id_word(frame).to_be_bytes());
    match frame.kind() {
        FrameKind::Classic | FrameKind::Remote { .. } => out.push(frame.dlc()),
        FrameKind::Fd { brs, esi } => {
            // An FD length is at most 64, so it never collides with the FD bit.
            out.push(frame.dlc() | FD_LEN_FLAG);
            out.push(if brs { FD_BRS } else { 0 } | if esi { FD_ESI } else { 0 });
        }
    }
    out.extend_from_slice(frame.data());
}

/// Why frames could not be encoded.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EncodeError {
    /// More than 65 535 frames for one packet (the count field is 16 bits).
    TooManyFrames(usize),
}

impl fmt::Display for EncodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::TooManyFrames(n) => {
                write!(f, "{n} frames do not fit one packet (at most 65535)")
            }
        }
    }
}

impl std::error::Error for EncodeError {}

/// Encodes one DATA packet holding all `frames`, with no size limit, replacing `out`'s content.
pub fn encode_packet(seq: u8, frames: &[CanFrame], out: &mut Vec<u8>) -> Result<(), EncodeError> {
    let count =
        u16::try_from(frames.len()).map_err(|_| EncodeError::TooManyFrames(frames.len()))?;
    out.clear();
    let header = Header {
        opcode: Opcode::Data,
        seq,
        count,
    };
    out.extend_from_slice(&header.to_bytes());
    frames.iter().for_each(|f| encode_frame(f, out));
    Ok(())
}

/// Packs frames into DATA packets no larger than a byte limit.
///
/// Push frames with [`try_push`](Self::try_push) until it refuses one, send
/// [`finish`](Self::finish)'s bytes, [`clear`](Self::clear), and push the refused frame again:
/// an empty writer always accepts any frame.
#[derive(Clone, Debug)]
pub struct PacketWriter {
    buf: Vec<u8>,
    count: u16,
    max_len: usize,
}

impl Default for PacketWriter {
    /// A writer with the [`DEFAULT_MAX_PACKET`] limit.
    fn default() -> Self {
        Self::new(DEFAULT_MAX_PACKET)
    }
}

impl PacketWriter {
    /// A writer whose packets stay within `max_len` bytes, clamped to
    /// [`MIN_PACKET_LEN`]`..=`[`MAX_UDP_PAYLOAD`] so any frame fits and the count cannot
    /// overflow.
    pub fn new(max_len: usize) -> Self {
        let max_len = max_len.clamp(MIN_PACKET_LEN, MAX_UDP_PAYLOAD);
        let mut buf = Vec::with_capacity(max_len);
        buf.extend_from_slice(&[0; HEADER_LEN]);
        Self {
            buf,
            count: 0,
            max_len,
        }
    }

    /// The packet size limit in bytes.
    pub fn max_len(&self) -> usize {
        self.max_len
    }

    /// Frames in the current packet.
    pub fn frame_count(&self) -> usize {
        usize::from(self.count)
    }

    /// True when the current packet holds no frame.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// Adds `frame` if it fits within the limit; returns false (and changes nothing) if not.
    pub fn try_push(&mut self, frame: &CanFrame) -> bool {
        let fits = self.buf.len() + encoded_len(frame) <= self.max_len;
        if !fits || self.count == u16::MAX {
            return false;
        }
        encode_frame(frame, &mut self.buf);
        self.count += 1;
        true
    }

    /// Writes the header with sequence number `seq` and returns the complete packet.
    pub fn finish(&mut self, seq: u8) -> &[u8] {
        let header = Header {
            opcode: Opcode::Data,
            seq,
            count: self.count,
        };
        self.buf[..HEADER_LEN].copy_from_slice(&header.to_bytes());
        &self.buf
    }

    /// Empties the writer for the next packet.
    pub fn clear(&mut self) {
        self.buf.truncate(HEADER_LEN);
        self.count = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference test vector: seq 7, three frames.
    const VECTOR: [u8; 31] = [
        0x02, 0x00, 0x07, 0x00, 0x03, // header
        0x00, 0x00, 0x01, 0x11, 0x08, 0x00, 0x96, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, // 0x111
        0x00, 0x00, 0x04, 0x21, 0x01, 0x01, // 0x421 `01`
        0x98, 0xff, 0x50, 0xe5, 0x02, 0xaa, 0xbb, // EFF 0x18FF50E5
    ];

    fn vector_frames() -> Vec<CanFrame> {
        let std = |raw| CanId::standard(raw).unwrap();
        vec![
            CanFrame::new(std(0x111), &[0, 0x96, 0, 0, 0, 0, 0, 0]).unwrap(),
            CanFrame::new(std(0x421), &[1]).unwrap(),
            CanFrame::new(CanId::extended(0x18FF_50E5).unwrap(), &[0xAA, 0xBB]).unwrap(),
        ]
    }

    #[test]
    fn test_vector_decodes() {
        let packet = decode(&VECTOR).unwrap();
        let header = Header {
            opcode: Opcode::Data,
            seq: 7,
            count: 3,
        };
        assert_eq!(packet.header, header);
        assert_eq!(packet.frames, vector_frames());
    }

    #[test]
    fn test_vector_encodes_byte_exact() {
        let mut out = Vec::new();
        encode_packet(7, &vector_frames(), &mut out).unwrap();
        assert_eq!(out, VECTOR);
        let mut writer = PacketWriter::default();
        assert!(vector_frames().iter().all(|f| writer.try_push(f)));
        assert_eq!(writer.finish(7), VECTOR);
    }

    #[test]
    fn fd_and_remote_frames_round_trip() {
        let id = CanId::standard(0x7FF).unwrap();
        let frames = [
            CanFrame::new_fd(id, &[0x5A; 64], true, true).unwrap(),
            CanFrame::new_fd(CanId::extended(0).unwrap(), &[], false, false).unwrap(),
            CanFrame::new_remote(id, 8).unwrap(),
        ];
        let mut out = Vec::new();
        encode_packet(0, &frames, &mut out).unwrap();
        assert_eq!(&out[5..11], &[0x00, 0x00, 0x07, 0xFF, 0xC0, 0x03]);
        assert_eq!(
            &out[75..],
            &[0x80, 0, 0, 0, 0x80, 0, 0x40, 0, 0x07, 0xFF, 8]
        );
        assert_eq!(decode(&out).unwrap().frames, frames);
    }

    /// Decodes `bytes` and returns the error (the test fails if decoding succeeds).
    fn err(bytes: &[u8]) -> DecodeError {
        decode(bytes).expect_err("packet must be rejected")
    }

    #[test]
    fn header_errors() {
        assert_eq!(err(&[2, 0, 0, 0]), DecodeError::TruncatedHeader { len: 4 });
        assert_eq!(err(&[]), DecodeError::TruncatedHeader { len: 0 });
        assert_eq!(err(&[1, 0, 0, 0, 0]), DecodeError::BadVersion { found: 1 });
        assert_eq!(
            err(&[2, 3, 0, 0, 0]),
            DecodeError::UnknownOpcode { found: 3 }
        );
    }

    #[test]
    fn truncation_and_count_errors() {
        let cut = &VECTOR[..VECTOR.len() - 1];
        assert_eq!(
            err(cut),
            DecodeError::TruncatedFrame {
                index: 2,
                offset: 24,
                end: 30
            }
        );
        let mut short = VECTOR[..24].to_vec();
        assert_eq!(
            err(&short),
            DecodeError::CountMismatch {
                declared: 3,
                found: 2
            }
        );
        short.extend_from_slice(&VECTOR[24..]);
        short.push(0xEE);
        assert_eq!(
            err(&short),
            DecodeError::TrailingBytes {
                offset: 31,
                extra: 1
            }
        );
        assert_eq!(
            err(&[2, 0, 0, 0, 1, 0, 0]),
            DecodeError::TruncatedFrame {
                index: 0,
                offset: 5,
                end: 7
            }
        );
    }

    /// A one-frame packet with the given frame bytes.
    fn one(frame: &[u8]) -> Vec<u8> {
        let mut p = vec![2, 0, 0, 0, 1];
        p.extend_from_slice(frame);
        p
    }

    #[test]
    fn frame_content_errors() {
        let at = |offset| (0u16, offset);
        let check = |frame: &[u8], expected: DecodeError| assert_eq!(err(&one(frame)), expected);
        let (index, offset) = at(9);
        check(
            &[0, 0, 1, 0x11, 9],
            DecodeError::ClassicTooLong {
                index,
                offset,
                len: 9,
            },
        );
        check(
            &[0, 0, 1, 0x11, 0x80 | 9, 0],
            DecodeError::InvalidFdLength {
                index,
                offset,
                len: 9,
            },
        );
        check(
            &[0, 0, 1, 0x11, 0x80 | 65, 0],
            DecodeError::InvalidFdLength {
                index,
                offset,
                len: 65,
            },
        );
        check(
            &[0, 0, 1, 0x11, 0x80, 0x10],
            DecodeError::UnknownFdFlags {
                index,
                offset: 10,
                flags: 0x10,
            },
        );
        check(
            &[0x20, 0, 0, 1, 0],
            DecodeError::ErrorFrame { index, offset: 5 },
        );
        check(
            &[0x40, 0, 0, 1, 0x80, 0],
            DecodeError::RemoteFd { index, offset: 5 },
        );
        check(
            &[0, 0, 0x08, 0, 0],
            DecodeError::StandardIdOutOfRange {
                index,
                offset: 5,
                raw: 0x800,
            },
        );
        check(
            &[0x40, 0, 0, 1, 9],
            DecodeError::ClassicTooLong {
                index,
                offset,
                len: 9,
            },
        );
    }

    #[test]
    fn fdf_flag_is_accepted() {
        let packet = one(&[0, 0, 1, 0x11, 0x81, FD_FDF | FD_BRS, 0xAB]);
        let frame = decode(&packet).unwrap().frames[0];
        assert!(frame.is_fd() && frame.is_brs() && !frame.is_esi());
        assert_eq!(frame.data(), &[0xAB]);
    }

    #[test]
    fn failed_decode_leaves_output_untouched() {
        let mut out = vector_frames();
        let mut bad = VECTOR.to_vec();
        bad[24] = 0x20; // third frame becomes an error frame
        assert!(decode_into(&bad, &mut out).is_err());
        assert_eq!(out, vector_frames());
    }

    #[test]
    fn writer_respects_limit_and_accepts_after_clear() {
        let id = CanId::standard(1).unwrap();
        let frame = CanFrame::new(id, &[0; 8]).unwrap(); // 13 bytes encoded
        let mut w = PacketWriter::new(HEADER_LEN + 13 * 100 + 12);
        let mut pushed = 0;
        while w.try_push(&frame) {
            pushed += 1;
        }
        assert_eq!(pushed, 100);
        assert_eq!(w.finish(9).len(), HEADER_LEN + 1300);
        let decoded = decode(w.finish(9)).unwrap();
        assert_eq!((decoded.header.seq, decoded.frames.len()), (9, 100));
        w.clear();
        assert!(w.is_empty() && w.try_push(&frame));
        assert_eq!(PacketWriter::new(0).max_len(), MIN_PACKET_LEN);
        assert_eq!(PacketWriter::new(usize::MAX).max_len(), MAX_UDP_PAYLOAD);
    }

    #[test]
    fn error_messages_name_offsets() {
        let text = DecodeError::ClassicTooLong {
            index: 2,
            offset: 28,
            len: 12,
        }
        .to_string();
        assert_eq!(text, "frame 2, byte 28: classic CAN length 12 exceeds 8");
    }
}
