//! A crash-safe append-only file of records: what serp keeps across restarts (the
//! parameter memory, the GCOT service's graph updates).
//!
//! - **Framing**: each record carries its user's 4-byte magic, a payload version, the
//!   payload's length and a CRC32 (layout in [`frame`]). A [`Format`] names the magic and
//!   the version its user writes; a file of one format reads as garbage in another, so one
//!   user's file can never be taken for another's.
//! - **Appends** write whole records with a single `write_all`, then `sync_data`: once
//!   [`Journal::append`] returns, the records survive a power cut.
//! - **Crash safety**: [`Journal::open`] reads every record. A torn or corrupt *last*
//!   record (the crash case) is reported as [`DamageKind::TornTail`], and the file is
//!   truncated back to the end of the last intact record before the next append, so new
//!   records never follow garbage: a crash loses at most the record being written. A
//!   corrupt record in the *middle* is reported as [`DamageKind::Corrupt`] and skipped by
//!   resynchronising on the next magic; every later intact record is kept. The file itself
//!   is never discarded or rewritten.
//! - **One writer**: an open [`Journal`] holds an exclusive advisory lock (`flock` on
//!   Linux, through `std::fs::File::try_lock`). A second [`Journal::open`] of the same file
//!   — from another process or this one — fails at once with [`JournalError::Locked`]
//!   instead of waiting. The lock is released when the journal is dropped.
//! - **Readers**: [`Journal::read`] reads a file without locking or changing it (listing
//!   what a running writer holds); a record being appended meanwhile shows as a torn tail.
//!
//! The journal neither decodes payloads nor logs: its users do both, in their own words.

pub mod frame;

use std::fmt;
use std::fs::{File, OpenOptions, TryLockError};
use std::io::{self, Read, Write};
use std::path::{Path, PathBuf};

use frame::Scanned;
pub use frame::{HEADER_LEN, MAX_PAYLOAD};

/// Which records a journal reads and writes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Format {
    /// First 4 bytes of every record; records with another magic are garbage. Its first
    /// byte should never occur in a payload (0xFF never occurs in UTF-8, so never in JSON),
    /// so resynchronising after damage only stops at record starts.
    pub magic: [u8; 4],
    /// Payload version [`Journal::append`] writes; records keep the version they were
    /// written with ([`Record::version`]), for the user to decode or skip.
    pub version: u16,
}

/// One intact record of the file.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Record {
    /// Offset of its first byte [bytes].
    pub start: u64,
    /// Offset just past its payload [bytes].
    pub end: u64,
    /// The payload version it was written with.
    pub version: u16,
    /// The payload.
    pub payload: Vec<u8>,
}

/// What kind of damage a scan found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DamageKind {
    /// Bytes after the last intact record: a record torn by a crash (or corrupted). They
    /// are cut off before the next append.
    TornTail,
    /// Bytes between two intact records that form no intact record; skipped.
    Corrupt,
}

/// A byte range of the file that holds no intact record.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Damage {
    /// What was wrong.
    pub kind: DamageKind,
    /// First byte of the range [byte offset].
    pub start: u64,
    /// Just past the range [byte offset].
    pub end: u64,
}

/// The intact records and the damage of a file, each in file order.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Contents {
    /// Every intact record of the journal's magic.
    pub records: Vec<Record>,
    /// The byte ranges that hold no intact record (empty for a healthy file).
    pub damage: Vec<Damage>,
}

impl Contents {
    /// The records and damage of `bytes`, scanned for `magic`.
    fn parse(magic: [u8; 4], bytes: &[u8]) -> Contents {
        let mut contents = Contents::default();
        for scanned in frame::scan(magic, bytes) {
            match scanned {
                Scanned::Frame(f) => contents.records.push(Record {
                    start: f.start as u64,
                    end: f.end as u64,
                    version: f.version,
                    payload: f.payload.to_vec(),
                }),
                Scanned::Garbage { start, end, tail } => contents.damage.push(Damage {
                    kind: if tail {
                        DamageKind::TornTail
                    } else {
                        DamageKind::Corrupt
                    },
                    start: start as u64,
                    end: end as u64,
                }),
            }
        }
        contents
    }

    /// End of the last intact record [bytes]: where the next record goes.
    fn valid_len(&self) -> u64 {
        self.records.last().map_or(0, |r| r.end)
    }
}

/// Why a journal could not be opened, read or appended to. Every variant names the file.
#[derive(Debug)]
pub enum JournalError {
    /// An I/O call failed at `offset` of `path`.
    Io {
        /// The journal file.
        path: PathBuf,
        /// Where in the file [byte offset].
        offset: u64,
        /// What was being done ("open", "read", "append", …).
        action: &'static str,
        /// The system error.
        source: io::Error,
    },
    /// Another open [`Journal`] (of this or another process) holds the file's lock.
    Locked {
        /// The journal file.
        path: PathBuf,
    },
    /// A payload is longer than [`MAX_PAYLOAD`]; nothing was written.
    TooLarge {
        /// The journal file.
        path: PathBuf,
        /// The payload's length [bytes].
        len: usize,
    },
}

