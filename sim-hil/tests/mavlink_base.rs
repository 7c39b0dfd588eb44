//! serp-hal's MAVLink base driver against the ArduPilot Rover emulator on loopback UDP:
//! start-up, motion and turn direction, GUID_TIMEOUT, pilot takeover, a missing EKF origin,
//! lost heartbeat and telemetry, refused arming, and junk on the link.

use mavlink::dialects::ardupilotmega::{
    HEARTBEAT_DATA, MavAutopilot, MavMessage, MavModeFlag, MavState, MavType,
};
use mavlink::{MAVLinkV2MessageRaw, MavHeader, MessageData};
use serp_core::kinematics::Control;
use serp_hal::base::mavlink::GUIDED_MODE;
use serp_hal::base::{Base, BaseError, Health, MavlinkBase, MavlinkConfig};
use serp_sim::ardupilot::{ArduRover, ArduRoverLink, GUIDED};
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::time::{Instant, sleep, timeout};

/// A loopback UDP port that was free a moment ago.
fn free_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .map(|a| a.port())
        .expect("bind an ephemeral loopback port")
}

/// The emulator listening (`udpin`) and the driver sending to it (`udpout`).
async fn pair(rover: ArduRover) -> (ArduRoverLink, Result<MavlinkBase, BaseError>) {
    let port = free_port();
    let sim = ArduRoverLink::spawn(&format!("udpin:127.0.0.1:{port}"), rover)
        .await
        .expect("emulator opens its port");
    let address = format!("udpout:127.0.0.1:{port}");
    let base = MavlinkBase::start(&address, MavlinkConfig::hunter2()).await;
    (sim, base)
}

async fn started() -> (ArduRoverLink, MavlinkBase) {
    let (sim, base) = pair(ArduRover::hunter2()).await;
    (sim, base.expect("start-up completes"))
}

/// The other way round: the driver listening (`udpin`, on the returned port), the emulator
/// sending to it.
async fn started_listening() -> (ArduRoverLink, MavlinkBase, u16) {
    let port = free_port();
    let driver = tokio::spawn(async move {
        MavlinkBase::start(&format!("udpin:127.0.0.1:{port}"), MavlinkConfig::hunter2()).await
    });
    sleep(Duration::from_millis(50)).await;
    let sim = ArduRoverLink::spawn(&format!("udpout:127.0.0.1:{port}"), ArduRover::hunter2())
        .await
        .expect("emulator connects");
    let base = driver.await.expect("task").expect("start-up completes");
    (sim, base, port)
}

/// Waits for `want`, failing after `within`; returns how long it took.
async fn wait_health(base: &MavlinkBase, want: Health, within: Duration) -> Duration {
    let t0 = Instant::now();
    let mut rx = base.health();
    let reached = timeout(within, rx.wait_for(|h| *h == want))
        .await
        .is_ok_and(|r| r.is_ok());
    assert!(
        reached,
        "health never became {want:?} within {within:?}; it is {:?}",
        *rx.borrow()
    );
    t0.elapsed()
}

fn speed(sim: &ArduRoverLink) -> f64 {
    sim.with(|r| r.vehicle().actual()).v
}

