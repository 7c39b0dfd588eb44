//! Property tests of the cannelloni codec: arbitrary frames round-trip exactly, packing respects
//! the size limit, and arbitrary or damaged input never panics.

use proptest::collection::vec;
use proptest::prelude::*;
use serp_hal::can::cannelloni::{self, DEFAULT_MAX_PACKET, HEADER_LEN, Opcode, PacketWriter};
use serp_hal::can::frame::FD_LENGTHS;
use serp_hal::can::{CanFrame, CanId};

fn arb_id() -> impl Strategy<Value = CanId> {
    prop_oneof![
        (0u16..=0x7FF).prop_map(CanId::Standard),
        (0u32..=0x1FFF_FFFF).prop_map(CanId::Extended),
    ]
}

fn arb_frame() -> impl Strategy<Value = CanFrame> {
    let classic = (arb_id(), vec(any::<u8>(), 0..=8))
        .prop_filter_map("valid classic", |(id, d)| CanFrame::new(id, &d).ok());
    let remote = (arb_id(), 0u8..=8).prop_filter_map("valid remote", |(id, dlc)| {
        CanFrame::new_remote(id, dlc).ok()
    });
    let fd = (arb_id(), prop::sample::select(&FD_LENGTHS[..]))
        .prop_flat_map(|(id, len)| {
            (
                Just(id),
                vec(any::<u8>(), len),
                any::<bool>(),
                any::<bool>(),
            )
        })
        .prop_filter_map("valid fd", |(id, d, brs, esi)| {
            CanFrame::new_fd(id, &d, brs, esi).ok()
        });
    prop_oneof![classic, remote, fd]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn frames_round_trip_through_one_packet(frames in vec(arb_frame(), 0..40), seq in any::<u8>()) {
        let mut bytes = Vec::new();
        prop_assert!(cannelloni::encode_packet(seq, &frames, &mut bytes).is_ok());
        let packet = cannelloni::decode(&bytes);
        prop_assert!(packet.is_ok(), "{:?}", packet);
        let packet = packet.unwrap_or_else(|_| unreachable!());
        prop_assert_eq!(packet.header.opcode, Opcode::Data);
        prop_assert_eq!(packet.header.seq, seq);
        prop_assert_eq!(usize::from(packet.header.count), frames.len());
        prop_assert_eq!(packet.frames, frames);
    }

    #[test]
    fn encoding_is_canonical(frames in vec(arb_frame(), 1..10)) {
        let mut first = Vec::new();
        prop_assert!(cannelloni::encode_packet(3, &frames, &mut first).is_ok());
        let decoded = cannelloni::decode(&first).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let mut second = Vec::new();
        prop_assert!(cannelloni::encode_packet(3, &decoded.frames, &mut second).is_ok());
        prop_assert_eq!(first, second);
    }

    #[test]
    fn writer_packs_within_limit_and_keeps_order(
        frames in vec(arb_frame(), 0..200),
        limit in 0usize..2000,
    ) {
        let mut writer = PacketWriter::new(limit);
        let mut packets: Vec<Vec<u8>> = Vec::new();
        for frame in &frames {
            if !writer.try_push(frame) {
                packets.push(writer.finish(packets.len() as u8).to_vec());
                writer.clear();
                prop_assert!(writer.try_push(frame), "empty writer refused a frame");
            }
        }
        if !writer.is_empty() {
            packets.push(writer.finish(packets.len() as u8).to_vec());
        }
        let mut decoded = Vec::new();
        for (i, packet) in packets.iter().enumerate() {
            prop_assert!(packet.len() <= writer.max_len());
            let header = cannelloni::decode_into(packet, &mut decoded)
                .map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(usize::from(header.seq), i);
            prop_assert!(header.count > 0);
        }
        prop_assert_eq!(decoded, frames);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in vec(any::<u8>(), 0..300)) {
        let _ = cannelloni::decode(&bytes);
    }

    #[test]
    fn bytes_behind_a_valid_header_never_panic_and_reencode(
        count in 0u16..20,
        body in vec(any::<u8>(), 0..300),
    ) {
        let mut bytes = vec![2, 0, 0];
        bytes.extend_from_slice(&count.to_be_bytes());
        bytes.extend_from_slice(&body);
        if let Ok(packet) = cannelloni::decode(&bytes) {
            prop_assert_eq!(usize::from(count), packet.frames.len());
            let mut again = Vec::new();
            prop_assert!(cannelloni::encode_packet(0, &packet.frames, &mut again).is_ok());
            let redecoded = cannelloni::decode(&again).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(redecoded.frames, packet.frames);
        }
    }

    #[test]
    fn every_strict_prefix_is_rejected(frames in vec(arb_frame(), 1..8)) {
        let mut bytes = Vec::new();
        prop_assert!(cannelloni::encode_packet(0, &frames, &mut bytes).is_ok());
        for cut in 0..bytes.len() {
            prop_assert!(cannelloni::decode(&bytes[..cut]).is_err(), "prefix {} accepted", cut);
        }
    }

    #[test]
    fn appended_bytes_are_rejected(
        frames in vec(arb_frame(), 0..8),
        extra in vec(any::<u8>(), 1..20),
    ) {
        let mut bytes = Vec::new();
        prop_assert!(cannelloni::encode_packet(0, &frames, &mut bytes).is_ok());
        let end = bytes.len();
        bytes.extend_from_slice(&extra);
        let expected = cannelloni::DecodeError::TrailingBytes { offset: end, extra: extra.len() };
        prop_assert_eq!(cannelloni::decode(&bytes), Err(expected));
    }

    #[test]
    fn corrupted_packets_never_panic(
        frames in vec(arb_frame(), 1..8),
        flips in vec((any::<prop::sample::Index>(), any::<u8>()), 1..6),
    ) {
        let mut bytes = Vec::new();
        prop_assert!(cannelloni::encode_packet(0, &frames, &mut bytes).is_ok());
        for (at, value) in flips {
            let i = at.index(bytes.len());
            bytes[i] = value;
        }
        let mut out = Vec::new();
        if cannelloni::decode_into(&bytes, &mut out).is_err() {
            prop_assert!(out.is_empty(), "a rejected packet delivered frames");
        }
    }
}

#[test]
fn default_limit_fits_a_full_ethernet_payload_of_classic_frames() {
    let id = CanId::standard(0x111).unwrap_or(CanId::Standard(0));
    let frame = CanFrame::new(id, &[0; 8]).unwrap_or_else(|e| panic!("{e}"));
    let mut writer = PacketWriter::default();
    while writer.try_push(&frame) {}
    // 13 bytes per 8-byte classic frame after the 5-byte header.
    assert_eq!(writer.frame_count(), (DEFAULT_MAX_PACKET - HEADER_LEN) / 13);
    assert!(writer.finish(0).len() <= DEFAULT_MAX_PACKET);
}
