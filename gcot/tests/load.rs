//! The GCOT service under hostile or broken clients, over real TCP: half-open
//! connections by the thousand, stalled and dribbled bodies, silent and idle connections.
//!
//! The time limits here are short (300 ms) or long (60 s) so that what a test sees can
//! only come from the mechanism under test. The upper bounds ([`PROMPT`]) are generous:
//! they catch a timer that never fires or a client left waiting for a timeout instead of
//! an eviction, not slowness.

mod common;

use std::io::Write;
use std::net::{SocketAddr, TcpStream};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::Running;
use common::wire::{HANG, Reply, closed_within, exchange, read_reply, read_to_close};
use serp_gcot::{PlanHandler, ServiceSettings};
use serp_gcot_api::{
    ApiError, ErrorCode, HEALTH_PATH, Health, PLAN_PATH, PlanRequest, PlanResponse,
};

/// Half-open connections held in the slowloris test.
const HALF_OPEN: usize = 1100;
/// A time limit a test must not reach.
const LONG: Duration = Duration::from_secs(60);
/// A time limit a test waits out.
const SHORT: Duration = Duration::from_millis(300);
/// The most a reply or a close may take beyond what the service was asked to wait.
const PROMPT: Duration = Duration::from_secs(5);

/// A planner that only reports health: nothing here gets as far as planning.
struct HealthOnly;

impl PlanHandler for HealthOnly {
    fn plan(&self, _: PlanRequest) -> Result<PlanResponse, ApiError> {
        Err(ApiError::new(
            ErrorCode::NotPlannable,
            "this service plans nothing",
        ))
    }

    fn health(&self) -> Health {
        Health {
            status: "ok".into(),
            scene: "load".into(),
            nodes: 0,
            embedder: "none".into(),
            reasoner: "none".into(),
        }
    }
}

fn start(settings: ServiceSettings) -> Running {
    Running::start(Arc::new(HealthOnly), settings)
}

fn health(address: SocketAddr) -> Reply {
    exchange(address, &format!("GET {HEALTH_PATH} HTTP/1.1"), b"")
}

/// Raises this process's soft limit of open files to its hard limit; the limit now.
fn raise_open_file_limit() -> usize {
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `limit` is a valid rlimit for getrlimit to fill and setrlimit to read.
    unsafe {
        assert_eq!(libc::getrlimit(libc::RLIMIT_NOFILE, &mut limit), 0);
        if limit.rlim_cur < limit.rlim_max {
            limit.rlim_cur = limit.rlim_max;
            assert_eq!(libc::setrlimit(libc::RLIMIT_NOFILE, &limit), 0);
        }
    }
    usize::try_from(limit.rlim_cur).unwrap_or(usize::MAX)
}

/// Connections that sent nothing and connections that sent part of a request's headers,
/// alternately.
fn half_open(address: SocketAddr, count: usize) -> Vec<TcpStream> {
    (0..count)
        .map(|i| {
            let mut stream = TcpStream::connect(address).unwrap();
            if i % 2 == 1 {
                let partial = format!("POST {PLAN_PATH} HTTP/1.1\r\nHost: {address}\r\nContent-Ty");
                stream.write_all(partial.as_bytes()).unwrap();
            }
            stream
        })
        .collect()
}

#[test]
fn a_valid_client_is_answered_while_1100_half_open_connections_are_held() {
    let settings = ServiceSettings {
        // No connection times out during the test: only evictions make room.
        header_timeout: LONG,
        idle_timeout: LONG,
        ..ServiceSettings::default()
    };
    let cap = settings.max_connections;
    // Both ends of every connection are in this process, and other tests run alongside.
    let room = raise_open_file_limit().saturating_sub(cap + 256);
    let count = HALF_OPEN.min(room);
    if count < HALF_OPEN {
        eprintln!(
            "only {count} half-open connections: the open-file limit is too low for {HALF_OPEN}"
        );
    }
    let service = start(settings);
    let mut held = half_open(service.address, count);

    let asked = Instant::now();
    let reply = health(service.address);
    let took = asked.elapsed();
    assert_eq!(reply.status, 200, "{reply:?}");
    assert!(took < PROMPT, "answered after {took:?}: waited for room");

    // The cap held: the service closed all but the newest of the half-open connections.
    let mut open: Vec<&mut TcpStream> = held.iter_mut().collect();
    while open.len() > cap {
        assert!(asked.elapsed() < HANG, "{} still open", open.len());
        open.retain_mut(|stream| !closed_within(stream, Duration::from_millis(1)));
    }
    assert_eq!(health(service.address).status, 200);
    drop(held);
    assert_eq!(health(service.address).status, 200);
}

