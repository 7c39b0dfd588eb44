//! Frames in one UDP datagram.
//!
//! Each datagram is read on its own: nothing of it is kept for the next one. A datagram may
//! hold several frames back to back; bytes that do not begin a valid frame are skipped up to
//! the next magic byte, and a frame cut off by the datagram's end is dropped. So a stray
//! header announcing 255 bytes costs its own datagram and nothing else — the next datagram
//! (a kill, say) is read as it arrives.

use crate::frame::{Candidate, FrameRef, Invalid, candidate, skip_candidate};

/// What a datagram held besides its frames.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Leftovers {
    /// Bytes skipped: before the first magic, between frames, inside rejected candidates.
    pub skipped: usize,
    /// Candidates with a wrong checksum.
    pub bad_crc: usize,
    /// Candidates whose message id the dialect does not know.
    pub unknown: usize,
    /// Candidates announcing more bytes than the datagram had left (a frame cut off, or a
    /// stray magic byte).
    pub cut_off: usize,
}

impl Leftovers {
    /// Whether anything was wrong.
    pub fn any(&self) -> bool {
        *self != Leftovers::default()
    }
}

/// Iterates over the valid frames of one datagram; [`Frames::leftovers`] tells what else it
/// held once the iterator is done.
#[derive(Debug)]
pub struct Frames<'a> {
    rest: &'a [u8],
    leftovers: Leftovers,
}

/// The frames of `datagram`.
pub fn frames(datagram: &[u8]) -> Frames<'_> {
    Frames {
        rest: datagram,
        leftovers: Leftovers::default(),
    }
}

impl<'a> Frames<'a> {
    /// What was skipped so far (everything, once [`Iterator::next`] returned `None`).
    pub fn leftovers(&self) -> Leftovers {
        self.leftovers
    }

    /// Drops the first byte of what is left and everything up to the next magic.
    fn skip_to_next_magic(&mut self) {
        let n = skip_candidate(self.rest).min(self.rest.len());
        self.leftovers.skipped += n;
        self.rest = &self.rest[n..];
    }
}

impl<'a> Iterator for Frames<'a> {
    type Item = FrameRef<'a>;

    fn next(&mut self) -> Option<FrameRef<'a>> {
        while !self.rest.is_empty() {
            match candidate(self.rest) {
                Candidate::Frame(frame) => {
                    self.rest = &self.rest[frame.bytes().len()..];
                    return Some(frame);
                }
                Candidate::Incomplete { .. } => {
                    // Not waited for: a real frame inside the candidate is still found.
                    self.leftovers.cut_off += 1;
                    self.skip_to_next_magic();
                }
                Candidate::Invalid(why) => {
                    match why {
                        Invalid::Crc => self.leftovers.bad_crc += 1,
                        Invalid::UnknownMessage(_) => self.leftovers.unknown += 1,
                        Invalid::NoMagic | Invalid::Flags(_) => {}
                    }
                    self.skip_to_next_magic();
                }
            }
        }
        None
    }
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

    fn kill() -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
            target_system: 1,
            target_component: 1,
            ..Default::default()
        })
    }

    fn ids(datagram: &[u8]) -> (Vec<u32>, Leftovers) {
        let mut it = frames(datagram);
        let ids = it.by_ref().map(|f| f.message_id()).collect();
        (ids, it.leftovers())
    }

    #[test]
    fn a_stray_header_costs_only_its_own_datagram() {
        let (found, left) = ids(&[0xFD, 0xFF, 0x00]);
        assert!(found.is_empty());
        assert_eq!((left.skipped, left.cut_off), (3, 1));
        let (found, left) = ids(encoder().encode(&kill()).as_slice());
        assert_eq!(found, vec![76]);
        assert!(!left.any());
    }

    #[test]
    fn several_frames_and_garbage_between_them() {
        let mut e = encoder();
        let mut datagram = b"junk".to_vec();
        datagram.extend_from_slice(e.encode(&kill()).as_slice());
        datagram.extend_from_slice(&[0xFD, 0x09, 0x00]); // a header with nothing after it
        datagram.extend_from_slice(
            e.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()))
                .as_slice(),
        );
        let (found, left) = ids(&datagram);
        assert_eq!(found, vec![76, 0]);
        assert_eq!(left.skipped, 4 + 3);
    }

    #[test]
    fn a_frame_inside_a_cut_off_candidate_is_still_found() {
        // A header announcing 255 bytes, then a real kill inside the same datagram.
        let mut datagram = vec![0xFD, 0xFF, 0x00];
        datagram.extend_from_slice(encoder().encode(&kill()).as_slice());
        let (found, left) = ids(&datagram);
        assert_eq!(found, vec![76]);
        assert_eq!((left.skipped, left.cut_off), (3, 1));
    }

    #[test]
    fn a_broken_checksum_is_skipped_and_counted() {
        let mut bytes = encoder().encode(&kill()).to_vec();
        let last = bytes.len() - 1;
        bytes[last] ^= 0xFF;
        let (found, left) = ids(&bytes);
        assert!(found.is_empty());
        assert_eq!(left.bad_crc, 1);
        assert_eq!(left.skipped, bytes.len());
    }
}
