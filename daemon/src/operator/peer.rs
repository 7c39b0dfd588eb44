//! Which sender is the ground station, and whether it is still there.
//!
//! - `udpout`: the configured destination is the ground station; nobody else can become it.
//! - `udpin` with `[operator] gcs_address`: only that address (any port of it, if no port is
//!   given) can become it.
//! - `udpin` without: the first sender that *qualifies* — with a signing key, a validly signed
//!   frame; without one, a GCS HEARTBEAT — becomes the ground station. It stays so while it is
//!   heard: stray datagrams (garbage, other senders, even valid MAVLink from elsewhere) do not
//!   move the link. Only after [`PEER_TIMEOUT`] of silence may another qualifying sender take
//!   its place.
//! - serial: whatever is on the wire.
//!
//! [`GcsWatch`] is the `fs_gcs_timeout` failsafe's view: when the accepted ground station's
//! heartbeats stopped.

use std::net::{IpAddr, SocketAddr};
use std::time::{Duration, Instant};

/// Silence after which an accepted `udpin` ground station may be replaced.
pub const PEER_TIMEOUT: Duration = Duration::from_secs(5);

/// `[operator] gcs_address`: the only ground station a `udpin` link answers — an IP (any
/// port of it) or IP:PORT.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum GcsPin {
    /// Any port of this address.
    Host(IpAddr),
    /// Exactly this address and port.
    Exact(SocketAddr),
}

impl GcsPin {
    /// Parses `IP` or `IP:PORT`.
    pub fn parse(text: &str) -> Result<GcsPin, String> {
        if let Ok(exact) = text.parse::<SocketAddr>() {
            return Ok(GcsPin::Exact(exact));
        }
        text.trim_matches(|c| c == '[' || c == ']')
            .parse::<IpAddr>()
            .map(GcsPin::Host)
            .map_err(|_| format!("{text:?} is not an IP address or IP:PORT"))
    }

    /// Whether `peer` is the pinned ground station.
    pub fn matches(&self, peer: SocketAddr) -> bool {
        match self {
            GcsPin::Host(ip) => peer.ip() == *ip,
            GcsPin::Exact(addr) => peer == *addr,
        }
    }
}

/// Where a frame came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// A UDP sender.
    Net(SocketAddr),
    /// The serial line.
    Wire,
}

/// How the ground station is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PeerRule {
    /// `udpout`: this address.
    Fixed(SocketAddr),
    /// `udpin` with `gcs_address`.
    Pinned(GcsPin),
    /// `udpin`: the first qualifying sender.
    FirstQualified,
    /// Serial: the wire.
    Wire,
}

/// A change of ground station, to report.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Accepted {
    /// The new ground station.
    pub address: SocketAddr,
    /// The one it replaced, if any.
    pub replaced: Option<SocketAddr>,
}

/// The ground station of a link.
#[derive(Debug)]
pub struct GcsPeer {
    rule: PeerRule,
    current: Option<SocketAddr>,
    heard: Option<Instant>,
}

impl GcsPeer {
    /// No ground station yet (except a fixed one).
    pub fn new(rule: PeerRule) -> Self {
        GcsPeer {
            rule,
            current: match rule {
                PeerRule::Fixed(address) => Some(address),
                _ => None,
            },
            heard: None,
        }
    }

    /// Where telemetry goes: the ground station's address (none on serial or before one is
    /// accepted).
    pub fn address(&self) -> Option<SocketAddr> {
        self.current
    }

    /// Whether `from` is the ground station.
    pub fn is_gcs(&self, from: Source) -> bool {
        match (from, self.rule) {
            (Source::Wire, _) => true,
            (Source::Net(a), PeerRule::Pinned(pin)) => pin.matches(a),
            (Source::Net(a), _) => self.current == Some(a),
        }
    }

    /// Notes a valid frame from `from` at `now`; `qualifies` if it may make `from` the
    /// ground station (signed with the key, or a GCS heartbeat when there is none). Returns
    /// the change if `from` became the ground station.
    pub fn offer(&mut self, from: Source, qualifies: bool, now: Instant) -> Option<Accepted> {
        let Source::Net(address) = from else {
            self.heard = Some(now);
            return None;
        };
        if self.current == Some(address) {
            self.heard = Some(now);
            return None;
        }
        let allowed = match self.rule {
            PeerRule::Fixed(_) | PeerRule::Wire => false,
            PeerRule::Pinned(pin) => pin.matches(address),
            PeerRule::FirstQualified => self.vacant(now),
        };
        if !(qualifies && allowed) {
            return None;
        }
        let replaced = self.current.replace(address);
        self.heard = Some(now);
        Some(Accepted { address, replaced })
    }

