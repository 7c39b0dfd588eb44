//! The journal file: round trip, a torn tail at every byte of the last record, corruption
//! in the middle, formats kept apart, the writer lock, readers beside a writer, clearing,
//! and random file contents that never make it panic or lose what it appends.

use std::path::Path;

use proptest::collection::vec;
use proptest::prelude::*;
use serp_journal::{Contents, Damage, DamageKind, Format, HEADER_LEN, Journal, JournalError};

const FORMAT: Format = Format {
    magic: [0xFF, b'T', b'S', b'T'],
    version: 2,
};

fn payloads(contents: &Contents) -> Vec<&[u8]> {
    contents.records.iter().map(|r| &r.payload[..]).collect()
}

/// Writes `texts` to a new journal `name` in `dir`, one append each; returns the file
/// length after each append and the file's bytes.
fn written(dir: &Path, name: &str, texts: &[&str]) -> (Vec<u64>, Vec<u8>) {
    let path = dir.join(name);
    let (mut journal, contents) = Journal::open(&path, FORMAT).unwrap();
    assert_eq!(contents, Contents::default());
    let ends = texts
        .iter()
        .map(|t| {
            journal.append(&[t]).unwrap();
            std::fs::metadata(&path).unwrap().len()
        })
        .collect();
    (ends, std::fs::read(&path).unwrap())
}

#[test]
fn records_round_trip_with_their_version_and_offsets() {
    let dir = tempfile::tempdir().unwrap();
    let (ends, _) = written(dir.path(), "j", &["one", "two"]);
    let (mut journal, contents) = Journal::open(dir.path().join("j"), FORMAT).unwrap();
    assert_eq!(payloads(&contents), [&b"one"[..], b"two"]);
    assert_eq!(ends, [(HEADER_LEN + 3) as u64, 2 * (HEADER_LEN + 3) as u64]);
    let r = &contents.records[1];
    assert_eq!((r.start, r.end, r.version), (ends[0], ends[1], 2));
    assert!(contents.damage.is_empty());
    // Several payloads in one append; a newer version is written as such.
    drop(journal);
    let newer = Format {
        version: 3,
        ..FORMAT
    };
    (journal, _) = Journal::open(dir.path().join("j"), newer).unwrap();
    journal
        .append(&[b"three".to_vec(), b"four".to_vec()])
        .unwrap();
    assert_eq!(journal.path(), dir.path().join("j"));
    drop(journal);
    let contents = Journal::read(dir.path().join("j"), FORMAT).unwrap();
    assert_eq!(
        payloads(&contents),
        [&b"one"[..], b"two", b"three", b"four"]
    );
    let versions: Vec<u16> = contents.records.iter().map(|r| r.version).collect();
    assert_eq!(versions, [2, 2, 3, 3]);
}

#[test]
fn a_torn_last_record_at_any_byte_loses_only_that_record() {
    let dir = tempfile::tempdir().unwrap();
    let (ends, bytes) = written(dir.path(), "clean", &["a", "bb", "ccc"]);
    let last_start = ends[1] as usize;
    let torn = dir.path().join("torn");
    for cut in last_start..bytes.len() {
        std::fs::write(&torn, &bytes[..cut]).unwrap();
        let (mut journal, contents) = Journal::open(&torn, FORMAT).unwrap();
        assert_eq!(payloads(&contents), [&b"a"[..], b"bb"], "cut at {cut}");
        let damage = (cut > last_start).then_some(Damage {
            kind: DamageKind::TornTail,
            start: last_start as u64,
            end: cut as u64,
        });
        assert_eq!(contents.damage, damage.as_slice(), "cut at {cut}");
        assert_eq!(
            std::fs::read(&torn).unwrap(),
            &bytes[..cut],
            "open changes nothing"
        );
        journal.append(&["d"]).unwrap();
        drop(journal);
        let (_, reopened) = Journal::open(&torn, FORMAT).unwrap();
        assert_eq!(
            payloads(&reopened),
            [&b"a"[..], b"bb", b"d"],
            "cut at {cut}"
        );
        assert!(
            reopened.damage.is_empty(),
            "cut at {cut}: torn bytes cut off"
        );
    }
}

#[test]
fn garbage_in_the_middle_is_skipped_and_kept() {
    let dir = tempfile::tempdir().unwrap();
    let (ends, bytes) = written(dir.path(), "clean", &["a", "b"]);
    let path = dir.path().join("garbage");
    let mut damaged = bytes[..ends[0] as usize].to_vec();
    damaged.extend_from_slice(b"\xFFnot a record");
    damaged.extend_from_slice(&bytes[ends[0] as usize..]);
    std::fs::write(&path, &damaged).unwrap();
    let (mut journal, contents) = Journal::open(&path, FORMAT).unwrap();
    assert_eq!(payloads(&contents), [&b"a"[..], b"b"]);
    let corrupt = Damage {
        kind: DamageKind::Corrupt,
        start: ends[0],
        end: ends[0] + 13,
    };
    assert_eq!(contents.damage, [corrupt]);
    journal.append(&["c"]).unwrap();
    drop(journal);
    let (_, reopened) = Journal::open(&path, FORMAT).unwrap();
    assert_eq!(payloads(&reopened), [&b"a"[..], b"b", b"c"]);
    assert_eq!(reopened.damage, [corrupt], "left in the file");
}

