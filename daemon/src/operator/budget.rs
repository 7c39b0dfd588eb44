//! Per-peer message budgets: a token bucket for each sender address, so one flooding peer
//! cannot crowd out the others. Kills are never charged: they are acted on before any budget
//! is asked (see the link's inbound path).
//!
//! The ground station has a bucket of its own. Other senders get one each, up to
//! [`MAX_PEERS`]; beyond that, senders without a bucket share one — a flood from ever-new
//! source ports then costs one shared bucket, not a fresh allowance per port. Buckets idle for
//! [`IDLE`] are dropped.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// Senders with a bucket of their own besides the ground station.
pub const MAX_PEERS: usize = 16;
/// A bucket unused this long is dropped.
pub const IDLE: Duration = Duration::from_secs(10);

/// Refill rate and depth of one bucket.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rate {
    /// Messages per second.
    pub per_second: f64,
    /// Largest burst [messages].
    pub burst: f64,
}

#[derive(Clone, Copy, Debug)]
struct Bucket {
    tokens: f64,
    last: Instant,
}

impl Bucket {
    fn full(rate: Rate, now: Instant) -> Self {
        Bucket {
            tokens: rate.burst,
            last: now,
        }
    }

    fn take(&mut self, rate: Rate, now: Instant) -> bool {
        let dt = now.saturating_duration_since(self.last).as_secs_f64();
        self.tokens = (self.tokens + dt * rate.per_second).min(rate.burst);
        self.last = now;
        if self.tokens >= 1.0 {
            self.tokens -= 1.0;
            true
        } else {
            false
        }
    }
}

/// Whom a message is charged to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Payer {
    /// The accepted ground station (or the serial wire).
    Gcs,
    /// Any other sender.
    Other(SocketAddr),
}

/// The buckets of a link.
#[derive(Debug)]
pub struct Budgets {
    gcs_rate: Rate,
    peer_rate: Rate,
    gcs: Bucket,
    peers: Vec<(SocketAddr, Bucket)>,
    crowd: Bucket,
}

impl Budgets {
    /// Buckets refilling at `gcs_rate` for the ground station and `peer_rate` for others.
    pub fn new(gcs_rate: Rate, peer_rate: Rate, now: Instant) -> Self {
        Budgets {
            gcs_rate,
            peer_rate,
            gcs: Bucket::full(gcs_rate, now),
            peers: Vec::with_capacity(MAX_PEERS),
            crowd: Bucket::full(peer_rate, now),
        }
    }

    /// Takes one message from `payer`'s budget; `false` if it is spent.
    pub fn take(&mut self, payer: Payer, now: Instant) -> bool {
        let from = match payer {
            Payer::Gcs => return self.gcs.take(self.gcs_rate, now),
            Payer::Other(from) => from,
        };
        let rate = self.peer_rate;
        if let Some((_, bucket)) = self.peers.iter_mut().find(|(a, _)| *a == from) {
            return bucket.take(rate, now);
        }
        self.peers
            .retain(|(_, b)| now.saturating_duration_since(b.last) < IDLE);
        if self.peers.len() < MAX_PEERS {
            let mut bucket = Bucket::full(rate, now);
            let ok = bucket.take(rate, now);
            self.peers.push((from, bucket));
            ok
        } else {
            self.crowd.take(rate, now)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RATE: Rate = Rate {
        per_second: 100.0,
        burst: 10.0,
    };

    fn addr(port: u16) -> SocketAddr {
        SocketAddr::from(([127, 0, 0, 1], port))
    }

    #[test]
    fn a_flooding_peer_is_held_to_its_rate_and_the_gcs_keeps_its_own() {
        let t0 = Instant::now();
        let mut budgets = Budgets::new(RATE, RATE, t0);
        let passed = (0..10_000)
            .filter(|i| budgets.take(Payer::Other(addr(9)), t0 + Duration::from_micros(i * 100)))
            .count();
        // 1 s of a 10 kHz flood: the burst, then 100 a second.
        assert!((100..=111).contains(&passed), "{passed}");
        let t1 = t0 + Duration::from_secs(1);
        assert!(
            (0..10).all(|_| budgets.take(Payer::Gcs, t1)),
            "the GCS is untouched"
        );
        assert!(budgets.take(Payer::Other(addr(10)), t1), "another peer too");
    }

    #[test]
    fn ever_new_ports_share_one_bucket_once_the_table_is_full() {
        let t0 = Instant::now();
        let mut budgets = Budgets::new(RATE, RATE, t0);
        let passed = (0..5000u16)
            .filter(|&p| budgets.take(Payer::Other(addr(1000 + p)), t0))
            .count();
        assert_eq!(passed, MAX_PEERS + 10, "16 first messages, then one burst");
        let later = t0 + IDLE + Duration::from_millis(1);
        assert!(
            budgets.take(Payer::Other(addr(60_000)), later),
            "idle buckets go"
        );
    }
}
