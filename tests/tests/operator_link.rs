//! The operator link as a safety system, end to end: `serp-sim`, `serpd run` and ground
//! stations written by others (pymavlink in `tests/gcs/gcs.py`, MAVProxy) on real sockets.
//!
//! - a stray partial MAVLink header cannot delay a kill;
//! - a flood at the rate loopback carries does not cost a single kill;
//! - with a signing key, unsigned and replayed commands are refused, signed ones obeyed, and
//!   unsigned kills follow `accept_unsigned_kill`;
//! - a `udpin` link keeps its ground station: a stranger's datagrams neither redirect the
//!   telemetry nor feed the GCS failsafe;
//! - MAVProxy's own `guided`, `position` and `mode HOLD` commands drive and stop the robot,
//!   with MAVProxy signing;
//!   GLOBAL_POSITION_INT matches the local pose.

use serde_json::{Value, json};
use serp_mavlink::{SecretKey, key_file};
use serp_tests::flood;
use serp_tests::rig::{ONE_AT_A_TIME, Rig, moving, speed, stays_stopped, x};
use serp_tests::serpd::Setup;
use std::io::{BufRead, BufReader, Write};
use std::net::SocketAddr;
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

const ARM_DISARM: u32 = 400;
const TERMINATE: u32 = 185;
const ACCEPTED: i64 = 0;
const DENIED: i64 = 2;
/// Hunter 2.0 braking limit [m/s²] (config/sim.toml).
const MAX_ACCEL: f64 = 1.0;
/// The map origin of config/sim.toml: lat, lon [deg].
const ORIGIN: (f64, f64) = (47.397742, 8.545594);

fn lock() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

/// serpd's status over its control socket.
fn status(rig: &Rig) -> Value {
    rig.sil.status()
}

/// serpd's address as the ground station sees it.
fn serpd_address(rig: &mut Rig) -> SocketAddr {
    let reply = rig.ask(json!({"op": "address"}));
    reply["address"]
        .as_str()
        .and_then(|a| a.parse().ok())
        .unwrap_or_else(|| panic!("no serpd address: {reply}"))
}

/// Arms, drives toward (12, 0) until moving, and returns the speed reached.
fn drive(rig: &mut Rig) -> f64 {
    assert_eq!(rig.command(ARM_DISARM, 1.0, 0.0)["result"], ACCEPTED);
    assert!(rig.goal(12.0, 0.0), "goal echoed");
    speed(&moving(rig, 0.3, 20.0))
}

/// The vehicle comes to rest within its braking time (from `v0`) plus `slack` [s].
fn stops_within(rig: &Rig, v0: f64, slack: f64) {
    let limit = v0 / MAX_ACCEL + slack;
    rig.truth(limit, |s| speed(s).abs() < 1e-3)
        .unwrap_or_else(|| panic!("still moving {limit:.2} s after the kill: {}", rig.now()));
}

#[test]
fn a_stray_partial_header_does_not_delay_the_kill() {
    let _one = lock();
    let mut rig = Rig::start(Setup::default());
    let v0 = drive(&mut rig);
    // One MAVLink 2 header announcing 255 payload bytes, from the ground station's own socket.
    rig.ask(json!({"op": "raw", "hex": "fdff00"}));
    let kill = rig.command(ARM_DISARM, 0.0, 0.0);
    assert_eq!(kill["result"], ACCEPTED, "{kill}");
    let rtt = kill["rtt_ms"].as_f64().unwrap();
    assert!(rtt < 500.0, "kill acknowledged after {rtt:.0} ms");
    stops_within(&rig, v0, 0.35);
    let s = status(&rig);
    assert_eq!(s["arming"], "Latched(OperatorKill)", "{s}");
    assert!(
        s["operator_link"]["skipped_bytes"].as_u64() >= Some(3),
        "{s}"
    );
    println!(
        "kill after a stray header: ACK in {rtt:.1} ms; datagram → stop frame {} µs",
        s["kill_latency_us"]["max"]
    );
}

