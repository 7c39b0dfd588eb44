//! CAN over UDP in the cannelloni format: a point-to-point tunnel between a local address and
//! one remote peer (a `cannelloni` instance bridging a robot's `can0`, or another serp).
//!
//! Only datagrams from the configured remote address are accepted; others are counted in
//! [`TransportStats::foreign_dropped`]. Malformed datagrams from the peer are counted in
//! [`TransportStats::malformed_dropped`] and skipped. A multi-frame datagram is queued and
//! [`recv`](CanTransport::recv) returns its frames one by one, in order.

use std::collections::VecDeque;
use std::net::SocketAddr;

use tokio::net::UdpSocket;
use tokio::sync::Mutex;

use super::cannelloni::{self, DEFAULT_MAX_PACKET, Opcode, PacketWriter};
use super::frame::CanFrame;
use super::transport::{CanError, CanTransport, Counter, Counters, TransportStats, UDP_SCHEME};

/// Receive buffer size in bytes: the largest possible UDP datagram.
const RECV_BUF_LEN: usize = 65_536;

/// Sending side: the packet being built and the next sequence number.
#[derive(Debug)]
struct TxState {
    writer: PacketWriter,
    seq: u8,
}

/// Receiving side: frames decoded but not yet returned, and reusable buffers.
#[derive(Debug)]
struct RxState {
    queue: VecDeque<CanFrame>,
    scratch: Vec<CanFrame>,
    buf: Box<[u8]>,
}

/// A cannelloni-format UDP transport bound to a local address, talking to one remote peer.
#[derive(Debug)]
pub struct UdpTransport {
    socket: UdpSocket,
    local: SocketAddr,
    remote: SocketAddr,
    name: String,
    tx: Mutex<TxState>,
    rx: Mutex<RxState>,
    counters: Counters,
}

impl UdpTransport {
    /// Binds `local` and sends to / accepts from `remote` only. Datagrams are limited to
    /// [`DEFAULT_MAX_PACKET`] (1472) bytes; see [`with_max_packet`](Self::with_max_packet).
    pub async fn bind(local: SocketAddr, remote: SocketAddr) -> Result<Self, CanError> {
        let socket = UdpSocket::bind(local)
            .await
            .map_err(|source| CanError::Bind { local, source })?;
        Self::from_socket(socket, remote)
    }

    /// Wraps an already bound tokio socket (e.g. bound to port 0 to get a free port).
    pub fn from_socket(socket: UdpSocket, remote: SocketAddr) -> Result<Self, CanError> {
        let local = socket.local_addr().map_err(|source| CanError::Io {
            link: format!("{UDP_SCHEME}?,{remote}"),
            op: "open",
            source,
        })?;
        Ok(Self {
            socket,
            local,
            remote,
            name: format!("{UDP_SCHEME}{local},{remote}"),
            tx: Mutex::new(TxState {
                writer: PacketWriter::new(DEFAULT_MAX_PACKET),
                seq: 0,
            }),
            rx: Mutex::new(RxState {
                queue: VecDeque::new(),
                scratch: Vec::new(),
                buf: vec![0; RECV_BUF_LEN].into_boxed_slice(),
            }),
            counters: Counters::default(),
        })
    }

    /// Two transports on 127.0.0.1 with free ports, wired to each other (for tests and
    /// measurements).
    pub async fn loopback_pair() -> Result<(Self, Self), CanError> {
        let any: SocketAddr = ([127, 0, 0, 1], 0).into();
        let bind = || async {
            UdpSocket::bind(any)
                .await
                .map_err(|source| CanError::Bind { local: any, source })
        };
        let (a, b) = (bind().await?, bind().await?);
        let addr = |s: &UdpSocket| {
            s.local_addr().map_err(|source| CanError::Io {
                link: "udp loopback pair".to_owned(),
                op: "open",
                source,
            })
        };
        let (addr_a, addr_b) = (addr(&a)?, addr(&b)?);
        Ok((Self::from_socket(a, addr_b)?, Self::from_socket(b, addr_a)?))
    }

    /// Limits every sent datagram to `bytes` (clamped to what one frame needs and to the UDP
    /// maximum; see [`PacketWriter::new`]).
    pub fn with_max_packet(mut self, bytes: usize) -> Self {
        self.tx.get_mut().writer = PacketWriter::new(bytes);
        self
    }

    /// The bound local address (with the real port if 0 was asked for).
    pub fn local_addr(&self) -> SocketAddr {
        self.local
    }

    /// The peer address.
    pub fn remote_addr(&self) -> SocketAddr {
        self.remote
    }

