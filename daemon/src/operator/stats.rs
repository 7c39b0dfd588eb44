//! What the operator link has seen, for `serpd status`: counters of every kind of input it
//! dropped or refused, the accepted ground station and the signing key in use.

use serde::Serialize;
use std::net::SocketAddr;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};

/// One counter.
#[derive(Debug, Default)]
pub struct Counter(AtomicU64);

impl Counter {
    /// Adds `n`.
    pub fn add(&self, n: u64) {
        self.0.fetch_add(n, Ordering::Relaxed);
    }

    /// Adds one.
    pub fn inc(&self) {
        self.add(1);
    }

    /// The count.
    pub fn get(&self) -> u64 {
        self.0.load(Ordering::Relaxed)
    }
}

/// The link's counters (all since start).
#[derive(Debug, Default)]
pub struct LinkStats {
    /// UDP datagrams (or serial reads) received.
    pub datagrams: Counter,
    /// Valid frames (CRC checked).
    pub frames: Counter,
    /// Bytes that were not part of a valid frame.
    pub skipped_bytes: Counter,
    /// Candidates with a wrong CRC.
    pub bad_crc: Counter,
    /// Frames that did not decode (unknown enum values).
    pub undecodable: Counter,
    /// Frames not handled because their sender's budget was spent.
    pub rate_limited: Counter,
    /// Frames beyond the most handled from one datagram.
    pub excess_frames: Counter,
    /// Stops obeyed (disarm, HOLD, termination).
    pub stops: Counter,
    /// Messages refused: not signed with the key.
    pub unsigned: Counter,
    /// Messages refused: bad signature.
    pub bad_signature: Counter,
    /// Messages refused: replayed or stale signature.
    pub replayed: Counter,
    /// Messages refused: no key, and not from the ground station.
    pub not_gcs: Counter,
    /// Goals refused.
    pub goals_refused: Counter,
    /// Messages from senders that are not the ground station.
    pub strangers: Counter,
}

/// The link as `serpd status` shows it.
#[derive(Debug, Default)]
pub struct LinkReport {
    /// Counters.
    pub stats: LinkStats,
    /// The accepted ground station.
    pub gcs: Mutex<Option<SocketAddr>>,
    /// The signing key's fingerprint; `None` when unsigned.
    pub signing: Mutex<Option<String>>,
}

/// [`LinkReport`] as JSON.
#[derive(Debug, Serialize)]
pub struct LinkSummary {
    gcs: Option<String>,
    signing: Option<String>,
    datagrams: u64,
    frames: u64,
    skipped_bytes: u64,
    bad_crc: u64,
    undecodable: u64,
    rate_limited: u64,
    excess_frames: u64,
    stops: u64,
    refused_unsigned: u64,
    refused_bad_signature: u64,
    refused_replayed: u64,
    refused_not_gcs: u64,
    goals_refused: u64,
    strangers: u64,
}

impl LinkReport {
    /// A snapshot for `serpd status`.
    pub fn summary(&self) -> LinkSummary {
        let s = &self.stats;
        let lock = |m: &Mutex<Option<String>>| crate::state::lock(m).clone();
        LinkSummary {
            gcs: crate::state::lock(&self.gcs).map(|a| a.to_string()),
            signing: lock(&self.signing),
            datagrams: s.datagrams.get(),
            frames: s.frames.get(),
            skipped_bytes: s.skipped_bytes.get(),
            bad_crc: s.bad_crc.get(),
            undecodable: s.undecodable.get(),
            rate_limited: s.rate_limited.get(),
            excess_frames: s.excess_frames.get(),
            stops: s.stops.get(),
            refused_unsigned: s.unsigned.get(),
            refused_bad_signature: s.bad_signature.get(),
            refused_replayed: s.replayed.get(),
            refused_not_gcs: s.not_gcs.get(),
            goals_refused: s.goals_refused.get(),
            strangers: s.strangers.get(),
        }
    }
}