#[test]
fn a_flood_at_loopback_rate_does_not_cost_a_kill() {
    let _one = lock();
    let mut rig = Rig::start(Setup::default());
    let to = serpd_address(&mut rig);
    let (stop, sent) = (
        Arc::new(AtomicBool::new(false)),
        Arc::new(AtomicU64::new(0)),
    );
    let flooder = {
        let (stop, sent) = (stop.clone(), sent.clone());
        std::thread::spawn(move || flood::flood_until(to, &stop, &sent))
    };
    let started = Instant::now();
    let mut rtts = Vec::new();
    for i in 0..100 {
        std::thread::sleep(Duration::from_millis(20));
        let arm = rig.command(ARM_DISARM, 1.0, 0.0);
        assert_eq!(arm["result"], ACCEPTED, "arm {i}: {arm}");
        let kill = rig.command(ARM_DISARM, 0.0, 0.0);
        assert_eq!(kill["result"], ACCEPTED, "kill {i} under the flood: {kill}");
        rtts.push(kill["rtt_ms"].as_f64().unwrap());
    }
    let seconds = started.elapsed().as_secs_f64();
    stop.store(true, Ordering::Relaxed);
    flooder.join().unwrap();
    let s = status(&rig);
    assert_eq!(s["arming"], "Latched(OperatorKill)", "{s}");
    let link = &s["operator_link"];
    let rate = sent.load(Ordering::Relaxed) as f64 / seconds;
    rtts.sort_by(f64::total_cmp);
    println!(
        "flood {rate:.0} datagrams/s for {seconds:.1} s: 100 of 100 kills acknowledged, \
         ACK p50 {:.1} ms max {:.1} ms; datagram → stop frame {}; link {link}",
        rtts[50], rtts[99], s["kill_latency_us"]
    );
    assert!(
        link["rate_limited"].as_u64() > Some(0),
        "the flood was held to its budget: {link}"
    );
    assert!(link["stops"].as_u64() >= Some(100), "{link}");
    let max = s["kill_latency_us"]["max"].as_f64().unwrap();
    assert!(
        max < 250_000.0,
        "a kill waited {max:.0} µs for its stop frame"
    );
    // The flood's refused messages do not become a flood of STATUSTEXTs: a few a second.
    let texts = rig.ask(json!({"op": "texts"}));
    let refusals = texts["texts"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|t| t.as_str().is_some_and(|t| t.contains("refused")))
        .count();
    let allowed = 2 * (seconds.ceil() as usize + 1);
    assert!(
        refusals <= allowed,
        "{refusals} refusal texts in {seconds:.1} s: {texts}"
    );
}

/// A 0600 key file in the run's directory and the `[operator]` lines that use it.
fn key_setup(dir: &std::path::Path, key: &SecretKey, strict: bool) -> String {
    let path = dir.join("mavlink.key");
    key_file::create(&path, key, true).unwrap();
    format!(
        "signing_key = {:?}\naccept_unsigned_kill = {}\n",
        path.display().to_string(),
        !strict
    )
}

