//! A MAVLink link to one peer — a flight controller — over UDP, TCP or a serial line.
//!
//! UDP datagrams are read one by one ([`crate::datagram`]); TCP and serial are byte streams,
//! resynchronised on magic bytes ([`crate::stream`]). A `udpin` link answers the sender of the
//! first valid frame and keeps it while it is heard: stray datagrams, even valid MAVLink from
//! another address, do not move it; after [`PEER_TIMEOUT`] of silence the next valid sender
//! takes its place. Frames that do not decode are counted ([`Connection::malformed`]).

use crate::address::{LinkAddress, resolve};
use crate::encode::{Encoder, Sender};
use crate::socket::DatagramSocket;
use crate::stream::StreamDecoder;
use crate::{FrameRef, frames};
use mavlink::dialects::ardupilotmega::MavMessage;
use std::collections::VecDeque;
use std::io;
use std::net::SocketAddr;
use std::sync::Mutex;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

/// Silence after which a `udpin` link's peer may be replaced.
pub const PEER_TIMEOUT: Duration = Duration::from_secs(5);
/// Largest datagram read whole [bytes].
const MAX_DATAGRAM: usize = 65_536;

/// One received message and who sent it.
#[derive(Clone, Debug, PartialEq)]
pub struct Incoming {
    /// The sender's system id.
    pub system_id: u8,
    /// The sender's component id.
    pub component_id: u8,
    /// The message.
    pub message: MavMessage,
}

type Reader = Box<dyn AsyncRead + Send + Unpin>;
type Writer = Box<dyn AsyncWrite + Send + Unpin>;

/// The peer of a UDP link.
#[derive(Debug)]
struct UdpPeer {
    fixed: bool,
    address: Option<SocketAddr>,
    heard: Option<Instant>,
}

impl UdpPeer {
    /// Notes a valid frame from `from`.
    fn heard(&mut self, from: SocketAddr, now: Instant) {
        let silent = self
            .heard
            .is_none_or(|t| now.saturating_duration_since(t) > PEER_TIMEOUT);
        match self.address {
            Some(a) if a == from => self.heard = Some(now),
            Some(_) if self.fixed || !silent => {}
            _ => {
                self.address = Some(from);
                self.heard = Some(now);
            }
        }
    }
}

enum Wire {
    Udp {
        socket: DatagramSocket,
        peer: Mutex<UdpPeer>,
    },
    Stream {
        writer: tokio::sync::Mutex<Writer>,
    },
}

/// What the receiving side holds between calls.
struct Inbox {
    queue: VecDeque<Incoming>,
    buf: Box<[u8]>,
    reader: Option<Reader>,
    decoder: StreamDecoder,
}

/// A link to one peer; see the module doc.
pub struct Connection {
    wire: Wire,
    encoder: Mutex<Encoder>,
    inbox: tokio::sync::Mutex<Inbox>,
    malformed: AtomicU64,
}

/// A UDP socket for `address` (`udpin` or `udpout`), and for `udpout` the destination.
pub async fn bind_udp(address: &LinkAddress) -> io::Result<(DatagramSocket, Option<SocketAddr>)> {
    let unresolved = |e: String| io::Error::new(io::ErrorKind::NotFound, e);
    match address {
        LinkAddress::UdpIn { host, port } => {
            let bind = resolve(host, *port, true).map_err(unresolved)?;
            Ok((DatagramSocket::bind(bind).await?, None))
        }
        LinkAddress::UdpOut { host, port } => {
            let to = resolve(host, *port, false).map_err(unresolved)?;
            let any: SocketAddr = if to.is_ipv4() {
                ([0, 0, 0, 0], 0).into()
            } else {
                ([0u16; 8], 0).into()
            };
            Ok((DatagramSocket::bind(any).await?, Some(to)))
        }
        other => Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("{other} is not a UDP link"),
        )),
    }
}

pub use tokio_serial::SerialStream;

