//! serpd end to end: `serp-sim` (AgileX firmware, vehicle, world, lidar) on a CAN bus,
//! `serpd run` against it, and a pymavlink ground station (`tests/gcs/gcs.py`) on the
//! operator link — three processes, real sockets. The vehicle's ground truth comes from the
//! simulator's stdout, never from the daemon.
//!
//! The tests share a lock: each runs a real-time simulator and daemon, and the 2-core CI
//! machine should not run two at once.

use serde_json::{Value, json};
use serp_tests::binary;
use serp_tests::rig::{ONE_AT_A_TIME, Rig, moving, speed, stays_stopped, x};
use serp_tests::serpd::Setup;
use std::process::Command;
use std::time::{Duration, Instant};

/// Hunter 2.0 braking limit [m/s²] (config/sim.toml, vehicle.max_accel).
const MAX_ACCEL: f64 = 1.0;
const MAV_CMD_COMPONENT_ARM_DISARM: u32 = 400;
const MAV_CMD_DO_FLIGHTTERMINATION: u32 = 185;
const ACCEPTED: i64 = 0;
const FORCE: f64 = 21196.0;

#[test]
fn parameters_goal_kill_and_explicit_arm() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut rig = Rig::start(Setup::default());
    let hb = rig.ask(json!({"op": "wait_heartbeat"}));
    assert_eq!(
        (hb["type"].as_i64(), hb["autopilot"].as_i64()),
        (Some(10), Some(0)),
        "{hb}"
    );
    assert_eq!(
        (hb["system"].as_i64(), hb["component"].as_i64()),
        (Some(1), Some(1))
    );
    assert_eq!(hb["armed"], false, "a real robot starts disarmed");

    // The whole parameter table, count and indices right.
    let params = rig.ask(json!({"op": "params"}));
    let count = serp_core::params::TABLE.len();
    assert_eq!(params["count"].as_u64(), Some(count as u64), "{params}");
    let indices: Vec<u64> = (0..count as u64).collect();
    assert_eq!(params["indices"], json!(indices), "{params}");
    for spec in &serp_core::params::TABLE {
        let value = params["values"][spec.name].as_f64();
        assert_eq!(value, Some(f64::from(spec.default as f32)), "{}", spec.name);
    }

    // A live change reaches the planner; bad values are refused and the old value echoed.
    let set = rig.ask(json!({"op": "set", "name": "MPC_ETA", "value": 1.5}));
    assert_eq!(set["echo"].as_f64(), Some(1.5));
    rig.expect_text("planner uses params v1", 3.0);
    let set = rig.ask(json!({"op": "set", "name": "MPC_ETA", "value": 1e9}));
    assert_eq!(
        set["echo"].as_f64(),
        Some(1.5),
        "rejected: the old value is echoed"
    );
    rig.expect_text("outside [0, 100]", 3.0);
    let read = rig.ask(json!({"op": "params"}));
    assert_eq!(read["values"]["MPC_ETA"].as_f64(), Some(1.5));
    // Back to the default before driving: with η = 1.5 the Hunter can stall in front of the
    // corridor's 1.2 m door (the failure ASE is for), which is not what this test is about.
    let set = rig.ask(json!({"op": "set", "name": "MPC_ETA", "value": 1.0}));
    assert_eq!(set["echo"].as_f64(), Some(1.0));
    rig.expect_text("planner uses params v2", 3.0);

    // Disarmed: a goal is refused and nothing moves.
    assert!(
        !rig.goal(16.0, 0.0),
        "a goal while disarmed must not be accepted"
    );
    rig.expect_text("goal refused: not armed", 3.0);
    stays_stopped(&rig, 1.0, "disarmed");

    // Arm, drive, kill mid-run.
    assert_eq!(
        rig.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)["result"],
        ACCEPTED
    );
    assert!(
        rig.goal(16.0, 0.0),
        "goal echoed in POSITION_TARGET_LOCAL_NED"
    );
    let fast = moving(&rig, 0.6, 20.0);
    let kill = rig.command(MAV_CMD_COMPONENT_ARM_DISARM, 0.0, FORCE);
    assert_eq!(kill["result"], ACCEPTED, "{kill}");
    let killed_at = Instant::now();
    let v0 = speed(&rig.now()).max(speed(&fast));
    let brake = v0 / MAX_ACCEL;
    let (stopped_at, _) = rig
        .truth(brake + 1.0, |s| speed(s).abs() < 1e-3)
        .expect("the vehicle stops after a kill");
    let took = stopped_at.duration_since(killed_at).as_secs_f64();
    assert!(
        took <= brake + 0.35,
        "stopped {took:.2} s after the kill; braking takes {brake:.2} s"
    );
    rig.expect_text("KILL forced: operator kill", 3.0);

    // Latched: repeated kills are re-acknowledged, goals refused, nothing moves.
    assert_eq!(
        rig.command(MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0)["result"],
        ACCEPTED
    );
    for _ in 0..3 {
        assert!(!rig.goal(15.0, 0.0));
    }
    stays_stopped(&rig, 2.0, "after a kill and repeated goals");
    let hb = rig.ask(json!({"op": "wait_heartbeat"}));
    assert_eq!(hb["armed"], false);

    // Arming alone does not resume; a new goal does.
    assert_eq!(
        rig.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)["result"],
        ACCEPTED
    );
    stays_stopped(&rig, 1.0, "armed again but no new goal");
    assert!(rig.goal(16.0, 0.0));
    let reached = rig
        .truth(60.0, |s| x(s) > 15.6 && speed(s).abs() < 1e-3)
        .map(|(_, s)| s)
        .unwrap_or_else(|| panic!("goal not reached: {}", rig.now()));
    assert_eq!(reached["collided"], false, "{reached}");
    rig.expect_text("goal reached", 3.0);

    // Flight termination latches for good.
    assert_eq!(
        rig.command(MAV_CMD_DO_FLIGHTTERMINATION, 1.0, 0.0)["result"],
        ACCEPTED
    );
    assert_ne!(
        rig.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)["result"],
        ACCEPTED
    );
    let hb = rig.ask(json!({"op": "wait_heartbeat"}));
    assert_eq!(
        hb["system_status"].as_i64(),
        Some(8),
        "MAV_STATE_FLIGHT_TERMINATION: {hb}"
    );
}

