//! Software-in-the-loop, across processes: `serp-sim` (the AgileX firmware, vehicle and world)
//! on one side of a CAN bus, the hal's AgileX `Base` driver on the other. The same test runs
//! over the cannelloni-format UDP transport (everywhere) and over real SocketCAN on vcan0
//! (natively where vcan0 exists, else inside the project's qemu VM: `scripts/vcan-vm`).

use serp_core::kinematics::Control;
use serp_hal::agilex::{self, Message, Motion};
use serp_hal::base::{AgileXBase, AgileXConfig, Base, Health};
use serp_hal::can::{self, CanFrame, CanId, CanTransport};
use serp_hal::perception::Perception;
use serp_tests::{JsonChild, binary, drive, example, field, free_udp_ports, repo, wait_health};
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::time::sleep;

const TRACK: f64 = 0.605;

fn spawn_sim(bus: &str, feed: Option<&str>) -> JsonChild {
    let mut cmd = Command::new(binary("serp-sim", "serp-sim"));
    cmd.args(["--bus", bus, "--state-period", "0.05", "--scenario"])
        .arg(repo().join("sim-hil/scenarios/corridor.toml"));
    if let Some(feed) = feed {
        cmd.args(["--feed", feed]);
    }
    JsonChild::spawn(cmd)
}

fn errors(v: &serde_json::Value) -> u64 {
    v["errors"].as_u64().unwrap_or(0)
}

/// Sends a raw motion command a few times while the base is in standby.
async fn poke_in_standby(bus: &impl CanTransport) {
    let motion = Motion::new(0.5, 0.0, 0.0, 0.0).unwrap_or(Motion::ZERO);
    let f = agilex::encode(&Message::MotionCommand(motion));
    let frame = CanFrame::new(CanId::standard(f.id).unwrap(), f.payload()).unwrap();
    for _ in 0..15 {
        bus.send(&frame).await.unwrap();
        sleep(Duration::from_millis(20)).await;
    }
}

async fn sil(sim_bus: &str, host_bus: &str, feed: Option<&str>) {
    let mut sim = spawn_sim(sim_bus, feed);
    let first = sim
        .wait_for(Duration::from_secs(20), |_| true)
        .expect("sim prints state");
    assert_eq!(first.1["mode"], "Standby", "the base boots in standby");
    let host = Arc::new(
        can::open(host_bus)
            .await
            .expect("open the host side of the bus"),
    );
    println!("SIL over {}", host.name());

    // Standby: motion commands are ignored until 0x421 asks for CAN control.
    poke_in_standby(&*host).await;
    let state = sim.latest().expect("sim still running");
    assert_eq!(
        (state["mode"].as_str(), field(&state, "speed")),
        (Some("Standby"), 0.0)
    );

    let base = AgileXBase::start(host.clone(), AgileXConfig::hunter2())
        .await
        .expect("start-up handshake");
    wait_health(&base, Health::Ready, Duration::from_secs(2)).await;
    check_odometry(&base, &sim).await;

    // Watchdog: the host goes silent; the base stops ~500 ms later and flags the loss.
    base.command(Control { v: 0.4, steer: 0.0 }).unwrap();
    sleep(Duration::from_millis(300)).await;
    drop(base);
    let silent_at = Instant::now();
    let (flagged_at, _) = sim
        .wait_for(Duration::from_secs(5), |v| errors(v) & 0x200 != 0)
        .expect("watchdog error bit");
    let delay = flagged_at.duration_since(silent_at).as_secs_f64();
    println!("watchdog tripped {delay:.3} s after the host went silent");
    assert!((0.4..1.5).contains(&delay), "watchdog after {delay} s");
    sim.wait_for(Duration::from_secs(3), |v| field(v, "speed") == 0.0)
        .expect("the base stops after the watchdog");

    // E-stop: reported by the driver as a health event; the vehicle stays stopped.
    let base = AgileXBase::start(host.clone(), AgileXConfig::hunter2())
        .await
        .expect("second start-up");
    wait_health(&base, Health::Ready, Duration::from_secs(2)).await;
    drive(&base, Control { v: 0.3, steer: 0.0 }, 0.5).await;
    sim.say("estop on");
    wait_health(&base, Health::EStop, Duration::from_secs(2)).await;
    assert!(base.command(Control { v: 0.3, steer: 0.0 }).is_err());
    sim.wait_for(Duration::from_secs(3), |v| {
        v["estop"] == true && field(v, "speed") == 0.0
    })
    .expect("vehicle stopped under E-stop");
    sim.say("quit");
}

