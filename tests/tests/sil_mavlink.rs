//! Software-in-the-loop across processes over MAVLink: `serp-sim --mavlink` (the ArduPilot
//! Rover emulation, its vehicle and the world) in its own process, serp-hal's `MavlinkBase`
//! driver on the other end of a loopback UDP link. Start-up to GUIDED and armed; a straight
//! run and a left arc against the ground truth on the sim's stdout; the driver's pose and speed
//! feedback against the same truth; braking; a pilot takeover (`rc on` on the sim's stdin);
//! GUID_TIMEOUT once the driver is gone; the emergency stop (a disarm). And `--vehicle`.

use serde_json::Value;
use serp_core::kinematics::Control;
use serp_hal::base::{Base, BaseError, Health, MavlinkBase, MavlinkConfig};
use serp_hal::perception::Perception;
use serp_tests::{JsonChild, binary, drive, field, repo, spawn_on_free_ports, wait_health};
use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};
use tokio::net::UdpSocket;
use tokio::time::sleep;

/// Hunter 2.0 (the corridor scenario's vehicle): wheelbase [m] and acceleration limit [m/s²].
const WHEELBASE: f64 = 0.65;
const ACCEL: f64 = 1.0;
/// ArduPilot Rover's GUID_TIMEOUT [s].
const GUID_TIMEOUT: f64 = 3.0;
/// How long a sim may take to print its first line (the first run also builds it) [s].
const START_LIMIT: Duration = Duration::from_secs(20);

/// `serp-sim` as an ArduPilot Rover listening on `udpin:127.0.0.1:PORT`, plus `extra` args.
fn sim_command(port: u16, extra: &[&str]) -> Command {
    let mut cmd = Command::new(binary("serp-sim", "serp-sim"));
    cmd.arg("--mavlink")
        .arg(format!("udpin:127.0.0.1:{port}"))
        .args(["--state-period", "0.05", "--scenario"])
        .arg(repo().join("sim-hil/scenarios/corridor.toml"))
        .args(extra);
    cmd
}

fn speed(v: &Value) -> f64 {
    field(v, "speed")
}

/// Ground-truth pose [x m, y m, θ rad].
fn pose(v: &Value) -> [f64; 3] {
    [0, 1, 2].map(|i| v["pose"][i].as_f64().unwrap_or(f64::NAN))
}

/// Path length of the rear axle's centre since start [m]: the mean of the wheels' travel.
fn path(v: &Value) -> f64 {
    let wheel = |i: usize| v["odometry"][i].as_f64().unwrap_or(f64::NAN);
    0.5 * (wheel(0) + wheel(1))
}

/// GUIDED targets the rover obeyed (`0`) or refused (`1`) so far.
fn targets(v: &Value, which: usize) -> u64 {
    v["targets"][which].as_u64().unwrap_or(0)
}

/// `a − b` wrapped to [−π, π).
fn angle_diff(a: f64, b: f64) -> f64 {
    (a - b + PI).rem_euclid(2.0 * PI) - PI
}

/// The sim's next ground-truth line (≤ 50 ms away), older ones dropped.
fn truth(sim: &JsonChild) -> Value {
    sim.latest();
    sim.wait_for(Duration::from_secs(1), |_| true)
        .expect("the sim prints its state")
        .1
}

/// Waits for the first line satisfying `want`; `what` says what was expected.
fn expect_line(
    sim: &JsonChild,
    limit: Duration,
    what: &str,
    want: impl FnMut(&Value) -> bool,
) -> (Instant, Value) {
    sim.wait_for(limit, want)
        .unwrap_or_else(|| panic!("{what} (within {limit:?})"))
}

