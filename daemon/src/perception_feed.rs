//! The perception feed's receiving end: SRPF datagrams (`serp_hal::perception`) decoded into
//! a double buffer that the control loop copies from.
//!
//! A datagram that does not decode is counted and skipped; the last good snapshot stays.
//! Buffers are swapped, never reallocated, once they have grown to the largest scan.

use crate::state::Shared;
use serp_hal::perception::Perception;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use tokio::net::UdpSocket;
use tokio::time::Instant;
use tracing::warn;

/// The latest decoded perception and when it arrived.
#[derive(Debug, Default)]
pub struct Snapshot {
    /// The last datagram that decoded.
    pub perception: Perception,
    /// When it arrived (receiver's clock); `None` before the first.
    pub received: Option<Instant>,
    /// Datagrams that did not decode.
    pub malformed: u64,
}

/// Shared between the receiver task and the control loop.
#[derive(Debug, Default)]
pub struct Feed {
    snapshot: Mutex<Snapshot>,
}

impl Feed {
    /// The snapshot, locked; hold it only to copy out.
    pub fn lock(&self) -> MutexGuard<'_, Snapshot> {
        self.snapshot.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Largest datagram accepted [bytes] (a full SRPF frame is ≈ 11 kB).
const MAX_DATAGRAM: usize = 65_536;

/// Receives datagrams on `socket` into the shared feed until the socket fails.
pub async fn receive(socket: UdpSocket, shared: Arc<Shared>) {
    let feed = &shared.feed;
    let mut buf = vec![0u8; MAX_DATAGRAM];
    let mut scratch = Perception::default();
    loop {
        let n = match socket.recv_from(&mut buf).await.map(|(n, _)| n) {
            Ok(n) => n,
            Err(e) => {
                warn!(error = %e, "perception feed receive failed; no more perception");
                return;
            }
        };
        match scratch.decode_into(&buf[..n]) {
            Ok(()) => {
                let mut s = feed.lock();
                std::mem::swap(&mut s.perception, &mut scratch);
                s.received = Some(Instant::now());
            }
            Err(e) => {
                let mut s = feed.lock();
                s.malformed += 1;
                if s.malformed.is_power_of_two() {
                    warn!(error = %e, count = s.malformed, "malformed perception datagram");
                }
            }
        }
    }
}