/// Opens the serial device `path` at `baud`.
pub fn open_serial(path: &std::path::Path, baud: u32) -> io::Result<SerialStream> {
    SerialStream::open(&tokio_serial::new(path.to_string_lossy(), baud))
        .map_err(|e| io::Error::other(format!("{}: {e}", path.display())))
}

impl Connection {
    /// Opens `address`; frames go out as `sender`.
    pub async fn open(address: &LinkAddress, sender: Sender) -> io::Result<Connection> {
        let (wire, reader): (Wire, Option<Reader>) = match address {
            LinkAddress::UdpIn { .. } | LinkAddress::UdpOut { .. } => {
                let (socket, to) = bind_udp(address).await?;
                let peer = UdpPeer {
                    fixed: to.is_some(),
                    address: to,
                    heard: None,
                };
                let wire = Wire::Udp {
                    socket,
                    peer: Mutex::new(peer),
                };
                (wire, None)
            }
            LinkAddress::TcpOut { host, port } => {
                let to = resolve(host, *port, false)
                    .map_err(|e| io::Error::new(io::ErrorKind::NotFound, e))?;
                let stream = tokio::net::TcpStream::connect(to).await?;
                stream.set_nodelay(true)?;
                let (r, w) = stream.into_split();
                stream_wire(Box::new(r), Box::new(w))
            }
            LinkAddress::Serial { path, baud } => {
                let (r, w) = tokio::io::split(open_serial(path, *baud)?);
                stream_wire(Box::new(r), Box::new(w))
            }
        };
        Ok(Connection {
            wire,
            encoder: Mutex::new(Encoder::new(sender)),
            inbox: tokio::sync::Mutex::new(Inbox {
                queue: VecDeque::new(),
                buf: vec![0; MAX_DATAGRAM].into_boxed_slice(),
                reader,
                decoder: StreamDecoder::new(),
            }),
            malformed: AtomicU64::new(0),
        })
    }

    /// Frames that were not valid or did not decode, and datagrams or reads that failed.
    pub fn malformed(&self) -> u64 {
        self.malformed.load(Ordering::Relaxed)
    }

    /// Sends `message` to the peer. On a `udpin` link nobody has spoken to yet there is no
    /// peer: the message is dropped (as on a radio with nobody listening) and `Ok` returned.
    pub async fn send(&self, message: &MavMessage) -> io::Result<()> {
        let frame = self
            .encoder
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .encode(message);
        match &self.wire {
            Wire::Udp { socket, peer } => {
                let to = peer
                    .lock()
                    .unwrap_or_else(std::sync::PoisonError::into_inner)
                    .address;
                match to {
                    Some(to) => socket.send_to(frame.as_slice(), to).await,
                    None => Ok(()),
                }
            }
            Wire::Stream { writer } => writer.lock().await.write_all(frame.as_slice()).await,
        }
    }

    /// The next message that decodes. I/O errors are returned (a closed stream is
    /// `UnexpectedEof`); everything malformed is counted and skipped.
    pub async fn recv(&self) -> io::Result<Incoming> {
        let mut inbox = self.inbox.lock().await;
        loop {
            if let Some(next) = inbox.queue.pop_front() {
                return Ok(next);
            }
            match &self.wire {
                Wire::Udp { socket, peer } => {
                    let inbox = &mut *inbox;
                    let got = socket.recv(&mut inbox.buf).await?;
                    let datagram = &inbox.buf[..got.len];
                    let mut it = frames(datagram);
                    for frame in it.by_ref() {
                        peer.lock()
                            .unwrap_or_else(std::sync::PoisonError::into_inner)
                            .heard(got.from, Instant::now());
                        self.queue(&frame, &mut inbox.queue);
                    }
                    if it.leftovers().any() {
                        self.malformed.fetch_add(1, Ordering::Relaxed);
                    }
                }
                Wire::Stream { .. } => self.read_stream(&mut inbox).await?,
            }
        }
    }