/// The driver's pose (LOCAL_POSITION_NED and ATTITUDE, back in serp's frame) against the
/// ground truth, within `metres` and `radians`.
fn check_pose_feedback(base: &MavlinkBase, sim: &JsonChild, metres: f64, radians: f64) {
    let fb = base.pose().expect("LOCAL_POSITION_NED seen");
    let [x, y, theta] = pose(&truth(sim));
    println!(
        "driver pose ({:.3}, {:.3}, {:.3}), truth ({x:.3}, {y:.3}, {theta:.3})",
        fb.x, fb.y, fb.theta
    );
    assert!((fb.x - x).hypot(fb.y - y) < metres, "{fb:?} vs ({x}, {y})");
    let dtheta = angle_diff(fb.theta, theta);
    assert!(dtheta.abs() < radians, "heading {} vs {theta}", fb.theta);
}

/// Straight, then a left arc, then a stop: the ground truth against the commanded motion,
/// the driver's feedback against the ground truth, and the braking time.
async fn check_motion(base: &MavlinkBase, sim: &JsonChild) {
    let (v, steer) = (0.5, 0.2);
    let start = truth(sim);
    drive(base, Control { v, steer: 0.0 }, 2.0).await;
    let straight = truth(sim);
    let [x0, y0, theta0] = pose(&start);
    let [x1, y1, theta1] = pose(&straight);
    // From rest at 1 m/s² to 0.5 m/s in 0.5 s, then 1.5 s at 0.5 m/s: 0.875 m. Tolerance
    // 0.1 m: the driver's 50 ms command period and the 50 ms state period.
    let expected = v * 2.0 - v * v / (2.0 * ACCEL);
    println!("straight: {:.3} m (commanded ≈ {expected:.3} m)", x1 - x0);
    assert!(
        ((x1 - x0) - expected).abs() < 0.1,
        "{} vs {expected}",
        x1 - x0
    );
    assert!((y1 - y0).abs() < 0.01 && angle_diff(theta1, theta0).abs() < 0.005);

    drive(base, Control { v, steer }, 2.0).await;
    let f = *base.feedback().borrow();
    let yaw_rate = v * steer.tan() / WHEELBASE;
    println!("feedback on the arc: {f:?}; commanded yaw rate {yaw_rate:.3} rad/s");
    assert!((f.speed - v).abs() < 0.02, "feedback speed {}", f.speed);
    assert!((f.yaw_rate - yaw_rate).abs() < 0.02, "feedback yaw rate");
    check_pose_feedback(base, sim, 0.1, 0.03);

    base.stop_now().await.expect("stop sent");
    let stop = Instant::now();
    let (at, end) = expect_line(sim, Duration::from_secs(2), "the rover stops", |t| {
        speed(t) == 0.0
    });
    // 0.5 m/s at 1 m/s²: 0.5 s; margin 0.2 s for the 50 ms state period and scheduling.
    let braking = at.duration_since(stop).as_secs_f64();
    println!(
        "braked to 0 in {braking:.3} s ({:.3} s at the limit)",
        v / ACCEL
    );
    assert!(braking <= v / ACCEL + 0.2, "{braking}");

    // 4 s at 0.5 m/s; the ramps at the start and at the stop cancel.
    let travelled = path(&end) - path(&start);
    println!("path {travelled:.3} m (commanded ≈ 2.0 m)");
    assert!((travelled - 2.0).abs() < 0.1, "{travelled}");
    // Curvature tan(δ)/L over the arc's 1 m, less 0.05 m while steering rises to 0.2 rad at
    // 1 rad/s, plus the 0.125 m braking with the wheels still turned.
    let heading = pose(&end)[2] - theta0;
    let expected = steer.tan() / WHEELBASE * (v * 2.0 - 0.05 + v * v / (2.0 * ACCEL));
    println!("heading change {heading:.3} rad (commanded ≈ {expected:.3} rad)");
    assert!((heading - expected).abs() < 0.05, "{heading} vs {expected}");
    sleep(Duration::from_millis(200)).await;
    check_pose_feedback(base, sim, 0.01, 0.005);
}

