//! A flood of the operator link from a socket of its own, as fast as loopback takes it: a
//! third each of garbage starting with a MAVLink magic byte, PARAM_SETs of an unknown name,
//! and GCS heartbeats of system 77 — input a budget must hold back and that must never cost
//! a kill.

use mavlink::dialects::ardupilotmega::{
    HEARTBEAT_DATA, MavAutopilot, MavMessage, MavParamType, MavType, PARAM_SET_DATA,
};
use serp_mavlink::{Encoder, Sender};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// The three datagrams the flood repeats.
fn datagrams() -> [Vec<u8>; 3] {
    let mut encoder = Encoder::new(Sender {
        system_id: 77,
        component_id: 1,
    });
    let set = encoder.encode(&MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 1.0,
        target_system: 1,
        target_component: 1,
        param_id: "NO_SUCH_PARAM".into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    }));
    let beat = encoder.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        ..Default::default()
    }));
    let garbage = (0..40u8)
        .map(|i| if i == 0 { 0xFD } else { i.wrapping_mul(37) })
        .collect();
    [garbage, set.to_vec(), beat.to_vec()]
}

/// Floods `to` until `stop` is set; `sent` counts the datagrams sent (updated as it goes).
pub fn flood_until(to: SocketAddr, stop: &AtomicBool, sent: &AtomicU64) {
    let Ok(socket) = UdpSocket::bind("127.0.0.1:0") else {
        return;
    };
    let kinds = datagrams();
    let mut n = 0u64;
    while !stop.load(Ordering::Relaxed) {
        for datagram in &kinds {
            // A full receive buffer on serpd's side is the point of a flood: ignore it.
            let _ = socket.send_to(datagram, to);
        }
        n += 3;
        if n.is_multiple_of(3000) {
            sent.store(n, Ordering::Relaxed);
        }
    }
    sent.store(n, Ordering::Relaxed);
}
