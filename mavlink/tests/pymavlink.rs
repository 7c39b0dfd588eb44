//! serp-mavlink against pymavlink (PyPI), an implementation written by others: frames and
//! signatures either side makes are read and verified by the other.

use mavlink::dialects::ardupilotmega::{
    COMMAND_LONG_DATA, HEARTBEAT_DATA, MavCmd, MavMessage, MavType, PARAM_SET_DATA,
};
use serp_mavlink::{Check, Encoder, SecretKey, Sender, Signer, Verifier, frames};
use std::io::Write;
use std::path::PathBuf;
use std::process::{Command, Stdio};

fn peer() -> Command {
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/pymavlink_peer.py");
    let mut command = Command::new("python3");
    command.arg(script);
    command
}

fn key() -> SecretKey {
    SecretKey::from_passphrase("interop passphrase")
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Vec<u8> {
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).unwrap())
        .collect()
}

#[test]
fn frames_pymavlink_signed_verify_here_and_its_replay_is_refused() {
    let out = peer()
        .args(["sign", &key().to_hex(), "5"])
        .output()
        .expect("python3 with pymavlink (pip install -r scripts/requirements-test.txt)");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let datagrams: Vec<Vec<u8>> = text.split_whitespace().map(unhex).collect();
    assert_eq!(datagrams.len(), 3);
    let mut verifier = Verifier::new(key(), 0);
    let mut wrong = Verifier::new(SecretKey::from_passphrase("another"), 0);
    let mut checks = Vec::new();
    for datagram in &datagrams {
        let frame = frames(datagram).next().expect("a frame");
        assert_eq!(frame.signature().map(|s| s.link_id), Some(5));
        assert_eq!(wrong.check(&frame), Check::BadSignature);
        checks.push((frame.decode().unwrap(), verifier.check(&frame)));
    }
    assert!(matches!(
        &checks[0],
        (MavMessage::COMMAND_LONG(c), Check::Valid)
            if c.command == MavCmd::MAV_CMD_COMPONENT_ARM_DISARM && c.param2 == 21196.0
    ));
    assert!(
        matches!(&checks[1], (MavMessage::HEARTBEAT(h), Check::Valid) if h.mavtype == MavType::MAV_TYPE_GCS)
    );
    assert_eq!(checks[2].1, Check::Replayed);
}

#[test]
fn frames_signed_here_verify_in_pymavlink() {
    let sender = Sender {
        system_id: 1,
        component_id: 1,
    };
    let mut signed = Encoder::signing(sender, Signer::new(key(), 2));
    let mut other = Encoder::signing(sender, Signer::new(SecretKey::from_passphrase("x"), 2));
    let mut plain = Encoder::new(sender);
    let beat = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 15,
        mavtype: MavType::MAV_TYPE_GROUND_ROVER,
        ..Default::default()
    });
    let set = MavMessage::PARAM_SET(PARAM_SET_DATA {
        param_value: 1.5,
        target_system: 1,
        target_component: 1,
        param_id: "MPC_ETA".into(),
        ..Default::default()
    });
    let kill = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
        ..Default::default()
    });
    let lines = [
        signed.encode(&beat),
        signed.encode(&set),
        signed.encode(&kill),
        other.encode(&beat),
        plain.encode(&beat),
    ]
    .map(|f| hex(f.as_slice()));
    let mut child = peer()
        .args(["verify", &key().to_hex()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3");
    let mut stdin = child.stdin.take().unwrap();
    writeln!(stdin, "{}", lines.join("\n")).unwrap();
    drop(stdin);
    let out = child.wait_with_output().unwrap();
    let replies: Vec<serde_json::Value> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(replies.len(), 5, "{replies:?}");
    for (reply, kind) in replies[..3]
        .iter()
        .zip(["HEARTBEAT", "PARAM_SET", "COMMAND_LONG"])
    {
        assert_eq!(reply["types"], serde_json::json!([kind]), "{reply}");
        assert_eq!(reply["good"], 1, "{reply}");
    }
    assert_eq!(replies[1]["fields"][0]["param_id"], "MPC_ETA");
    assert_eq!(replies[1]["fields"][0]["param_value"], 1.5);
    let refused = |reply: &serde_json::Value| {
        reply["types"] == serde_json::json!([]) || reply["error"].is_string()
    };
    assert!(refused(&replies[3]), "another key: {}", replies[3]);
    assert!(refused(&replies[4]), "unsigned: {}", replies[4]);
}