/// `rc on` while driving: the driver reports the takeover and sends nothing that moves — not
/// while the pilot has the vehicle, and not once the pilot hands it back (`rc off`).
async fn check_takeover(base: &MavlinkBase, sim: &mut JsonChild) {
    base.command(Control { v: 0.3, steer: 0.0 }).expect("ready");
    expect_line(sim, Duration::from_secs(2), "the rover moves", |t| {
        speed(t) > 0.25
    });
    sim.say("rc on");
    // The next vehicle heartbeat (1 s period) tells the driver.
    wait_health(base, Health::RcTakeover, Duration::from_millis(1500)).await;
    assert_eq!(
        base.command(Control { v: 0.3, steer: 0.0 }),
        Err(BaseError::NotReady(Health::RcTakeover))
    );
    let manual = expect_line(sim, Duration::from_secs(1), "MANUAL at rest", |t| {
        t["mode"] == "MANUAL" && speed(t) == 0.0
    });
    sleep(Duration::from_millis(500)).await;
    let later = truth(sim);
    assert!(
        targets(&later, 1) > targets(&manual.1, 1) + 5,
        "zero targets keep flowing (refused in MANUAL)"
    );
    sim.say("rc off");
    wait_health(base, Health::Ready, Duration::from_millis(1500)).await;
    let back = truth(sim);
    sleep(Duration::from_secs(1)).await;
    let after = truth(sim);
    assert_eq!(after["mode"], "GUIDED");
    assert!(
        targets(&after, 0) > targets(&back, 0) + 10,
        "GUIDED obeys the driver's targets again"
    );
    assert_eq!(
        speed(&after),
        0.0,
        "they are zero: nothing moves until commanded"
    );
}

/// The driver is dropped while the rover drives a right arc: it keeps the last target until
/// GUID_TIMEOUT, then brakes.
async fn check_guid_timeout(base: MavlinkBase, sim: &JsonChild) {
    let (v, steer) = (0.3, -0.2);
    base.command(Control { v, steer }).expect("ready");
    expect_line(sim, Duration::from_secs(2), "the rover moves", |t| {
        speed(t) > 0.25
    });
    drop(base);
    let gone = Instant::now();
    tokio::time::sleep_until((gone + Duration::from_millis(2500)).into()).await;
    let before = truth(sim);
    assert!(speed(&before) > 0.25, "still on the last target");
    assert_eq!(before["guid_timeouts"], 0);
    let (at, stopped) = expect_line(sim, Duration::from_secs(3), "GUID_TIMEOUT stops", |t| {
        speed(t) == 0.0
    });
    // The last target left ≤ 50 ms before the drop; then 3 s, then 0.3 s of braking; margin
    // 0.4 s for the 50 ms state period and scheduling.
    let delay = at.duration_since(gone).as_secs_f64();
    let limit = GUID_TIMEOUT + v / ACCEL + 0.4;
    println!("stopped {delay:.3} s after the driver was dropped (limit {limit:.1} s)");
    assert!((GUID_TIMEOUT - 0.1..limit).contains(&delay), "{delay}");
    assert_eq!(stopped["guid_timeouts"], 1);
}

