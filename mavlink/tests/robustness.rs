//! Arbitrary bytes never panic the readers, and a valid frame is found whatever garbage
//! surrounds it — in one datagram, and in a stream cut into arbitrary pieces.

use mavlink::dialects::ardupilotmega::{COMMAND_LONG_DATA, MavCmd, MavMessage};
use proptest::prelude::*;
use serp_mavlink::frame::{Candidate, MAGIC_V1, MAGIC_V2, candidate};
use serp_mavlink::{Encoder, Sender, StreamDecoder, frames};

fn kill_frame() -> Vec<u8> {
    Encoder::new(Sender {
        system_id: 255,
        component_id: 190,
    })
    .encode(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    }))
    .to_vec()
}

/// Garbage that may start frames: magic bytes, then anything (a stray header among them).
fn garbage() -> impl Strategy<Value = Vec<u8>> {
    prop::collection::vec(
        prop_oneof![Just(MAGIC_V2), Just(MAGIC_V1), any::<u8>()],
        0..600,
    )
}

/// Whether a CRC-valid frame starts inside `bytes[..garbage]` and reaches past it. A CRC-16
/// lets about one random candidate in 65,536 through; such a false frame hides the real one
/// it overlaps, which no MAVLink reader can tell apart (the sender's retry gets through).
fn shadowed(bytes: &[u8], garbage: usize) -> bool {
    (0..garbage).any(
        |i| matches!(candidate(&bytes[i..]), Candidate::Frame(f) if i + f.bytes().len() > garbage),
    )
}

fn stream_ids(bytes: &[u8], piece: usize) -> Vec<u32> {
    let mut decoder = StreamDecoder::new();
    let mut ids = Vec::new();
    for chunk in bytes.chunks(piece.max(1)) {
        let mut rest = chunk;
        while !rest.is_empty() {
            let n = decoder.push(rest);
            rest = &rest[n..];
            while let Some(frame) = decoder.next_frame() {
                ids.push(frame.message_id());
            }
        }
    }
    ids
}

proptest! {
    #[test]
    fn random_datagrams_never_panic(bytes in garbage()) {
        let mut it = frames(&bytes);
        let found = it.by_ref().count();
        let left = it.leftovers();
        prop_assert!(found * 12 + left.skipped <= bytes.len());
    }

    #[test]
    fn a_kill_behind_garbage_in_a_stream_is_found(
        before in garbage(),
        piece in 1usize..64,
    ) {
        let garbage = before.len();
        let mut bytes = before;
        bytes.extend_from_slice(&kill_frame());
        prop_assume!(!shadowed(&bytes, garbage));
        let ids = stream_ids(&bytes, piece);
        prop_assert_eq!(ids.last(), Some(&76), "ids {:?}", ids);
    }

    #[test]
    fn a_kill_behind_garbage_in_one_datagram_is_found(before in garbage()) {
        let garbage = before.len();
        let mut bytes = before;
        bytes.extend_from_slice(&kill_frame());
        prop_assume!(!shadowed(&bytes, garbage));
        let ids: Vec<u32> = frames(&bytes).map(|f| f.message_id()).collect();
        prop_assert_eq!(ids.last(), Some(&76));
    }
}