fn keyed_rig(strict: bool) -> (Rig, SecretKey) {
    let key = SecretKey::from_passphrase("test field passphrase");
    // The key file must exist before serpd starts, so it goes in a directory of our own.
    let dir = std::env::temp_dir().join(format!("serp-key-{}-{strict}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let setup = Setup {
        operator: key_setup(&dir, &key, strict),
        gcs_key: Some(key.to_hex()),
        ..Setup::default()
    };
    (Rig::start(setup), key)
}

#[test]
fn with_a_key_only_signed_commands_are_obeyed_and_replays_are_refused() {
    let _one = lock();
    let (mut rig, _key) = keyed_rig(false);
    let to = serpd_address(&mut rig);
    rig.ask(json!({"op": "stranger", "address": to.to_string()}));
    // Unsigned, from another system: arm, a parameter, a goal — all refused.
    let arm = rig.ask(json!({"op": "stranger_command", "cmd": ARM_DISARM, "p1": 1.0}));
    assert_eq!(arm["result"], DENIED, "{arm}");
    let set = rig.ask(json!({"op": "stranger_set", "name": "MPC_ETA", "value": 0.0}));
    assert_eq!(set["echo"], Value::Null, "{set}");
    let s = status(&rig);
    assert_eq!(s["arming"], "Latched(NotArmed)", "{s}");
    assert!(
        s["operator_link"]["refused_unsigned"].as_u64() >= Some(2),
        "{s}"
    );
    // Signed, from the ground station: obeyed.
    let v0 = drive(&mut rig);
    let set = rig.ask(json!({"op": "set", "name": "MPC_ETA", "value": 2.5}));
    assert_eq!(set["echo"], 2.5, "{set}");
    // An unsigned kill from the stranger stops the robot (accept_unsigned_kill = true).
    let kill = rig.ask(json!({"op": "stranger_command", "cmd": ARM_DISARM, "p1": 0.0}));
    assert_eq!(kill["result"], ACCEPTED, "{kill}");
    stops_within(&rig, v0, 0.35);
    // Re-sending the ground station's signed arm (captured as sent) does not re-arm.
    let sent = rig.ask(json!({"op": "sent_count"}))["count"]
        .as_u64()
        .unwrap();
    assert!(sent > 0);
    let arms = rig.ask(json!({"op": "find_sent", "command": ARM_DISARM, "p1": 1.0}));
    let index = arms["index"].as_i64().expect("the signed arm was sent");
    rig.ask(json!({"op": "replay", "index": index}));
    std::thread::sleep(Duration::from_millis(500));
    let s = status(&rig);
    assert_eq!(
        s["arming"], "Latched(OperatorKill)",
        "a replayed arm re-armed: {s}"
    );
    assert!(
        s["operator_link"]["refused_replayed"].as_u64() >= Some(1),
        "{s}"
    );
    // A stranger's termination only stops; the operator can still arm.
    let end = rig.ask(json!({"op": "stranger_command", "cmd": TERMINATE, "p1": 1.0}));
    assert_eq!(end["result"], DENIED, "{end}");
    assert_eq!(rig.command(ARM_DISARM, 1.0, 0.0)["result"], ACCEPTED);
    assert_eq!(
        rig.command(ARM_DISARM, 0.0, 0.0)["result"],
        ACCEPTED,
        "signed kill"
    );
}

#[test]
fn with_accept_unsigned_kill_off_only_a_signed_kill_stops() {
    let _one = lock();
    let (mut rig, _key) = keyed_rig(true);
    let to = serpd_address(&mut rig);
    rig.ask(json!({"op": "stranger", "address": to.to_string()}));
    let v0 = drive(&mut rig);
    let kill = rig.ask(json!({"op": "stranger_command", "cmd": ARM_DISARM, "p1": 0.0}));
    assert_eq!(kill["result"], DENIED, "{kill}");
    assert!(
        speed(&rig.now()) > 0.2,
        "an unsigned kill stopped it: {}",
        rig.now()
    );
    assert_eq!(rig.command(ARM_DISARM, 0.0, 0.0)["result"], ACCEPTED);
    stops_within(&rig, v0, 0.35);
}

#[test]
fn a_udpin_link_keeps_its_ground_station() {
    let _one = lock();
    let mut rig = Rig::start(Setup {
        listen: true,
        fs_gcs_timeout: 2.0,
        armed: true,
        ..Setup::default()
    });
    let to = SocketAddr::from(([127, 0, 0, 1], rig.sil.operator_port));
    rig.ask(json!({"op": "stranger", "address": to.to_string()}));
    let before = rig.ask(json!({"op": "wait_heartbeat"}))["count"]
        .as_u64()
        .unwrap();
    // 4 s of a stranger's GCS heartbeats and stray datagrams.
    let stray = rig.ask(json!({"op": "stranger_beats", "seconds": 4.0, "rate": 20.0}));
    let after = rig.ask(json!({"op": "wait_heartbeat"}))["count"]
        .as_u64()
        .unwrap();
    assert!(
        after >= before + 3,
        "the ground station lost its heartbeats: {before} → {after}"
    );
    let received = &stray["received"];
    assert_eq!(
        received.get("HEARTBEAT"),
        None,
        "telemetry went to the stranger: {received}"
    );
    // The ground station falls silent; the stranger's heartbeats do not keep the failsafe off.
    assert!(rig.goal(12.0, 0.0));
    let v0 = speed(&moving(&rig, 0.3, 20.0));
    rig.ask(json!({"op": "silence", "on": true}));
    rig.ask(json!({"op": "stranger_beats", "seconds": 3.0, "rate": 10.0}));
    rig.expect_text("GCS lost", 3.0);
    stops_within(&rig, v0, 1.0);
    assert_eq!(
        status(&rig)["operator_link"]["gcs"]
            .as_str()
            .map(|a| a.parse::<SocketAddr>().is_ok()),
        Some(true)
    );
}

/// MAVProxy on `udpout` to serpd, commands on its stdin, its output collected.
struct MavProxy {
    child: Child,
    lines: std::sync::mpsc::Receiver<String>,
}

impl MavProxy {
    fn start(port: u16, dir: &std::path::Path) -> MavProxy {
        let mut child = Command::new("mavproxy.py")
            .args([
                "--master",
                &format!("udpout:127.0.0.1:{port}"),
                "--source-system",
                "255",
            ])
            .current_dir(dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("mavproxy.py (scripts/test installs MAVProxy from PyPI)");
        let out = child.stdout.take().unwrap();
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    return;
                }
            }
        });
        MavProxy { child, lines }
    }

    fn say(&mut self, command: &str) {
        let stdin = self.child.stdin.as_mut().unwrap();
        writeln!(stdin, "{command}").unwrap();
        stdin.flush().unwrap();
    }

    /// Waits for an output line containing `text`.
    fn expect(&self, text: &str, seconds: f64) -> String {
        let deadline = Instant::now() + Duration::from_secs_f64(seconds);
        let mut seen = Vec::new();
        while let Ok(line) = self
            .lines
            .recv_timeout(deadline.saturating_duration_since(Instant::now()))
        {
            if line.contains(text) {
                return line;
            }
            seen.push(line);
        }
        panic!(
            "MAVProxy never printed {text:?}; it printed:\n{}",
            seen.join("\n")
        );
    }
}