/// A connection that has sent a plan request's headers announcing `length` body bytes.
fn body_announced(address: SocketAddr, length: usize) -> TcpStream {
    let mut stream = TcpStream::connect(address).unwrap();
    stream.set_read_timeout(Some(HANG)).unwrap();
    let head = format!(
        "POST {PLAN_PATH} HTTP/1.1\r\nHost: {address}\r\nContent-Type: application/json\r\n\
         Content-Length: {length}\r\n\r\n"
    );
    stream.write_all(head.as_bytes()).unwrap();
    stream
}

/// Reads the reply and the close of a body that came too slowly: 408 within the body
/// timeout, then the connection closed.
fn assert_body_timed_out(stream: &mut TcpStream, since: Instant) {
    let reply = read_to_close(stream);
    assert_took_the_limit(since, "408");
    assert_eq!(reply.status, 408, "{reply:?}");
    let error = reply.error();
    assert_eq!(error.code, ErrorCode::RequestTimeout);
    assert!(error.message.contains("0.3 s"), "{}", error.message);
    assert_eq!(reply.header("connection"), Some("close"));
}

/// Asserts that the time limit under test ([`SHORT`]) has passed since `since`, and not
/// much more ([`PROMPT`]): what was seen came from it, without delay.
fn assert_took_the_limit(since: Instant, what: &str) {
    let took = since.elapsed();
    assert!(
        took >= SHORT && took < SHORT + PROMPT,
        "{what} after {took:?}"
    );
}

#[test]
fn a_stalled_or_dribbled_body_gets_408_within_the_body_timeout() {
    let service = start(ServiceSettings {
        body_timeout: SHORT,
        header_timeout: LONG,
        idle_timeout: LONG,
        ..ServiceSettings::default()
    });
    let body = br#"{"task":"find the cup in the kitchen, then go to bed"}"#;

    let sent = Instant::now();
    let mut stalled = body_announced(service.address, body.len());
    stalled.write_all(&body[..10]).unwrap();
    assert_body_timed_out(&mut stalled, sent);

    // One byte every 50 ms: the whole body would take 2.7 s.
    let sent = Instant::now();
    let mut dribbled = body_announced(service.address, body.len());
    let mut writer = dribbled.try_clone().unwrap();
    let dribbling = std::thread::spawn(move || {
        for byte in body {
            if writer.write_all(&[*byte]).is_err() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    });
    assert_body_timed_out(&mut dribbled, sent);
    dribbling.join().unwrap();
    assert_eq!(health(service.address).status, 200);
}

#[test]
fn a_connection_without_complete_headers_is_closed_after_the_header_timeout() {
    let service = start(ServiceSettings {
        header_timeout: SHORT,
        idle_timeout: LONG,
        ..ServiceSettings::default()
    });
    let connected = Instant::now();
    for mut stream in half_open(service.address, 2) {
        assert!(closed_within(&mut stream, HANG), "still open");
        assert_took_the_limit(connected, "closed");
    }
    assert_eq!(health(service.address).status, 200);
}

#[test]
fn an_idle_keep_alive_connection_serves_requests_until_the_idle_timeout() {
    let service = start(ServiceSettings {
        header_timeout: LONG,
        idle_timeout: SHORT,
        ..ServiceSettings::default()
    });
    let address = service.address;
    let mut stream = TcpStream::connect(address).unwrap();
    stream.set_read_timeout(Some(HANG)).unwrap();
    let request = format!("GET {HEALTH_PATH} HTTP/1.1\r\nHost: {address}\r\n\r\n");
    let mut ask = || {
        let asked = Instant::now();
        stream.write_all(request.as_bytes()).unwrap();
        assert_eq!(read_reply(&mut stream).status, 200);
        asked
    };
    ask();
    // The idle time counts from the last reply, which came after it was asked for.
    let asked = ask();
    assert!(closed_within(&mut stream, HANG), "still open");
    assert_took_the_limit(asked, "closed");
}
