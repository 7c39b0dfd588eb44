//! What a user sees of a goal, end to end: `serp-sim` on the corridor, `serpd run` against
//! it, and `serpd goal … --wait` as a user runs it. A goal off the map, in a wall, or before
//! any perception is refused with the reason and a non-zero exit code; a reachable one exits
//! 0; a perception feed that goes silent (or loses its pose) stops the goal and is told again
//! and again until it comes back.
//!
//! The second test is the perception feed itself: the simulator sends none, the test sends
//! SRPF frames from the source serpd believes.

use serde_json::Value;
use serp_core::kinematics::Pose;
use serp_hal::perception::Perception;
use serp_tests::JsonChild;
use serp_tests::rig::ONE_AT_A_TIME;
use serp_tests::serpd::{Setup, Sil};
use std::net::UdpSocket;
use std::process::{Child, Output};
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::{Duration, Instant};

/// Exit codes of `serpd goal --wait` (daemon/src/nav_wait.rs).
const EXIT_REFUSED: i32 = 3;
const EXIT_NO_PERCEPTION: i32 = 5;

/// `serp-sim` and `serpd run` of one test; serpd is killed when this goes.
struct Run {
    sil: Sil,
    _sim: JsonChild,
    daemon: Child,
}

impl Drop for Run {
    fn drop(&mut self) {
        let _ = self.daemon.kill();
        let _ = self.daemon.wait();
    }
}

impl Run {
    /// The simulator (with its perception feed if `feed`) and an armed serpd, once serpd
    /// answers on its control socket.
    fn start(feed: bool) -> Run {
        let sil = Sil::prepare(&Setup {
            armed: true,
            ..Setup::default()
        });
        let sim = if feed {
            sil.simulator()
        } else {
            sil.simulator_without_feed()
        };
        let sim = JsonChild::spawn(sim);
        let daemon = sil.daemon().spawn().expect("spawn serpd");
        let run = Run {
            sil,
            _sim: sim,
            daemon,
        };
        run.sil.until(30.0, "serpd answers", |_| Some(()));
        run
    }

    /// `serpd goal X Y --wait --timeout 60`: its output and how long it took [s].
    fn goal_wait(&self, x: f64, y: f64) -> (Output, f64) {
        let began = Instant::now();
        let (x, y) = (x.to_string(), y.to_string());
        let out = self
            .sil
            .cli(&["goal", &x, &y, "--wait", "--timeout", "60"])
            .output()
            .expect("run serpd goal");
        (out, began.elapsed().as_secs_f64())
    }

    /// Starts `serpd goal 10 0 --wait`, waits until the goal is driven, then switches the
    /// test's feed to `then`; the waiter's output.
    fn drive_then(&self, mode: &AtomicU8, then: u8) -> Output {
        let waiter = self
            .sil
            .cli(&["goal", "10", "0", "--wait", "--timeout", "60"])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .expect("spawn serpd goal --wait");
        self.sil.until(10.0, "driving", |s| {
            (s["nav"]["state"] == "driving").then_some(())
        });
        mode.store(then, Ordering::SeqCst);
        waiter.wait_with_output().expect("serpd goal --wait")
    }

    /// How many of the last events' texts contain `text`.
    fn events_with(&self, status: &Value, text: &str) -> usize {
        status["events"].as_array().map_or(0, |e| {
            e.iter().filter(|e| contains(&e["text"], text)).count()
        })
    }
}

