//! Record framing: header, CRC32, payload; and the scan that finds the intact records in
//! a file that may hold torn or corrupt bytes.
//!
//! Layout of one record (little-endian):
//!
//! | bytes | field |
//! |---|---|
//! | 0..4 | magic (the [`Format`]'s; memory's is `FF 'S' 'P' 'M'`) |
//! | 4..6 | payload version |
//! | 6..8 | reserved, 0 |
//! | 8..12 | payload length n [bytes] |
//! | 12..16 | CRC32 (IEEE) of bytes 4..12 followed by the payload |
//! | 16..16+n | payload |
//!
//! The magic is not covered by the CRC: a record of another format fails at its magic.

use crate::Format;

/// Bytes before the payload.
pub const HEADER_LEN: usize = 16;
/// Largest payload accepted [bytes]: far above any record its users write, small enough
/// that a corrupt length can never make the reader allocate much.
pub const MAX_PAYLOAD: usize = 1 << 24;

/// One intact record found in the bytes.
#[derive(Debug)]
pub(crate) struct Frame<'a> {
    /// Offset of the magic [bytes].
    pub start: usize,
    /// Offset just past the payload [bytes].
    pub end: usize,
    /// Payload version.
    pub version: u16,
    /// The payload.
    pub payload: &'a [u8],
}

/// What the scan found, in file order.
#[derive(Debug)]
pub(crate) enum Scanned<'a> {
    /// An intact record.
    Frame(Frame<'a>),
    /// Bytes `start..end` that are no intact record; `tail` when nothing intact follows.
    Garbage {
        /// First bad byte.
        start: usize,
        /// Just past the last bad byte (the next record's magic, or the end).
        end: usize,
        /// Nothing intact follows: a torn or corrupt last record.
        tail: bool,
    },
}

/// The bytes of one record of `format` holding `payload` (at most [`MAX_PAYLOAD`] bytes;
/// the caller checks).
pub(crate) fn encode(format: Format, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&format.magic);
    out.extend_from_slice(&format.version.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    let crc = checksum(&out[4..12], payload);
    out.extend_from_slice(&crc.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// Splits `bytes` into intact records with `magic` and the garbage between them. A bad
/// record is skipped by resynchronising on the next magic that starts an intact record, so
/// damage never hides the good records after it.
pub(crate) fn scan(magic: [u8; 4], bytes: &[u8]) -> Vec<Scanned<'_>> {
    let mut out = Vec::new();
    let mut pos = 0;
    while pos < bytes.len() {
        if let Some(frame) = parse_at(magic, bytes, pos) {
            pos = frame.end;
            out.push(Scanned::Frame(frame));
            continue;
        }
        let next = (pos + 1..bytes.len())
            .filter(|&q| bytes[q..].starts_with(&magic))
            .find(|&q| parse_at(magic, bytes, q).is_some());
        let end = next.unwrap_or(bytes.len());
        out.push(Scanned::Garbage {
            start: pos,
            end,
            tail: next.is_none(),
        });
        pos = end;
    }
    out
}

/// The intact record with `magic` starting at `pos`, if there is one.
fn parse_at(magic: [u8; 4], bytes: &[u8], pos: usize) -> Option<Frame<'_>> {
    let header = bytes.get(pos..pos.checked_add(HEADER_LEN)?)?;
    if header[..4] != magic || header[6..8] != [0, 0] {
        return None;
    }
    let field = |at: usize| [header[at], header[at + 1], header[at + 2], header[at + 3]];
    let len = u32::from_le_bytes(field(8)) as usize;
    if len > MAX_PAYLOAD {
        return None;
    }
    let end = pos + HEADER_LEN + len;
    let payload = bytes.get(pos + HEADER_LEN..end)?;
    if checksum(&header[4..12], payload) != u32::from_le_bytes(field(12)) {
        return None;
    }
    Some(Frame {
        start: pos,
        end,
        version: u16::from_le_bytes([header[4], header[5]]),
        payload,
    })
}

