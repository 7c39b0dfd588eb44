//! The async CAN transport trait, its error and statistics types, and [`open`], which picks a
//! transport from a spec string (`vcan0`, `can0`, `udp://LOCAL,REMOTE`).

use std::fmt;
use std::io;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, Ordering};

use super::frame::CanFrame;
use super::socketcan::SocketCanTransport;
use super::udp::UdpTransport;

/// Prefix of a cannelloni-format UDP transport spec.
pub const UDP_SCHEME: &str = "udp://";

/// Longest Linux interface name, in bytes (`IFNAMSIZ` minus the NUL).
const IFNAME_MAX: usize = 15;

/// A bidirectional CAN link: a kernel CAN socket or a CAN-over-UDP tunnel.
///
/// All methods take `&self`, so one transport can be shared through an `Arc` by a sending task
/// and a receiving task at the same time. Implementations keep their counters in atomics.
pub trait CanTransport: Send + Sync + 'static {
    /// Sends one frame as soon as possible (no batching delay).
    fn send(&self, frame: &CanFrame) -> impl Future<Output = Result<(), CanError>> + Send;

    /// Waits for the next frame. Malformed input is counted in [`TransportStats`] and skipped;
    /// only errors of the link itself are returned.
    fn recv(&self) -> impl Future<Output = Result<CanFrame, CanError>> + Send;

    /// Human-readable link name for logs, e.g. `vcan0` or
    /// `udp://127.0.0.1:20000,127.0.0.1:20001`.
    fn name(&self) -> &str;

    /// A snapshot of the link's counters.
    fn stats(&self) -> TransportStats;

    /// Sends several frames. Transports that can pack frames (UDP) override this to put as many
    /// frames as fit into each datagram; the default sends them one by one, in order, and stops at
    /// the first error.
    fn send_batch(&self, frames: &[CanFrame]) -> impl Future<Output = Result<(), CanError>> + Send {
        async move {
            for frame in frames {
                self.send(frame).await?;
            }
            Ok(())
        }
    }
}

/// Counters of one transport since it was opened.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct TransportStats {
    /// Frames handed to the link.
    pub frames_sent: u64,
    /// Frames delivered by [`CanTransport::recv`] (or queued for it).
    pub frames_received: u64,
    /// Datagrams sent (UDP only; 0 for SocketCAN).
    pub packets_sent: u64,
    /// Well-formed datagrams received from the peer (UDP only; 0 for SocketCAN).
    pub packets_received: u64,
    /// Input dropped because it was malformed or unsupported: undecodable datagrams from the
    /// peer, cannelloni ACK/NACK packets, CAN error frames from the kernel.
    pub malformed_dropped: u64,
    /// Datagrams dropped because they came from an address other than the configured peer.
    pub foreign_dropped: u64,
}

/// Lock-free counters behind [`TransportStats`], shared by the transports of this module.
#[derive(Debug, Default)]
pub(crate) struct Counters {
    frames_sent: AtomicU64,
    frames_received: AtomicU64,
    packets_sent: AtomicU64,
    packets_received: AtomicU64,
    malformed_dropped: AtomicU64,
    foreign_dropped: AtomicU64,
}

/// Which counter to bump.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Counter {
    FramesSent,
    FramesReceived,
    PacketsSent,
    PacketsReceived,
    MalformedDropped,
    ForeignDropped,
}

impl Counters {
    /// Adds `n` to one counter.
    pub(crate) fn add(&self, counter: Counter, n: u64) {
        let cell = match counter {
            Counter::FramesSent => &self.frames_sent,
            Counter::FramesReceived => &self.frames_received,
            Counter::PacketsSent => &self.packets_sent,
            Counter::PacketsReceived => &self.packets_received,
            Counter::MalformedDropped => &self.malformed_dropped,
            Counter::ForeignDropped => &self.foreign_dropped,
        };
        cell.fetch_add(n, Ordering::Relaxed);
    }