fn contains(v: &Value, text: &str) -> bool {
    v.as_str().is_some_and(|s| s.contains(text))
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The record `--wait` printed on stdout.
fn record(out: &Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or(Value::Null)
}

#[test]
fn unreachable_goals_are_refused_with_their_reason_and_a_reachable_one_is_reached() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let run = Run::start(true);
    run.sil.until(30.0, "localised", |s| {
        (s["status"]["localised"] == true).then_some(())
    });

    let (out, took) = run.goal_wait(100.0, 0.0);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(EXIT_REFUSED), "{err}");
    assert!(err.contains("refused: off the map"), "{err}");
    // Generous: a refusal comes with the first plan; this guards against a wait that only
    // ends at its time limit.
    assert!(took < 10.0, "the refusal took {took:.1} s");
    let nav = &run.sil.status()["nav"];
    assert_eq!(
        (nav["state"].as_str(), nav["reason"].as_str()),
        (Some("refused"), Some("off the map")),
        "{nav}"
    );
    assert_eq!(nav["goal"]["x"], 100.0, "{nav}");
    assert_eq!(
        record(&out)["id"],
        nav["id"],
        "--wait printed its goal's record"
    );

    // Inside the corridor's wall at y = 1.2 m, 4 m ahead: the lidar sees it from the start.
    let (out, _) = run.goal_wait(5.0, 1.2);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(EXIT_REFUSED), "{err}");
    assert!(err.contains("in an obstacle or too near one"), "{err}");
    let status = run.sil.status();
    assert_eq!(status["nav"]["state"], "refused", "{status}");
    assert_eq!(
        status["status"]["mode"], "Hold",
        "a refused goal leaves nothing to drive"
    );
    assert!(
        run.events_with(&status, "refused: in an obstacle") >= 1,
        "the refusal is an event (STATUSTEXT): {status}"
    );

    let (out, took) = run.goal_wait(4.0, 0.0);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(0), "{err}");
    assert!(err.contains("reached"), "{err}");
    assert_eq!(record(&out)["state"], "reached");
    assert_eq!(run.sil.status()["nav"]["state"], "reached");
    println!("3 m along the corridor: reached, --wait returned after {took:.1} s");
}

/// What the test's perception feed sends.
const OFF: u8 = 0;
const WITH_POSE: u8 = 1;
const WITHOUT_POSE: u8 = 2;

/// Sends SRPF frames at 10 Hz from `from` to `to` as `mode` says, for good (a thread).
fn feeder(from: UdpSocket, to: std::net::SocketAddr, mode: Arc<AtomicU8>) {
    std::thread::spawn(move || {
        let mut bytes = Vec::new();
        for seq in 1.. {
            let pose = match mode.load(Ordering::SeqCst) {
                OFF => None,
                WITH_POSE => Some(Some(Pose::new(1.0, 0.0, 0.0))),
                _ => Some(None),
            };
            if let Some(pose) = pose {
                let frame = Perception {
                    seq,
                    pose,
                    ..Perception::default()
                };
                bytes.clear();
                frame.encode(&mut bytes).expect("encode a frame");
                let _ = from.send_to(&bytes, to);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    });
}

#[test]
fn without_perception_goals_are_refused_stopped_and_the_silence_is_told_until_it_ends() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let run = Run::start(false);
    let (from, to) = run.sil.feed_ends();
    let mode = Arc::new(AtomicU8::new(OFF));
    feeder(
        UdpSocket::bind(from).expect("bind the feed's source"),
        to,
        mode.clone(),
    );

    // No perception yet: a goal is refused at once, and the silence is told every 5 s.
    let (out, took) = run.goal_wait(4.0, 0.0);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(EXIT_REFUSED), "{err}");
    assert!(err.contains("not localised"), "{err}");
    assert!(took < 10.0, "{took:.1} s");
    run.sil.until(15.0, "two warnings of the silence", |s| {
        (run.events_with(s, "no perception yet: goals refused") >= 2).then_some(())
    });

    // Perception comes: said once; a goal is taken and driven.
    mode.store(WITH_POSE, Ordering::SeqCst);
    run.sil.until(5.0, "perception back", |s| {
        (run.events_with(s, "perception back after") == 1 && s["status"]["localised"] == true)
            .then_some(())
    });
    // Frames without a pose: the goal stops, no pose.
    let out = run.drive_then(&mode, WITHOUT_POSE);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(EXIT_NO_PERCEPTION), "{err}");
    assert!(err.contains("no_pose: perception without a pose"), "{err}");

    // With a pose again, then silence: the goal stops, no perception, and it is told.
    mode.store(WITH_POSE, Ordering::SeqCst);
    run.sil.until(5.0, "localised again", |s| {
        (s["status"]["localised"] == true).then_some(())
    });
    let out = run.drive_then(&mode, OFF);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(EXIT_NO_PERCEPTION), "{err}");
    assert!(
        err.contains("no_perception: perception feed silent"),
        "{err}"
    );
    let status = run.sil.until(5.0, "the silence told", |s| {
        (run.events_with(s, "no perception for") >= 1).then(|| s.clone())
    });
    assert_eq!(status["nav"]["state"], "no_perception", "{status}");
    assert_eq!(status["status"]["mode"], "Hold", "{status}");
}
