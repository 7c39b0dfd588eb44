//! The perception feed's receiving end: SRPF datagrams (`serp_hal::perception`) decoded into
//! a double buffer that the control loop copies from.
//!
//! A datagram is believed only if it passes the [`Gate`]: it comes from `perception.source`
//! (any port of that address if its port is 0) and its sequence number is newer (wrapping
//! comparison) than the last accepted one — so a forged or replayed pose is not. After
//! `perception.stale_after` without an accepted datagram any sequence number is accepted:
//! the sender restarted, and the robot has stopped meanwhile (stale perception stops it).
//! Every datagram is counted ([`FeedCounters`], in `serpd status`); one that does not pass,
//! or does not decode, is dropped and the last good snapshot stays. Buffers are swapped,
//! never reallocated, once they have grown to the largest scan.

use crate::state::Shared;
use serde::Serialize;
use serp_hal::perception::Perception;
use std::net::SocketAddr;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::time::Instant;
use tracing::{info, warn};

/// The latest decoded perception and when it arrived.
#[derive(Debug, Default)]
pub struct Snapshot {
    /// The last datagram accepted.
    pub perception: Perception,
    /// When it arrived (receiver's clock); `None` before the first.
    pub received: Option<Instant>,
    /// What the receiver saw.
    pub counters: FeedCounters,
}

/// Datagrams the receiver saw, by fate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct FeedCounters {
    /// All datagrams received.
    pub received: u64,
    /// From another address than `perception.source`: dropped.
    pub foreign: u64,
    /// From the source but not a valid SRPF frame: dropped.
    pub malformed: u64,
    /// Valid, but its sequence number is not newer than the last accepted one: dropped.
    pub out_of_sequence: u64,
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

    /// The counters so far.
    pub fn counters(&self) -> FeedCounters {
        self.lock().counters
    }
}

/// Which datagrams are believed: from one sender, in sequence (see the module doc).
#[derive(Clone, Copy, Debug)]
pub struct Gate {
    source: SocketAddr,
    stale_after: Duration,
    /// The last accepted sequence number and when it came.
    last: Option<(u32, Instant)>,
}

/// Whether sequence number `seq` comes after `last`, in wrapping order (within half the
/// number space ahead).
fn newer(seq: u32, last: u32) -> bool {
    let ahead = seq.wrapping_sub(last);
    ahead != 0 && ahead < 1 << 31
}

impl Gate {
    /// Datagrams from `source` (its port 0: any port of its address); after `stale_after`
    /// without one accepted, any sequence number resynchronises.
    pub fn new(source: SocketAddr, stale_after: Duration) -> Gate {
        Gate {
            source,
            stale_after,
            last: None,
        }
    }

    /// Whether `from` is the source.
    fn admits(&self, from: SocketAddr) -> bool {
        from.ip().to_canonical() == self.source.ip().to_canonical()
            && (self.source.port() == 0 || from.port() == self.source.port())
    }

    /// Whether sequence number `seq`, arriving `now`, is to be accepted; takes it if so.
    /// Logs a resynchronisation.
    fn take(&mut self, seq: u32, now: Instant) -> bool {
        let accept = match self.last {
            None => true,
            Some((last, _)) if newer(seq, last) => true,
            Some((last, at)) if now.duration_since(at) > self.stale_after => {
                info!(
                    seq,
                    last, "perception feed resynchronised (the sender restarted?)"
                );
                true
            }
            Some(_) => false,
        };
        if accept {
            self.last = Some((seq, now));
        }
        accept
    }
}

/// Largest datagram accepted [bytes] (a full SRPF frame is ≈ 11 kB).
const MAX_DATAGRAM: usize = 65_536;

/// Receives datagrams on `socket` into the shared feed, believing those `gate` passes, until
/// the socket fails.
pub async fn receive(socket: UdpSocket, shared: Arc<Shared>, mut gate: Gate) {
    let feed = &shared.feed;
    let mut buf = vec![0u8; MAX_DATAGRAM];
    let mut scratch = Perception::default();
    loop {
        let (n, from) = match socket.recv_from(&mut buf).await {
            Ok(received) => received,
            Err(e) => {
                warn!(error = %e, "perception feed receive failed; no more perception");
                return;
            }
        };
        let now = Instant::now();
        feed.lock().counters.received += 1;
        if !gate.admits(from) {
            count(
                feed,
                |c| &mut c.foreign,
                from,
                "perception datagram from a foreign sender",
            );
            continue;
        }
        if let Err(e) = scratch.decode_into(&buf[..n]) {
            let mut s = feed.lock();
            s.counters.malformed += 1;
            if s.counters.malformed.is_power_of_two() {
                warn!(error = %e, count = s.counters.malformed, "malformed perception datagram");
            }
            continue;
        }
        if !gate.take(scratch.seq, now) {
            count(
                feed,
                |c| &mut c.out_of_sequence,
                from,
                "perception datagram out of sequence",
            );
            continue;
        }
        let mut s = feed.lock();
        std::mem::swap(&mut s.perception, &mut scratch);
        s.received = Some(now);
    }
}