    /// Sends the writer's packet with the next sequence number, then empties the writer.
    async fn flush(&self, tx: &mut TxState) -> Result<(), CanError> {
        let frames = tx.writer.frame_count() as u64;
        let seq = tx.seq;
        tx.seq = tx.seq.wrapping_add(1);
        let packet = tx.writer.finish(seq);
        let sent = self.socket.send_to(packet, self.remote).await;
        tx.writer.clear();
        sent.map_err(|source| self.io_error("send", source))?;
        self.counters.add(Counter::PacketsSent, 1);
        self.counters.add(Counter::FramesSent, frames);
        Ok(())
    }

    /// Receives one datagram and queues its frames, counting and dropping bad input.
    async fn receive_packet(&self, rx: &mut RxState) -> Result<(), CanError> {
        let (len, from) = self
            .socket
            .recv_from(&mut rx.buf)
            .await
            .map_err(|source| self.io_error("recv", source))?;
        if !same_peer(from, self.remote) {
            self.counters.add(Counter::ForeignDropped, 1);
            return Ok(());
        }
        rx.scratch.clear();
        match cannelloni::decode_into(&rx.buf[..len], &mut rx.scratch) {
            Ok(header) if header.opcode == Opcode::Data => {
                self.counters.add(Counter::PacketsReceived, 1);
                self.counters
                    .add(Counter::FramesReceived, rx.scratch.len() as u64);
                rx.queue.extend(rx.scratch.drain(..));
            }
            // ACK/NACK belong to a reliable mode this transport does not implement.
            Ok(_) | Err(_) => self.counters.add(Counter::MalformedDropped, 1),
        }
        Ok(())
    }

    /// A socket error naming this link.
    fn io_error(&self, op: &'static str, source: std::io::Error) -> CanError {
        CanError::Io {
            link: self.name.clone(),
            op,
            source,
        }
    }
}

/// True when `from` is the configured peer (an IPv4-mapped IPv6 source matches its IPv4 form).
fn same_peer(from: SocketAddr, remote: SocketAddr) -> bool {
    from.port() == remote.port() && from.ip().to_canonical() == remote.ip().to_canonical()
}

impl CanTransport for UdpTransport {
    /// Sends `frame` alone in one datagram right away (no batching delay).
    async fn send(&self, frame: &CanFrame) -> Result<(), CanError> {
        let mut tx = self.tx.lock().await;
        tx.writer.clear();
        // An empty writer always has room for one frame.
        tx.writer.try_push(frame);
        self.flush(&mut tx).await
    }

    async fn recv(&self) -> Result<CanFrame, CanError> {
        let mut rx = self.rx.lock().await;
        loop {
            if let Some(frame) = rx.queue.pop_front() {
                return Ok(frame);
            }
            self.receive_packet(&mut rx).await?;
        }
    }

    fn name(&self) -> &str {
        &self.name
    }

    fn stats(&self) -> TransportStats {
        self.counters.snapshot()
    }

    /// Packs the frames, in order, into as few datagrams as the size limit allows.
    async fn send_batch(&self, frames: &[CanFrame]) -> Result<(), CanError> {
        let mut tx = self.tx.lock().await;
        tx.writer.clear();
        for frame in frames {
            if !tx.writer.try_push(frame) {
                self.flush(&mut tx).await?;
                tx.writer.try_push(frame);
            }
        }
        if tx.writer.is_empty() {
            return Ok(());
        }
        self.flush(&mut tx).await
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn peer_matching_handles_v4_mapped_sources() {
        let remote: SocketAddr = "127.0.0.1:20001".parse().unwrap();
        assert!(same_peer("127.0.0.1:20001".parse().unwrap(), remote));
        assert!(same_peer(
            "[::ffff:127.0.0.1]:20001".parse().unwrap(),
            remote
        ));
        assert!(!same_peer("127.0.0.1:20002".parse().unwrap(), remote));
        assert!(!same_peer("127.0.0.2:20001".parse().unwrap(), remote));
    }

    #[tokio::test]
    async fn name_shows_real_bound_port() {
        let (a, b) = UdpTransport::loopback_pair().await.unwrap();
        assert_ne!(a.local_addr().port(), 0);
        assert_eq!(a.remote_addr(), b.local_addr());
        let expected = format!("udp://{},{}", a.local_addr(), b.local_addr());
        assert_eq!(a.name(), expected);
    }

    #[tokio::test]
    async fn bind_failure_names_the_address() {
        let (a, _b) = UdpTransport::loopback_pair().await.unwrap();
        let taken = a.local_addr();
        let err = UdpTransport::bind(taken, taken).await.unwrap_err();
        assert!(matches!(err, CanError::Bind { local, .. } if local == taken));
        assert!(err.to_string().contains(&taken.to_string()), "{err}");
    }
}