/// CRC32 of the header fields followed by the payload.
fn checksum(fields: &[u8], payload: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(fields);
    h.update(payload);
    h.finalize()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::collection::vec;
    use proptest::prelude::*;

    const FORMAT: Format = Format {
        magic: [0xFF, b'T', b'S', b'T'],
        version: 3,
    };

    fn frames(bytes: &[u8]) -> Vec<&[u8]> {
        scan(FORMAT.magic, bytes)
            .into_iter()
            .filter_map(|s| match s {
                Scanned::Frame(f) => Some(f.payload),
                Scanned::Garbage { .. } => None,
            })
            .collect()
    }

    #[test]
    fn records_round_trip_and_the_header_is_as_documented() {
        let rec = encode(FORMAT, b"{}");
        assert_eq!(rec.len(), HEADER_LEN + 2);
        assert_eq!(&rec[..4], &FORMAT.magic);
        assert_eq!(u16::from_le_bytes([rec[4], rec[5]]), FORMAT.version);
        assert_eq!(u32::from_le_bytes([rec[8], rec[9], rec[10], rec[11]]), 2);
        let mut file = rec.clone();
        file.extend(encode(FORMAT, b"[1]"));
        assert_eq!(frames(&file), [&b"{}"[..], b"[1]"]);
    }

    #[test]
    fn the_crc_matches_the_ieee_check_value() {
        // The CRC-32/IEEE check value of "123456789".
        assert_eq!(checksum(b"1234", b"56789"), 0xCBF4_3926);
    }

    #[test]
    fn a_bad_length_in_the_middle_does_not_swallow_later_records() {
        let mut file = encode(FORMAT, b"\"a\"");
        let second = file.len();
        file.extend(encode(FORMAT, b"\"b\""));
        file.extend(encode(FORMAT, b"\"c\""));
        // A length pointing past the end of the file.
        file[second + 8..second + 12].copy_from_slice(&1000u32.to_le_bytes());
        assert_eq!(frames(&file), [&b"\"a\""[..], b"\"c\""]);
        let garbage: Vec<_> = scan(FORMAT.magic, &file)
            .into_iter()
            .filter_map(|s| match s {
                Scanned::Garbage { start, end, tail } => Some((start, end, tail)),
                Scanned::Frame(_) => None,
            })
            .collect();
        assert_eq!(garbage, [(second, second + HEADER_LEN + 3, false)]);
    }

    #[test]
    fn an_oversized_length_is_refused_without_reading() {
        let mut rec = encode(FORMAT, b"x");
        rec[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(parse_at(FORMAT.magic, &rec, 0).is_none());
        assert!(matches!(
            scan(FORMAT.magic, &rec)[..],
            [Scanned::Garbage { tail: true, .. }]
        ));
    }

    #[test]
    fn records_of_another_magic_are_garbage() {
        let other = Format {
            magic: [0xFF, b'S', b'P', b'M'],
            ..FORMAT
        };
        let file = encode(other, b"{}");
        assert!(frames(&file).is_empty());
        assert_eq!(scan(other.magic, &file).len(), 1);
    }

    /// Checks that the scan covers `bytes` exactly, in order, with no overlap.
    fn assert_covers(bytes: &[u8]) {
        let mut pos = 0;
        for s in scan(FORMAT.magic, bytes) {
            let (start, end) = match s {
                Scanned::Frame(f) => (f.start, f.end),
                Scanned::Garbage { start, end, .. } => (start, end),
            };
            assert_eq!(start, pos);
            assert!(end > start);
            pos = end;
        }
        assert_eq!(pos, bytes.len());
    }

    fn payloads() -> impl Strategy<Value = Vec<Vec<u8>>> {
        // Bytes below 0xFF, as in UTF-8 payloads: no magic inside a payload.
        vec(vec(0u8..0xFF, 0..40), 0..6)
    }

    fn file_of(payloads: &[Vec<u8>]) -> Vec<u8> {
        payloads.iter().flat_map(|p| encode(FORMAT, p)).collect()
    }

    proptest! {
        #[test]
        fn random_bytes_never_panic_and_are_covered(bytes in vec(any::<u8>(), 0..300)) {
            assert_covers(&bytes);
        }

        #[test]
        fn random_bytes_with_magics_never_panic(
            chunks in vec(prop_oneof![
                Just(FORMAT.magic.to_vec()),
                vec(any::<u8>(), 0..20),
            ], 0..30)
        ) {
            assert_covers(&chunks.concat());
        }

        /// A truncated file yields exactly the records written before the cut.
        #[test]
        fn a_truncation_yields_the_records_before_the_cut(
            written in payloads(),
            cut in any::<prop::sample::Index>(),
        ) {
            let file = file_of(&written);
            let cut = cut.index(file.len() + 1);
            let mut ends = 0;
            let whole = written
                .iter()
                .take_while(|p| {
                    ends += HEADER_LEN + p.len();
                    ends <= cut
                })
                .count();
            let found: Vec<Vec<u8>> = frames(&file[..cut]).into_iter().map(<[u8]>::to_vec).collect();
            prop_assert_eq!(&found[..], &written[..whole]);
            assert_covers(&file[..cut]);
        }

        /// Random damage (flipped and inserted bytes) never produces a record that
        /// was not written, and garbage without a magic between records hides none of them.
        #[test]
        fn damage_never_invents_a_record(
            written in payloads(),
            flips in vec((any::<prop::sample::Index>(), 1u8..=255), 0..4),
            insert in (any::<prop::sample::Index>(), vec(any::<u8>(), 0..30)),
        ) {
            let mut file = file_of(&written);
            for (at, mask) in flips {
                if !file.is_empty() {
                    let at = at.index(file.len());
                    file[at] ^= mask;
                }
            }
            let (at, garbage) = insert;
            let at = at.index(file.len() + 1);
            file.splice(at..at, garbage);
            for found in frames(&file) {
                prop_assert!(written.iter().any(|w| w == found), "invented {:?}", found);
            }
            assert_covers(&file);
        }

        #[test]
        fn garbage_between_records_hides_none(
            written in payloads(),
            garbage in vec(0u8..0xFF, 1..40),
            at in any::<prop::sample::Index>(),
        ) {
            let at = at.index(written.len() + 1);
            let mut file = file_of(&written[..at]);
            file.extend(&garbage);
            file.extend(file_of(&written[at..]));
            let found: Vec<Vec<u8>> = frames(&file).into_iter().map(<[u8]>::to_vec).collect();
            prop_assert_eq!(found, written);
        }
    }
}
