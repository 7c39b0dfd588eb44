//! Writing frames: MAVLink 2, trailing payload zeros cut, a sequence number per sender, and a
//! signature when the link has a key.

use crate::frame::{CRC_LEN, HEADER_V2, IFLAG_SIGNED, MAGIC_V2, MAX_FRAME, SIGNATURE_LEN};
use crate::signing::Signer;
use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{MavlinkVersion, Message};

/// Who a frame says it is from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Sender {
    /// MAVLink system id.
    pub system_id: u8,
    /// MAVLink component id.
    pub component_id: u8,
}

/// One encoded frame, held without allocation.
#[derive(Clone)]
pub struct FrameBuf {
    bytes: [u8; MAX_FRAME],
    len: usize,
}

impl FrameBuf {
    /// The frame's bytes.
    pub fn as_slice(&self) -> &[u8] {
        &self.bytes[..self.len]
    }

    /// The frame's bytes, copied.
    pub fn to_vec(&self) -> Vec<u8> {
        self.as_slice().to_vec()
    }
}

impl std::fmt::Debug for FrameBuf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "FrameBuf({:02x?})", self.as_slice())
    }
}

/// Encodes messages of one sender: counts the sequence and signs when given a [`Signer`].
#[derive(Debug)]
pub struct Encoder {
    sender: Sender,
    sequence: u8,
    signer: Option<Signer>,
}

impl Encoder {
    /// An encoder for `sender` that does not sign.
    pub fn new(sender: Sender) -> Self {
        Encoder {
            sender,
            sequence: 0,
            signer: None,
        }
    }

    /// An encoder for `sender` that signs every frame with `signer`.
    pub fn signing(sender: Sender, signer: Signer) -> Self {
        Encoder {
            signer: Some(signer),
            ..Encoder::new(sender)
        }
    }

    /// Whether frames are signed.
    pub fn signs(&self) -> bool {
        self.signer.is_some()
    }

    /// Encodes `message` as the next frame of this sender.
    pub fn encode(&mut self, message: &MavMessage) -> FrameBuf {
        let mut out = FrameBuf {
            bytes: [0; MAX_FRAME],
            len: 0,
        };
        let payload = &mut out.bytes[HEADER_V2..HEADER_V2 + 255];
        let written = message.ser(MavlinkVersion::V2, payload);
        let payload_len = trimmed_len(&payload[..written]);
        let message_id = message.message_id();
        let id = message_id.to_le_bytes();
        let flags = if self.signer.is_some() {
            IFLAG_SIGNED
        } else {
            0
        };
        out.bytes[..HEADER_V2].copy_from_slice(&[
            MAGIC_V2,
            payload_len as u8,
            flags,
            0,
            self.sequence,
            self.sender.system_id,
            self.sender.component_id,
            id[0],
            id[1],
            id[2],
        ]);
        self.sequence = self.sequence.wrapping_add(1);
        let end = HEADER_V2 + payload_len;
        let crc = mavlink::calculate_crc(&out.bytes[1..end], MavMessage::extra_crc(message_id));
        out.bytes[end..end + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
        out.len = end + CRC_LEN;
        if let Some(signer) = &mut self.signer {
            out.len += SIGNATURE_LEN;
            signer.sign(&mut out.bytes[..out.len]);
        }
        out
    }
}

/// MAVLink 2 payload truncation: trailing zero bytes are not sent, but at least one byte is.
fn trimmed_len(payload: &[u8]) -> usize {
    payload
        .iter()
        .rposition(|&b| b != 0)
        .map_or(1, |last| last + 1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::frame::{Candidate, candidate};
    use mavlink::dialects::ardupilotmega::{COMMAND_LONG_DATA, HEARTBEAT_DATA, MavCmd};

    #[test]
    fn trailing_zeros_are_cut_but_one_byte_stays() {
        assert_eq!(trimmed_len(&[1, 2, 0, 0]), 2);
        assert_eq!(trimmed_len(&[0, 0, 0]), 1);
        assert_eq!(trimmed_len(&[0, 5]), 2);
    }

    #[test]
    fn frames_decode_back_and_count_their_sequence() {
        let mut encoder = Encoder::new(Sender {
            system_id: 7,
            component_id: 190,
        });
        let kill = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        });
        for expected_seq in 0..3u8 {
            let buf = encoder.encode(&kill);
            let Candidate::Frame(frame) = candidate(buf.as_slice()) else {
                panic!("not a frame: {buf:?}");
            };
            assert_eq!(frame.sequence(), expected_seq);
            assert_eq!((frame.system_id(), frame.component_id()), (7, 190));
            assert_eq!(frame.decode().unwrap(), kill);
        }
        let beat = encoder.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        assert!(matches!(candidate(beat.as_slice()), Candidate::Frame(_)));
    }
}