    fn vacant(&self, now: Instant) -> bool {
        self.current.is_none()
            || self
                .heard
                .is_none_or(|t| now.saturating_duration_since(t) > PEER_TIMEOUT)
    }
}

/// The `fs_gcs_timeout` failsafe's record of the ground station's heartbeats.
#[derive(Debug, Default)]
pub struct GcsWatch {
    last: Option<Instant>,
    lost: bool,
}

/// What a check of the watch found.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Watch {
    /// Nothing new.
    Steady,
    /// Heartbeats stopped for longer than the timeout: hold (reported once).
    Lost,
    /// Heartbeats came back after a loss.
    Back,
}

impl GcsWatch {
    /// A heartbeat of the accepted ground station at `now`.
    pub fn beat(&mut self, now: Instant) -> Watch {
        self.last = Some(now);
        if std::mem::take(&mut self.lost) {
            Watch::Back
        } else {
            Watch::Steady
        }
    }

    /// Whether the heartbeats have stopped for more than `timeout` (once per loss; only after
    /// a first heartbeat: a link nobody ever watched does not hold the robot).
    pub fn check(&mut self, timeout: Duration, now: Instant) -> Watch {
        let silent = self
            .last
            .is_some_and(|t| now.saturating_duration_since(t) > timeout);
        if silent && !self.lost {
            self.lost = true;
            Watch::Lost
        } else {
            Watch::Steady
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn net(port: u16) -> Source {
        Source::Net(SocketAddr::from(([127, 0, 0, 1], port)))
    }

    #[test]
    fn the_first_qualified_sender_stays_the_gcs_until_it_falls_silent() {
        let t0 = Instant::now();
        let mut peer = GcsPeer::new(PeerRule::FirstQualified);
        assert_eq!(
            peer.offer(net(1), false, t0),
            None,
            "garbage does not qualify"
        );
        let first = peer.offer(net(2), true, t0).unwrap();
        assert_eq!((first.address.port(), first.replaced), (2, None));
        let t1 = t0 + Duration::from_secs(1);
        assert_eq!(peer.offer(net(3), true, t1), None, "no hijack while heard");
        assert!(peer.is_gcs(net(2)) && !peer.is_gcs(net(3)));
        peer.offer(net(2), false, t1);
        let t2 = t1 + PEER_TIMEOUT + Duration::from_millis(1);
        let next = peer.offer(net(3), true, t2).unwrap();
        assert_eq!(next.replaced.map(|a| a.port()), Some(2));
        assert_eq!(peer.address().map(|a| a.port()), Some(3));
    }

    #[test]
    fn a_pin_matches_its_host_or_exact_address() {
        let a: SocketAddr = "10.0.0.5:14550".parse().unwrap();
        let b: SocketAddr = "10.0.0.5:40000".parse().unwrap();
        assert!(GcsPin::parse("10.0.0.5").unwrap().matches(b));
        let exact = GcsPin::parse("10.0.0.5:14550").unwrap();
        assert!(exact.matches(a) && !exact.matches(b));
        assert!(GcsPin::parse("ten").is_err());
    }

    #[test]
    fn fixed_and_pinned_peers_never_move() {
        let t0 = Instant::now();
        let fixed = SocketAddr::from(([127, 0, 0, 1], 14550));
        let mut peer = GcsPeer::new(PeerRule::Fixed(fixed));
        assert_eq!(peer.address(), Some(fixed));
        let later = t0 + 10 * PEER_TIMEOUT;
        assert_eq!(peer.offer(net(9), true, later), None);
        let pin = GcsPin::parse("10.1.1.1").unwrap();
        let mut peer = GcsPeer::new(PeerRule::Pinned(pin));
        assert_eq!(peer.offer(net(9), true, t0), None, "not the pinned host");
        let gcs = Source::Net("10.1.1.1:5000".parse().unwrap());
        assert!(peer.offer(gcs, true, t0).is_some());
        assert!(peer.is_gcs(Source::Net("10.1.1.1:6000".parse().unwrap())));
    }

    #[test]
    fn the_watch_reports_a_loss_once_and_the_return() {
        let t0 = Instant::now();
        let timeout = Duration::from_secs(5);
        let mut watch = GcsWatch::default();
        assert_eq!(
            watch.check(timeout, t0 + 3 * timeout),
            Watch::Steady,
            "never heard"
        );
        watch.beat(t0);
        let late = t0 + timeout + Duration::from_millis(1);
        assert_eq!(watch.check(timeout, late), Watch::Lost);
        assert_eq!(watch.check(timeout, late), Watch::Steady, "once");
        assert_eq!(watch.beat(late), Watch::Back);
    }
}