#[test]
fn a_file_of_another_format_yields_no_record() {
    let dir = tempfile::tempdir().unwrap();
    let (_, bytes) = written(dir.path(), "j", &["a"]);
    let other = Format {
        magic: [0xFF, b'O', b'T', b'H'],
        version: 2,
    };
    let contents = Journal::read(dir.path().join("j"), other).unwrap();
    assert!(contents.records.is_empty());
    let whole = Damage {
        kind: DamageKind::TornTail,
        start: 0,
        end: bytes.len() as u64,
    };
    assert_eq!(contents.damage, [whole]);
}

#[test]
fn a_second_open_fails_to_lock_until_the_first_is_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("locked.j");
    let first = Journal::open(&path, FORMAT).unwrap();
    match Journal::open(&path, FORMAT) {
        Err(e @ JournalError::Locked { .. }) => {
            assert!(e.to_string().contains("locked.j"), "{e}");
        }
        other => panic!("expected Locked, got {other:?}"),
    }
    // A reader is not stopped by the lock.
    assert_eq!(Journal::read(&path, FORMAT).unwrap(), Contents::default());
    drop(first);
    Journal::open(&path, FORMAT).unwrap();
}

#[test]
fn clear_empties_the_file_and_keeps_the_lock() {
    let dir = tempfile::tempdir().unwrap();
    let (ends, bytes) = written(dir.path(), "j", &["a", "b"]);
    let path = dir.path().join("j");
    std::fs::write(&path, &bytes[..ends[1] as usize - 1]).unwrap();
    let (mut journal, _) = Journal::open(&path, FORMAT).unwrap();
    journal.clear().unwrap();
    assert_eq!(std::fs::metadata(&path).unwrap().len(), 0);
    assert!(matches!(
        Journal::open(&path, FORMAT),
        Err(JournalError::Locked { .. })
    ));
    journal.append(&["c"]).unwrap();
    drop(journal);
    assert_eq!(payloads(&Journal::read(&path, FORMAT).unwrap()), [b"c"]);
}

#[test]
fn errors_name_the_file_and_offset() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no-such-dir").join("j");
    let text = Journal::open(&path, FORMAT).unwrap_err().to_string();
    assert!(
        text.contains("no-such-dir/j") && text.contains("open at byte 0"),
        "{text}"
    );
    let missing = Journal::read(dir.path().join("none"), FORMAT).unwrap_err();
    assert!(missing.to_string().contains("none"), "{missing}");
    assert!(
        !dir.path().join("none").exists(),
        "a reader creates nothing"
    );
    let (mut journal, _) = Journal::open(dir.path().join("j"), FORMAT).unwrap();
    let huge = vec![b' '; serp_journal::MAX_PAYLOAD + 1];
    let e = journal.append(&[b"fits".to_vec(), huge]).unwrap_err();
    assert!(matches!(e, JournalError::TooLarge { .. }), "{e}");
    drop(journal);
    assert_eq!(
        std::fs::metadata(dir.path().join("j")).unwrap().len(),
        0,
        "nothing written"
    );
}

/// The bytes of records of `FORMAT` holding "r0", "r1", … "r{n-1}", one each.
fn sample_records(n: usize) -> Vec<Vec<u8>> {
    let dir = tempfile::tempdir().unwrap();
    (0..n)
        .map(|i| {
            let name = format!("r{i}");
            written(dir.path(), &name, &[&name]).1
        })
        .collect()
}

/// A chunk of a random file: random bytes, the magic and random bytes, or a sample
/// record (of [`sample_records`]`(4)`).
fn chunk() -> impl Strategy<Value = (u8, Vec<u8>, usize)> {
    (0u8..3, vec(any::<u8>(), 0..24), 0usize..4)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Whatever a file holds, opening it neither panics, nor changes it, nor yields a
    /// record that was not written whole; what is appended after is read back after the
    /// records that were there.
    #[test]
    fn any_file_opens_and_keeps_what_is_appended(
        chunks in vec(chunk(), 0..12),
        texts in vec("[a-z]{0,12}", 1..4),
    ) {
        let samples = sample_records(4);
        let mut bytes = Vec::new();
        for (kind, random, sample) in chunks {
            match kind {
                0 => bytes.extend(random),
                1 => {
                    bytes.extend(FORMAT.magic);
                    bytes.extend(random);
                }
                _ => bytes.extend(&samples[sample]),
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("random");
        std::fs::write(&path, &bytes).unwrap();
        let (mut journal, before) = Journal::open(&path, FORMAT).unwrap();
        prop_assert_eq!(std::fs::read(&path).unwrap(), bytes);
        for p in payloads(&before) {
            prop_assert!(samples.iter().any(|s| s.ends_with(p) && s.len() == p.len() + HEADER_LEN));
        }
        journal.append(&texts).unwrap();
        drop(journal);
        let (_, after) = Journal::open(&path, FORMAT).unwrap();
        let mut expected = payloads(&before);
        expected.extend(texts.iter().map(String::as_bytes));
        prop_assert_eq!(payloads(&after), expected);
        prop_assert!(after.damage.iter().all(|d| d.kind == DamageKind::Corrupt));
    }
}
