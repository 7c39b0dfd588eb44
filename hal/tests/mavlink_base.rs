//! The MAVLink base driver's behaviour that needs no vehicle: its identity on the link, and
//! clear start-up failures. (The driver against the ArduPilot Rover emulator is tested in
//! serp-sim's `tests/mavlink_base.rs`.)

use serp_hal::base::mavlink::ONBOARD_COMPUTER_COMPONENT;
use serp_hal::base::{BaseError, MavlinkBase, MavlinkConfig};
use std::time::Duration;
use tokio::net::UdpSocket;
use tokio::time::{Instant, timeout};

/// Offsets in a MAVLink 2 frame: component id, message id (3 bytes), payload start.
const COMPID: usize = 6;
const MSGID: usize = 7;
const PAYLOAD: usize = 10;

fn quick() -> MavlinkConfig {
    MavlinkConfig {
        startup_timeout: Duration::from_millis(400),
        ..MavlinkConfig::hunter2()
    }
}

#[tokio::test]
async fn the_driver_heartbeats_as_an_onboard_computer_and_times_out_without_a_vehicle() {
    let peer = UdpSocket::bind("127.0.0.1:0").await.expect("bind");
    let port = peer.local_addr().expect("addr").port();
    let t0 = Instant::now();
    let driver = tokio::spawn(async move {
        MavlinkBase::start(&format!("udpout:127.0.0.1:{port}"), quick()).await
    });
    let mut buf = [0u8; 300];
    let n = timeout(Duration::from_millis(300), peer.recv(&mut buf))
        .await
        .expect("a heartbeat at once")
        .expect("recv");
    let frame = &buf[..n];
    assert_eq!(frame[0], 0xfd, "MAVLink 2");
    assert_eq!(frame[COMPID], ONBOARD_COMPUTER_COMPONENT);
    assert_eq!(&frame[MSGID..MSGID + 3], &[0, 0, 0], "HEARTBEAT");
    assert_eq!(frame[PAYLOAD + 4], 18, "MAV_TYPE_ONBOARD_CONTROLLER");
    assert_eq!(frame[PAYLOAD + 5], 8, "MAV_AUTOPILOT_INVALID");
    match driver.await.expect("task") {
        Err(BaseError::StartupTimeout(what)) => assert!(what.contains("no HEARTBEAT"), "{what}"),
        Err(other) => panic!("wrong error {other:?}"),
        Ok(_) => panic!("started without a vehicle"),
    }
    let took = t0.elapsed();
    assert!(
        took >= Duration::from_millis(400) && took < Duration::from_millis(900),
        "{took:?}"
    );
}

#[tokio::test]
async fn a_bad_connection_string_is_a_link_error() {
    for address in ["bogus:1.2.3.4:5", "serial:/dev/serp-no-such-port:57600"] {
        match MavlinkBase::start(address, quick()).await {
            Err(BaseError::Link(what)) => assert!(what.contains(address), "{what}"),
            Err(other) => panic!("{address}: wrong error {other:?}"),
            Ok(_) => panic!("{address} opened"),
        }
    }
}