#[test]
#[ignore = "needs vcan0: runs natively where it exists, else through scripts/vcan-vm"]
fn kill_and_explicit_arm_over_vcan0() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let path = if std::path::Path::new("/sys/class/net/vcan0").exists() {
        "vcan0 (SocketCAN)"
    } else {
        "no vcan0"
    };
    println!("serpd over {path}");
    let mut rig = Rig::start(Setup {
        bus: Some("vcan0".into()),
        ..Setup::default()
    });
    assert!(!rig.goal(16.0, 0.0), "disarmed: refused");
    assert_eq!(
        rig.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)["result"],
        ACCEPTED
    );
    assert!(rig.goal(16.0, 0.0));
    let fast = moving(&rig, 0.5, 60.0);
    let kill = rig.command(MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 0.0);
    assert_eq!(kill["result"], ACCEPTED, "{kill}");
    let killed_at = Instant::now();
    let brake = speed(&fast) / MAX_ACCEL;
    let (at, _) = rig
        .truth(brake + 3.0, |s| speed(s).abs() < 1e-3)
        .expect("the vehicle stops after a kill");
    // The guest CPU is emulated (7–40× slower): the bound is looser than over UDP.
    let took = at.duration_since(killed_at).as_secs_f64();
    println!("kill → standstill {took:.2} s (braking alone {brake:.2} s)");
    assert!(took <= brake + 1.5, "stopped {took:.2} s after the kill");
    assert!(!rig.goal(16.0, 0.0), "latched: refused");
    stays_stopped(&rig, 1.0, "after a kill over vcan0");
    assert_eq!(
        rig.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0, 0.0)["result"],
        ACCEPTED
    );
    assert!(rig.goal(16.0, 0.0));
    moving(&rig, 0.3, 60.0);
}

#[test]
fn gcs_loss_holds_and_feedback_loss_stops() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut rig = Rig::start(Setup {
        armed: true,
        fs_gcs_timeout: 1.5,
        ..Setup::default()
    });
    assert!(rig.goal(15.0, 0.0));
    moving(&rig, 0.5, 20.0);
    rig.ask(json!({"op": "silence", "on": true}));
    rig.expect_text("GCS lost", 5.0);
    rig.truth(3.0, |s| speed(s).abs() < 1e-3)
        .expect("GCS loss holds the vehicle");
    rig.ask(json!({"op": "silence", "on": false}));
    rig.expect_text("GCS heartbeat back", 4.0);
    stays_stopped(&rig, 1.0, "GCS back: still holding");

    // Base feedback cut: freeze the simulator for 0.5 s.
    assert!(rig.goal(15.0, 0.0));
    moving(&rig, 0.3, 20.0);
    let pid = rig.sim_pid();
    signal(pid, "STOP");
    std::thread::sleep(Duration::from_millis(500));
    signal(pid, "CONT");
    rig.expect_text("base feedback lost: stopped", 5.0);
    rig.truth(3.0, |s| speed(s).abs() < 1e-3)
        .expect("lost feedback stops the vehicle");
    stays_stopped(&rig, 1.0, "feedback back: still latched");
}

