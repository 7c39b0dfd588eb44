//! Checks `hal/dbc/agilex_v2.dbc` against the `serp_hal::agilex` codec with cantools.
//!
//! A seeded generator makes a few hundred commands and feedback frames with the codec; they are
//! written as JSON (id, hex payload, the codec's own raw and physical decoding) and
//! `hal/tests/cantools_check.py` decodes and re-encodes each one with cantools, failing on any
//! disagreement. Needs `python3` with the PyPI package `cantools` (`./scripts/test` installs it).

use std::error::Error;
use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::{Map, Value, json};
use serp_hal::agilex::{
    self, Brake, ControlMode, ControlModeRequest, Decivolts, ErrorBits, ErrorClear, Message, Milli,
    Motion, Odometry, SystemState, VehicleState,
};

type TestResult = Result<(), Box<dyn Error>>;

const SEED: u64 = 0x5e4b_a617_e000_0002;
const ROUNDS: usize = 60; // × 7 message kinds, plus the vendor examples
const INSTALL_HINT: &str = "run ./scripts/test, which installs cantools \
                            (python3 -m pip install cantools)";

/// SplitMix64: a tiny seeded generator, so the frames are the same on every run.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    fn bits<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0; N];
        for b in &mut out {
            *b = self.next().to_le_bytes()[0];
        }
        out
    }

    /// Uniform in [-40, 40): covers the whole ±32.767 range and saturation beyond it.
    fn physical(&mut self) -> f64 {
        let unit = (self.next() >> 11) as f64 / (1u64 << 53) as f64;
        -40.0 + 80.0 * unit
    }
}

fn random_motion(rng: &mut Rng) -> Result<Motion, Box<dyn Error>> {
    let (a, b, c, d) = (
        rng.physical(),
        rng.physical(),
        rng.physical(),
        rng.physical(),
    );
    Ok(Motion::new(a, b, c, d)?)
}

fn random_state(rng: &mut Rng) -> SystemState {
    let [state, mode, v0, v1, e0, e1, count] = rng.bits::<7>();
    SystemState {
        vehicle_state: VehicleState::from_raw(state % 4),
        control_mode: ControlMode::from_raw(if mode < 128 { mode % 3 } else { mode }),
        battery: Decivolts::from_raw(u16::from_be_bytes([v0, v1])),
        errors: ErrorBits::from_bits(u16::from_be_bytes([e0, e1])),
        count,
    }
}

fn random_messages(rng: &mut Rng) -> Result<Vec<Message>, Box<dyn Error>> {
    let mut out = Vec::new();
    for _ in 0..ROUNDS {
        let [brake, mode, code] = rng.bits::<3>();
        out.push(Message::MotionCommand(random_motion(rng)?));
        out.push(Message::MotionState(random_motion(rng)?));
        out.push(Message::SystemState(random_state(rng)));
        out.push(Message::Odometry(Odometry {
            left_mm: i32::from_be_bytes(rng.bits()),
            right_mm: i32::from_be_bytes(rng.bits()),
        }));
        out.push(Message::Brake(if brake % 2 == 0 {
            Brake::Release
        } else {
            Brake::Lock
        }));
        out.push(Message::ControlModeRequest(if mode % 2 == 0 {
            ControlModeRequest::Standby
        } else {
            ControlModeRequest::Can
        }));
        out.push(Message::ErrorClear(ErrorClear { code }));
    }
    Ok(out)
}

/// The three worked examples from the vendor documentation.
fn vendor_examples() -> Result<Vec<Message>, Box<dyn Error>> {
    Ok(vec![
        Message::MotionCommand(Motion::new(0.15, 0.0, 0.0, 0.0)?),
        Message::MotionCommand(Motion::new(0.0, 0.0, 0.0, 0.2)?),
        Message::MotionCommand(Motion::new(-1.0, 0.0, 0.0, -0.576)?),
    ])
}