/// Polls until the simulated vehicle is faster than `v`, failing after `within`.
async fn wait_speed_above(sim: &ArduRoverLink, v: f64, within: Duration) {
    let t0 = Instant::now();
    while speed(sim) <= v {
        assert!(t0.elapsed() < within, "vehicle never exceeded {v} m/s");
        sleep(Duration::from_millis(20)).await;
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn start_up_switches_to_guided_and_arms_with_the_driver_listening() {
    let (sim, base, _) = started_listening().await;
    assert_eq!(*base.health().borrow(), Health::Ready);
    let vehicle = base.vehicle().expect("vehicle learnt");
    assert_eq!((vehicle.system, vehicle.component), (1, 1));
    assert_eq!((vehicle.custom_mode, vehicle.armed), (GUIDED_MODE, true));
    assert_eq!(
        (sim.with(|r| r.mode()), sim.with(|r| r.armed())),
        (GUIDED, true)
    );
    let frames = base.feedback().borrow().frames;
    sleep(Duration::from_millis(500)).await;
    let per_second = (base.feedback().borrow().frames - frames) * 2;
    assert!(per_second >= 20, "≥ 10 Hz of each stream: {per_second}/s");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_left_turn_setpoint_drives_the_vehicle_forward_and_left() {
    let (sim, base) = started().await;
    base.command(Control { v: 0.8, steer: 0.3 }).expect("ready");
    sleep(Duration::from_millis(2000)).await;
    let pose = sim.with(|r| r.vehicle().pose());
    let actual = sim.with(|r| r.vehicle().actual());
    assert!(pose.x > 0.9, "moved forward: {pose:?}");
    assert!(
        pose.theta > 0.3,
        "turned left (counter-clockwise): {pose:?}"
    );
    assert!((actual.v - 0.8).abs() < 0.02, "speed {actual:?}");
    assert!(
        (actual.steer - 0.3).abs() < 0.02,
        "δ = atan(ωL/v): {actual:?}"
    );
    let f = *base.feedback().borrow();
    assert!((f.speed - 0.8).abs() < 0.05, "feedback speed {f:?}");
    assert!(f.yaw_rate > 0.3, "left turn has a positive yaw rate {f:?}");
    assert!((f.steer - 0.3).abs() < 0.05, "feedback steering {f:?}");
    let pose_fb = base.pose().expect("LOCAL_POSITION_NED seen");
    assert!((pose_fb.x - pose.x).abs() < 0.1 && (pose_fb.y - pose.y).abs() < 0.1);
    base.stop_now().await.expect("stop sent");
    sleep(Duration::from_millis(900)).await;
    assert!(speed(&sim).abs() < 0.01, "stopped: {}", speed(&sim));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn guid_timeout_stops_the_vehicle_three_seconds_after_the_driver_is_gone() {
    let (sim, base) = started().await;
    base.command(Control { v: 1.0, steer: 0.0 }).expect("ready");
    wait_speed_above(&sim, 0.95, Duration::from_secs(2)).await;
    drop(base);
    let gone = Instant::now();
    sleep(Duration::from_millis(2500)).await;
    assert!(
        speed(&sim) > 0.95,
        "still driving the last target before GUID_TIMEOUT"
    );
    assert_eq!(sim.with(|r| r.guid_timeouts()), 0);
    tokio::time::sleep_until(gone + Duration::from_millis(4400)).await;
    assert!(speed(&sim).abs() < 0.01, "stopped: {}", speed(&sim));
    assert_eq!(sim.with(|r| r.guid_timeouts()), 1);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn pilot_takeover_is_rc_takeover_and_nothing_resumes_when_guided_returns() {
    let (sim, base) = started().await;
    base.command(Control { v: 0.5, steer: 0.0 }).expect("ready");
    wait_speed_above(&sim, 0.4, Duration::from_secs(2)).await;
    sim.with(|r| r.pilot_takeover());
    let took = wait_health(&base, Health::RcTakeover, Duration::from_millis(1300)).await;
    assert!(
        took <= Duration::from_millis(1100),
        "next heartbeat: {took:?}"
    );
    assert_eq!(
        base.command(Control { v: 0.5, steer: 0.0 }),
        Err(BaseError::NotReady(Health::RcTakeover))
    );
    sim.with(|r| r.pilot_release());
    wait_health(&base, Health::Ready, Duration::from_millis(1300)).await;
    let accepted = sim.with(|r| r.targets_accepted());
    sleep(Duration::from_millis(800)).await;
    assert!(
        sim.with(|r| r.targets_accepted()) > accepted + 5,
        "zero targets flow"
    );
    assert!(speed(&sim).abs() < 0.01, "no motion until commanded again");
    base.command(Control { v: 0.5, steer: 0.0 })
        .expect("ready again");
    sim.with(|r| r.disarm());
    wait_health(&base, Health::RcTakeover, Duration::from_millis(1300)).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn without_an_ekf_origin_targets_are_ignored_and_the_vehicle_stays_still() {
    let (sim, base) = started().await;
    sim.with(|r| r.set_origin(false));
    base.command(Control { v: 1.0, steer: 0.2 }).expect("ready");
    sleep(Duration::from_millis(1000)).await;
    assert_eq!(sim.with(|r| r.vehicle().pose()).x, 0.0);
    assert_eq!(sim.with(|r| r.targets_accepted()), 0);
    assert!(
        sim.with(|r| r.targets_refused()) >= 15,
        "20 Hz targets arrived"
    );
    assert_eq!(
        *base.health().borrow(),
        Health::Ready,
        "ArduPilot gives no sign"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_lost_heartbeat_is_feedback_lost_after_its_timeout() {
    let (sim, base) = started().await;
    base.command(Control { v: 0.5, steer: 0.0 }).expect("ready");
    sim.with(|r| r.mute_heartbeat(true));
    let lost = wait_health(&base, Health::FeedbackLost, Duration::from_millis(2700)).await;
    assert!(
        lost >= Duration::from_millis(400),
        "telemetry kept it alive: {lost:?}"
    );
    assert!(matches!(
        base.command(Control::default()),
        Err(BaseError::NotReady(Health::FeedbackLost))
    ));
    sim.with(|r| r.mute_heartbeat(false));
    wait_health(&base, Health::Ready, Duration::from_millis(1300)).await;
    sleep(Duration::from_millis(1200)).await;
    assert!(
        speed(&sim).abs() < 0.01,
        "setpoint was zeroed: {}",
        speed(&sim)
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn lost_telemetry_is_feedback_lost_within_its_timeout() {
    let (sim, base) = started().await;
    drop(sim);
    let lost = wait_health(&base, Health::FeedbackLost, Duration::from_millis(600)).await;
    assert!(lost >= Duration::from_millis(250), "{lost:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn refused_arming_fails_start_up_with_the_vehicles_answer() {
    let mut rover = ArduRover::hunter2();
    rover.set_arming_allowed(false);
    let (sim, base) = pair(rover).await;
    match base {
        Err(BaseError::Refused(what)) => {
            assert!(what.contains("MAV_CMD_COMPONENT_ARM_DISARM"), "{what}");
            assert!(what.contains("MAV_RESULT_FAILED"), "{what}");
        }
        Err(other) => panic!("wrong error {other:?}"),
        Ok(_) => panic!("start-up succeeded without arming"),
    }
    assert!(!sim.with(|r| r.armed()));
}

/// A HEARTBEAT frame from `system`/`component`; with `invalid_type` its MAV_TYPE byte is
/// out of range (CRC still valid), so it fails to parse.
fn heartbeat_frame(system: u8, component: u8, invalid_type: bool) -> Vec<u8> {
    let header = MavHeader {
        system_id: u32::from(system),
        component_id: component,
        sequence: 0,
    };
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let mut raw = MAVLinkV2MessageRaw::new();
    raw.serialize_message(header, &hb);
    let mut bytes = raw.raw_bytes().to_vec();
    if invalid_type {
        let len = bytes[1] as usize;
        bytes[10 + 4] = 200;
        let crc = mavlink::calculate_crc(&bytes[1..10 + len], HEARTBEAT_DATA::EXTRA_CRC);
        bytes[10 + len..12 + len].copy_from_slice(&crc.to_le_bytes());
    }
    bytes
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn junk_and_foreign_messages_are_counted_and_change_nothing() {
    let (sim, base, port) = started_listening().await;
    let junk = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let to = format!("127.0.0.1:{port}");
    let (ignored, malformed) = (base.ignored_messages(), base.malformed_messages());
    let mut corrupted = heartbeat_frame(1, 1, false);
    corrupted[12] ^= 0xff;
    for datagram in [
        vec![0xfd, 0x09, 0x00],
        (0u8..=255).collect(),
        corrupted,
        heartbeat_frame(1, 1, true),
        heartbeat_frame(255, 190, false),
    ] {
        junk.send_to(&datagram, &to).await.expect("send junk");
    }
    sleep(Duration::from_millis(300)).await;
    assert!(
        base.malformed_messages() > malformed,
        "the bad MAV_TYPE is counted"
    );
    assert!(
        base.ignored_messages() > ignored,
        "the GCS heartbeat is ignored"
    );
    assert_eq!(*base.health().borrow(), Health::Ready);
    base.command(Control { v: 0.5, steer: 0.0 })
        .expect("still ready");
    wait_speed_above(&sim, 0.3, Duration::from_secs(2)).await;
}