#[test]
fn a_dead_daemon_is_stopped_by_the_base_watchdog() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut rig = Rig::start(Setup {
        armed: true,
        ..Setup::default()
    });
    assert!(rig.goal(15.0, 0.0));
    let fast = moving(&rig, 0.6, 20.0);
    rig.daemon.kill().expect("SIGKILL serpd");
    let killed_at = Instant::now();
    let brake = speed(&fast) / MAX_ACCEL;
    let (at, s) = rig
        .truth(brake + 2.0, |s| speed(s).abs() < 1e-3)
        .expect("the watchdog stops the vehicle");
    let took = at.duration_since(killed_at).as_secs_f64();
    assert!(
        took <= 0.5 + brake + 0.3,
        "stopped {took:.2} s after SIGKILL"
    );
    assert_ne!(s["errors"].as_u64(), Some(0), "watchdog error bit: {s}");
}

#[test]
fn hostile_operator_input_is_ignored_and_the_daemon_keeps_running() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut rig = Rig::start(Setup {
        armed: true,
        ..Setup::default()
    });
    let before = rig.ask(json!({"op": "wait_heartbeat"}))["count"]
        .as_u64()
        .unwrap_or(0);
    let sent = rig.ask(json!({"op": "garbage"}));
    assert!(sent["random"].as_u64() > Some(100), "{sent}");
    rig.expect_text("goal refused: coordinates not finite", 3.0);
    for (name, value) in [("MPC_ETA", f64::NAN), ("MPC_Q_S", -1.0), ("MPC_D_MAX", 1e6)] {
        // As text: JSON has no NaN.
        let set = rig.ask(json!({"op": "set", "name": name, "value": value.to_string()}));
        let default = serp_core::params::ParamId::find(name).map(|id| id.spec().default);
        assert_eq!(set["echo"].as_f64(), default, "{name} = {value}: {set}");
    }
    std::thread::sleep(Duration::from_millis(2500));
    let hb = rig.ask(json!({"op": "wait_heartbeat"}));
    assert!(
        hb["count"].as_u64().unwrap_or(0) >= before + 2,
        "heartbeats go on: {hb}"
    );
    assert_eq!(hb["armed"], true, "no garbage disarmed it: {hb}");
    let texts = rig.ask(json!({"op": "texts"}));
    assert!(
        !texts.to_string().contains("KILL"),
        "a corrupted or misaddressed disarm killed: {texts}"
    );
    assert!(rig.goal(8.0, 0.0), "still takes goals");
    moving(&rig, 0.3, 20.0);
}

fn signal(pid: u32, sig: &str) {
    let status = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status()
        .expect("run kill");
    assert!(status.success(), "kill -{sig} {pid}");
}

/// Runs `serpd ARGS --config <the rig's config>`; returns (success, stdout, stderr).
fn serpd(config: &std::path::Path, args: &[&str]) -> (bool, String, String) {
    let out = Command::new(binary("serpd", "serpd"))
        .args(args)
        .arg("--config")
        .arg(config)
        .output()
        .expect("run serpd");
    let text = |b: Vec<u8>| String::from_utf8_lossy(&b).into_owned();
    (out.status.success(), text(out.stdout), text(out.stderr))
}

