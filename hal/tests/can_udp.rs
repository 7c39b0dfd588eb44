//! Cannelloni-format UDP transport over loopback: ordering and content, peer filtering,
//! malformed-input accounting, multi-frame datagrams, packing, sharing through an `Arc`.

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use serp_hal::can::cannelloni::{self, Opcode};
use serp_hal::can::{AnyTransport, CanError, CanFrame, CanId, CanTransport, UdpTransport, open};
use tokio::net::UdpSocket;
use tokio::time::timeout;

/// Longest a test waits for one frame or datagram.
const WAIT: Duration = Duration::from_secs(5);

/// The reference cannelloni test vector: seq 7, frames 0x111, 0x421, 0x18FF50E5.
const VECTOR: [u8; 31] = [
    0x02, 0x00, 0x07, 0x00, 0x03, 0x00, 0x00, 0x01, 0x11, 0x08, 0x00, 0x96, 0x00, 0x00, 0x00, 0x00,
    0x00, 0x00, 0x00, 0x00, 0x04, 0x21, 0x01, 0x01, 0x98, 0xff, 0x50, 0xe5, 0x02, 0xaa, 0xbb,
];

fn std_id(raw: u16) -> CanId {
    CanId::standard(raw).expect("test id in range")
}

/// A varied sequence of `n` frames: classic, extended, remote and FD.
fn sample_frames(n: usize) -> Vec<CanFrame> {
    (0..n)
        .map(|i| {
            let b = i as u8;
            let frame = match i % 4 {
                0 => CanFrame::new(std_id((i % 0x800) as u16), &[b, b ^ 0xFF, 1, 2][..i % 5]),
                1 => CanFrame::new(CanId::Extended(0x1800_0000 | i as u32), &[b; 8]),
                2 => CanFrame::new_remote(std_id(0x7FF), (i % 9) as u8),
                _ => CanFrame::new_fd(std_id(0x123), &[b; 24], i % 8 == 3, false),
            };
            frame.expect("sample frames are valid")
        })
        .collect()
}

async fn recv_one(t: &impl CanTransport) -> CanFrame {
    timeout(WAIT, t.recv())
        .await
        .expect("no frame within 5 s")
        .expect("recv failed")
}

/// A transport whose peer is a raw UDP socket the test drives directly.
async fn transport_with_raw_peer() -> (UdpTransport, UdpSocket) {
    let peer = UdpSocket::bind("127.0.0.1:0").await.expect("bind peer");
    let peer_addr = peer.local_addr().expect("peer addr");
    let local: SocketAddr = "127.0.0.1:0".parse().expect("addr");
    let t = UdpTransport::bind(local, peer_addr)
        .await
        .expect("bind transport");
    (t, peer)
}

#[tokio::test]
async fn frames_arrive_in_order_with_ids_and_data_intact() {
    let (a, b) = UdpTransport::loopback_pair().await.expect("pair");
    let frames = sample_frames(200);
    for frame in &frames {
        a.send(frame).await.expect("send");
    }
    for expected in &frames {
        assert_eq!(&recv_one(&b).await, expected);
    }
    let (sa, sb) = (a.stats(), b.stats());
    assert_eq!((sa.frames_sent, sa.packets_sent), (200, 200));
    assert_eq!((sb.frames_received, sb.packets_received), (200, 200));
    assert_eq!((sb.malformed_dropped, sb.foreign_dropped), (0, 0));
}

#[tokio::test]
async fn foreign_datagrams_are_dropped_and_not_counted_as_frames() {
    let (a, b) = UdpTransport::loopback_pair().await.expect("pair");
    let stranger = UdpSocket::bind("127.0.0.1:0").await.expect("bind stranger");
    // A well-formed packet, but from the wrong address.
    stranger
        .send_to(&VECTOR, b.local_addr())
        .await
        .expect("inject");
    stranger
        .send_to(b"junk", b.local_addr())
        .await
        .expect("inject");
    let real = CanFrame::new(std_id(0x211), &[0, 1, 0xF0, 0, 0, 0, 0, 7]).expect("frame");
    a.send(&real).await.expect("send");
    assert_eq!(recv_one(&b).await, real);
    let s = b.stats();
    assert_eq!(s.foreign_dropped, 2);
    assert_eq!(s.frames_received, 1);
    assert_eq!(s.malformed_dropped, 0);
}

#[tokio::test]
async fn malformed_datagrams_from_the_peer_are_counted_and_skipped() {
    let (t, peer) = transport_with_raw_peer().await;
    let garbage: [&[u8]; 6] = [
        b"",
        &[2, 0, 0],                               // truncated header
        &[3, 0, 0, 0, 0],                         // bad version
        &[2, 9, 0, 0, 0],                         // unknown opcode
        &[2, 0, 0, 0, 1, 0, 0, 1, 0x11, 9],       // classic len 9
        &[2, 0, 0, 0, 2, 0, 0, 1, 0x11, 1, 0xAA], // count says 2, holds 1
    ];
    for g in garbage {
        peer.send_to(g, t.local_addr()).await.expect("inject");
    }
    peer.send_to(&VECTOR, t.local_addr())
        .await
        .expect("send vector");
    assert_eq!(recv_one(&t).await.id(), std_id(0x111));
    let s = t.stats();
    assert_eq!(s.malformed_dropped, 6);
    assert_eq!(s.foreign_dropped, 0);
    assert_eq!((s.packets_received, s.frames_received), (1, 3));
}