/// Drives straight then on an arc; odometry must match the commanded motion and the truth.
async fn check_odometry(base: &impl Base, sim: &JsonChild) {
    let start = base.feedback().borrow().odometry;
    let truth0 = sim.latest().expect("sim state");
    drive(base, Control { v: 0.5, steer: 0.0 }, 2.0).await;
    drive(base, Control { v: 0.5, steer: 0.2 }, 2.0).await;
    base.command(Control::default()).unwrap();
    sleep(Duration::from_millis(900)).await;
    let fb = *base.feedback().borrow();
    let travelled = 0.5 * (fb.odometry[0] - start[0] + fb.odometry[1] - start[1]);
    // 0.5 m/s for 4 s, less the 0.5 s ramps at 1 m/s² at both ends (≈ 0.125 m each).
    let expected = 0.5 * 4.0;
    println!("odometry travelled {travelled:.3} m, commanded ≈ {expected:.3} m");
    assert!(
        (travelled - expected).abs() < 0.2 * expected,
        "{travelled} vs {expected}"
    );
    let turned = (fb.odometry[1] - start[1] - (fb.odometry[0] - start[0])) / TRACK;
    let truth = sim.latest().expect("sim state");
    let heading = truth["pose"][2].as_f64().unwrap_or(f64::NAN)
        - truth0["pose"][2].as_f64().unwrap_or(f64::NAN);
    println!("odometry heading change {turned:.3} rad, ground truth {heading:.3} rad");
    assert!(heading > 0.2, "the arc turned left: {heading}");
    assert!((turned - heading).abs() < 0.05, "{turned} vs {heading}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sil_over_udp() {
    // The feed listener takes its port from the kernel first; the bus ports are picked free.
    let listener = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    let feed_port = listener.local_addr().unwrap().port();
    let p = free_udp_ports(3);
    let sim = format!("udp://127.0.0.1:{},127.0.0.1:{}", p[0], p[1]);
    let host = format!("udp://127.0.0.1:{},127.0.0.1:{}", p[1], p[0]);
    let feed = format!("udp://127.0.0.1:{},127.0.0.1:{feed_port}", p[2]);
    let scan = tokio::spawn(async move {
        let mut buf = vec![0; 65536];
        let n = listener.recv(&mut buf).await.unwrap();
        Perception::decode(&buf[..n]).unwrap()
    });
    sil(&sim, &host, Some(&feed)).await;
    let scan = scan.await.unwrap();
    let pose = scan.pose.expect("the feed carries the pose");
    println!("perception feed: {} points at {pose:?}", scan.points.len());
    // The corridor is 2.4 m wide: the scan sees both walls within ~1.3 m.
    assert!(scan.points.len() > 100, "{} points", scan.points.len());
    assert!(
        scan.points
            .iter()
            .any(|p| p[1].abs() < 1.4 && p[1].abs() > 1.0)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs vcan0: runs natively where it exists, else through scripts/vcan-vm"]
async fn sil_over_vcan0() {
    // A third socket on the bus: a candump-equivalent printing decoded frames during the run.
    let mut dump = Command::new(example("serp-hal", "can_dump"));
    dump.args(["vcan0", "--count", "400"])
        .stdout(std::process::Stdio::piped());
    let dump = dump.spawn().expect("start can_dump");
    sil("vcan0", "vcan0", None).await;
    let out = dump.wait_with_output().expect("can_dump output");
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<_> = text.lines().collect();
    println!("can_dump saw {} frames, e.g.:", lines.len());
    for line in lines.iter().filter(|l| l.contains("211#")).take(2) {
        println!("  {line}");
    }
    assert_eq!(lines.len(), 400, "can_dump printed every frame it counted");
    for decoded in [
        "ControlModeRequest(Can)",
        "SystemState",
        "MotionState",
        "MotionCommand",
    ] {
        assert!(text.contains(decoded), "can_dump shows {decoded}");
    }
}

#[test]
fn a_bad_scenario_is_refused_naming_file_and_line() {
    let dir = std::env::temp_dir().join(format!("serp-sil-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(
        &path,
        "name = \"bad\"\n[robot]\nprofile = \"hunter2\"\nstart = [0.0, 0.0]\n",
    )
    .unwrap();
    let out = Command::new(binary("serp-sim", "serp-sim"))
        .args(["--bus", "udp://127.0.0.1:1,127.0.0.1:2", "--scenario"])
        .arg(&path)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("bad.toml") && err.contains("line 4"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
