//! The service's kept state: every update feedback made to the long-term graph, in a
//! crash-safe file (`serp-gcot serve --state FILE`), replayed onto the graph at start.
//!
//! The file is a [`serp_journal`] journal of magic `FF 'G' 'C' 'S'` (never read as another
//! serp file, e.g. a parameter memory, nor they as it), payload version 1 = one [`Update`]
//! as JSON per record. What is kept is the *change* made to the graph, not the feedback
//! that caused it, so a replay does the same whatever the settings: a `stuck_at` report
//! is kept as the passage it blocked, and a report that changed nothing (an object already
//! removed, nothing open near where the robot got stuck) is not kept.
//!
//! A crash while appending loses at most the updates being written (the torn last record
//! is cut off before the next append); damage elsewhere in the file is skipped with a
//! warning and the rest is kept; the file is never discarded. While a server has the
//! file open it holds its lock, so no second server or `state clear` can write it.

use std::fmt;
use std::path::{Path, PathBuf};
use std::time::{SystemTime, UNIX_EPOCH};

use serde::{Deserialize, Serialize};
use serp_gcot_api::Point;
use serp_journal::{DamageKind, Format, Journal, JournalError};

/// The state file's records: magic `FF 'G' 'C' 'S'`, payload version 1 = JSON [`Update`].
pub const FORMAT: Format = Format {
    magic: [0xFF, b'G', b'C', b'S'],
    version: 1,
};

/// One update of the long-term graph, as kept in the state file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Update {
    /// When the engine applied it [unix time, s].
    pub time_unix_s: u64,
    /// The session of the request whose feedback it was, if the request named one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub session: Option<String>,
    /// What changed.
    pub change: Change,
}

/// A change feedback makes to the long-term graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Change {
    /// Object `id` was reported missing (`object_missing`) and removed.
    ObjectRemoved {
        /// Id of the object.
        id: String,
    },
    /// The passage between rooms `from` and `to` was blocked: reported so
    /// (`passage_blocked`), or the nearest open one to where the robot got stuck
    /// (`stuck_at`, then `stuck_at` is that position [m]).
    PassageBlocked {
        /// Id of one room.
        from: String,
        /// Id of the other room.
        to: String,
        /// Where the robot reported it was stuck, for a `stuck_at` report.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        stuck_at: Option<Point>,
    },
}

impl Update {
    /// `change`, applied now, from `session`.
    pub fn now(session: Option<&str>, change: Change) -> Self {
        Self {
            time_unix_s: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            session: session.map(str::to_owned),
            change,
        }
    }
}

impl fmt::Display for Update {
    /// One line: time [unix s], kind, ids (and the stuck position), session.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} {}", self.time_unix_s, self.change)?;
        match &self.session {
            Some(session) => write!(f, " session={session}"),
            None => Ok(()),
        }
    }
}

impl fmt::Display for Change {
    /// Kind and ids: `object_removed cup_1`, `passage_blocked hall~kitchen`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Change::ObjectRemoved { id } => write!(f, "object_removed {id}"),
            Change::PassageBlocked { from, to, stuck_at } => {
                write!(f, "passage_blocked {from}~{to}")?;
                match stuck_at {
                    Some([x, y, z]) => write!(f, " stuck_at=({x}, {y}, {z})"),
                    None => Ok(()),
                }
            }
        }
    }
}

/// A byte range of the state file that yielded no update.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Skipped {
    /// First byte [byte offset].
    pub start: u64,
    /// Just past the range [byte offset].
    pub end: u64,
    /// Why: a torn last record, a corrupt record, or one this version cannot decode.
    pub why: String,
}

impl fmt::Display for Skipped {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "bytes {}..{}: {}", self.start, self.end, self.why)
    }
}

/// What a state file holds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Kept {
    /// Every decoded update, in file (application) order.
    pub updates: Vec<Update>,
    /// What yielded no update, in file order (empty for a healthy file).
    pub skipped: Vec<Skipped>,
}

impl Kept {
    fn decode(read: serp_journal::Contents) -> Self {
        let mut skipped: Vec<Skipped> = read
            .damage
            .iter()
            .map(|d| Skipped {
                start: d.start,
                end: d.end,
                why: match d.kind {
                    DamageKind::TornTail => {
                        "torn or corrupt last record (cut off before the next append)"
                    }
                    DamageKind::Corrupt => "corrupt record (skipped, left in the file)",
                }
                .to_owned(),
            })
            .collect();
        let mut updates = Vec::new();
        for record in read.records {
            let decoded = if record.version == FORMAT.version {
                serde_json::from_slice::<Update>(&record.payload).map_err(|e| e.to_string())
            } else {
                Err(format!(
                    "payload version {}, this build reads {}",
                    record.version, FORMAT.version
                ))
            };
            match decoded {
                Ok(update) => updates.push(update),
                Err(why) => skipped.push(Skipped {
                    start: record.start,
                    end: record.end,
                    why: format!("undecodable record (skipped, left in the file): {why}"),
                }),
            }
        }
        skipped.sort_by_key(|s| s.start);
        Self { updates, skipped }
    }
}

