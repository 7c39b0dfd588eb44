//! The persistent store: one append-only file of [`Entry`] records.
//!
//! The file is a [`serp_journal`] journal of magic `FF 'S' 'P' 'M'` (0xFF never occurs in
//! UTF-8, so never inside a JSON payload), payload version 1 = the entry's JSON; the
//! journal's docs give the record layout and its crash-safety rules:
//!
//! - **Appends** write one whole record with a single `write_all`, then `sync_data`: once
//!   [`Store::append`] returns, the record survives a power cut.
//! - **Crash safety**: [`Store::open`] reads every record. A torn or corrupt *last* record
//!   (the crash case) is skipped with a warning, and the file is truncated back to the end
//!   of the last intact record before the next append, so new records never follow garbage.
//!   A corrupt record in the *middle* is skipped by resynchronising on the next magic; every
//!   later intact record is kept. An intact record this version cannot decode (a newer
//!   payload version) is skipped but left in the file.
//! - **One writer**: the open store holds an exclusive advisory lock (`flock` on Linux,
//!   through `std::fs::File::try_lock`). A second [`Store::open`] of the same file — from
//!   another process or this one — fails at once with [`StoreError::Locked`] instead of
//!   waiting: two daemons sharing one memory is a configuration error to report, not to
//!   queue behind. The lock is released when the store is dropped.
//! - **Readers**: [`Store::read`] reads a file without locking or changing it (an operator
//!   listing the memory of a running daemon); a record being appended meanwhile shows as a
//!   torn tail.

use serde::Serialize;
use serp_journal::{Format, Journal, JournalError};
use std::collections::HashMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::entry::{CaptionEmbedding, Entry};

/// The store's records: magic `FF 'S' 'P' 'M'`, payload version 1 = JSON of [`Entry`].
pub(crate) const FORMAT: Format = Format {
    magic: [0xFF, b'S', b'P', b'M'],
    version: 1,
};

/// What kind of damage [`Store::open`] found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DamageKind {
    /// Bytes after the last intact record: a record torn by a crash (or corrupted). They
    /// are cut off before the next append.
    TornTail,
    /// Bytes between two intact records that form no intact record; skipped.
    Corrupt,
    /// An intact record whose payload this version cannot decode (unknown payload version
    /// or not an entry); skipped and left in the file.
    Undecodable,
}

/// A byte range of the file that yielded no entry, as found by [`Store::open`].
#[derive(Clone, Debug, PartialEq, Eq, Serialize)]
pub struct Damage {
    /// What was wrong.
    pub kind: DamageKind,
    /// First byte of the range [byte offset].
    pub start: u64,
    /// Just past the range [byte offset].
    pub end: u64,
}

/// Why the store could not be opened or appended to. Every variant names the file.
#[derive(Debug)]
pub enum StoreError {
    /// The file could not be opened, locked, read or appended to; the [`JournalError`]
    /// says which, at what offset and why. [`JournalError::Locked`]: another open
    /// [`Store`] (this or another process) holds the file's lock.
    File(JournalError),
    /// The entry does not serialise.
    Encode {
        /// The store file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
}

impl fmt::Display for StoreError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StoreError::File(JournalError::Locked { path }) => write!(
                f,
                "{}: locked by another open parameter memory (another serpd?)",
                path.display()
            ),
            StoreError::File(e) => e.fmt(f),
            StoreError::Encode { path, reason } => {
                write!(f, "{}: cannot write entry: {reason}", path.display())
            }
        }
    }
}

impl std::error::Error for StoreError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            StoreError::File(e) => std::error::Error::source(e),
            StoreError::Encode { .. } => None,
        }
    }
}

impl From<JournalError> for StoreError {
    fn from(e: JournalError) -> Self {
        StoreError::File(e)
    }
}

/// The entries and damage of a store file, as read by [`Store::read`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Contents {
    /// Every decoded entry, in file order.
    pub entries: Vec<Entry>,
    /// The byte ranges that yielded no entry, in file order.
    pub damage: Vec<Damage>,
}

impl Contents {
    /// Decodes the records of the journal `read` from the file `path`; damage is logged
    /// as a warning, in file order.
    fn decode(path: &Path, read: serp_journal::Contents) -> Contents {
        let mut entries = Vec::new();
        let mut skipped: Vec<(Damage, String)> = read
            .damage
            .iter()
            .map(|d| {
                let (kind, why) = match d.kind {
                    serp_journal::DamageKind::TornTail => (
                        DamageKind::TornTail,
                        "torn or corrupt last record; cut off before the next append",
                    ),
                    serp_journal::DamageKind::Corrupt => (
                        DamageKind::Corrupt,
                        "corrupt record; resynchronised on the next intact one",
                    ),
                };
                let (start, end) = (d.start, d.end);
                (Damage { kind, start, end }, why.to_owned())
            })
            .collect();
        for record in read.records {
            let decoded = match record.version {
                v if v == FORMAT.version => {
                    serde_json::from_slice::<Entry>(&record.payload).map_err(|e| e.to_string())
                }
                v => Err(format!(
                    "payload version {v}, this build reads {}",
                    FORMAT.version
                )),
            };
            match decoded {
                Ok(entry) => entries.push(entry),
                Err(why) => {
                    let (start, end) = (record.start, record.end);
                    let kind = DamageKind::Undecodable;
                    skipped.push((Damage { kind, start, end }, why));
                }
            }
        }
        skipped.sort_by_key(|(d, _)| d.start);
        for (Damage { start, end, .. }, why) in &skipped {
            tracing::warn!(
                file = %path.display(),
                start,
                end,
                "parameter memory: skipped bytes {start}..{end}: {why}"
            );
        }
        Contents {
            entries,
            damage: skipped.into_iter().map(|(d, _)| d).collect(),
        }
    }
}

