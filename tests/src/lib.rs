//! Harness for the cross-process tests: builds and spawns the project's binaries, reads their
//! JSON output, picks free loopback ports, and drives a base.

use serp_core::kinematics::Control;
use serp_hal::base::{Base, Health};
use std::io::{BufRead, BufReader, Write};
use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

pub mod demo;
pub mod flood;
pub mod pty;
pub mod rig;
pub mod serpd;

/// Path of a workspace binary: `$SERP_<NAME>_BIN` if set (prebuilt, e.g. inside the VM,
/// where cargo cannot run), else built now with the same profile as this test.
pub fn binary(package: &str, name: &str) -> PathBuf {
    artefact(package, "--bin", name, "")
}

/// Path of a workspace example, like [`binary`].
pub fn example(package: &str, name: &str) -> PathBuf {
    artefact(package, "--example", name, "examples")
}

fn artefact(package: &str, kind: &str, name: &str, subdir: &str) -> PathBuf {
    let var = format!("SERP_{}_BIN", name.to_uppercase().replace('-', "_"));
    if let Ok(path) = std::env::var(&var) {
        return PathBuf::from(path);
    }
    let release = !cfg!(debug_assertions);
    let mut cargo = Command::new(env!("CARGO"));
    cargo
        .current_dir(repo())
        .args(["build", "-q", "-p", package, kind, name]);
    if release {
        cargo.arg("--release");
    }
    let status = cargo.status().expect("run cargo build");
    assert!(
        status.success(),
        "cargo build -p {package} {kind} {name} failed"
    );
    let profile = if release { "release" } else { "debug" };
    target_dir().join(profile).join(subdir).join(name)
}

/// Cargo's target directory: `$CARGO_TARGET_DIR`, else `target/` in the repository.
pub fn target_dir() -> PathBuf {
    std::env::var("CARGO_TARGET_DIR").map_or(repo().join("target"), PathBuf::from)
}

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// `n` distinct free UDP ports on 127.0.0.1.
pub fn free_udp_ports(n: usize) -> Vec<u16> {
    let sockets: Vec<_> = (0..n)
        .map(|_| UdpSocket::bind("127.0.0.1:0").expect("bind an ephemeral port"))
        .collect();
    sockets
        .iter()
        .map(|s| s.local_addr().expect("local addr").port())
        .collect()
}

/// How often [`spawn_on_free_ports`] tries before giving up.
const SPAWN_ATTEMPTS: usize = 3;

/// Spawns the child that `command` makes for `n` free UDP ports and waits up to `limit` for
/// its first stdout line. A child that exits first — one of its ports was taken between
/// picking and binding; its stderr says so — is tried again on new ports, three times at
/// most. Returns the child, its ports and its first line.
pub fn spawn_on_free_ports(
    n: usize,
    limit: Duration,
    command: impl Fn(&[u16]) -> Command,
) -> (JsonChild, Vec<u16>, serde_json::Value) {
    for _ in 0..SPAWN_ATTEMPTS {
        let ports = free_udp_ports(n);
        let child = JsonChild::spawn(command(&ports));
        if let Some((_, first)) = child.wait_for(limit, |_| true) {
            return (child, ports, first);
        }
    }
    panic!("the child printed nothing in {SPAWN_ATTEMPTS} attempts on free ports");
}

/// A child process whose stdout lines are JSON values, read on a thread.
pub struct JsonChild {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: mpsc::Receiver<(Instant, serde_json::Value)>,
}

impl JsonChild {
    /// Spawns `command` with piped stdin/stdout; stderr is inherited (logs show in the test).
    pub fn spawn(mut command: Command) -> Self {
        command.stdin(Stdio::piped()).stdout(Stdio::piped());
        let mut child = command.spawn().expect("spawn child process");
        let stdout = child.stdout.take().expect("piped stdout");
        let stdin = child.stdin.take();
        let (tx, rx) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Ok(v) = serde_json::from_str(&line)
                    && tx.send((Instant::now(), v)).is_err()
                {
                    return;
                }
            }
        });
        JsonChild {
            child,
            stdin,
            lines: rx,
        }
    }

    /// Writes one command line to the child's stdin.
    pub fn say(&mut self, line: &str) {
        let stdin = self.stdin.as_mut().expect("stdin open");
        writeln!(stdin, "{line}").expect("write to child stdin");
        stdin.flush().expect("flush child stdin");
    }

    /// The first line (with its arrival time) satisfying `want` within `limit`.
    pub fn wait_for(
        &self,
        limit: Duration,
        mut want: impl FnMut(&serde_json::Value) -> bool,
    ) -> Option<(Instant, serde_json::Value)> {
        let deadline = Instant::now() + limit;
        while let Some(left) = deadline.checked_duration_since(Instant::now()) {
            match self.lines.recv_timeout(left) {
                Ok((at, v)) if want(&v) => return Some((at, v)),
                Ok(_) => {}
                Err(_) => return None,
            }
        }
        None
    }

    /// The child's process id (to signal it).
    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// The most recent line received so far (drains the queue).
    pub fn latest(&self) -> Option<serde_json::Value> {
        self.lines.try_iter().last().map(|(_, v)| v)
    }
}

impl Drop for JsonChild {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A child process killed and reaped when dropped, so a test that fails half-way leaves no
/// daemon running behind it.
pub struct KillOnDrop(pub std::process::Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A number field of a JSON line; NaN if it is missing or not a number.
pub fn field(v: &serde_json::Value, key: &str) -> f64 {
    v[key].as_f64().unwrap_or(f64::NAN)
}

/// Waits until `base`'s health is `want`; fails the test after `limit`.
pub async fn wait_health(base: &impl Base, want: Health, limit: Duration) {
    let mut h = base.health();
    let reached = tokio::time::timeout(limit, h.wait_for(|h| *h == want)).await;
    assert!(
        reached.is_ok(),
        "health never became {want:?}: {:?}",
        *base.health().borrow()
    );
}

/// Commands `setpoint` to `base` every 20 ms for `seconds` [s].
pub async fn drive(base: &impl Base, setpoint: Control, seconds: f64) {
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    while Instant::now() < end {
        base.command(setpoint).expect("base accepts commands");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
}
