//! Where a MAVLink link listens or sends, written as connection strings:
//!
//! - `udpin:ADDRESS:PORT` — listen; ADDRESS is an IP address (`127.0.0.1`, `0.0.0.0`) or the
//!   name of a network interface (`wlan0`), which stands for that interface's IPv4 address at
//!   start-up;
//! - `udpout:HOST:PORT` — send to a peer listening there;
//! - `tcpout:HOST:PORT` — connect to a TCP server (ArduPilot SITL's 5760);
//! - `serial:PATH:BAUD` — a telemetry radio, a USB or a UART link.

use std::fmt;
use std::net::{IpAddr, SocketAddr, ToSocketAddrs};
use std::path::PathBuf;

/// A parsed `[operator] link`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum LinkAddress {
    /// Listen on a UDP port.
    UdpIn {
        /// An IP address or an interface name.
        host: String,
        /// The port.
        port: u16,
    },
    /// Send to a peer's UDP port.
    UdpOut {
        /// Host name or IP address.
        host: String,
        /// The port.
        port: u16,
    },
    /// Connect to a TCP server.
    TcpOut {
        /// Host name or IP address.
        host: String,
        /// The port.
        port: u16,
    },
    /// A serial device.
    Serial {
        /// The device, e.g. `/dev/serial/by-id/usb-…`.
        path: PathBuf,
        /// Its baud rate.
        baud: u32,
    },
}

impl LinkAddress {
    /// Parses a link string; the error says what a valid one looks like.
    pub fn parse(text: &str) -> Result<LinkAddress, String> {
        let usage = || {
            format!(
                "{text:?}: expected udpin:ADDRESS:PORT (ADDRESS an IP or an interface such as \
                 wlan0), udpout:HOST:PORT, tcpout:HOST:PORT or serial:PATH:BAUD"
            )
        };
        let (kind, rest) = text.split_once(':').ok_or_else(usage)?;
        let (head, tail) = rest.rsplit_once(':').ok_or_else(usage)?;
        if head.is_empty() {
            return Err(usage());
        }
        match kind {
            "udpin" | "udpout" | "tcpout" => {
                let port = tail
                    .parse::<u16>()
                    .map_err(|_| format!("{text:?}: port {tail:?} is not a number 0–65535"))?;
                let host = head.trim_matches(|c| c == '[' || c == ']').to_owned();
                Ok(match kind {
                    "udpin" => LinkAddress::UdpIn { host, port },
                    "udpout" => LinkAddress::UdpOut { host, port },
                    _ => LinkAddress::TcpOut { host, port },
                })
            }
            "serial" => {
                let baud = tail
                    .parse::<u32>()
                    .ok()
                    .filter(|&b| b > 0)
                    .ok_or_else(|| format!("{text:?}: baud rate {tail:?} is not a number"))?;
                Ok(LinkAddress::Serial {
                    path: PathBuf::from(head),
                    baud,
                })
            }
            _ => Err(usage()),
        }
    }

    /// Whether a `udpin` link listens on every interface (`0.0.0.0`, `::`).
    pub fn listens_everywhere(&self) -> bool {
        match self {
            LinkAddress::UdpIn { host, .. } => {
                host.parse::<IpAddr>().is_ok_and(|ip| ip.is_unspecified())
            }
            _ => false,
        }
    }

    /// Whether the link stays on this machine (loopback), so nothing on the network can
    /// reach it.
    pub fn is_local(&self) -> bool {
        match self {
            LinkAddress::UdpIn { host, .. }
            | LinkAddress::UdpOut { host, .. }
            | LinkAddress::TcpOut { host, .. } => host
                .parse::<IpAddr>()
                .map(|ip| ip.is_loopback())
                .unwrap_or(host == "localhost" || host == "lo"),
            LinkAddress::Serial { .. } => false,
        }
    }
}

