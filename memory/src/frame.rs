//! Record framing of the store file: header, CRC32, payload; and the scan that finds the
//! intact records in a file that may hold torn or corrupt bytes.
//!
//! Layout of one record (little-endian):
//!
//! | bytes | field |
//! |---|---|
//! | 0..4 | magic `FF 'S' 'P' 'M'` (0xFF never occurs in UTF-8, so never inside a JSON payload) |
//! | 4..6 | payload version (1 = JSON [`Entry`](crate::Entry)) |
//! | 6..8 | reserved, 0 |
//! | 8..12 | payload length n [bytes] |
//! | 12..16 | CRC32 (IEEE) of bytes 4..12 followed by the payload |
//! | 16..16+n | payload |

/// First bytes of every record.
pub(crate) const MAGIC: [u8; 4] = [0xFF, b'S', b'P', b'M'];
/// Payload version written by this code: JSON of [`Entry`](crate::Entry).
pub(crate) const VERSION: u16 = 1;
/// Bytes before the payload.
pub(crate) const HEADER_LEN: usize = 16;
/// Largest payload accepted [bytes]: far above any entry, small enough that a corrupt
/// length can never make the reader allocate much.
pub(crate) const MAX_PAYLOAD: usize = 1 << 24;

/// One intact record found in the file.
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
        /// Just past the last bad byte (the next record's magic, or the file's end).
        end: usize,
        /// Nothing intact follows: a torn or corrupt last record.
        tail: bool,
    },
}

/// The bytes of one record holding `payload` (at most [`MAX_PAYLOAD`] bytes; the caller
/// checks).
pub(crate) fn encode(payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_LEN + payload.len());
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&VERSION.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u32).to_le_bytes());
    let crc = checksum(&out[4..12], payload);
    out.extend_from_slice(&crc.to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// Splits `bytes` into intact records and the garbage between them. A bad record is
/// skipped by resynchronising on the next magic that starts an intact record, so damage
/// never hides the good records after it.
pub(crate) fn scan(bytes: &[u8]) -> Vec<Scanned<'_>> {
    let mut out = Vec::new();
    let mut pos = 0;
    while pos < bytes.len() {
        if let Some(frame) = parse_at(bytes, pos) {
            pos = frame.end;
            out.push(Scanned::Frame(frame));
            continue;
        }
        let next = (pos + 1..bytes.len())
            .filter(|&q| bytes[q..].starts_with(&MAGIC))
            .find(|&q| parse_at(bytes, q).is_some());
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

/// The intact record starting at `pos`, if there is one.
fn parse_at(bytes: &[u8], pos: usize) -> Option<Frame<'_>> {
    let header = bytes.get(pos..pos.checked_add(HEADER_LEN)?)?;
    if header[..4] != MAGIC || header[6..8] != [0, 0] {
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

    fn frames(bytes: &[u8]) -> Vec<&[u8]> {
        scan(bytes)
            .into_iter()
            .filter_map(|s| match s {
                Scanned::Frame(f) => Some(f.payload),
                Scanned::Garbage { .. } => None,
            })
            .collect()
    }

    #[test]
    fn records_round_trip_and_the_header_is_as_documented() {
        let rec = encode(b"{}");
        assert_eq!(rec.len(), HEADER_LEN + 2);
        assert_eq!(&rec[..4], &MAGIC);
        assert_eq!(u16::from_le_bytes([rec[4], rec[5]]), VERSION);
        assert_eq!(u32::from_le_bytes([rec[8], rec[9], rec[10], rec[11]]), 2);
        let mut file = rec.clone();
        file.extend(encode(b"[1]"));
        assert_eq!(frames(&file), [&b"{}"[..], b"[1]"]);
    }

    #[test]
    fn the_crc_matches_the_ieee_check_value() {
        // The CRC-32/IEEE check value of "123456789".
        assert_eq!(checksum(b"1234", b"56789"), 0xCBF4_3926);
    }

    #[test]
    fn a_bad_length_in_the_middle_does_not_swallow_later_records() {
        let mut file = encode(b"\"a\"");
        let second = file.len();
        file.extend(encode(b"\"b\""));
        file.extend(encode(b"\"c\""));
        // A length pointing past the end of the file.
        file[second + 8..second + 12].copy_from_slice(&1000u32.to_le_bytes());
        assert_eq!(frames(&file), [&b"\"a\""[..], b"\"c\""]);
        let garbage: Vec<_> = scan(&file)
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
        let mut rec = encode(b"x");
        rec[8..12].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(parse_at(&rec, 0).is_none());
        assert!(matches!(
            scan(&rec)[..],
            [Scanned::Garbage { tail: true, .. }]
        ));
    }
}
