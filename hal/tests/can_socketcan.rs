//! SocketCAN transport tests.
//!
//! - Always run: opening an interface that does not exist (or on a kernel without CAN) gives a
//!   clear error naming the interface and the fix.
//! - Need a real `vcan0` (the project's qemu VM, or `modprobe vcan; ip link add dev vcan0 type
//!   vcan; ip link set up vcan0`): `#[ignore]`d here, run with `-- --ignored` (scripts/test does
//!   so through `scripts/vcan-vm`). `SERP_VCAN_IF` overrides the interface name.

use std::sync::Arc;
use std::time::Duration;

use serp_hal::can::socketcan::kernel_has_socketcan;
use serp_hal::can::{CanError, CanFrame, CanId, CanTransport, SocketCanTransport, open};
use tokio::time::timeout;

/// Longest a vcan test waits for one frame (the VM's CPU is slow).
const WAIT: Duration = Duration::from_secs(10);

/// Whether the vcan tests were asked for through the environment.
fn vcan_enabled() -> bool {
    std::env::var("SERP_VCAN").is_ok_and(|v| v == "1")
}

/// The virtual interface to use.
fn vcan_name() -> String {
    std::env::var("SERP_VCAN_IF").unwrap_or_else(|_| "vcan0".to_owned())
}

fn std_id(raw: u16) -> CanId {
    CanId::standard(raw).expect("test id in range")
}

#[tokio::test]
async fn missing_interface_error_names_it_and_the_fix() {
    let err = SocketCanTransport::open("vcannone7").expect_err("interface cannot exist");
    let text = err.to_string();
    assert!(text.contains("`vcannone7`"), "{text}");
    match err {
        CanError::NoKernelCan { .. } => {
            assert_eq!(kernel_has_socketcan(), Some(false));
            assert!(text.contains("use a udp:// transport or run inside the project's VM"));
        }
        CanError::NoInterface { .. } => {
            assert!(text.contains("sudo modprobe vcan && sudo ip link add dev vcannone7"));
        }
        other => panic!("unexpected error kind: {other}"),
    }
}

#[tokio::test]
async fn opening_vcan0_outside_the_vm_fails_with_a_clear_message() {
    if vcan_enabled() {
        eprintln!("skipped: SERP_VCAN=1, vcan0 is expected to exist");
        return;
    }
    match open("vcan0").await {
        // A developer box with vcan0 set up: nothing to check here.
        Ok(t) => assert_eq!(t.name(), "vcan0"),
        Err(e @ (CanError::NoKernelCan { .. } | CanError::NoInterface { .. })) => {
            assert!(e.to_string().contains("`vcan0`"), "{e}");
        }
        Err(other) => panic!("unclear error for vcan0: {other}"),
    }
}

/// Opens the vcan interface, failing the test with the transport's own advice.
fn open_vcan() -> SocketCanTransport {
    let name = vcan_name();
    SocketCanTransport::open(&name).unwrap_or_else(|e| panic!("cannot open {name}: {e}"))
}

fn vcan_sample_frames() -> Vec<CanFrame> {
    let mut frames = Vec::new();
    for i in 0..40u16 {
        let b = i as u8;
        let frame = match i % 3 {
            0 => CanFrame::new(
                std_id(0x111),
                &[0, b, 0, 0, 0, 0, 0, b][..usize::from(i % 9)],
            ),
            1 => CanFrame::new(CanId::Extended(0x18FF_5000 | u32::from(i)), &[b, 0xBB]),
            _ => CanFrame::new_remote(std_id(0x7FF), b % 9),
        };
        frames.push(frame.expect("sample frames are valid"));
    }
    frames
}

/// Two sockets on vcan0: frames sent on one arrive on the other, intact and counted.
async fn frames_cross_between_two_sockets() {
    let (tx, rx) = (open_vcan(), open_vcan());
    let frames = vcan_sample_frames();
    for f in &frames {
        tx.send(f).await.expect("send on vcan");
    }
    for expected in &frames {
        let got = timeout(WAIT, rx.recv())
            .await
            .expect("frame in time")
            .expect("recv");
        assert_eq!(&got, expected);
    }
    assert_eq!(tx.stats().frames_sent, frames.len() as u64);
    assert_eq!(rx.stats().frames_received, frames.len() as u64);
}

/// CAN FD frames are refused by the classic socket with an explanation, not sent.
async fn fd_frames_are_refused() {
    let t = open_vcan();
    let fd = CanFrame::new_fd(std_id(0x123), &[0; 12], true, false).expect("fd frame");
    let err = t
        .send(&fd)
        .await
        .expect_err("classic socket must refuse FD");
    assert!(matches!(err, CanError::Unsupported { .. }), "{err}");
    assert_eq!(t.stats().frames_sent, 0);
}

/// One `Arc`'d transport is used by a sender task and a receiver task at once.
async fn shared_transport_sends_and_receives_concurrently() {
    let (mine, peer) = (Arc::new(open_vcan()), open_vcan());
    let receiver = {
        let mine = Arc::clone(&mine);
        tokio::spawn(async move { timeout(WAIT, mine.recv()).await })
    };
    let sender = {
        let mine = Arc::clone(&mine);
        tokio::spawn(async move {
            let f = CanFrame::new(std_id(0x421), &[1]).expect("frame");
            mine.send(&f).await
        })
    };
    sender.await.expect("sender task").expect("send");
    let from_mine = timeout(WAIT, peer.recv())
        .await
        .expect("in time")
        .expect("recv");
    assert_eq!(from_mine.to_string(), "421#01");
    let reply = CanFrame::new(std_id(0x211), &[0, 1, 0, 0xF0, 0, 0, 0, 1]).expect("frame");
    peer.send(&reply).await.expect("reply");
    let got = receiver
        .await
        .expect("receiver task")
        .expect("in time")
        .expect("recv");
    assert_eq!(got, reply);
}

/// Serialises the vcan scenarios: they share one bus, so parallel tests would see each other's
/// frames.
static BUS: tokio::sync::Mutex<()> = tokio::sync::Mutex::const_new(());

#[tokio::test]
#[ignore = "needs a real vcan0: scripts/test runs these through scripts/vcan-vm with --ignored"]
async fn vcan_frames_cross_between_two_sockets() {
    let _bus = BUS.lock().await;
    frames_cross_between_two_sockets().await;
}

#[tokio::test]
#[ignore = "needs a real vcan0: scripts/test runs these through scripts/vcan-vm with --ignored"]
async fn vcan_fd_frames_are_refused() {
    let _bus = BUS.lock().await;
    fd_frames_are_refused().await;
}

#[tokio::test]
#[ignore = "needs a real vcan0: scripts/test runs these through scripts/vcan-vm with --ignored"]
async fn vcan_shared_transport_sends_and_receives_concurrently() {
    let _bus = BUS.lock().await;
    shared_transport_sends_and_receives_concurrently().await;
}