/// Why the state file could not be used. Every variant names the file.
#[derive(Debug)]
pub enum StateError {
    /// It could not be opened, locked, read or written ([`JournalError`] says which and
    /// where); [`JournalError::Locked`]: a running server (or `state clear`) has it open.
    File(JournalError),
    /// An update did not serialise.
    Encode {
        /// The state file.
        path: PathBuf,
        /// What was wrong.
        reason: String,
    },
}

impl fmt::Display for StateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            StateError::File(JournalError::Locked { path }) => write!(
                f,
                "{}: in use by a running `serp-gcot serve --state` (it holds the file's \
                 lock); stop it first, or give this one another file",
                path.display()
            ),
            StateError::File(e) => e.fmt(f),
            StateError::Encode { path, reason } => {
                write!(f, "{}: cannot write an update: {reason}", path.display())
            }
        }
    }
}

impl std::error::Error for StateError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            StateError::File(e) => std::error::Error::source(e),
            StateError::Encode { .. } => None,
        }
    }
}

impl From<JournalError> for StateError {
    fn from(e: JournalError) -> Self {
        StateError::File(e)
    }
}

/// The open state file: locked while it lives, appended to by the engine.
#[derive(Debug)]
pub struct StateFile {
    journal: Journal,
}

impl StateFile {
    /// Opens (creating if needed) and locks the state file at `path`, and reads what it
    /// keeps; each skipped range is logged as a warning.
    ///
    /// Errors: [`JournalError::Locked`] (wrapped) while another server has it open; the
    /// file cannot be created or read.
    pub fn open(path: impl AsRef<Path>) -> Result<(Self, Kept), StateError> {
        let (journal, read) = Journal::open(path.as_ref(), FORMAT)?;
        let kept = Kept::decode(read);
        for skipped in &kept.skipped {
            tracing::warn!(
                file = %journal.path().display(),
                start = skipped.start,
                end = skipped.end,
                "GCOT state: skipped {skipped}"
            );
        }
        Ok((Self { journal }, kept))
    }

    /// Reads the state file at `path` without locking, creating or changing it (listing
    /// it beside a running server).
    ///
    /// Errors: it cannot be read (a missing file included).
    pub fn read(path: impl AsRef<Path>) -> Result<Kept, StateError> {
        Ok(Kept::decode(Journal::read(path, FORMAT)?))
    }

    /// Empties the state file at `path`; returns how many updates it held. The file must
    /// exist: a mistyped path is an error, not a new empty file.
    ///
    /// Errors: [`JournalError::Locked`] (wrapped) while a server has it open; it cannot be
    /// read or truncated.
    pub fn clear(path: impl AsRef<Path>) -> Result<usize, StateError> {
        let path = path.as_ref();
        // Reading first reports a missing file without creating it.
        Journal::read(path, FORMAT)?;
        let (mut file, kept) = Self::open(path)?;
        file.journal.clear()?;
        Ok(kept.updates.len())
    }

    /// Appends `updates` durably (one record each, written and synced at once).
    ///
    /// Errors: they do not serialise, or the write fails (nothing counts as written).
    pub fn append(&mut self, updates: &[Update]) -> Result<(), StateError> {
        let payloads = updates
            .iter()
            .map(serde_json::to_vec)
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| StateError::Encode {
                path: self.journal.path().to_path_buf(),
                reason: e.to_string(),
            })?;
        Ok(self.journal.append(&payloads)?)
    }

    /// The state file.
    pub fn path(&self) -> &Path {
        self.journal.path()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn updates_are_kept_as_documented_json() {
        let update = Update {
            time_unix_s: 7,
            session: Some("s".into()),
            change: Change::PassageBlocked {
                from: "hall".into(),
                to: "kitchen".into(),
                stuck_at: None,
            },
        };
        let json = serde_json::to_string(&update).unwrap();
        assert_eq!(
            json,
            r#"{"time_unix_s":7,"session":"s","change":{"kind":"passage_blocked","from":"hall","to":"kitchen"}}"#
        );
        assert_eq!(serde_json::from_str::<Update>(&json).unwrap(), update);
        assert_eq!(
            update.to_string(),
            "7 passage_blocked hall~kitchen session=s"
        );
        let stuck = Change::PassageBlocked {
            from: "a".into(),
            to: "b".into(),
            stuck_at: Some([1.0, 2.5, 0.0]),
        };
        assert_eq!(
            stuck.to_string(),
            "passage_blocked a~b stuck_at=(1, 2.5, 0)"
        );
        let removed = r#"{"time_unix_s":1,"change":{"kind":"object_removed","id":"cup"}}"#;
        let removed: Update = serde_json::from_str(removed).unwrap();
        assert_eq!(removed.to_string(), "1 object_removed cup");
    }

    #[test]
    fn a_record_of_a_newer_version_is_skipped_and_named() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("state");
        let newer = Format {
            version: 2,
            ..FORMAT
        };
        let (mut journal, _) = Journal::open(&path, newer).unwrap();
        journal.append(&[b"{}"]).unwrap();
        drop(journal);
        let kept = StateFile::read(&path).unwrap();
        assert!(kept.updates.is_empty());
        assert_eq!(kept.skipped.len(), 1);
        assert!(
            kept.skipped[0].why.contains("payload version 2"),
            "{:?}",
            kept.skipped
        );
    }
}