/// `estop on`: the rover disarms (the driver sees a takeover) and refuses to arm until
/// `estop off`.
async fn check_estop(address: &str, sim: &mut JsonChild) {
    let base = MavlinkBase::start(address, MavlinkConfig::hunter2())
        .await
        .expect("a new driver starts");
    sim.say("estop on");
    wait_health(&base, Health::RcTakeover, Duration::from_millis(1500)).await;
    expect_line(sim, Duration::from_secs(1), "disarmed under E-stop", |t| {
        t["estop"] == true && t["armed"] == false
    });
    drop(base);
    match MavlinkBase::start(address, MavlinkConfig::hunter2()).await {
        Err(BaseError::Refused(what)) => {
            println!("start-up under E-stop: refused {what}");
            assert!(what.contains("MAV_CMD_COMPONENT_ARM_DISARM"), "{what}");
        }
        Err(other) => panic!("wrong error {other:?}"),
        Ok(_) => panic!("armed while the E-stop is held"),
    }
    sim.say("estop off");
    let base = MavlinkBase::start(address, MavlinkConfig::hunter2())
        .await
        .expect("arms once the E-stop is released");
    assert_eq!(*base.health().borrow(), Health::Ready);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sil_over_mavlink_udp() {
    // The feed listener takes its port from the kernel first; the sim's are picked free.
    let listener = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let feed_port = listener.local_addr().expect("local addr").port();
    let (mut sim, ports, first) = spawn_on_free_ports(2, START_LIMIT, |p| {
        let feed = format!("udp://127.0.0.1:{},127.0.0.1:{feed_port}", p[1]);
        sim_command(p[0], &["--feed", &feed])
    });
    assert_eq!(
        (first["mode"].as_str(), first["armed"].as_bool()),
        (Some("MANUAL"), Some(false)),
        "ArduPilot boots disarmed in MANUAL"
    );
    assert_eq!(pose(&first), [1.0, 0.0, 0.0], "the scenario's start pose");
    let scan = tokio::spawn(async move {
        let mut buf = vec![0; 65536];
        let n = listener.recv(&mut buf).await.expect("a scan");
        Perception::decode(&buf[..n]).expect("decodes")
    });

    let address = format!("udpout:127.0.0.1:{}", ports[0]);
    let base = MavlinkBase::start(&address, MavlinkConfig::hunter2())
        .await
        .expect("start-up: GUIDED and armed");
    expect_line(&sim, Duration::from_secs(2), "GUIDED and armed", |t| {
        t["mode"] == "GUIDED" && t["armed"] == true
    });
    check_motion(&base, &sim).await;
    check_takeover(&base, &mut sim).await;
    check_guid_timeout(base, &sim).await;
    check_estop(&address, &mut sim).await;
    assert_eq!(
        truth(&sim)["collided"],
        false,
        "ends clear of the walls and the box"
    );
    sim.say("quit");

    let scan = scan.await.expect("scan task");
    println!("perception feed: {} points", scan.points.len());
    assert_eq!(
        scan.pose.map(|p| p.x),
        Some(1.0),
        "the first scan, at the start"
    );
    assert!(scan.points.len() > 100, "{} points", scan.points.len());
}

/// A daemon-style config file: `[vehicle]` (Hunter 2.0 with `width` [m] and `max_accel`
/// [m/s²]) among other tables.
fn vehicle_file(dir: &Path, name: &str, width: f64, max_accel: f64) -> PathBuf {
    let path = dir.join(name);
    let text = format!(
        "[daemon]\nrate = 20.0\n\n[vehicle]\nkinematics = \"bicycle\"\nwheelbase = 0.65\n\
         track = 0.605\nlength = 0.98\nwidth = {width:?}\nrear_overhang = 0.165\n\
         max_speed = 1.5\nmax_accel = {max_accel:?}\nmax_steer = 0.461\nmax_steer_rate = 1.0\n\n\
         [mpc]\nq_s = 1.0\n"
    );
    std::fs::write(&path, text).expect("write the vehicle file");
    path
}

#[test]
fn a_vehicle_file_replaces_the_profile_and_a_bad_one_is_refused_naming_file_and_field() {
    let dir = std::env::temp_dir().join(format!("serp-sil-vehicle-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    // 3 m wide in a 2.4 m corridor: the body touches both walls from the start.
    let wide = vehicle_file(&dir, "wide.toml", 3.0, 1.0);
    let (_sim, _, first) = spawn_on_free_ports(1, START_LIMIT, |p| {
        let mut cmd = sim_command(p[0], &["--no-stdin", "--duration", "5"]);
        cmd.arg("--vehicle").arg(&wide);
        cmd
    });
    assert_eq!(
        first["collided"], true,
        "the file's body is the one checked"
    );

    let bad = vehicle_file(&dir, "bad.toml", 0.745, -1.0);
    let out = sim_command(1, &["--no-stdin", "--vehicle"])
        .arg(&bad)
        .output()
        .expect("run serp-sim");
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("bad.toml") && err.contains("max_accel"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
