//! The operator link's wire: a UDP socket (datagrams read one by one, with their kernel
//! arrival time) or a serial line (a byte stream, resynchronised on magic bytes).

use super::address::{LinkAddress, resolve};
use super::peer::{PeerRule, Source};
use serp_mavlink::DatagramSocket;
use std::io;
use std::net::SocketAddr;
use tokio::io::{AsyncWriteExt, ReadHalf, WriteHalf};
use tokio::sync::Mutex;
use tokio_serial::SerialStream;

/// An open link.
pub enum Transport {
    /// UDP, `udpin` or `udpout`.
    Udp(DatagramSocket),
    /// A serial line: the reader goes to the inbound task once, the writer is shared.
    Serial {
        /// Read side, taken by [`Transport::take_serial_reader`].
        reader: std::sync::Mutex<Option<ReadHalf<SerialStream>>>,
        /// Write side.
        writer: Mutex<WriteHalf<SerialStream>>,
    },
}

impl Transport {
    /// Opens `address`; returns the transport and how its ground station is chosen
    /// (`pinned` applies to `udpin`).
    pub async fn open(
        address: &LinkAddress,
        pinned: Option<super::address::GcsPin>,
    ) -> io::Result<(Transport, PeerRule)> {
        let unresolved = |e: String| io::Error::new(io::ErrorKind::NotFound, e);
        match address {
            LinkAddress::UdpIn { host, port } => {
                let bind = resolve(host, *port, true).map_err(unresolved)?;
                let socket = DatagramSocket::bind(bind).await?;
                let rule = pinned.map_or(PeerRule::FirstQualified, PeerRule::Pinned);
                Ok((Transport::Udp(socket), rule))
            }
            LinkAddress::UdpOut { host, port } => {
                let to = resolve(host, *port, false).map_err(unresolved)?;
                let any = SocketAddr::new(
                    if to.is_ipv4() {
                        std::net::Ipv4Addr::UNSPECIFIED.into()
                    } else {
                        std::net::Ipv6Addr::UNSPECIFIED.into()
                    },
                    0,
                );
                let socket = DatagramSocket::bind(any).await?;
                Ok((Transport::Udp(socket), PeerRule::Fixed(to)))
            }
            LinkAddress::Serial { path, baud } => {
                let port = tokio_serial::SerialStream::open(&tokio_serial::new(
                    path.to_string_lossy(),
                    *baud,
                ))
                .map_err(io::Error::other)?;
                let (reader, writer) = tokio::io::split(port);
                let transport = Transport::Serial {
                    reader: std::sync::Mutex::new(Some(reader)),
                    writer: Mutex::new(writer),
                };
                Ok((transport, PeerRule::Wire))
            }
        }
    }

    /// The serial reader, once (for the inbound task).
    pub fn take_serial_reader(&self) -> Option<ReadHalf<SerialStream>> {
        match self {
            Transport::Serial { reader, .. } => crate::state::lock(reader).take(),
            Transport::Udp(_) => None,
        }
    }

    /// Sends one frame to `to`.
    pub async fn send(&self, to: Source, bytes: &[u8]) -> io::Result<()> {
        match (self, to) {
            (Transport::Udp(socket), Source::Net(address)) => socket.send_to(bytes, address).await,
            (Transport::Serial { writer, .. }, _) => writer.lock().await.write_all(bytes).await,
            (Transport::Udp(_), Source::Wire) => Ok(()),
        }
    }
}