impl fmt::Display for JournalError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            JournalError::Io {
                path,
                offset,
                action,
                source,
            } => write!(f, "{}: {action} at byte {offset}: {source}", path.display()),
            JournalError::Locked { path } => write!(
                f,
                "{}: locked by another process (or handle) that has it open for writing",
                path.display()
            ),
            JournalError::TooLarge { path, len } => write!(
                f,
                "{}: a record of {len} bytes; a record holds at most {MAX_PAYLOAD}",
                path.display()
            ),
        }
    }
}

impl std::error::Error for JournalError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            JournalError::Io { source, .. } => Some(source),
            JournalError::Locked { .. } | JournalError::TooLarge { .. } => None,
        }
    }
}

/// An open journal file: locked, positioned to append after its last intact record.
#[derive(Debug)]
pub struct Journal {
    path: PathBuf,
    file: File,
    format: Format,
    /// End of the last intact record [bytes].
    valid_len: u64,
    /// Whether bytes after `valid_len` must be cut off before the next append.
    torn_tail: bool,
}

impl Journal {
    /// Opens (creating if needed) the journal at `path`, locks it and reads every record of
    /// `format`'s magic. Damage is returned, not repaired: a torn tail is cut off by the
    /// next [`Journal::append`], corrupt middle ranges stay in the file.
    ///
    /// Errors: [`JournalError::Locked`] if another open journal holds the file;
    /// [`JournalError::Io`] if it cannot be created, locked or read.
    pub fn open(
        path: impl AsRef<Path>,
        format: Format,
    ) -> Result<(Journal, Contents), JournalError> {
        let path = path.as_ref().to_path_buf();
        let io_err = |offset, action, source| JournalError::Io {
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
            Err(TryLockError::WouldBlock) => return Err(JournalError::Locked { path }),
            Err(TryLockError::Error(e)) => return Err(io_err(0, "lock", e)),
        }
        if !existed {
            sync_parent(&path).map_err(|e| io_err(0, "sync the directory of", e))?;
        }
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes)
            .map_err(|e| io_err(bytes.len() as u64, "read", e))?;
        let contents = Contents::parse(format.magic, &bytes);
        let journal = Journal {
            valid_len: contents.valid_len(),
            torn_tail: contents
                .damage
                .last()
                .is_some_and(|d| d.kind == DamageKind::TornTail),
            path,
            file,
            format,
        };
        Ok((journal, contents))
    }

    /// Reads the journal at `path` without locking, creating or changing it. Damage is
    /// reported as by [`Journal::open`]; a record being appended while this reads is a
    /// torn tail here.
    ///
    /// Errors: [`JournalError::Io`] if the file cannot be read (a missing file included).
    pub fn read(path: impl AsRef<Path>, format: Format) -> Result<Contents, JournalError> {
        let path = path.as_ref();
        let bytes = std::fs::read(path).map_err(|source| JournalError::Io {
            path: path.to_path_buf(),
            offset: 0,
            action: "read",
            source,
        })?;
        Ok(Contents::parse(format.magic, &bytes))
    }

    /// Appends one record per payload, durably: all of them written with a single
    /// `write_all`, then `sync_data`. A torn tail found by [`Journal::open`] is cut off
    /// first. A crash during the write keeps the records written whole before it.
    ///
    /// Errors name the file and the offset of the first record: [`JournalError::TooLarge`]
    /// (nothing written) or [`JournalError::Io`]. After a failed write the file is cut back
    /// to its last intact record (best effort; the next [`Journal::open`] finds a torn tail
    /// anyway), so none of the payloads count as written.
    pub fn append<P: AsRef<[u8]>>(&mut self, payloads: &[P]) -> Result<(), JournalError> {
        let mut records = Vec::new();
        for payload in payloads {
            let payload = payload.as_ref();
            if payload.len() > MAX_PAYLOAD {
                return Err(JournalError::TooLarge {
                    path: self.path.clone(),
                    len: payload.len(),
                });
            }
            records.extend(frame::encode(self.format, payload));
        }
        if self.torn_tail {
            self.cut_back()
                .map_err(|e| self.io_err("truncate the torn tail", e))?;
            self.torn_tail = false;
        }
        if let Err(e) = self
            .file
            .write_all(&records)
            .and_then(|()| self.file.sync_data())
        {
            // Leave no partial record behind; if even that fails, open() will skip it.
            self.torn_tail = self.cut_back().is_err();
            return Err(self.io_err("append", e));
        }
        self.valid_len += records.len() as u64;
        Ok(())
    }

    /// Empties the file (every record and any damage) and syncs; the lock stays held.
    ///
    /// Errors: [`JournalError::Io`] if it cannot be truncated.
    pub fn clear(&mut self) -> Result<(), JournalError> {
        self.valid_len = 0;
        // Until the truncation succeeds, what is left counts as a torn tail: the next
        // append cuts it off first.
        self.torn_tail = true;
        self.cut_back().map_err(|e| self.io_err("clear", e))?;
        self.torn_tail = false;
        Ok(())
    }

    /// The journal file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Truncates the file to the end of its last intact record and syncs.
    fn cut_back(&self) -> io::Result<()> {
        self.file.set_len(self.valid_len)?;
        self.file.sync_data()
    }

    fn io_err(&self, action: &'static str, source: io::Error) -> JournalError {
        JournalError::Io {
            path: self.path.clone(),
            offset: self.valid_len,
            action,
            source,
        }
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