impl fmt::Display for LinkAddress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkAddress::UdpIn { host, port } => write!(f, "udpin:{host}:{port}"),
            LinkAddress::UdpOut { host, port } => write!(f, "udpout:{host}:{port}"),
            LinkAddress::TcpOut { host, port } => write!(f, "tcpout:{host}:{port}"),
            LinkAddress::Serial { path, baud } => write!(f, "serial:{}:{baud}", path.display()),
        }
    }
}

/// Resolves `host` (an IP, a host name, or for `udpin` an interface name) and `port`.
pub fn resolve(host: &str, port: u16, interfaces_too: bool) -> Result<SocketAddr, String> {
    if let Ok(ip) = host.parse::<IpAddr>() {
        return Ok(SocketAddr::new(ip, port));
    }
    if interfaces_too && let Some(ip) = interface_ipv4(host) {
        return Ok(SocketAddr::new(IpAddr::V4(ip), port));
    }
    (host, port)
        .to_socket_addrs()
        .map_err(|e| format!("{host}: {e}"))?
        .next()
        .ok_or_else(|| format!("{host}: no address (not an interface, nor a host name)"))
}

/// The first IPv4 address of the network interface `name`, if it has one.
fn interface_ipv4(name: &str) -> Option<std::net::Ipv4Addr> {
    let mut list: *mut libc::ifaddrs = std::ptr::null_mut();
    // SAFETY: getifaddrs fills `list` with a linked list freed below by freeifaddrs.
    if unsafe { libc::getifaddrs(&mut list) } != 0 {
        return None;
    }
    let mut found = None;
    let mut at = list;
    while !at.is_null() {
        // SAFETY: `at` is a node of the list getifaddrs returned; its name is a C string and
        // its address, when not null, a sockaddr of the family it states.
        let entry = unsafe { &*at };
        let is_name = unsafe { std::ffi::CStr::from_ptr(entry.ifa_name) }
            .to_str()
            .is_ok_and(|n| n == name);
        if is_name && !entry.ifa_addr.is_null() {
            let addr = unsafe { &*entry.ifa_addr };
            if i32::from(addr.sa_family) == libc::AF_INET {
                let v4 = unsafe { &*entry.ifa_addr.cast::<libc::sockaddr_in>() };
                found = Some(std::net::Ipv4Addr::from(u32::from_be(v4.sin_addr.s_addr)));
                break;
            }
        }
        at = entry.ifa_next;
    }
    // SAFETY: the list came from getifaddrs and is freed once.
    unsafe { libc::freeifaddrs(list) };
    found
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_strings_parse_and_print_back() {
        for text in [
            "udpin:127.0.0.1:14550",
            "udpin:wlan0:14550",
            "udpout:10.0.0.5:14550",
            "tcpout:127.0.0.1:5760",
            "serial:/dev/ttyUSB0:57600",
        ] {
            assert_eq!(LinkAddress::parse(text).unwrap().to_string(), text);
        }
        assert!(
            LinkAddress::parse("udpin:0.0.0.0:14550")
                .unwrap()
                .listens_everywhere()
        );
        assert!(LinkAddress::parse("udpout:127.0.0.1:1").unwrap().is_local());
        assert!(!LinkAddress::parse("udpin:wlan0:1").unwrap().is_local());
        for bad in [
            "tcp:1.2.3.4:5760",
            "udpin:14550",
            "udpin::14550",
            "udpin:x:99999",
            "serial:/dev/x:fast",
        ] {
            assert!(LinkAddress::parse(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn loopback_resolves_by_name_and_by_address() {
        assert_eq!(
            resolve("lo", 5, true).unwrap(),
            "127.0.0.1:5".parse().unwrap()
        );
        assert_eq!(
            resolve("127.0.0.1", 5, false).unwrap(),
            "127.0.0.1:5".parse().unwrap()
        );
        assert!(resolve("no-such-interface-or-host.invalid", 5, true).is_err());
    }
}
