//! The store file: round trip, crash safety at every byte of the last record, corruption
//! in the middle, the writer lock, readers beside a writer, errors that name the file.

mod common;

use std::path::Path;

use serp_embed::HashEmbedder;
use serp_memory::{Damage, DamageKind, Entry, JournalError, Store, StoreError};

/// `n` distinct entries with short (32-d) embeddings, so records stay small.
fn entries(n: usize) -> Vec<Entry> {
    let embedder = HashEmbedder::new(32);
    (0..n)
        .map(|i| {
            common::entry(
                &format!("corridor {i}.5 m wide; speed 0.{i} m/s"),
                i as f64 + 1.0,
                &embedder,
            )
        })
        .collect()
}

/// Writes `n` entries to a new store `clean.serp` in `dir`; returns the entries, the file
/// length after each append and the file's bytes.
fn written(dir: &Path, n: usize) -> (Vec<Entry>, Vec<u64>, Vec<u8>) {
    let path = dir.join("clean.serp");
    let all = entries(n);
    let mut store = Store::open(&path).unwrap();
    let ends = all
        .iter()
        .map(|e| {
            store.append(e.clone()).unwrap();
            std::fs::metadata(&path).unwrap().len()
        })
        .collect();
    (all, ends, std::fs::read(&path).unwrap())
}

#[test]
fn entries_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let (all, _, _) = written(dir.path(), 3);
    let path = dir.path().join("clean.serp");
    let store = Store::open(&path).unwrap();
    assert_eq!(store.entries(), &all[..]);
    assert!(store.damage().is_empty());
    assert_eq!(store.path(), path);
}

#[test]
fn a_torn_last_record_at_any_byte_loses_only_that_record() {
    let dir = tempfile::tempdir().unwrap();
    let (all, ends, bytes) = written(dir.path(), 4);
    let last_start = ends[ends.len() - 2] as usize;
    let extra = entries(5).pop().unwrap();

    let torn = dir.path().join("torn.serp");
    for cut in last_start..bytes.len() {
        std::fs::write(&torn, &bytes[..cut]).unwrap();
        let mut store = Store::open(&torn).unwrap();
        assert_eq!(store.entries(), &all[..3], "cut at {cut}");
        let expected_damage = (cut > last_start).then_some(Damage {
            kind: DamageKind::TornTail,
            start: last_start as u64,
            end: cut as u64,
        });
        assert_eq!(store.damage(), expected_damage.as_slice(), "cut at {cut}");
        store.append(extra.clone()).unwrap();
        drop(store);

        let reopened = Store::open(&torn).unwrap();
        assert_eq!(reopened.entries().len(), 4, "cut at {cut}");
        assert_eq!(&reopened.entries()[..3], &all[..3]);
        assert_eq!(reopened.entries()[3], extra, "cut at {cut}");
        assert!(
            reopened.damage().is_empty(),
            "cut at {cut}: the torn bytes were cut off"
        );
    }
}

#[test]
fn a_flipped_byte_in_a_middle_record_loses_only_that_record() {
    let dir = tempfile::tempdir().unwrap();
    let (all, ends, bytes) = written(dir.path(), 5);
    let (start, end) = (ends[1] as usize, ends[2] as usize);
    let path = dir.path().join("flipped.serp");
    // Magic, version, length, CRC, first and last payload byte of record 2.
    for at in [start, start + 4, start + 9, start + 13, start + 16, end - 1] {
        let mut damaged = bytes.clone();
        damaged[at] ^= 0x20;
        std::fs::write(&path, &damaged).unwrap();
        let mut store = Store::open(&path).unwrap();
        let kept: Vec<Entry> = [0, 1, 3, 4].iter().map(|&i| all[i].clone()).collect();
        assert_eq!(store.entries(), &kept[..], "byte {at}");
        assert_eq!(
            store.damage(),
            [Damage {
                kind: DamageKind::Corrupt,
                start: start as u64,
                end: end as u64,
            }],
            "byte {at}"
        );
        store.append(all[2].clone()).unwrap();
        drop(store);
        let reopened = Store::open(&path).unwrap();
        assert_eq!(reopened.entries().len(), 5, "byte {at}");
        assert_eq!(reopened.entries()[4], all[2]);
    }
}

#[test]
fn a_second_open_fails_to_lock_until_the_first_is_dropped() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("memory.serp");
    let first = Store::open(&path).unwrap();
    match Store::open(&path) {
        Err(e @ StoreError::File(JournalError::Locked { .. })) => {
            assert!(e.to_string().contains("memory.serp"), "{e}");
        }
        other => panic!("expected Locked, got {other:?}"),
    }
    drop(first);
    Store::open(&path).unwrap();
}

#[test]
fn a_reader_sees_a_locked_store_and_its_damage_without_changing_it() {
    let dir = tempfile::tempdir().unwrap();
    let (all, ends, bytes) = written(dir.path(), 3);
    let path = dir.path().join("torn.serp");
    let cut = ends[1] as usize + 5;
    std::fs::write(&path, &bytes[..cut]).unwrap();
    let _writer = Store::open(&path).unwrap();
    let read = Store::read(&path).unwrap();
    assert_eq!(read.entries, &all[..2]);
    let torn = Damage {
        kind: DamageKind::TornTail,
        start: ends[1],
        end: cut as u64,
    };
    assert_eq!(read.damage, [torn]);
    assert_eq!(
        std::fs::read(&path).unwrap(),
        &bytes[..cut],
        "left as it was"
    );
    let missing = Store::read(dir.path().join("none.serp")).unwrap_err();
    assert!(missing.to_string().contains("none.serp"), "{missing}");
    assert!(
        !dir.path().join("none.serp").exists(),
        "a reader creates nothing"
    );
}

#[test]
fn errors_name_the_file_and_offset() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("no-such-dir").join("memory.serp");
    let e = Store::open(&path).unwrap_err();
    let text = e.to_string();
    assert!(
        text.contains("no-such-dir/memory.serp") && text.contains("open at byte 0"),
        "{text}"
    );
}