#[test]
fn field_dumps_loads_status_and_goals_through_the_control_socket() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut rig = Rig::start(Setup {
        armed: true,
        ..Setup::default()
    });
    let cfg = rig.sil.config.clone();
    let socket = rig.sil.socket.clone();
    let mode =
        std::os::unix::fs::PermissionsExt::mode(&std::fs::metadata(&socket).unwrap().permissions());
    assert_eq!(mode & 0o777, 0o600, "control socket mode");

    let set = rig.ask(json!({"op": "set", "name": "MPC_ETA", "value": "1.25"}));
    assert_eq!(set["echo"].as_f64(), Some(1.25));
    let parm = rig.sil.dir().join("field.parm");
    let (ok, _, err) = serpd(
        &cfg,
        &[
            "params",
            "dump",
            "--format",
            "parm",
            "--out",
            parm.to_str().unwrap(),
        ],
    );
    assert!(ok, "{err}");
    let text = std::fs::read_to_string(&parm).unwrap();
    assert!(
        text.lines()
            .any(|l| l.split_whitespace().collect::<Vec<_>>() == ["MPC_ETA", "1.25"]),
        "{text}"
    );
    let (ok, json_text, err) = serpd(&cfg, &["params", "dump", "--format", "json"]);
    assert!(ok, "{err}");
    let dump: Value = serde_json::from_str(&json_text).expect("JSON dump");
    assert_eq!(dump["robot_id"], "sim-hunter2");
    let rows = dump["params"].as_array().expect("params");
    assert_eq!(rows.len(), serp_core::params::TABLE.len());
    let eta = rows
        .iter()
        .find(|r| r["name"] == "MPC_ETA")
        .expect("MPC_ETA row");
    assert_eq!(
        (eta["value"].as_f64(), eta["unit"].as_str()),
        (Some(1.25), Some("1/m"))
    );

    // The dump loads back as written; a hand edit breaks its end line's checksum, so it
    // loads only with --no-check; there it reaches the GCS's view; an invalid one changes
    // nothing.
    let (ok, _, err) = serpd(&cfg, &["params", "load", parm.to_str().unwrap()]);
    assert!(ok, "{err}");
    std::fs::write(&parm, edit(&edit(&text, "MPC_ETA", "1.75"), "MPC_P_V", "2")).unwrap();
    let (ok, _, err) = serpd(&cfg, &["params", "load", parm.to_str().unwrap()]);
    assert!(!ok && err.contains("changed or damaged"), "{err}");
    let (ok, _, err) = serpd(
        &cfg,
        &["params", "load", "--no-check", parm.to_str().unwrap()],
    );
    assert!(ok, "{err}");
    let params = rig.ask(json!({"op": "params"}));
    assert_eq!(params["values"]["MPC_ETA"].as_f64(), Some(1.75));
    assert_eq!(params["values"]["MPC_P_V"].as_f64(), Some(2.0));
    std::fs::write(&parm, "MPC_ETA 0.5\nMPC_D_MAX 99\n").unwrap();
    let (ok, _, err) = serpd(
        &cfg,
        &["params", "load", "--no-check", parm.to_str().unwrap()],
    );
    assert!(!ok && err.contains("MPC_D_MAX"), "{err}");
    let params = rig.ask(json!({"op": "params"}));
    assert_eq!(
        params["values"]["MPC_ETA"].as_f64(),
        Some(1.75),
        "nothing applied"
    );

    let (ok, status, err) = serpd(&cfg, &["status"]);
    assert!(ok, "{err}");
    let status: Value = serde_json::from_str(&status).unwrap();
    assert_eq!(status["arming"], "Armed", "{status}");
    let (ok, _, err) = serpd(&cfg, &["goal", "8", "0"]);
    assert!(ok, "{err}");
    moving(&rig, 0.3, 20.0);

    // With the daemon gone, a dump falls back to the config and says so.
    rig.daemon.kill().unwrap();
    rig.daemon.wait().unwrap();
    let (ok, out, err) = serpd(&cfg, &["params", "dump"]);
    assert!(ok && err.contains("no daemon running"), "{err}");
    let row = |t: &str, name: &str| {
        t.lines()
            .find(|l| l.split_whitespace().next() == Some(name))
            .map(|l| l.split_whitespace().skip(1).collect::<Vec<_>>().join(" "))
    };
    assert_eq!(
        row(&out, "MPC_ETA").as_deref(),
        Some("1"),
        "the config's value: {out}"
    );
}

/// `text` (a .parm file) with `name`'s value replaced.
fn edit(text: &str, name: &str, value: &str) -> String {
    text.lines()
        .map(|l| {
            if l.split_whitespace().next() == Some(name) {
                format!("{name} {value}\n")
            } else {
                format!("{l}\n")
            }
        })
        .collect()
}