/// One named signal: its raw bus integer and its physical value.
type Signal = (&'static str, i64, f64);

fn milli(name: &'static str, m: Milli) -> Signal {
    (name, m.raw().into(), m.to_f64())
}

fn int(name: &'static str, v: impl Into<i64> + Copy) -> Signal {
    (name, v.into(), v.into() as f64)
}

fn motion_signals(m: &Motion) -> Vec<Signal> {
    vec![
        milli("LinearVelocity", m.linear),
        milli("AngularVelocity", m.angular),
        milli("LateralVelocity", m.lateral),
        milli("SteeringAngle", m.steering),
    ]
}

fn state_signals(s: &SystemState) -> Vec<Signal> {
    vec![
        int("VehicleState", s.vehicle_state.raw()),
        int("ControlMode", s.control_mode.raw()),
        ("BatteryVoltage", s.battery.raw().into(), s.battery.volts()),
        int("ErrorBits", s.errors.bits()),
        int("Count", s.count),
    ]
}

/// The DBC sender and signals of a message, named as in the DBC.
fn dbc_view(message: &Message) -> (&'static str, Vec<Signal>) {
    match message {
        Message::MotionCommand(m) => ("HOST", motion_signals(m)),
        Message::MotionState(m) => ("BASE", motion_signals(m)),
        Message::SystemState(s) => ("BASE", state_signals(s)),
        Message::Odometry(o) => {
            let signals = vec![int("LeftWheel", o.left_mm), int("RightWheel", o.right_mm)];
            ("BASE", signals)
        }
        Message::Brake(b) => ("HOST", vec![int("Brake", u8::from(*b == Brake::Lock))]),
        Message::ControlModeRequest(r) => {
            let can = u8::from(*r == ControlModeRequest::Can);
            ("HOST", vec![int("RequestedMode", can)])
        }
        Message::ErrorClear(e) => ("HOST", vec![int("ErrorCode", e.code)]),
    }
}

/// Encodes `message`, checks the codec decodes its own bytes back, and describes the frame as
/// JSON using the codec's decoding (not the generator's input).
fn frame_json(message: &Message) -> Result<Value, Box<dyn Error>> {
    let frame = agilex::encode(message);
    let decoded = agilex::decode(frame.id, frame.payload())?;
    assert_eq!(&decoded, message, "codec round trip of {frame:?}");
    let (sender, signals) = dbc_view(&decoded);
    let hex: String = frame.payload().iter().map(|b| format!("{b:02x}")).collect();
    let mut raw = Map::new();
    let mut physical = Map::new();
    for (name, r, p) in signals {
        raw.insert(name.into(), json!(r));
        physical.insert(name.into(), json!(p));
    }
    Ok(json!({"id": frame.id, "data": hex, "sender": sender, "raw": raw, "signals": physical}))
}

fn hal_path(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(relative)
}

/// Fails with the install hint unless `python3` can import cantools.
fn require_cantools() {
    let probe = Command::new("python3")
        .args(["-c", "import cantools"])
        .output();
    match probe {
        Err(e) => panic!("cannot run python3 ({e}): {INSTALL_HINT}"),
        Ok(out) if !out.status.success() => panic!(
            "python3 cannot import cantools ({}): {INSTALL_HINT}",
            String::from_utf8_lossy(&out.stderr).trim()
        ),
        Ok(_) => {}
    }
}

fn run_checker(json_path: &Path) -> Result<std::process::Output, Box<dyn Error>> {
    Ok(Command::new("python3")
        .arg(hal_path("tests/cantools_check.py"))
        .arg(hal_path("dbc/agilex_v2.dbc"))
        .arg(json_path)
        .output()?)
}

#[test]
fn agilex_dbc_agrees_with_codec_under_cantools() -> TestResult {
    require_cantools();
    let mut messages = vendor_examples()?;
    messages.extend(random_messages(&mut Rng(SEED))?);
    let frames = messages
        .iter()
        .map(frame_json)
        .collect::<Result<Vec<_>, _>>()?;
    let json_path =
        std::env::temp_dir().join(format!("serp_agilex_dbc_{}.json", std::process::id()));
    std::fs::write(
        &json_path,
        serde_json::to_vec(&json!({ "frames": frames }))?,
    )?;
    let out = run_checker(&json_path);
    let _ = std::fs::remove_file(&json_path);
    let out = out?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    println!("{stdout}");
    assert!(
        out.status.success(),
        "cantools disagrees with the codec or the DBC is invalid ({}):\n{stdout}{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let expected = format!("{} frames of 7 message types", messages.len());
    assert!(stdout.contains(&expected), "unexpected summary: {stdout}");
    Ok(())
}

#[test]
fn agilex_dbc_checker_detects_a_mismatch() -> TestResult {
    // The checker must be able to fail: claim 0.15 m/s is 0.151 m/s.
    require_cantools();
    let mut frame = frame_json(&vendor_examples()?[0])?;
    frame["signals"]["LinearVelocity"] = json!(0.151);
    let json_path =
        std::env::temp_dir().join(format!("serp_agilex_dbc_bad_{}.json", std::process::id()));
    std::fs::write(
        &json_path,
        serde_json::to_vec(&json!({ "frames": [frame] }))?,
    )?;
    let out = run_checker(&json_path);
    let _ = std::fs::remove_file(&json_path);
    let out = out?;
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(out.status.code(), Some(1), "checker output:\n{stdout}");
    assert!(stdout.contains("MISMATCH id 0x111"), "{stdout}");
    assert!(stdout.contains("never exercised"), "{stdout}");
    Ok(())
}