    /// A consistent-enough snapshot (each counter is read atomically, not all together).
    pub(crate) fn snapshot(&self) -> TransportStats {
        let get = |c: &AtomicU64| c.load(Ordering::Relaxed);
        TransportStats {
            frames_sent: get(&self.frames_sent),
            frames_received: get(&self.frames_received),
            packets_sent: get(&self.packets_sent),
            packets_received: get(&self.packets_received),
            malformed_dropped: get(&self.malformed_dropped),
            foreign_dropped: get(&self.foreign_dropped),
        }
    }
}

/// A transport failure. `Display` names the interface or peer and says what to do.
#[derive(Debug)]
pub enum CanError {
    /// The transport spec string could not be understood.
    BadSpec {
        /// The spec as given.
        spec: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The named CAN interface does not exist (errno 19, ENODEV).
    NoInterface {
        /// Interface name, e.g. `vcan0`.
        ifname: String,
    },
    /// The running kernel has no SocketCAN support (errno 97, EAFNOSUPPORT).
    NoKernelCan {
        /// Interface that was being opened.
        ifname: String,
    },
    /// The interface exists but is down (errno 100, ENETDOWN).
    InterfaceDown {
        /// Interface name.
        ifname: String,
    },
    /// The interface's transmit queue is full (errno 105, ENOBUFS): usually no other node
    /// acknowledges frames (bus off, wrong bitrate, missing termination).
    TxQueueFull {
        /// Interface name.
        ifname: String,
    },
    /// A frame kind this link cannot carry (e.g. CAN FD on a classic SocketCAN socket).
    Unsupported {
        /// Link name.
        link: String,
        /// What was refused.
        what: String,
    },
    /// The UDP socket could not be bound to the local address.
    Bind {
        /// Local address asked for.
        local: SocketAddr,
        /// The OS error.
        source: io::Error,
    },
    /// No tokio runtime with I/O is running, so no async socket can be registered.
    NoRuntime {
        /// Link that was being opened.
        link: String,
    },
    /// Any other operating-system error on the link.
    Io {
        /// Link name.
        link: String,
        /// What was being done: `open`, `send`, `recv`.
        op: &'static str,
        /// The OS error.
        source: io::Error,
    },
}

impl fmt::Display for CanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::BadSpec { spec, reason } => write!(
                f,
                "bad CAN transport `{spec}`: {reason} (expected an interface name like `can0` \
                 or `udp://LOCAL_IP:PORT,REMOTE_IP:PORT`)"
            ),
            Self::NoInterface { ifname } => write_no_interface(f, ifname),
            Self::NoKernelCan { ifname } => write!(
                f,
                "cannot open `{ifname}`: this kernel has no SocketCAN (CONFIG_CAN): use a udp:// \
                 transport or run inside the project's VM"
            ),
            Self::InterfaceDown { ifname } => write!(
                f,
                "CAN interface `{ifname}` is down: bring it up with `sudo ip link set up {ifname}`"
            ),
            Self::TxQueueFull { ifname } => write!(
                f,
                "transmit queue of `{ifname}` is full: no node acknowledges frames; check that the \
                 base is powered, the bitrate (500000) and the 120 ohm termination"
            ),
            Self::Unsupported { link, what } => write!(f, "`{link}` cannot carry {what}"),
            Self::Bind { local, source } => write!(
                f,
                "cannot bind UDP {local}: {source} (is another process using the port, or is \
                 the address not on this host?)"
            ),
            Self::NoRuntime { link } => write!(
                f,
                "cannot open `{link}` outside a tokio runtime with I/O enabled: open it from \
                 async code"
            ),
            Self::Io { link, op, source } => write!(f, "CAN {op} on `{link}` failed: {source}"),
        }
    }
}

/// The ENODEV message: how to create a virtual interface, or bring up a real adapter.
fn write_no_interface(f: &mut fmt::Formatter<'_>, ifname: &str) -> fmt::Result {
    if ifname.starts_with("vcan") {
        write!(
            f,
            "no CAN interface `{ifname}`: create it with `sudo modprobe vcan && sudo ip link add \
             dev {ifname} type vcan && sudo ip link set up {ifname}`"
        )
    } else {
        write!(
            f,
            "no CAN interface `{ifname}`: plug in the adapter and bring it up with `sudo ip link \
             set {ifname} up type can bitrate 500000`"
        )
    }
}