/// Counts a dropped datagram from `from` in the counter `which` picks; logs `what` at the
/// 1st, 2nd, 4th, 8th… time.
fn count(feed: &Feed, which: impl Fn(&mut FeedCounters) -> &mut u64, from: SocketAddr, what: &str) {
    let mut s = feed.lock();
    let counter = which(&mut s.counters);
    *counter += 1;
    if counter.is_power_of_two() {
        warn!(%from, count = *counter, "{what}: dropped");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::events::Events;
    use serp_core::kinematics::Pose;
    use serp_core::params::PlannerParams;

    /// A daemon's shared state with its receiver on a loopback port; returns the port.
    async fn receiver(
        source: impl FnOnce(SocketAddr) -> SocketAddr,
        stale_after: Duration,
        sender: &UdpSocket,
    ) -> (Arc<Shared>, SocketAddr) {
        let (events, _rx) = Events::new(4);
        let params = PlannerParams::default();
        let shared = Arc::new(Shared::new("r".into(), 0, params, false, events));
        let socket = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let at = socket.local_addr().unwrap();
        let gate = Gate::new(source(sender.local_addr().unwrap()), stale_after);
        tokio::spawn(receive(socket, shared.clone(), gate));
        (shared, at)
    }

    async fn sender() -> UdpSocket {
        UdpSocket::bind("127.0.0.1:0").await.unwrap()
    }

    /// Sends a frame with sequence number `seq` and pose x = `x` from `from` to `to`.
    async fn send(from: &UdpSocket, to: SocketAddr, seq: u32, x: f64) {
        let frame = Perception {
            seq,
            pose: Some(Pose::new(x, 0.0, 0.0)),
            ..Perception::default()
        };
        let mut bytes = Vec::new();
        frame.encode(&mut bytes).unwrap();
        from.send_to(&bytes, to).await.unwrap();
    }

    /// Waits until the receiver has seen `n` datagrams; returns the counters and the pose
    /// x believed.
    async fn after(shared: &Shared, n: u64) -> (FeedCounters, Option<f64>) {
        let deadline = Instant::now() + Duration::from_secs(5);
        loop {
            let (counters, x) = {
                let s = shared.feed.lock();
                (s.counters, s.perception.pose.map(|p| p.x))
            };
            if counters.received >= n {
                return (counters, x);
            }
            assert!(Instant::now() < deadline, "{n} datagrams not received");
            tokio::time::sleep(Duration::from_millis(5)).await;
        }
    }

    #[tokio::test]
    async fn a_forged_datagram_from_another_socket_is_dropped_and_counted() {
        let (sim, forger) = (sender().await, sender().await);
        let (shared, at) = receiver(|s| s, Duration::from_secs(1), &sim).await;
        send(&sim, at, 1, 1.0).await;
        assert_eq!(after(&shared, 1).await.1, Some(1.0));
        // The same address, another port: the pinned port decides.
        send(&forger, at, 2, 16.0).await;
        let (counters, x) = after(&shared, 2).await;
        assert_eq!(x, Some(1.0), "the forged pose is not believed");
        assert_eq!(counters.foreign, 1);
        send(&forger, at, 3, 16.0).await;
        send(&sim, at, 2, 2.0).await;
        let (counters, x) = after(&shared, 4).await;
        assert_eq!(x, Some(2.0));
        let expected = FeedCounters {
            received: 4,
            foreign: 2,
            malformed: 0,
            out_of_sequence: 0,
        };
        assert_eq!(counters, expected);
        sim.send_to(b"SRPF but not a frame", at).await.unwrap();
        assert_eq!(after(&shared, 5).await.0.malformed, 1);
    }

    #[tokio::test]
    async fn port_zero_admits_any_port_of_the_source_address() {
        let (sim, other) = (sender().await, sender().await);
        let any_port = |s: SocketAddr| SocketAddr::new(s.ip(), 0);
        let (shared, at) = receiver(any_port, Duration::from_secs(1), &sim).await;
        send(&sim, at, 1, 1.0).await;
        send(&other, at, 2, 2.0).await;
        let (counters, x) = after(&shared, 2).await;
        assert_eq!((counters.foreign, x), (0, Some(2.0)));
        let elsewhere = |_| "127.0.0.2:0".parse().unwrap();
        let (shared, at) = receiver(elsewhere, Duration::from_secs(1), &sim).await;
        send(&sim, at, 1, 1.0).await;
        let (counters, x) = after(&shared, 1).await;
        assert_eq!((counters.foreign, x), (1, None), "another address");
    }

    #[tokio::test]
    async fn a_replayed_datagram_is_dropped_and_a_restarted_sender_resyncs_after_stale_after() {
        let sim = sender().await;
        let stale_after = Duration::from_millis(300);
        let (shared, at) = receiver(|s| s, stale_after, &sim).await;
        send(&sim, at, 1000, 1.0).await;
        send(&sim, at, 1001, 2.0).await;
        send(&sim, at, 1001, 3.0).await;
        send(&sim, at, 998, 4.0).await;
        let (counters, x) = after(&shared, 4).await;
        assert_eq!(
            (counters.out_of_sequence, x),
            (2, Some(2.0)),
            "replays dropped"
        );
        // The sender restarts at 1: refused while the feed is fresh…
        send(&sim, at, 1, 5.0).await;
        assert_eq!(after(&shared, 5).await.1, Some(2.0));
        // …accepted once nothing was accepted for stale_after, and followed from there.
        tokio::time::sleep(stale_after + Duration::from_millis(100)).await;
        send(&sim, at, 1, 6.0).await;
        send(&sim, at, 2, 7.0).await;
        let (counters, x) = after(&shared, 7).await;
        assert_eq!((counters.out_of_sequence, x), (3, Some(7.0)));
    }

    #[test]
    fn sequence_numbers_compare_across_the_wrap() {
        assert!(newer(1, 0) && newer(0, u32::MAX) && newer(5, u32::MAX - 5));
        assert!(!newer(7, 7) && !newer(u32::MAX, 0) && !newer(3, 4));
        assert!(newer(1 << 30, 0) && !newer((1 << 31) + 1, 0));
    }
}