#[test]
fn mavproxy_connects_and_fetches_the_parameter_table_at_once() {
    use std::io::BufRead;
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut rig = Rig::start(Setup::default());
    // MAVProxy takes over the ground-station port from the pymavlink station.
    let port = rig.sil.operator_port;
    rig.gcs.say(r#"{"op": "quit"}"#);
    std::thread::sleep(Duration::from_millis(500));
    let dir = rig.sil.dir().to_path_buf();
    let mut mavproxy = Command::new("mavproxy.py")
        .args([
            "--master",
            &format!("udpin:127.0.0.1:{port}"),
            "--non-interactive",
        ])
        .current_dir(&dir)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .expect("mavproxy.py (scripts/test installs MAVProxy from PyPI)");
    let out = mavproxy.stdout.take().expect("piped");
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            if tx.send((Instant::now(), line)).is_err() {
                return;
            }
        }
    });
    let (mut detected, mut received) = (None, None);
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        let Ok((at, line)) = rx.recv_timeout(left) else {
            let _ = mavproxy.kill();
            panic!("MAVProxy did not fetch the parameters (detected: {detected:?})");
        };
        if line.contains("Detected vehicle 1:1") {
            detected = Some(at);
        }
        let n = serp_core::params::TABLE.len();
        if line.contains(&format!("Received {n} parameters")) {
            received = Some(at);
        }
        if line.contains(&format!("Saved {n} parameters to mav.parm")) {
            break;
        }
    }
    let _ = mavproxy.kill();
    let _ = mavproxy.wait();
    let detected = detected.expect("MAVProxy saw the vehicle's heartbeat");
    let received = received.expect("MAVProxy received the table");
    let took = received.duration_since(detected).as_secs_f64();
    println!(
        "MAVProxy: vehicle detected → {} parameters in {took:.2} s",
        serp_core::params::TABLE.len()
    );
    // Without the FTP NAK MAVProxy waits ≈ 12 s for MAVLink-FTP before falling back.
    assert!(took < 6.0, "parameter fetch took {took:.2} s");
    let saved = std::fs::read_to_string(dir.join("mav.parm")).expect("MAVProxy saved mav.parm");
    assert!(saved.contains("MPC_ETA"), "{saved}");
}

/// NeuPAN's weights (η = 10, d_max = 1 m) hold the Hunter back about a metre before the
/// corridor's box; a short stall window keeps the run short.
const NEUPAN_WEIGHTS: &str = "[mpc]\neta = 10.0\nd_max = 1.0\n\n[mpc.ase]\nstall_time = 2.5\n";

/// The corridor's far end, past both boxes and the 1.2 m door [m].
const CORRIDOR_END: f64 = 16.0;

#[test]
fn ase_repairs_weights_that_stall_the_robot_and_reaches_the_goal() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let mut rig = Rig::start(Setup {
        armed: true,
        extra: NEUPAN_WEIGHTS.into(),
        ..Setup::default()
    });
    let before = rig.ask(json!({"op": "params"}));
    assert_eq!(before["values"]["MPC_ETA"].as_f64(), Some(10.0));
    assert!(rig.goal(CORRIDOR_END, 0.0));
    rig.expect_text("failure: stationary", 40.0);
    let stalled = rig.latest();
    assert!(
        x(&stalled) < 5.5,
        "stalled before the box at x = 6: {stalled}"
    );
    rig.expect_text("ASE 0 AD", 5.0);
    rig.expect_text("ASE verified", 120.0);
    rig.expect_text("goal reached", 150.0);
    let end = rig.latest();
    assert!(x(&end) > CORRIDOR_END - 0.5, "{end}");
    assert_eq!(end["errors"], 0, "{end}");

    // The evolved values are live in PARAM and in the field dump with their history.
    let after = rig.ask(json!({"op": "params"}));
    let eta = after["values"]["MPC_ETA"].as_f64().unwrap_or(f64::NAN);
    assert_ne!(eta, 10.0, "η evolved: {after}");
    let (ok, text, err) = serpd(&rig.sil.config, &["params", "dump", "--format", "json"]);
    assert!(ok, "{err}");
    let dump: Value = serde_json::from_str(&text).expect("JSON dump");
    // One episode per obstacle (the box, maybe the door), each verified by getting past it.
    let episodes = dump["ase_history"].as_array().expect("ase_history");
    assert!(!episodes.is_empty(), "{dump}");
    let mut epochs = Vec::new();
    for episode in episodes {
        assert_eq!(episode["end"], "verified", "{episode}");
        let own = episode["epochs"].as_array().expect("epochs");
        assert_eq!(own.last().unwrap()["outcome"], "verified", "{episode}");
        epochs.extend(own.iter().cloned());
    }
    let ms: Vec<f64> = epochs
        .iter()
        .filter_map(|e| e["compute_ms"].as_f64())
        .collect();
    assert_eq!(ms.len(), epochs.len());
    println!(
        "ASE: {} episodes, {} epochs ({} IL), compute per epoch {:.2}–{:.2} ms, η {eta:.2}",
        episodes.len(),
        ms.len(),
        epochs.iter().filter(|e| e["kind"] == "il").count(),
        ms.iter().copied().fold(f64::INFINITY, f64::min),
        ms.iter().copied().fold(0.0, f64::max)
    );
    let last = epochs.last().unwrap()["params"]["eta"].as_f64();
    assert_eq!(
        last.map(|v| v as f32),
        Some(eta as f32),
        "PARAM shows the verified P"
    );
}