impl std::error::Error for CanError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Bind { source, .. } | Self::Io { source, .. } => Some(source),
            _ => None,
        }
    }
}

/// A parsed transport spec.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum TransportSpec {
    /// A kernel CAN interface by name.
    SocketCan(String),
    /// Cannelloni-format UDP between a local and a remote address.
    Udp {
        /// Address to bind.
        local: SocketAddr,
        /// The only peer frames are sent to and accepted from.
        remote: SocketAddr,
    },
}

impl TransportSpec {
    /// Parses `can0` / `vcan0` (any valid interface name) or `udp://LOCAL_IP:PORT,REMOTE_IP:PORT`
    /// (IPv6 as `[::1]:PORT`).
    pub fn parse(spec: &str) -> Result<Self, CanError> {
        let bad = |reason: &str| CanError::BadSpec {
            spec: spec.to_owned(),
            reason: reason.to_owned(),
        };
        if let Some(rest) = spec.strip_prefix(UDP_SCHEME) {
            let (local, remote) = rest
                .split_once(',')
                .ok_or_else(|| bad("a udp:// spec needs `LOCAL,REMOTE` separated by a comma"))?;
            let local = parse_addr(local.trim()).map_err(|e| bad(&format!("local {e}")))?;
            let remote = parse_addr(remote.trim()).map_err(|e| bad(&format!("remote {e}")))?;
            return Ok(Self::Udp { local, remote });
        }
        check_ifname(spec).map_err(|reason| bad(&reason))?;
        Ok(Self::SocketCan(spec.to_owned()))
    }
}

/// Parses one `IP:PORT`, explaining a failure.
fn parse_addr(text: &str) -> Result<SocketAddr, String> {
    text.parse()
        .map_err(|_| format!("address `{text}` is not IP:PORT (e.g. 127.0.0.1:20000)"))
}

/// Checks that `name` can be a Linux network interface name.
fn check_ifname(name: &str) -> Result<(), String> {
    if name.contains("://") {
        return Err("unknown scheme (only udp:// is supported)".to_owned());
    }
    if name.is_empty() || name.len() > IFNAME_MAX {
        return Err(format!(
            "an interface name has 1 to {IFNAME_MAX} characters"
        ));
    }
    let bad_char =
        |c: char| c.is_whitespace() || c == '/' || c == ':' || c == ',' || c.is_control();
    if name.chars().any(bad_char) || name == "." || name == ".." {
        return Err("an interface name has no spaces, `/`, `:` or `,`".to_owned());
    }
    Ok(())
}

/// Either transport, chosen at run time from a spec string by [`open`].
#[derive(Debug)]
#[expect(
    clippy::large_enum_variant,
    reason = "one transport per link, opened once: boxing would only add an indirection"
)]
pub enum AnyTransport {
    /// A kernel CAN interface.
    SocketCan(SocketCanTransport),
    /// A cannelloni-format UDP tunnel.
    Udp(UdpTransport),
}

impl CanTransport for AnyTransport {
    async fn send(&self, frame: &CanFrame) -> Result<(), CanError> {
        match self {
            Self::SocketCan(t) => t.send(frame).await,
            Self::Udp(t) => t.send(frame).await,
        }
    }

    async fn recv(&self) -> Result<CanFrame, CanError> {
        match self {
            Self::SocketCan(t) => t.recv().await,
            Self::Udp(t) => t.recv().await,
        }
    }

    fn name(&self) -> &str {
        match self {
            Self::SocketCan(t) => t.name(),
            Self::Udp(t) => t.name(),
        }
    }

    fn stats(&self) -> TransportStats {
        match self {
            Self::SocketCan(t) => t.stats(),
            Self::Udp(t) => t.stats(),
        }
    }

