//! Raw HTTP/1.1 over `std::net`, so tests can send malformed, partial and slow requests
//! exactly as they are, and read replies as they come off the wire.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpStream};
use std::time::Duration;

use serp_gcot_api::{ApiError, ErrorBody, PlanResponse};

/// How long a test waits for anything before it calls the service hung.
pub const HANG: Duration = Duration::from_secs(30);

/// An HTTP reply as it came off the wire.
#[derive(Debug)]
pub struct Reply {
    pub status: u16,
    pub headers: Vec<(String, String)>,
    pub body: Vec<u8>,
}

impl Reply {
    pub fn header(&self, name: &str) -> Option<&str> {
        self.headers
            .iter()
            .find(|(key, _)| key.eq_ignore_ascii_case(name))
            .map(|(_, value)| value.as_str())
    }

    /// The body as an error reply; panics unless it is one, served as JSON.
    pub fn error(&self) -> ApiError {
        assert_eq!(
            self.header("content-type"),
            Some("application/json"),
            "{self:?}"
        );
        let body: ErrorBody = serde_json::from_slice(&self.body)
            .unwrap_or_else(|e| panic!("not an ErrorBody ({e}): {self:?}"));
        body.error
    }

    pub fn plan(&self) -> PlanResponse {
        assert_eq!(self.status, 200, "{self:?}");
        assert_eq!(self.header("content-type"), Some("application/json"));
        serde_json::from_slice(&self.body).unwrap()
    }
}

/// Sends `head` (request line and headers, no blank line) and `body` on a new
/// connection, and reads the reply until the server closes it.
pub fn exchange(address: SocketAddr, head: &str, body: &[u8]) -> Reply {
    let mut stream = TcpStream::connect(address).unwrap();
    stream.set_read_timeout(Some(HANG)).unwrap();
    let mut request =
        format!("{head}\r\nHost: {address}\r\nConnection: close\r\n\r\n").into_bytes();
    request.extend_from_slice(body);
    stream.write_all(&request).unwrap();
    read_to_close(&mut stream)
}

/// Reads a reply until the server closes the connection.
pub fn read_to_close(stream: &mut TcpStream) -> Reply {
    let mut raw = Vec::new();
    stream.read_to_end(&mut raw).unwrap();
    parse_reply(&raw)
}

/// Reads the head of a reply (status line and headers, with the blank line), leaving
/// its body unread.
pub fn read_head(stream: &mut TcpStream) -> Vec<u8> {
    let mut raw = Vec::new();
    let mut byte = [0u8];
    while !raw.ends_with(b"\r\n\r\n") {
        let read = stream.read(&mut byte).unwrap();
        assert_eq!(
            read,
            1,
            "closed in a reply's head: {:?}",
            String::from_utf8_lossy(&raw)
        );
        raw.push(byte[0]);
    }
    raw
}

/// Reads one reply (headers, then `Content-Length` bytes of body) from `stream`, leaving
/// the connection open.
pub fn read_reply(stream: &mut TcpStream) -> Reply {
    let mut reply = parse_head(&read_head(stream));
    let length: usize = reply.header("content-length").unwrap().parse().unwrap();
    reply.body = vec![0; length];
    stream.read_exact(&mut reply.body).unwrap();
    reply
}

/// Whether the server has closed `stream` (end of stream or reset), waiting up to
/// `wait` for it; panics on data.
pub fn closed_within(stream: &mut TcpStream, wait: Duration) -> bool {
    stream.set_read_timeout(Some(wait)).unwrap();
    let mut buffer = [0u8; 64];
    match stream.read(&mut buffer) {
        Ok(0) => true,
        Ok(read) => panic!(
            "unexpected data {:?}",
            String::from_utf8_lossy(&buffer[..read])
        ),
        Err(e) if e.kind() == ErrorKind::ConnectionReset => true,
        Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => false,
        Err(e) => panic!("reading: {e}"),
    }
}

/// Parses a whole reply: status line, headers and the rest as the body (which must match
/// a `Content-Length`).
pub fn parse_reply(raw: &[u8]) -> Reply {
    let split = raw
        .windows(4)
        .position(|window| window == b"\r\n\r\n")
        .unwrap_or_else(|| panic!("no end of headers in {:?}", String::from_utf8_lossy(raw)));
    let mut reply = parse_head(&raw[..split]);
    reply.body = raw[split + 4..].to_vec();
    if let Some(length) = reply.header("content-length") {
        assert_eq!(
            length.parse::<usize>().unwrap(),
            reply.body.len(),
            "{reply:?}"
        );
    }
    reply
}

/// The status and headers of a reply's head (without the blank line); no body yet.
fn parse_head(head: &[u8]) -> Reply {
    let head = std::str::from_utf8(head).unwrap();
    let mut lines = head.trim_end().split("\r\n");
    let status = lines
        .next()
        .unwrap()
        .split(' ')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let headers: Vec<(String, String)> = lines
        .map(|line| {
            let (name, value) = line.split_once(':').unwrap();
            (name.trim().to_string(), value.trim().to_string())
        })
        .collect();
    Reply {
        status,
        headers,
        body: Vec::new(),
    }
}