/// The open parameter memory: every entry of the file in memory, the file locked for
/// appending. Retrieval lives in the `recall` module ([`Store::recall`],
/// [`Store::initial_params`]).
#[derive(Debug)]
pub struct Store {
    journal: Journal,
    contents: Contents,
    /// Captions of entries from another embedder, re-embedded by the embedder of a query:
    /// entry index → embedding.
    pub(crate) reembedded: Mutex<HashMap<usize, CaptionEmbedding>>,
}

impl Store {
    /// Opens (creating if needed) the store at `path`, locks it and reads every entry.
    /// Damage is skipped with a `tracing` warning and listed in [`Store::damage`].
    ///
    /// Errors: [`StoreError::Locked`] if another open store holds the file;
    /// [`StoreError::Io`] if it cannot be created or read.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, StoreError> {
        let (journal, read) = Journal::open(path.as_ref(), FORMAT)?;
        Ok(Store {
            contents: Contents::decode(journal.path(), read),
            journal,
            reembedded: Mutex::new(HashMap::new()),
        })
    }

    /// Reads the store file at `path` without locking, creating or changing it: what an
    /// operator lists while a daemon holds the store. Damage is reported as by
    /// [`Store::open`]; a record being appended while this reads is a torn tail here.
    ///
    /// Errors: [`StoreError::Io`] if the file cannot be read (a missing file included).
    pub fn read(path: impl AsRef<Path>) -> Result<Contents, StoreError> {
        let path = path.as_ref();
        Ok(Contents::decode(path, Journal::read(path, FORMAT)?))
    }

    /// Appends `entry` durably: one record written with a single `write_all`, then
    /// `sync_data`. A torn tail found by [`Store::open`] is cut off first.
    ///
    /// Errors name the file and the offset of the record. After a failed write the file is
    /// cut back to its last intact record (best effort; the next [`Store::open`] skips a
    /// torn tail anyway) and the entry is not added.
    pub fn append(&mut self, entry: Entry) -> Result<(), StoreError> {
        let payload = serde_json::to_vec(&entry).map_err(|e| StoreError::Encode {
            path: self.journal.path().to_path_buf(),
            reason: e.to_string(),
        })?;
        self.journal.append(&[payload])?;
        self.contents.entries.push(entry);
        Ok(())
    }

    /// Every decoded entry, in file (append) order.
    pub fn entries(&self) -> &[Entry] {
        &self.contents.entries
    }

    /// The damage [`Store::open`] found and skipped, in file order (empty for a healthy
    /// file). A [`DamageKind::TornTail`] stays listed after the next append has cut it off.
    pub fn damage(&self) -> &[Damage] {
        &self.contents.damage
    }

    /// The store file.
    pub fn path(&self) -> &Path {
        self.journal.path()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_intact_record_that_does_not_decode_is_skipped_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("memory.serp");
        Journal::open(&path, FORMAT)
            .unwrap()
            .0
            .append(&[b"{\"from\": \"a newer serp\"}"])
            .unwrap();
        let unknown = std::fs::read(&path).unwrap();
        let mut store = Store::open(&path).unwrap();
        assert!(store.entries().is_empty());
        let damage = [Damage {
            kind: DamageKind::Undecodable,
            start: 0,
            end: unknown.len() as u64,
        }];
        assert_eq!(store.damage(), damage);
        let entry: Entry = serde_json::from_str(ENTRY).unwrap();
        store.append(entry.clone()).unwrap();
        drop(store);
        // Not cut off: the record is intact, a newer build may read it.
        let bytes = std::fs::read(&path).unwrap();
        assert_eq!(&bytes[..unknown.len()], &unknown[..]);
        let store = Store::open(&path).unwrap();
        assert_eq!(store.entries(), [entry]);
        assert_eq!(store.damage(), damage);
    }

    /// An entry as JSON.
    const ENTRY: &str = r#"{"time_unix_s": 1, "robot_id": "r", "pose": {"x": 0, "y": 0, "theta": 0},
        "caption": "open", "params": {"q_s": 1, "p_v": 1, "eta": 1, "d_max": 1, "d_min": 0.1},
        "loss_weights": {"alpha": 1, "beta": 1, "gamma": 1, "omega": 1},
        "outcome": {"result": "verified", "epochs": 0}, "source": "memorize",
        "embedding": {"embedder": "e", "dim": 1, "vector": [1.0]}}"#;
}
