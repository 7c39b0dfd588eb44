//! A UDP socket for a MAVLink link: datagrams with the kernel's arrival time, and a receive
//! buffer large enough to ride out a flood.
//!
//! The arrival time (`SO_TIMESTAMPNS`, the wall clock when the kernel took the datagram off
//! the wire) is what a kill's latency is measured from: it includes the time the datagram
//! waited in the socket behind others, which a timestamp taken after `recv` would hide.

use std::io;
use std::mem::MaybeUninit;
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, SocketAddrV4, SocketAddrV6};
use std::os::fd::AsRawFd;
use std::time::{Duration, SystemTime, UNIX_EPOCH};
use tokio::io::Interest;
use tokio::net::UdpSocket;

/// The receive buffer asked for [bytes]. Linux caps it at `net.core.rmem_max` (often
/// 208 KiB; 4 MiB here); the kernel doubles what it grants for its bookkeeping.
pub const RECEIVE_BUFFER: usize = 4 << 20;

/// One datagram taken from the socket.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Received {
    /// Its length [bytes] (at most the buffer passed in; longer datagrams are cut).
    pub len: usize,
    /// Who sent it.
    pub from: SocketAddr,
    /// When the kernel received it (wall clock); the time of the `recv` if the kernel gave
    /// no timestamp.
    pub arrived: SystemTime,
}

/// A bound UDP socket that reports arrival times.
#[derive(Debug)]
pub struct DatagramSocket {
    socket: UdpSocket,
}

impl DatagramSocket {
    /// Binds `address`, asks for [`RECEIVE_BUFFER`] and for kernel timestamps.
    pub async fn bind(address: SocketAddr) -> io::Result<Self> {
        let socket = UdpSocket::bind(address).await?;
        let sock = socket2::SockRef::from(&socket);
        // Best effort: a smaller buffer than asked for still works, only floods hurt more.
        let _ = sock.set_recv_buffer_size(RECEIVE_BUFFER);
        set_timestamps(&socket)?;
        Ok(DatagramSocket { socket })
    }

    /// The address bound.
    pub fn local_addr(&self) -> io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// The receive buffer the kernel granted [bytes].
    pub fn receive_buffer(&self) -> io::Result<usize> {
        socket2::SockRef::from(&self.socket).recv_buffer_size()
    }

    /// Waits for the next datagram.
    pub async fn recv(&self, buf: &mut [u8]) -> io::Result<Received> {
        self.socket
            .async_io(Interest::READABLE, || recv_timestamped(&self.socket, buf))
            .await
    }

    /// The next datagram if one is waiting; `WouldBlock` if none is.
    pub fn try_recv(&self, buf: &mut [u8]) -> io::Result<Received> {
        self.socket
            .try_io(Interest::READABLE, || recv_timestamped(&self.socket, buf))
    }

    /// Sends one datagram to `to`.
    pub async fn send_to(&self, bytes: &[u8], to: SocketAddr) -> io::Result<()> {
        let n = self.socket.send_to(bytes, to).await?;
        if n == bytes.len() {
            Ok(())
        } else {
            Err(io::Error::new(
                io::ErrorKind::WriteZero,
                "datagram sent incompletely",
            ))
        }
    }
}

fn set_timestamps(socket: &UdpSocket) -> io::Result<()> {
    let on: libc::c_int = 1;
    // SAFETY: a valid socket descriptor and a c_int option value of the size passed.
    let rc = unsafe {
        libc::setsockopt(
            socket.as_raw_fd(),
            libc::SOL_SOCKET,
            libc::SO_TIMESTAMPNS,
            (&on as *const libc::c_int).cast(),
            std::mem::size_of::<libc::c_int>() as libc::socklen_t,
        )
    };
    if rc == 0 {
        Ok(())
    } else {
        Err(io::Error::last_os_error())
    }
}

/// Room for one `SCM_TIMESTAMPNS` control message (a `timespec`), aligned for `cmsghdr`.
#[repr(C, align(8))]
struct Control([u8; 64]);

