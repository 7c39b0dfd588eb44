//! The persistent store: one append-only file of [`Entry`] records.
//!
//! - **Framing**: each record carries a magic, a version, its length and a CRC32 (layout in
//!   the `frame` module's docs); the payload is the entry's JSON.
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
use std::collections::HashMap;
use std::fmt;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use crate::entry::{CaptionEmbedding, Entry};
use crate::frame::{self, MAX_PAYLOAD, Scanned, VERSION};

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
    /// An I/O call failed at `offset` of `path`.
    Io {
        /// The store file.
        path: PathBuf,
        /// Where in the file [byte offset].
        offset: u64,
        /// What was being done ("open", "read", "append", …).
        action: &'static str,
        /// The system error.
        source: io::Error,
    },
    /// Another open [`Store`] (this or another process) holds the file's lock.
    Locked {
        /// The store file.
        path: PathBuf,
    },
    /// The entry cannot be written (it does not serialise, or it is larger than a record
    /// may be).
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
            StoreError::Io {
                path,
                offset,
                action,
                source,
            } => write!(f, "{}: {action} at byte {offset}: {source}", path.display()),
            StoreError::Locked { path } => write!(
                f,
                "{}: locked by another open parameter memory (another serpd?)",
                path.display()
            ),
            StoreError::Encode { path, reason } => {
                write!(f, "{}: cannot write entry: {reason}", path.display())
            }
        }
    }
}

impl std::error::Error for StoreError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            StoreError::Io { source, .. } => Some(source),
            StoreError::Locked { .. } | StoreError::Encode { .. } => None,
        }
    }
}

/// The entries and damage of a store file, as read by [`Store::read`].
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Contents {
    /// Every decoded entry, in file order.
    pub entries: Vec<Entry>,
    /// The byte ranges that yielded no entry, in file order.
    pub damage: Vec<Damage>,
    /// End of the last intact record [bytes]: where the next record goes.
    valid_len: u64,
    /// Whether bytes after `valid_len` must be cut off before the next append.
    torn_tail: bool,
}

impl Contents {
    /// Decodes the records of `bytes` (the file `path`); damage is logged as a warning.
    fn parse(path: &Path, bytes: &[u8]) -> Contents {
        let mut contents = Contents::default();
        for scanned in frame::scan(bytes) {
            contents.take(path, scanned);
        }
        contents
    }

    /// Files one scan result: an entry, or a damage note with its warning.
    fn take(&mut self, path: &Path, scanned: Scanned<'_>) {
        let (kind, start, end, why) = match scanned {
            Scanned::Frame(f) => {
                self.valid_len = f.end as u64;
                let decoded = match f.version {
                    VERSION => {
                        serde_json::from_slice::<Entry>(f.payload).map_err(|e| e.to_string())
                    }
                    v => Err(format!("payload version {v}, this build reads {VERSION}")),
                };
                match decoded {
                    Ok(entry) => {
                        self.entries.push(entry);
                        return;
                    }
                    Err(why) => (DamageKind::Undecodable, f.start, f.end, why),
                }
            }
            Scanned::Garbage { start, end, tail } => {
                if tail {
                    self.torn_tail = true;
                    let why = "torn or corrupt last record; cut off before the next append";
                    (DamageKind::TornTail, start, end, why.to_owned())
                } else {
                    let why = "corrupt record; resynchronised on the next intact one";
                    (DamageKind::Corrupt, start, end, why.to_owned())
                }
            }
        };
        tracing::warn!(
            file = %path.display(),
            start,
            end,
            "parameter memory: skipped bytes {start}..{end}: {why}"
        );
        self.damage.push(Damage {
            kind,
            start: start as u64,
            end: end as u64,
        });
    }
}

/// The open parameter memory: every entry of the file in memory, the file locked for
/// appending. Retrieval lives in the `recall` module ([`Store::recall`],
/// [`Store::initial_params`]).
#[derive(Debug)]
pub struct Store {
    path: PathBuf,
    file: File,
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
        let path = path.as_ref().to_path_buf();
        let io_err = |offset, action, source| StoreError::Io {
            path: path.clone(),
            offset,
            action,
            source,
        };
        let existed = path.exists();
        let mut file = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&path)
            .map_err(|e| io_err(0, "open", e))?;
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => return Err(StoreError::Locked { path }),
            Err(TryLockError::Error(e)) => return Err(io_err(0, "lock", e)),
        }
        if !existed {
            sync_parent(&path).map_err(|e| io_err(0, "sync the directory of", e))?;
        }
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes)
            .map_err(|e| io_err(bytes.len() as u64, "read", e))?;
        Ok(Store {
            contents: Contents::parse(&path, &bytes),
            path,
            file,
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
        let bytes = std::fs::read(path).map_err(|source| StoreError::Io {
            path: path.to_path_buf(),
            offset: 0,
            action: "read",
            source,
        })?;
        Ok(Contents::parse(path, &bytes))
    }

    /// Appends `entry` durably: one record written with a single `write_all`, then
    /// `sync_data`. A torn tail found by [`Store::open`] is cut off first.
    ///
    /// Errors name the file and the offset of the record. After a failed write the file is
    /// cut back to its last intact record (best effort; the next [`Store::open`] skips a
    /// torn tail anyway) and the entry is not added.
    pub fn append(&mut self, entry: Entry) -> Result<(), StoreError> {
        let payload = serde_json::to_vec(&entry).map_err(|e| self.encode_err(e.to_string()))?;
        if payload.len() > MAX_PAYLOAD {
            let reason = format!(
                "{} bytes, a record holds at most {MAX_PAYLOAD}",
                payload.len()
            );
            return Err(self.encode_err(reason));
        }
        let record = frame::encode(&payload);
        if self.contents.torn_tail {
            self.cut_back()
                .map_err(|e| self.io_err("truncate the torn tail", e))?;
            self.contents.torn_tail = false;
        }
        if let Err(e) = self
            .file
            .write_all(&record)
            .and_then(|()| self.file.sync_data())
        {
            // Leave no partial record behind; if even that fails, open() will skip it.
            self.contents.torn_tail = self.cut_back().is_err();
            return Err(self.io_err("append", e));
        }
        self.contents.valid_len += record.len() as u64;
        self.contents.entries.push(entry);
        Ok(())
    }

    /// Truncates the file to the end of its last intact record and syncs.
    fn cut_back(&self) -> io::Result<()> {
        self.file.set_len(self.contents.valid_len)?;
        self.file.sync_data()
    }

    fn io_err(&self, action: &'static str, source: io::Error) -> StoreError {
        StoreError::Io {
            path: self.path.clone(),
            offset: self.contents.valid_len,
            action,
            source,
        }
    }

    fn encode_err(&self, reason: String) -> StoreError {
        StoreError::Encode {
            path: self.path.clone(),
            reason,
        }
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
        &self.path
    }
}

/// Syncs the directory holding `path`, so a newly created file survives a power cut.
fn sync_parent(path: &Path) -> io::Result<()> {
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    File::open(dir)?.sync_all()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_intact_record_that_does_not_decode_is_skipped_and_kept() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("memory.serp");
        let unknown = frame::encode(b"{\"from\": \"a newer serp\"}");
        std::fs::write(&path, &unknown).unwrap();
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
