//! SocketCAN transport: a Linux kernel CAN interface (`can0`, `vcan0`) through the `socketcan`
//! crate's tokio socket. Classic CAN 2.0 frames only; CAN FD frames are refused with
//! [`CanError::Unsupported`].

use std::io;

use ::socketcan::{
    CanDataFrame, CanRemoteFrame, EmbeddedFrame, ExtendedId, Id, Socket, StandardId,
    tokio::CanSocket,
};

use super::frame::{CanFrame, CanId};
use super::transport::{CanError, CanTransport, Counter, Counters, TransportStats};

/// errno `ENODEV`: no such device (the interface does not exist).
const ENODEV: i32 = 19;
/// errno `EAFNOSUPPORT`: address family not supported (kernel without `CONFIG_CAN`).
const EAFNOSUPPORT: i32 = 97;
/// errno `ENETDOWN`: the interface is down.
const ENETDOWN: i32 = 100;
/// errno `ENOBUFS`: the transmit queue is full.
const ENOBUFS: i32 = 105;

/// A kernel CAN interface opened as a raw CAN socket.
#[derive(Debug)]
pub struct SocketCanTransport {
    socket: CanSocket,
    ifname: String,
    counters: Counters,
}

impl SocketCanTransport {
    /// Opens interface `ifname` (e.g. `can0`, `vcan0`). Must be called inside a tokio runtime
    /// with I/O enabled. A missing interface or a kernel without SocketCAN gives an error that
    /// says how to fix it.
    pub fn open(ifname: &str) -> Result<Self, CanError> {
        if tokio::runtime::Handle::try_current().is_err() {
            return Err(CanError::NoRuntime {
                link: ifname.to_owned(),
            });
        }
        let socket =
            CanSocket::open(ifname).map_err(|e| open_error(ifname, e, kernel_has_socketcan()))?;
        Ok(Self {
            socket,
            ifname: ifname.to_owned(),
            counters: Counters::default(),
        })
    }
}

/// Whether the running kernel supports SocketCAN at all: `Some(false)` if creating a raw CAN
/// socket fails with EAFNOSUPPORT, `Some(true)` if it works, `None` if it failed otherwise.
///
/// Needed because opening a named interface on a kernel without CAN fails first at the name
/// look-up (ENODEV), which alone would wrongly suggest creating the interface.
pub fn kernel_has_socketcan() -> Option<bool> {
    // Interface index 0 binds to "all CAN interfaces"; the socket is closed right away.
    match ::socketcan::CanSocket::open_iface(0) {
        Ok(_) => Some(true),
        Err(e) if e.raw_os_error() == Some(EAFNOSUPPORT) => Some(false),
        Err(_) => None,
    }
}

/// Maps an error from opening `ifname` to a [`CanError`] that says what to do. `kernel_can` is
/// the result of [`kernel_has_socketcan`].
pub fn open_error(ifname: &str, err: io::Error, kernel_can: Option<bool>) -> CanError {
    let ifname = ifname.to_owned();
    match (err.raw_os_error(), kernel_can) {
        (Some(EAFNOSUPPORT), _) | (Some(ENODEV), Some(false)) => CanError::NoKernelCan { ifname },
        (Some(ENODEV), _) => CanError::NoInterface { ifname },
        (Some(ENETDOWN), _) => CanError::InterfaceDown { ifname },
        _ => CanError::Io {
            link: ifname,
            op: "open",
            source: err,
        },
    }
}

/// Maps an error of an open socket (`op` is `send` or `recv`).
pub fn io_error(ifname: &str, op: &'static str, err: io::Error) -> CanError {
    let ifname = ifname.to_owned();
    match err.raw_os_error() {
        Some(ENETDOWN) => CanError::InterfaceDown { ifname },
        Some(ENOBUFS) => CanError::TxQueueFull { ifname },
        Some(ENODEV) => CanError::NoInterface { ifname },
        _ => CanError::Io {
            link: ifname,
            op,
            source: err,
        },
    }
}

/// Converts a frame to the socketcan crate's classic frame, refusing CAN FD.
fn to_socketcan(frame: &CanFrame, ifname: &str) -> Result<::socketcan::CanFrame, CanError> {
    let unsupported = |what: &str| CanError::Unsupported {
        link: ifname.to_owned(),
        what: what.to_owned(),
    };
    if frame.is_fd() {
        return Err(unsupported(
            "CAN FD frames (the socket is classic CAN only)",
        ));
    }
    let id = to_embedded_id(frame.id()).ok_or_else(|| unsupported("this identifier"))?;
    let built = if frame.is_remote() {
        CanRemoteFrame::new_remote(id, usize::from(frame.dlc())).map(::socketcan::CanFrame::Remote)
    } else {
        CanDataFrame::new(id, frame.data()).map(::socketcan::CanFrame::Data)
    };
    built.ok_or_else(|| unsupported("this frame"))
}

/// Our identifier as an embedded-hal identifier (always `Some` for a validated id).
fn to_embedded_id(id: CanId) -> Option<Id> {
    match id {
        CanId::Standard(raw) => StandardId::new(raw).map(Id::Standard),
        CanId::Extended(raw) => ExtendedId::new(raw).map(Id::Extended),
    }
}