impl Drop for MavProxy {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// World x of the MAVProxy test's `guided` goto [m].
const GOTO_X: f64 = 7.5;

#[test]
fn mavproxy_guided_position_and_hold_drive_the_robot_with_signing() {
    let _one = lock();
    let passphrase = "mavproxy-field-key";
    let key = SecretKey::from_passphrase(passphrase);
    let dir = std::env::temp_dir().join(format!("serp-mavproxy-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut rig = Rig::start(Setup {
        listen: true,
        operator: key_setup(&dir, &key, false),
        gcs_key: Some(key.to_hex()),
        ..Setup::default()
    });
    // The pymavlink station yields the link to MAVProxy (after PEER_TIMEOUT of silence).
    rig.gcs.say(r#"{"op": "quit"}"#);
    std::thread::sleep(Duration::from_secs(6));
    let mut mavproxy = MavProxy::start(rig.sil.operator_port, &dir);
    // `signing setup` sends SETUP_SIGNING with the key (unsigned), then signs: serpd already
    // has that key, so it takes the message as a confirmation.
    mavproxy.say(&format!("signing setup {passphrase}"));
    mavproxy.expect("Setup signing key", 20.0);
    mavproxy.say("arm throttle");
    mavproxy.expect("armed", 10.0);
    // `position 2.5 0 0`: BODY_NED, 2.5 m ahead of the start (x = 1, facing +x).
    let start = x(&rig.now());
    mavproxy.say("position 2.5 0 0");
    let ahead = rig
        .truth(30.0, |s| {
            (x(s) - start - 2.5).abs() < 0.5 && speed(s).abs() < 1e-3
        })
        .unwrap_or_else(|| panic!("position goal not reached from {start}: {}", rig.now()));
    println!("position: from x = {start:.2} to {:.2} m", x(&ahead.1));
    // `guided LAT LON ALT` as a MISSION_ITEM_INT goto, 7.5 m north of the origin (world
    // x = 7.5; the 0 MAVProxy sends in param4 is not a heading, as for ArduPilot Rover);
    // `mode HOLD` on the way stops the robot, `mode GUIDED` and the goto again (as
    // DO_REPOSITION) finish it.
    let (lat, lon) = (ORIGIN.0 + GOTO_X / 111_200.0, ORIGIN.1);
    let guided = format!("guided {lat:.7} {lon:.7} 0");
    mavproxy.say("set guided_use_reposition 0");
    mavproxy.say(&guided);
    let v0 = speed(&moving(&rig, 0.3, 20.0));
    mavproxy.say("mode HOLD");
    stops_within(&rig, v0, 0.5);
    let held = x(&rig.now());
    assert!(
        held < GOTO_X - 0.5,
        "HOLD came too late to tell: stopped at x = {held:.2} m"
    );
    mavproxy.say("mode GUIDED");
    // The goto again, now as MAV_CMD_DO_REPOSITION (COMMAND_INT), as QGC sends it.
    mavproxy.say("set guided_use_reposition 1");
    mavproxy.say(&guided);
    let near = rig
        .truth(40.0, |s| {
            (x(s) - GOTO_X).abs() < 0.5 && speed(s).abs() < 1e-3
        })
        .unwrap_or_else(|| panic!("guided goal not reached: {}", rig.now()));
    let goal = &status(&rig)["nav"]["goal"];
    assert!(
        goal["x"].is_number() && goal["yaw"].is_null(),
        "a guided goto has no heading: {goal}"
    );
    println!(
        "guided: held at x = {held:.2} m, then stopped at x = {:.2} m",
        x(&near.1)
    );
    mavproxy.say("disarm");
    stays_stopped(&rig, 1.0, "disarmed");
    assert_eq!(status(&rig)["arming"], "Latched(OperatorKill)");
}

#[test]
fn the_global_position_matches_the_local_pose() {
    let _one = lock();
    let mut rig = Rig::start(Setup {
        armed: true,
        ..Setup::default()
    });
    assert!(rig.goal(12.0, 0.0));
    rig.truth(30.0, |s| x(s) > 3.0).expect("driving");
    let got = rig.ask(json!({"op": "position"}));
    let p = &got["positions"];
    let (global, local, home) = (
        &p["GLOBAL_POSITION_INT"],
        &p["LOCAL_POSITION_NED"],
        &p["HOME_POSITION"],
    );
    assert!(
        global.is_object() && local.is_object() && home.is_object(),
        "{got}"
    );
    let lat = global["lat"].as_f64().unwrap() * 1e-7;
    let lon = global["lon"].as_f64().unwrap() * 1e-7;
    assert_eq!(home["latitude"].as_f64(), Some((ORIGIN.0 * 1e7).round()));
    // Haversine from the origin (independent of serpd's tangent plane), against the local
    // north/east the same station received.
    let (n, e) = (local["x"].as_f64().unwrap(), local["y"].as_f64().unwrap());
    let r = 6_371_008.8;
    let (p1, p2) = (ORIGIN.0.to_radians(), lat.to_radians());
    let dp = p2 - p1;
    let dl = (lon - ORIGIN.1).to_radians();
    let a = (dp / 2.0).sin().powi(2) + p1.cos() * p2.cos() * (dl / 2.0).sin().powi(2);
    let distance = 2.0 * r * a.sqrt().asin();
    let local_distance = n.hypot(e);
    assert!(
        (distance - local_distance).abs() < 0.05 + 0.01 * local_distance,
        "GLOBAL_POSITION_INT {distance:.3} m from the origin, LOCAL_POSITION_NED {local_distance:.3} m"
    );
    assert!(lat > ORIGIN.0, "x is north");
    println!(
        "global {lat:.7} {lon:.7}: {distance:.3} m from the origin; local {local_distance:.3} m"
    );
}

/// Reads the controller side of `pty` until a frame satisfying `want` arrives (or `limit`).
fn serial_wait(
    pty: &mut serp_tests::pty::Pty,
    decoder: &mut serp_mavlink::StreamDecoder,
    limit: Duration,
    mut want: impl FnMut(&mavlink::dialects::ardupilotmega::MavMessage) -> bool,
) -> Option<Duration> {
    use std::io::Read;
    use std::os::fd::AsRawFd;
    let started = Instant::now();
    let mut buf = [0u8; 512];
    while started.elapsed() < limit {
        let mut poll = libc::pollfd {
            fd: pty.controller.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        // SAFETY: one valid pollfd for a descriptor this test owns.
        if unsafe { libc::poll(&mut poll, 1, 50) } <= 0 {
            continue;
        }
        let Ok(n) = pty.controller.read(&mut buf) else {
            continue;
        };
        decoder.push(&buf[..n]);
        while let Some(frame) = decoder.next_frame() {
            if frame.decode().is_ok_and(|m| want(&m)) {
                return Some(started.elapsed());
            }
        }
    }
    None
}

#[test]
fn a_serial_link_resynchronises_and_a_kill_behind_a_stray_header_is_obeyed() {
    use mavlink::dialects::ardupilotmega::{
        COMMAND_LONG_DATA, HEARTBEAT_DATA, MavCmd, MavFrame, MavMessage, MavResult, MavType,
        PositionTargetTypemask, SET_POSITION_TARGET_LOCAL_NED_DATA,
    };
    use serp_mavlink::{Encoder, Sender, StreamDecoder};
    let _one = lock();
    let mut pty = serp_tests::pty::Pty::open().expect("a pseudo-terminal");
    let sil = serp_tests::serpd::Sil::prepare(&Setup {
        armed: true,
        link: Some(format!("serial:{}:57600", pty.path.display())),
        ..Setup::default()
    });
    let sim = serp_tests::JsonChild::spawn(sil.simulator());
    let daemon = serp_tests::KillOnDrop(sil.daemon().spawn().expect("serpd"));
    let mut decoder = StreamDecoder::new();
    let is_heartbeat = |m: &MavMessage| matches!(m, MavMessage::HEARTBEAT(_));
    assert!(
        serial_wait(
            &mut pty,
            &mut decoder,
            Duration::from_secs(30),
            is_heartbeat
        )
        .is_some(),
        "no heartbeat on the serial line"
    );
    // serpd refuses goals until its first perception frame: wait for it, not only the link.
    sil.until(30.0, "serpd localised", |s| {
        (s["status"]["localised"] == true).then_some(())
    });
    let mut gcs = Encoder::new(Sender {
        system_id: 255,
        component_id: 190,
    });
    let beat = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        ..Default::default()
    });
    let goal = MavMessage::SET_POSITION_TARGET_LOCAL_NED(SET_POSITION_TARGET_LOCAL_NED_DATA {
        x: 12.0,
        type_mask: PositionTargetTypemask::from_bits_truncate(3580),
        target_system: 1,
        target_component: 1,
        coordinate_frame: MavFrame::MAV_FRAME_LOCAL_NED,
        ..Default::default()
    });
    for m in [&beat, &goal] {
        pty.controller.write_all(gcs.encode(m).as_slice()).unwrap();
    }
    let moving = sim
        .wait_for(Duration::from_secs(20), |s| s["speed"].as_f64() > Some(0.3))
        .expect("the serial goal drives the robot");
    let v0 = moving.1["speed"].as_f64().unwrap();
    // Garbage, then a header announcing 255 bytes, then the kill — and nothing after it.
    let kill = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    });
    let mut bytes = vec![0x55, 0xFE, 0x03, 0xFD, 0xFF, 0x00];
    bytes.extend_from_slice(gcs.encode(&kill).as_slice());
    pty.controller.write_all(&bytes).unwrap();
    let acked = serial_wait(
        &mut pty,
        &mut decoder,
        Duration::from_secs(2),
        |m| matches!(m, MavMessage::COMMAND_ACK(a) if a.result == MavResult::MAV_RESULT_ACCEPTED),
    );
    let acked = acked.expect("the kill behind the stray header was acknowledged");
    assert!(acked < Duration::from_millis(500), "ACK after {acked:?}");
    let limit = v0 / MAX_ACCEL + 0.35;
    sim.wait_for(Duration::from_secs_f64(limit), |s| {
        s["speed"].as_f64().is_some_and(|v| v.abs() < 1e-3)
    })
    .unwrap_or_else(|| panic!("still moving {limit:.2} s after the serial kill"));
    let status = sil.status();
    assert_eq!(status["arming"], "Latched(OperatorKill)", "{status}");
    assert!(
        status["operator_link"]["skipped_bytes"].as_u64() >= Some(6),
        "{status}"
    );
    println!("serial kill behind a stray header: ACK after {acked:?}");
    drop(daemon);
}