    async fn send_batch(&self, frames: &[CanFrame]) -> Result<(), CanError> {
        match self {
            Self::SocketCan(t) => t.send_batch(frames).await,
            Self::Udp(t) => t.send_batch(frames).await,
        }
    }
}

/// Opens the transport named by `spec`: an interface name (`can0`, `vcan0`) for SocketCAN, or
/// `udp://LOCAL_IP:PORT,REMOTE_IP:PORT` for cannelloni-format UDP. Must run inside a tokio
/// runtime with I/O enabled.
pub async fn open(spec: &str) -> Result<AnyTransport, CanError> {
    match TransportSpec::parse(spec)? {
        TransportSpec::SocketCan(ifname) => {
            SocketCanTransport::open(&ifname).map(AnyTransport::SocketCan)
        }
        TransportSpec::Udp { local, remote } => UdpTransport::bind(local, remote)
            .await
            .map(AnyTransport::Udp),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_interface_names() {
        assert_eq!(
            TransportSpec::parse("vcan0").unwrap(),
            TransportSpec::SocketCan("vcan0".into())
        );
        assert_eq!(
            TransportSpec::parse("can0").unwrap(),
            TransportSpec::SocketCan("can0".into())
        );
    }

    #[test]
    fn parses_udp_pairs_including_ipv6() {
        let spec = TransportSpec::parse("udp://127.0.0.1:20000,127.0.0.1:20001").unwrap();
        assert_eq!(
            spec,
            TransportSpec::Udp {
                local: "127.0.0.1:20000".parse().unwrap(),
                remote: "127.0.0.1:20001".parse().unwrap(),
            }
        );
        let v6 = TransportSpec::parse("udp://[::1]:1,[::1]:2").unwrap();
        assert!(matches!(v6, TransportSpec::Udp { local, .. } if local.is_ipv6()));
    }

    #[test]
    fn rejects_bad_specs_with_reason() {
        for (spec, needle) in [
            ("", "1 to 15"),
            ("averyveryverylongname0", "1 to 15"),
            ("can 0", "no spaces"),
            ("tcp://1.2.3.4:5", "unknown scheme"),
            ("udp://127.0.0.1:1", "comma"),
            ("udp://127.0.0.1,127.0.0.1:2", "local address `127.0.0.1`"),
            ("udp://127.0.0.1:1,nowhere", "remote address `nowhere`"),
        ] {
            let err = TransportSpec::parse(spec).unwrap_err();
            let text = err.to_string();
            assert!(matches!(err, CanError::BadSpec { .. }), "{spec}");
            assert!(text.contains(needle), "{spec}: {text}");
        }
    }

    #[test]
    fn error_messages_say_what_to_do() {
        let vcan = CanError::NoInterface {
            ifname: "vcan0".into(),
        }
        .to_string();
        assert_eq!(
            vcan,
            "no CAN interface `vcan0`: create it with `sudo modprobe vcan && sudo ip link add dev \
             vcan0 type vcan && sudo ip link set up vcan0`"
        );
        let can = CanError::NoInterface {
            ifname: "can0".into(),
        }
        .to_string();
        assert!(
            can.contains("ip link set can0 up type can bitrate 500000"),
            "{can}"
        );
        let kernel = CanError::NoKernelCan {
            ifname: "vcan0".into(),
        }
        .to_string();
        assert!(kernel.contains("this kernel has no SocketCAN (CONFIG_CAN): use a udp://"));
    }

    #[test]
    fn counters_snapshot_adds_up() {
        let c = Counters::default();
        c.add(Counter::FramesSent, 3);
        c.add(Counter::FramesSent, 2);
        c.add(Counter::ForeignDropped, 1);
        let s = c.snapshot();
        assert_eq!(
            (s.frames_sent, s.foreign_dropped, s.frames_received),
            (5, 1, 0)
        );
    }

    #[tokio::test]
    async fn open_rejects_bad_spec_before_touching_sockets() {
        let err = open("udp://x").await.unwrap_err();
        assert!(matches!(err, CanError::BadSpec { .. }));
    }
}