    async fn read_stream(&self, inbox: &mut Inbox) -> io::Result<()> {
        let Inbox {
            queue,
            buf,
            reader,
            decoder,
        } = inbox;
        let Some(reader) = reader.as_mut() else {
            return Err(io::Error::other("the stream has no reader"));
        };
        let n = reader.read(&mut buf[..4096]).await?;
        if n == 0 {
            return Err(io::Error::new(
                io::ErrorKind::UnexpectedEof,
                "the peer closed the link",
            ));
        }
        let skipped = decoder.skipped();
        let mut rest = &buf[..n];
        while !rest.is_empty() {
            let taken = decoder.push(rest);
            rest = &rest[taken..];
            while let Some(frame) = decoder.next_frame() {
                self.queue(&frame, queue);
            }
        }
        if decoder.skipped() != skipped {
            self.malformed.fetch_add(1, Ordering::Relaxed);
        }
        Ok(())
    }

    fn queue(&self, frame: &FrameRef<'_>, queue: &mut VecDeque<Incoming>) {
        match frame.decode() {
            Ok(message) => queue.push_back(Incoming {
                system_id: frame.system_id(),
                component_id: frame.component_id(),
                message,
            }),
            Err(_) => {
                self.malformed.fetch_add(1, Ordering::Relaxed);
            }
        }
    }
}

fn stream_wire(reader: Reader, writer: Writer) -> (Wire, Option<Reader>) {
    let wire = Wire::Stream {
        writer: tokio::sync::Mutex::new(writer),
    };
    (wire, Some(reader))
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::ardupilotmega::HEARTBEAT_DATA;

    const PEER: Sender = Sender {
        system_id: 1,
        component_id: 1,
    };

    fn beat() -> MavMessage {
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
    }

    #[tokio::test]
    async fn a_udpin_link_answers_its_first_peer_not_a_stray_sender() {
        let us = LinkAddress::parse("udpin:127.0.0.1:0").unwrap();
        let link = Connection::open(&us, PEER).await.unwrap();
        let Wire::Udp { socket, .. } = &link.wire else {
            panic!("udp");
        };
        let at = socket.local_addr().unwrap();
        link.send(&beat())
            .await
            .expect("nobody to send to yet: dropped");
        let fc = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let stray = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let mut encoder = Encoder::new(Sender {
            system_id: 9,
            component_id: 1,
        });
        // A stray partial header first: it costs its own datagram only.
        stray.send_to(&[0xFD, 0xFF, 0x00], at).unwrap();
        fc.send_to(encoder.encode(&beat()).as_slice(), at).unwrap();
        let got = link.recv().await.unwrap();
        assert_eq!((got.system_id, got.message), (9, beat()));
        stray
            .send_to(encoder.encode(&beat()).as_slice(), at)
            .unwrap();
        link.recv().await.unwrap();
        link.send(&beat()).await.unwrap();
        fc.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
        let mut buf = [0u8; 300];
        let n = fc.recv(&mut buf).expect("the first peer keeps the link");
        assert!(frames(&buf[..n]).next().is_some());
        assert_eq!(link.malformed(), 1);
    }

    #[tokio::test]
    async fn a_tcp_link_resynchronises_after_garbage() {
        let server = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
        let port = server.local_addr().unwrap().port();
        let to = LinkAddress::parse(&format!("tcpout:127.0.0.1:{port}")).unwrap();
        let (link, accepted) = tokio::join!(Connection::open(&to, PEER), server.accept());
        let (link, (mut peer, _)) = (link.unwrap(), accepted.unwrap());
        let mut bytes = vec![0xFD, 0xFF, 0x00, 0x13];
        bytes.extend_from_slice(Encoder::new(PEER).encode(&beat()).as_slice());
        peer.write_all(&bytes).await.unwrap();
        let got = tokio::time::timeout(Duration::from_secs(2), link.recv())
            .await
            .expect("the heartbeat behind the stray header")
            .unwrap();
        assert_eq!(got.message, beat());
        link.send(&beat()).await.unwrap();
        let mut back = [0u8; 64];
        let n = peer.read(&mut back).await.unwrap();
        assert!(frames(&back[..n]).next().is_some());
        drop(peer);
        let closed = link.recv().await.unwrap_err();
        assert_eq!(closed.kind(), io::ErrorKind::UnexpectedEof);
    }
}