#[tokio::test]
async fn ack_packets_are_dropped_as_unsupported() {
    let (t, peer) = transport_with_raw_peer().await;
    peer.send_to(&[2, Opcode::Ack as u8, 0, 0, 0], t.local_addr())
        .await
        .expect("ack");
    peer.send_to(&VECTOR, t.local_addr()).await.expect("vector");
    assert_eq!(recv_one(&t).await.id(), std_id(0x111));
    assert_eq!(t.stats().malformed_dropped, 1);
}

#[tokio::test]
async fn multi_frame_datagram_is_delivered_frame_by_frame() {
    let (t, peer) = transport_with_raw_peer().await;
    peer.send_to(&VECTOR, t.local_addr())
        .await
        .expect("send vector");
    let got = [recv_one(&t).await, recv_one(&t).await, recv_one(&t).await];
    assert_eq!(got[0].to_string(), "111#0096000000000000");
    assert_eq!(got[1].to_string(), "421#01");
    assert_eq!(got[2].to_string(), "18FF50E5#AABB");
    let s = t.stats();
    assert_eq!((s.packets_received, s.frames_received), (1, 3));
}

#[tokio::test]
async fn send_batch_packs_frames_and_numbers_packets() {
    let (t, peer) = transport_with_raw_peer().await;
    let t = t.with_max_packet(200);
    let frames = sample_frames(100);
    t.send_batch(&frames).await.expect("batch");
    let mut buf = vec![0u8; 65_536];
    let mut decoded = Vec::new();
    let mut seqs = Vec::new();
    while decoded.len() < frames.len() {
        let (n, _) = timeout(WAIT, peer.recv_from(&mut buf))
            .await
            .expect("datagram within 5 s")
            .expect("recv");
        assert!(n <= 200, "datagram of {n} bytes exceeds the 200-byte limit");
        let header = cannelloni::decode_into(&buf[..n], &mut decoded).expect("valid packet");
        seqs.push(header.seq);
    }
    assert_eq!(decoded, frames);
    assert!(
        seqs.len() > 1 && seqs.len() < frames.len(),
        "{} packets",
        seqs.len()
    );
    let expected: Vec<u8> = (0..seqs.len() as u8).collect();
    assert_eq!(seqs, expected);
    let s = t.stats();
    assert_eq!((s.frames_sent, s.packets_sent), (100, seqs.len() as u64));
}

#[tokio::test]
async fn one_shared_transport_serves_a_sender_and_a_receiver_task() {
    let (a, b) = UdpTransport::loopback_pair().await.expect("pair");
    let (a, b) = (Arc::new(a), Arc::new(b));
    // b echoes every frame back to a.
    let echo = {
        let b = Arc::clone(&b);
        tokio::spawn(async move {
            for _ in 0..50 {
                let f = recv_one(&*b).await;
                b.send(&f).await.expect("echo");
            }
        })
    };
    let frames = sample_frames(50);
    let receiver = {
        let a = Arc::clone(&a);
        tokio::spawn(async move {
            let mut got = Vec::new();
            for _ in 0..50 {
                got.push(recv_one(&*a).await);
            }
            got
        })
    };
    for f in &frames {
        a.send(f).await.expect("send");
    }
    assert_eq!(receiver.await.expect("receiver task"), frames);
    echo.await.expect("echo task");
    assert_eq!(a.stats().frames_received, 50);
}

#[tokio::test]
async fn open_with_a_udp_spec_gives_a_working_transport() {
    let peer = UdpSocket::bind("127.0.0.1:0").await.expect("bind peer");
    let spec = format!("udp://127.0.0.1:0,{}", peer.local_addr().expect("addr"));
    let t = open(&spec).await.expect("open");
    assert!(matches!(t, AnyTransport::Udp(_)));
    assert!(t.name().starts_with("udp://127.0.0.1:"));
    assert!(!t.name().starts_with("udp://127.0.0.1:0,"), "{}", t.name());
    let frame = CanFrame::new(std_id(0x421), &[1]).expect("frame");
    t.send(&frame).await.expect("send");
    let mut buf = [0u8; 64];
    let (n, _) = timeout(WAIT, peer.recv_from(&mut buf))
        .await
        .expect("datagram")
        .expect("recv");
    assert_eq!(&buf[..n], &[2, 0, 0, 0, 1, 0, 0, 4, 0x21, 1, 1]);
}

#[tokio::test]
async fn open_with_an_unusable_address_is_a_bind_error() {
    // 192.0.2.1 (TEST-NET-1) is never a local address, so binding must fail.
    let err = open("udp://192.0.2.1:20000,127.0.0.1:20001")
        .await
        .expect_err("must fail");
    assert!(matches!(err, CanError::Bind { .. }), "{err}");
    assert!(err.to_string().contains("192.0.2.1:20000"), "{err}");
}
