//! One SIL run as three processes — `serp-sim`, `serpd run` and a pymavlink ground station
//! (`tests/gcs/gcs.py`) — and the checks the cross-process tests make on it. The vehicle's
//! ground truth comes from the simulator's stdout, never from the daemon.

use crate::serpd::{Setup, Sil};
use crate::{JsonChild, repo};
use serde_json::{Value, json};
use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// Runs share this lock: each runs a real-time simulator and daemon, and the 2-core CI
/// machine should not run two at once.
pub static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// The three processes of one run.
pub struct Rig {
    /// `serp-sim`, printing ground truth.
    pub sim: JsonChild,
    /// `serpd run`.
    pub daemon: std::process::Child,
    /// The pymavlink ground station (`tests/gcs/gcs.py`).
    pub gcs: JsonChild,
    /// The run's files and ports.
    pub sil: Sil,
    /// How long to wait for an answer (COMMAND_ACK, target echo) [s]: longer inside the VM,
    /// whose CPU is emulated.
    pub patience: f64,
}

impl Rig {
    /// Starts the simulator, the ground station and serpd for `setup`, and waits for serpd's
    /// first heartbeat.
    pub fn start(setup: Setup) -> Rig {
        let sil = Sil::prepare(&setup);
        let sim = JsonChild::spawn(sil.simulator());
        let mut gcs = Command::new("python3");
        gcs.arg(repo().join("tests/gcs/gcs.py"))
            .arg(sil.operator_port.to_string())
            .arg(if sil.listen { "out" } else { "in" })
            .args(setup.gcs_key.as_deref());
        let gcs = JsonChild::spawn(gcs);
        assert!(
            gcs.wait_for(Duration::from_secs(60), |v| v["ready"] == true)
                .is_some(),
            "the pymavlink ground station did not start (pip install -r scripts/requirements-test.txt)"
        );
        let daemon = sil.daemon().spawn().expect("spawn serpd");
        let patience = if setup.bus.is_some() { 5.0 } else { 1.0 };
        let mut rig = Rig {
            sim,
            daemon,
            gcs,
            sil,
            patience,
        };
        let hb = rig.ask(json!({"op": "wait_heartbeat", "timeout": 30.0}));
        assert_eq!(hb["ok"], true, "no heartbeat from serpd: {hb}");
        rig.wait_localised(30.0);
        rig
    }

    /// Waits until serpd is localised (it refuses goals before); fails after `limit` [s].
    pub fn wait_localised(&self, limit: f64) {
        self.sil.until(limit, "serpd localised", |s| {
            (s["status"]["localised"] == true).then_some(())
        });
    }

    /// Sends one command to the ground station and returns its reply.
    pub fn ask(&mut self, request: Value) -> Value {
        let op = request["op"].clone();
        self.gcs.say(&request.to_string());
        let (_, reply) = self
            .gcs
            .wait_for(Duration::from_secs(30), |v| v["reply"] == op)
            .unwrap_or_else(|| panic!("no reply from the ground station to {request}"));
        assert!(reply.get("error").is_none(), "{request} → {reply}");
        reply
    }

    /// A COMMAND_LONG from the ground station; its reply (`result`, `rtt_ms`).
    pub fn command(&mut self, cmd: u32, p1: f64, p2: f64) -> Value {
        let timeout = self.patience;
        self.ask(json!({"op": "command", "cmd": cmd, "p1": p1, "p2": p2, "timeout": timeout}))
    }

    /// A LOCAL_NED goal (world x, y) from the ground station; whether it was echoed.
    pub fn goal(&mut self, x: f64, y: f64) -> bool {
        // LOCAL_NED: north = x, east = −y.
        let timeout = self.patience;
        self.ask(json!({"op": "goal", "x": x, "y": -y, "timeout": timeout}))["echoed"] == true
    }

    /// Waits for a STATUSTEXT containing `contains`; fails with every text seen so far.
    /// Long waits are asked in slices shorter than [`Rig::ask`]'s reply timeout.
    pub fn expect_text(&mut self, contains: &str, timeout: f64) {
        let end = Instant::now() + Duration::from_secs_f64(timeout);
        loop {
            let left = end.saturating_duration_since(Instant::now()).as_secs_f64();
            let slice = left.min(20.0);
            let reply =
                self.ask(json!({"op": "wait_text", "contains": contains, "timeout": slice}));
            if reply["found"] == true {
                return;
            }
            assert!(
                slice < left,
                "no STATUSTEXT with {contains:?} within {timeout} s: {reply}"
            );
        }
    }

    /// The next ground-truth line satisfying `want` within `limit`.
    pub fn truth(&self, limit: f64, want: impl FnMut(&Value) -> bool) -> Option<(Instant, Value)> {
        self.sim.wait_for(Duration::from_secs_f64(limit), want)
    }

    /// The most recent ground-truth line (skipping those not read yet).
    pub fn latest(&self) -> Value {
        self.sim.latest().unwrap_or_else(|| self.now())
    }

    /// The next ground-truth line.
    pub fn now(&self) -> Value {
        self.truth(1.0, |_| true)
            .expect("the simulator prints ground truth")
            .1
    }
}

impl Drop for Rig {
    fn drop(&mut self) {
        let _ = self.daemon.kill();
        let _ = self.daemon.wait();
    }
}

/// x [m] of a ground-truth line.
pub fn x(v: &Value) -> f64 {
    v["pose"][0].as_f64().unwrap_or(f64::NAN)
}

/// Speed [m/s] of a ground-truth line.
pub fn speed(v: &Value) -> f64 {
    v["speed"].as_f64().unwrap_or(f64::NAN)
}

/// Waits until the vehicle moves faster than `v` [m/s]; returns that line.
pub fn moving(rig: &Rig, v: f64, limit: f64) -> Value {
    rig.truth(limit, |s| speed(s) > v)
        .unwrap_or_else(|| panic!("the vehicle never exceeded {v} m/s: {}", rig.now()))
        .1
}

/// Asserts that the vehicle stays where it is for `seconds`.
pub fn stays_stopped(rig: &Rig, seconds: f64, why: &str) {
    let start = rig.now();
    let end = Instant::now() + Duration::from_secs_f64(seconds);
    while Instant::now() < end {
        let s = rig.now();
        assert!(
            speed(&s).abs() < 1e-3 && (x(&s) - x(&start)).abs() < 0.02,
            "{why}: the vehicle moved: {s}"
        );
    }
}

impl Rig {
    /// The simulator's process id.
    pub fn sim_pid(&self) -> u32 {
        self.sim.id()
    }
}
