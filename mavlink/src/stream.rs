//! Frames in a byte stream (a serial telemetry radio): bytes arrive in arbitrary pieces, so a
//! frame may span several reads.
//!
//! Resynchronisation: bytes that do not begin a valid frame are skipped up to the next magic
//! byte — after no magic, unknown flags, an unknown message id or a wrong CRC. A candidate
//! still waiting for bytes is given up as soon as a complete valid frame starts after its
//! magic in the bytes already here: a stray header announcing 255 bytes then swallows nothing
//! that follows it (a kill right behind it is read at once instead of waiting for 255 more
//! bytes of other traffic). The buffer is fixed ([`CAPACITY`]); nothing grows.

use crate::frame::{Candidate, FrameRef, MAX_FRAME, Version, candidate, skip_candidate};

/// Bytes the decoder holds: two of the longest frames.
pub const CAPACITY: usize = 2 * MAX_FRAME;

/// Reassembles frames from a byte stream.
#[derive(Debug)]
pub struct StreamDecoder {
    buf: Box<[u8; CAPACITY]>,
    start: usize,
    end: usize,
    skipped: u64,
}

impl Default for StreamDecoder {
    fn default() -> Self {
        StreamDecoder {
            buf: Box::new([0; CAPACITY]),
            start: 0,
            end: 0,
            skipped: 0,
        }
    }
}

impl StreamDecoder {
    /// An empty decoder.
    pub fn new() -> Self {
        StreamDecoder::default()
    }

    /// Bytes skipped so far while resynchronising.
    pub fn skipped(&self) -> u64 {
        self.skipped
    }

    /// Room left for [`push`](Self::push) before frames must be taken out [bytes].
    pub fn room(&self) -> usize {
        CAPACITY - (self.end - self.start)
    }

    /// Appends as much of `bytes` as fits ([`room`](Self::room)); returns how much was taken.
    pub fn push(&mut self, bytes: &[u8]) -> usize {
        if self.start > 0 {
            self.buf.copy_within(self.start..self.end, 0);
            self.end -= self.start;
            self.start = 0;
        }
        let n = bytes.len().min(CAPACITY - self.end);
        self.buf[self.end..self.end + n].copy_from_slice(&bytes[..n]);
        self.end += n;
        n
    }

    /// The next complete valid frame, if the bytes so far hold one.
    pub fn next_frame(&mut self) -> Option<FrameRef<'_>> {
        loop {
            let held = &self.buf[self.start..self.end];
            if held.is_empty() {
                return None;
            }
            match candidate(held) {
                Candidate::Frame(frame) => {
                    let (from, len, version) = (self.start, frame.bytes().len(), frame.version());
                    self.start += len;
                    return Some(FrameRef::checked(&self.buf[from..from + len], version));
                }
                Candidate::Incomplete { .. } => match later_frame(held) {
                    Some(at) => self.skip(at),
                    None if self.end - self.start == CAPACITY => self.skip_to_next_magic(),
                    None => return None,
                },
                Candidate::Invalid(_) => self.skip_to_next_magic(),
            }
        }
    }

    fn skip(&mut self, n: usize) {
        self.start += n;
        self.skipped += n as u64;
    }

    fn skip_to_next_magic(&mut self) {
        let n = skip_candidate(&self.buf[self.start..self.end]);
        self.skip(n);
    }
}

/// Where, after the first byte of `held`, a complete valid frame starts.
fn later_frame(held: &[u8]) -> Option<usize> {
    (1..held.len()).find(|&i| {
        Version::of_magic(held[i]).is_some() && matches!(candidate(&held[i..]), Candidate::Frame(_))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::encode::{Encoder, Sender};
    use mavlink::dialects::ardupilotmega::{COMMAND_LONG_DATA, HEARTBEAT_DATA, MavCmd, MavMessage};

    fn encoder() -> Encoder {
        Encoder::new(Sender {
            system_id: 255,
            component_id: 190,
        })
    }

    fn kill() -> Vec<u8> {
        encoder()
            .encode(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                target_system: 1,
                target_component: 1,
                ..Default::default()
            }))
            .to_vec()
    }

    fn drain(decoder: &mut StreamDecoder) -> Vec<u32> {
        let mut ids = Vec::new();
        while let Some(frame) = decoder.next_frame() {
            ids.push(frame.message_id());
        }
        ids
    }

    #[test]
    fn a_frame_split_over_reads_is_reassembled() {
        let bytes = kill();
        let mut decoder = StreamDecoder::new();
        for chunk in bytes.chunks(3) {
            assert!(drain(&mut decoder).is_empty());
            decoder.push(chunk);
        }
        assert_eq!(drain(&mut decoder), vec![76]);
        assert_eq!(decoder.skipped(), 0);
    }

    #[test]
    fn a_stray_header_does_not_hold_back_the_kill_behind_it() {
        let mut decoder = StreamDecoder::new();
        decoder.push(&[0xFD, 0xFF, 0x00]);
        assert!(drain(&mut decoder).is_empty(), "might still be a frame");
        decoder.push(&kill());
        assert_eq!(drain(&mut decoder), vec![76]);
        assert_eq!(decoder.skipped(), 3);
    }

    #[test]
    fn garbage_and_bad_crc_are_skipped_to_the_next_frame() {
        let mut decoder = StreamDecoder::new();
        let mut broken = kill();
        let last = broken.len() - 1;
        broken[last] ^= 0x55;
        let beat = encoder()
            .encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
            .to_vec();
        for piece in [&b"\x00\x01\xfe"[..], &broken, &beat, &kill()] {
            decoder.push(piece);
        }
        assert_eq!(drain(&mut decoder), vec![0, 76]);
        assert_eq!(decoder.skipped() as usize, 3 + broken.len());
    }

    #[test]
    fn endless_garbage_never_fills_the_buffer_for_good() {
        let mut decoder = StreamDecoder::new();
        let noise: Vec<u8> = (0..10_000u32)
            .map(|i| (i * 7919 % 251) as u8 | 0x01)
            .collect();
        for chunk in noise.chunks(100) {
            let mut rest = chunk;
            while !rest.is_empty() {
                let n = decoder.push(rest);
                rest = &rest[n..];
                drain(&mut decoder);
            }
        }
        decoder.push(&kill());
        assert_eq!(drain(&mut decoder).last(), Some(&76));
    }
}