/// One non-blocking `recvmsg` with the kernel's timestamp.
fn recv_timestamped(socket: &UdpSocket, buf: &mut [u8]) -> io::Result<Received> {
    let mut from = MaybeUninit::<libc::sockaddr_storage>::zeroed();
    let mut control = Control([0; 64]);
    let mut iov = libc::iovec {
        iov_base: buf.as_mut_ptr().cast(),
        iov_len: buf.len(),
    };
    // SAFETY: an all-zero msghdr is a valid empty header; its pointers are set below to
    // buffers that outlive the call.
    let mut msg: libc::msghdr = unsafe { std::mem::zeroed() };
    msg.msg_name = from.as_mut_ptr().cast();
    msg.msg_namelen = std::mem::size_of::<libc::sockaddr_storage>() as libc::socklen_t;
    msg.msg_iov = &mut iov;
    msg.msg_iovlen = 1;
    msg.msg_control = control.0.as_mut_ptr().cast();
    msg.msg_controllen = control.0.len() as _;
    // SAFETY: msg points at live buffers of the lengths it states.
    let n = unsafe { libc::recvmsg(socket.as_raw_fd(), &mut msg, libc::MSG_DONTWAIT) };
    if n < 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: recvmsg filled `from` with an address of `msg_namelen` bytes.
    let from = unsafe { socket_addr(from.as_ptr(), msg.msg_namelen) }?;
    Ok(Received {
        len: n as usize,
        from,
        arrived: arrival(&msg).unwrap_or_else(SystemTime::now),
    })
}

/// The `SCM_TIMESTAMPNS` of a received message, if the kernel attached one.
fn arrival(msg: &libc::msghdr) -> Option<SystemTime> {
    // SAFETY: the CMSG_* macros walk the control buffer recvmsg filled, within
    // msg_controllen; the timespec is read unaligned.
    unsafe {
        let mut cmsg = libc::CMSG_FIRSTHDR(msg);
        while !cmsg.is_null() {
            let header = &*cmsg;
            if header.cmsg_level == libc::SOL_SOCKET && header.cmsg_type == libc::SCM_TIMESTAMPNS {
                let ts = std::ptr::read_unaligned(libc::CMSG_DATA(cmsg).cast::<libc::timespec>());
                let since = Duration::new(u64::try_from(ts.tv_sec).ok()?, ts.tv_nsec as u32);
                return Some(UNIX_EPOCH + since);
            }
            cmsg = libc::CMSG_NXTHDR(msg, cmsg);
        }
    }
    None
}

/// The socket address in a `sockaddr_storage` of `len` bytes.
///
/// # Safety
/// `storage` must point at an initialised `sockaddr_storage` whose first `len` bytes the
/// kernel wrote.
unsafe fn socket_addr(
    storage: *const libc::sockaddr_storage,
    len: libc::socklen_t,
) -> io::Result<SocketAddr> {
    let family = unsafe { (*storage).ss_family };
    let len = len as usize;
    match i32::from(family) {
        libc::AF_INET if len >= std::mem::size_of::<libc::sockaddr_in>() => {
            let a = unsafe { &*storage.cast::<libc::sockaddr_in>() };
            let ip = Ipv4Addr::from(u32::from_be(a.sin_addr.s_addr));
            Ok(SocketAddr::V4(SocketAddrV4::new(
                ip,
                u16::from_be(a.sin_port),
            )))
        }
        libc::AF_INET6 if len >= std::mem::size_of::<libc::sockaddr_in6>() => {
            let a = unsafe { &*storage.cast::<libc::sockaddr_in6>() };
            let ip = Ipv6Addr::from(a.sin6_addr.s6_addr);
            Ok(SocketAddr::V6(SocketAddrV6::new(
                ip,
                u16::from_be(a.sin6_port),
                a.sin6_flowinfo,
                a.sin6_scope_id,
            )))
        }
        _ => Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!("datagram from an address of family {family}"),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[tokio::test]
    async fn datagrams_come_with_their_sender_and_a_kernel_arrival_time() {
        let socket = DatagramSocket::bind("127.0.0.1:0".parse().unwrap())
            .await
            .unwrap();
        let to = socket.local_addr().unwrap();
        let peer = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        let before = SystemTime::now();
        peer.send_to(b"hello", to).unwrap();
        let mut buf = [0u8; 16];
        let got = socket.recv(&mut buf).await.unwrap();
        let after = SystemTime::now();
        assert_eq!(
            (&buf[..got.len], got.from),
            (&b"hello"[..], peer.local_addr().unwrap())
        );
        assert!(got.arrived >= before - Duration::from_millis(5) && got.arrived <= after);
        let err = socket.try_recv(&mut buf).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::WouldBlock);
        let cap = std::fs::read_to_string("/proc/sys/net/core/rmem_max")
            .ok()
            .and_then(|t| t.trim().parse::<usize>().ok())
            .unwrap_or(0);
        assert!(socket.receive_buffer().unwrap() >= RECEIVE_BUFFER.min(cap));
    }
}