/// Converts a received kernel frame; `None` for error frames (and anything unrepresentable).
fn from_socketcan(frame: &::socketcan::CanFrame) -> Option<CanFrame> {
    let id = match frame.id() {
        Id::Standard(id) => CanId::standard(id.as_raw()).ok()?,
        Id::Extended(id) => CanId::extended(id.as_raw()).ok()?,
    };
    match frame {
        ::socketcan::CanFrame::Data(f) => CanFrame::new(id, f.data()).ok(),
        ::socketcan::CanFrame::Remote(f) => {
            CanFrame::new_remote(id, u8::try_from(f.dlc()).ok()?).ok()
        }
        ::socketcan::CanFrame::Error(_) => None,
    }
}

impl CanTransport for SocketCanTransport {
    async fn send(&self, frame: &CanFrame) -> Result<(), CanError> {
        let raw = to_socketcan(frame, &self.ifname)?;
        self.socket
            .write_frame(raw)
            .await
            .map_err(|e| io_error(&self.ifname, "send", e))?;
        self.counters.add(Counter::FramesSent, 1);
        Ok(())
    }

    async fn recv(&self) -> Result<CanFrame, CanError> {
        loop {
            let raw = self
                .socket
                .read_frame()
                .await
                .map_err(|e| io_error(&self.ifname, "recv", e))?;
            match from_socketcan(&raw) {
                Some(frame) => {
                    self.counters.add(Counter::FramesReceived, 1);
                    return Ok(frame);
                }
                None => self.counters.add(Counter::MalformedDropped, 1),
            }
        }
    }

    fn name(&self) -> &str {
        &self.ifname
    }

    fn stats(&self) -> TransportStats {
        self.counters.snapshot()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn os(code: i32) -> io::Error {
        io::Error::from_raw_os_error(code)
    }

    #[test]
    fn enodev_on_a_can_kernel_means_missing_interface() {
        let err = open_error("vcan0", os(ENODEV), Some(true));
        assert!(matches!(err, CanError::NoInterface { ref ifname } if ifname == "vcan0"));
        assert!(
            err.to_string()
                .contains("sudo modprobe vcan && sudo ip link add dev vcan0")
        );
        let err = open_error("can0", os(ENODEV), None);
        assert!(
            err.to_string()
                .contains("ip link set can0 up type can bitrate 500000")
        );
    }

    #[test]
    fn no_kernel_can_is_reported_as_such() {
        for (code, probe) in [
            (EAFNOSUPPORT, None),
            (EAFNOSUPPORT, Some(true)),
            (ENODEV, Some(false)),
        ] {
            let err = open_error("vcan0", os(code), probe);
            assert!(
                matches!(err, CanError::NoKernelCan { .. }),
                "{code} {probe:?}"
            );
            assert!(err.to_string().contains("no SocketCAN (CONFIG_CAN)"));
        }
    }

    #[test]
    fn other_errors_keep_the_os_message() {
        let err = open_error("can0", os(1), Some(true));
        assert!(matches!(err, CanError::Io { op: "open", .. }));
        assert!(matches!(
            io_error("can0", "send", os(ENOBUFS)),
            CanError::TxQueueFull { .. }
        ));
        assert!(matches!(
            io_error("can0", "recv", os(ENETDOWN)),
            CanError::InterfaceDown { .. }
        ));
    }

    #[test]
    fn frames_convert_both_ways() {
        let frames = [
            CanFrame::new(CanId::standard(0x111).unwrap(), &[0, 0x96]).unwrap(),
            CanFrame::new(CanId::extended(0x18FF_50E5).unwrap(), &[1; 8]).unwrap(),
            CanFrame::new_remote(CanId::standard(0x7FF).unwrap(), 5).unwrap(),
        ];
        for frame in frames {
            let raw = to_socketcan(&frame, "vcan0").unwrap();
            assert_eq!(from_socketcan(&raw), Some(frame));
        }
        let fd = CanFrame::new_fd(CanId::standard(1).unwrap(), &[0; 12], false, false).unwrap();
        let err = to_socketcan(&fd, "vcan0").unwrap_err();
        assert!(
            err.to_string().contains("`vcan0` cannot carry CAN FD"),
            "{err}"
        );
    }

    /// On a kernel without CAN (this project's dev machine) opening must explain that; on one
    /// with CAN a surely-missing interface must give the "create it" hint.
    #[tokio::test]
    async fn opening_a_missing_interface_explains_what_to_do() {
        let err = SocketCanTransport::open("vcanserp9").unwrap_err();
        let text = err.to_string();
        match kernel_has_socketcan() {
            Some(false) => assert!(matches!(err, CanError::NoKernelCan { .. }), "{text}"),
            _ => assert!(matches!(err, CanError::NoInterface { .. }), "{text}"),
        }
        assert!(text.contains("`vcanserp9`"), "{text}");
    }

    #[test]
    fn open_outside_runtime_is_an_error_not_a_panic() {
        let err = SocketCanTransport::open("vcan0").unwrap_err();
        assert!(matches!(err, CanError::NoRuntime { .. }), "{err}");
    }
}
