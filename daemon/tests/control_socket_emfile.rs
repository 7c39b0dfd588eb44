//! The control socket outlives a process out of file descriptors (EMFILE): `accept` fails,
//! the server backs off and tries again, logging at most once a second with a count, and the
//! connection that waited is served once descriptors are free again.
//!
//! In process, on purpose alone in its test binary: it lowers this process's
//! `RLIMIT_NOFILE` and fills the descriptor table, which would break any test running beside
//! it. Cargo runs each file of `tests/` as a process of its own, so nothing else sees it.

use serp_core::params::PlannerParams;
use serp_hal::base::Health;
use serpd::control_socket::{self, Request};
use serpd::events::Events;
use serpd::state::Shared;
use std::fs::File;
use std::io::{self, Write};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::watch;
use tokio::time::{Instant, sleep};

/// The log, as text lines.
#[derive(Clone, Default)]
struct Log(Arc<Mutex<Vec<u8>>>);

impl Write for Log {
    fn write(&mut self, bytes: &[u8]) -> io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(bytes);
        Ok(bytes.len())
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

impl Log {
    fn lines_with(&self, words: &str) -> usize {
        let text = String::from_utf8_lossy(&self.0.lock().unwrap()).into_owned();
        text.lines().filter(|l| l.contains(words)).count()
    }
}

/// Opens /dev/null until the process is out of descriptors; returns them all.
fn exhaust_descriptors() -> Vec<File> {
    let mut held = Vec::new();
    loop {
        match File::open("/dev/null") {
            Ok(f) => held.push(f),
            Err(e) if e.raw_os_error() == Some(libc::EMFILE) => return held,
            Err(e) => panic!("open /dev/null: {e}"),
        }
        assert!(held.len() < 10_000, "the descriptor limit did not hold");
    }
}

/// Lowers this process's soft descriptor limit to `n`.
fn limit_descriptors(n: libc::rlim_t) {
    let mut limit = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: getrlimit/setrlimit read and write the struct passed, nothing else.
    unsafe {
        assert_eq!(libc::getrlimit(libc::RLIMIT_NOFILE, &mut limit), 0);
        limit.rlim_cur = n.min(limit.rlim_max);
        assert_eq!(libc::setrlimit(libc::RLIMIT_NOFILE, &limit), 0);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn out_of_descriptors_the_control_socket_backs_off_logs_and_serves_again() {
    let log = Log::default();
    let writer = log.clone();
    tracing_subscriber::fmt()
        .with_writer(move || writer.clone())
        .with_ansi(false)
        .init();
    limit_descriptors(256);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("serpd.sock");
    let listener = control_socket::bind(&path).await.unwrap();
    let (events, _rx) = Events::new(4);
    let params = PlannerParams::default();
    let shared = Arc::new(Shared::new("r".into(), 0, params, false, events));
    let health = watch::channel(Health::Ready).1;
    let server = tokio::spawn(control_socket::serve(listener, shared, health));
    let before = control_socket::request(&path, &Request::Status)
        .await
        .unwrap();
    assert_eq!(before["robot_id"], "r");

    // Out of descriptors but one, which the client's socket takes at once (connected in the
    // listener's backlog); the server's accept then has none and fails. The server closes
    // its side of the first connection when it sees the client's end, freeing a descriptor
    // some time later: take such late ones too until none has come for 300 ms.
    let mut held = exhaust_descriptors();
    loop {
        sleep(Duration::from_millis(300)).await;
        let late = exhaust_descriptors();
        if late.is_empty() {
            break;
        }
        held.extend(late);
    }
    held.pop();
    let mut client = std::os::unix::net::UnixStream::connect(&path).expect("the freed descriptor");
    client.write_all(b"{\"cmd\":\"status\"}\n").unwrap();
    client.set_nonblocking(true).unwrap();
    let starved = Instant::now();
    sleep(Duration::from_millis(1500)).await;
    assert!(!server.is_finished(), "an accept error ended the server");
    let mut byte = [0u8; 1];
    let early = std::io::Read::read(&mut client, &mut byte);
    assert!(
        matches!(&early, Err(e) if e.kind() == io::ErrorKind::WouldBlock),
        "answered without a descriptor to accept on: {early:?}"
    );
    let logged = log.lines_with("control socket: accept failed");
    // ~15 failures in 1.5 s (one every 100 ms), logged once a second with their count.
    let seconds = starved.elapsed().as_secs_f64();
    assert!(
        (1..=seconds.ceil() as usize + 1).contains(&logged),
        "{logged} log lines in {seconds:.1} s"
    );
    assert!(log.lines_with("Too many open files") >= 1);
    assert!(log.lines_with("failures=") >= 1);

    drop(held);
    client.set_nonblocking(false).unwrap();
    client
        .set_read_timeout(Some(Duration::from_secs(5)))
        .unwrap();
    let reply = tokio::task::spawn_blocking(move || {
        let mut line = String::new();
        std::io::BufRead::read_line(&mut std::io::BufReader::new(client), &mut line).map(|_| line)
    })
    .await
    .unwrap()
    .expect("served once descriptors are free");
    let reply: serde_json::Value = serde_json::from_str(&reply).unwrap();
    assert_eq!(reply["robot_id"], "r");
    assert!(!server.is_finished());
}
