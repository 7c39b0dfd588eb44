//! The operator link's wire: a UDP socket (datagrams read one by one, with their kernel
//! arrival time) or a serial line (a byte stream, resynchronised on magic bytes).

use super::peer::{GcsPin, PeerRule, Source};
use serp_mavlink::DatagramSocket;
use serp_mavlink::address::LinkAddress;
use serp_mavlink::connection::{self, SerialStream};
use std::io;
use tokio::io::{AsyncWriteExt, ReadHalf, WriteHalf};
use tokio::sync::Mutex;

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
    /// (`pinned` applies to `udpin`). TCP is refused: ground stations speak UDP or serial to
    /// a vehicle.
    pub async fn open(
        address: &LinkAddress,
        pinned: Option<GcsPin>,
    ) -> io::Result<(Transport, PeerRule)> {
        match address {
            LinkAddress::UdpIn { .. } | LinkAddress::UdpOut { .. } => {
                let (socket, to) = connection::bind_udp(address).await?;
                let rule = match (to, pinned) {
                    (Some(to), _) => PeerRule::Fixed(to),
                    (None, Some(pin)) => PeerRule::Pinned(pin),
                    (None, None) => PeerRule::FirstQualified,
                };
                Ok((Transport::Udp(socket), rule))
            }
            LinkAddress::Serial { path, baud } => {
                let (reader, writer) = tokio::io::split(connection::open_serial(path, *baud)?);
                let transport = Transport::Serial {
                    reader: std::sync::Mutex::new(Some(reader)),
                    writer: Mutex::new(writer),
                };
                Ok((transport, PeerRule::Wire))
            }
            LinkAddress::TcpOut { .. } => Err(io::Error::new(
                io::ErrorKind::InvalidInput,
                "the operator link is udpin, udpout or serial",
            )),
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
