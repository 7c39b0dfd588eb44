//! Unit tests of the AgileX v2 codec: vendor vectors, layouts, errors, scaling, steering.

use super::*;

const L: f64 = HUNTER2_WHEELBASE_M;
const W: f64 = HUNTER2_TRACK_M;

fn motion_cmd(linear: f64, angular: f64, lateral: f64, steering: f64) -> Message {
    match Motion::new(linear, angular, lateral, steering) {
        Ok(m) => Message::MotionCommand(m),
        Err(e) => panic!("test input rejected: {e}"),
    }
}

fn raw(value: f64) -> i16 {
    match Milli::from_f64(value) {
        Ok(m) => m.raw(),
        Err(e) => panic!("test input rejected: {e}"),
    }
}

fn sample_messages() -> Vec<Message> {
    let state = SystemState {
        vehicle_state: VehicleState::Unknown(0x7f),
        control_mode: ControlMode::Remote(2),
        battery: Decivolts::from_raw(0xfffe),
        errors: ErrorBits::from_bits(0x8001),
        count: 255,
    };
    vec![
        motion_cmd(1.5, -0.3, 0.0, 0.576),
        Message::MotionState(Motion {
            linear: Milli::from_raw(i16::MIN),
            angular: Milli::from_raw(i16::MAX),
            lateral: Milli::from_raw(-1),
            steering: Milli::from_raw(1),
        }),
        Message::Brake(Brake::Lock),
        Message::Brake(Brake::Release),
        Message::SystemState(state),
        Message::Odometry(Odometry {
            left_mm: i32::MIN,
            right_mm: i32::MAX,
        }),
        Message::ControlModeRequest(ControlModeRequest::Can),
        Message::ControlModeRequest(ControlModeRequest::Standby),
        Message::ErrorClear(ErrorClear {
            code: ErrorClear::ALL_NON_CRITICAL,
        }),
    ]
}

#[test]
fn agilex_vendor_vector_linear() {
    let f = encode(&motion_cmd(0.15, 0.0, 0.0, 0.0));
    assert_eq!(f.id, 0x111);
    assert_eq!(f.len, 8);
    assert_eq!(f.data, [0x00, 0x96, 0, 0, 0, 0, 0, 0]);
}

#[test]
fn agilex_vendor_vector_steering() {
    let f = encode(&motion_cmd(0.0, 0.0, 0.0, 0.2));
    assert_eq!(f.data, [0, 0, 0, 0, 0, 0, 0x00, 0xC8]);
}

#[test]
fn agilex_vendor_vector_reverse_full_lock() {
    let f = encode(&motion_cmd(-1.0, 0.0, 0.0, -0.576));
    assert_eq!(f.data, [0xfc, 0x18, 0, 0, 0, 0, 0xfd, 0xc0]);
}

#[test]
fn agilex_event_frames_are_padded_to_eight_bytes() {
    let cases = [
        (
            Message::ControlModeRequest(ControlModeRequest::Can),
            0x421,
            1,
        ),
        (
            Message::ControlModeRequest(ControlModeRequest::Standby),
            0x421,
            0,
        ),
        (Message::Brake(Brake::Lock), 0x131, 1),
        (Message::Brake(Brake::Release), 0x131, 0),
        (Message::ErrorClear(ErrorClear { code: 0xff }), 0x441, 0xff),
    ];
    for (msg, id, byte0) in cases {
        let f = encode(&msg);
        assert_eq!((f.id, f.len, f.payload()[0]), (id, 8, byte0), "{msg:?}");
        assert_eq!(f.data[1..], [0; 7], "{msg:?} padding");
    }
}

#[test]
fn agilex_cannelloni_vector_frames_decode() {
    // The two AgileX frames of the reference cannelloni test vector.
    let motion = decode(0x111, &[0x00, 0x96, 0, 0, 0, 0, 0, 0]);
    assert_eq!(motion, Ok(motion_cmd(0.15, 0.0, 0.0, 0.0)));
    let mode = decode(0x421, &[0x01]);
    assert_eq!(
        mode,
        Ok(Message::ControlModeRequest(ControlModeRequest::Can))
    );
}

#[test]
fn agilex_event_frames_accept_sdk_padding() {
    let padded = [0x01, 0, 0, 0, 0, 0, 0, 0];
    assert_eq!(
        decode(0x421, &padded),
        Ok(Message::ControlModeRequest(ControlModeRequest::Can))
    );
    assert_eq!(decode(0x131, &padded[..2]), Ok(Message::Brake(Brake::Lock)));
    assert_eq!(
        decode(0x441, &[0x05, 0xaa]),
        Ok(Message::ErrorClear(ErrorClear { code: 5 }))
    );
}

#[test]
fn agilex_round_trip_every_message() {
    for msg in sample_messages() {
        let f = encode(&msg);
        assert_eq!(f.id, msg.id());
        assert_eq!(decode(f.id, f.payload()), Ok(msg), "{msg:?} via {f:?}");
    }
}

#[test]
fn agilex_system_state_layout() {
    let data = [0x01, 0x02, 0x01, 0x0e, 0x01, 0x02, 0xaa, 0x33];
    let Ok(Message::SystemState(s)) = decode(0x211, &data) else {
        panic!("0x211 did not decode as system state");
    };
    assert_eq!(s.vehicle_state, VehicleState::EStop);
    assert_eq!(s.control_mode, ControlMode::Remote(2));
    assert_eq!(s.battery.raw(), 270);
    assert!((s.battery.volts() - 27.0).abs() < 1e-12);
    assert_eq!(s.errors.bits(), 0x0102);
    assert_eq!(s.count, 0x33);
    assert!(!s.allows_can_motion());
    // Reserved byte 6 is ignored on decode and sent as zero.
    let f = encode(&Message::SystemState(s));
    assert_eq!(f.data, [0x01, 0x02, 0x01, 0x0e, 0x01, 0x02, 0x00, 0x33]);
}

#[test]
fn agilex_system_state_enums() {
    assert_eq!(VehicleState::from_raw(0), VehicleState::Normal);
    assert_eq!(VehicleState::from_raw(2), VehicleState::Exception);
    assert_eq!(VehicleState::from_raw(9), VehicleState::Unknown(9));
    assert_eq!(ControlMode::from_raw(0), ControlMode::Standby);
    assert_eq!(ControlMode::from_raw(1), ControlMode::Can);
    assert_eq!(ControlMode::from_raw(3), ControlMode::Remote(3));
    for b in 0..=255u8 {
        assert_eq!(VehicleState::from_raw(b).raw(), b);
        assert_eq!(ControlMode::from_raw(b).raw(), b);
    }
}

#[test]
fn agilex_allows_can_motion_only_in_can_without_estop() {
    let mut s = SystemState {
        vehicle_state: VehicleState::Normal,
        control_mode: ControlMode::Can,
        battery: Decivolts::from_raw(252),
        errors: ErrorBits::NONE,
        count: 0,
    };
    assert!(s.allows_can_motion());
    s.control_mode = ControlMode::Standby;
    assert!(!s.allows_can_motion());
    s.control_mode = ControlMode::Can;
    s.vehicle_state = VehicleState::EStop;
    assert!(!s.allows_can_motion());
}

#[test]
fn agilex_error_bits() {
    let e = ErrorBits::from_bits(0x0102);
    assert!(e.is_set(1) && e.is_set(8));
    assert!(!e.is_set(0) && !e.is_set(15) && !e.is_set(16));
    assert!(e.contains(ErrorBits::from_bits(0x0100)));
    assert!(!e.contains(ErrorBits::from_bits(0x0101)));
    assert!(ErrorBits::NONE.is_empty() && !e.is_empty());
}

#[test]
fn agilex_odometry_layout() {
    let data = [0xff, 0xff, 0xff, 0xfe, 0x01, 0x02, 0x03, 0x04];
    let expected = Odometry {
        left_mm: -2,
        right_mm: 0x0102_0304,
    };
    assert_eq!(decode(0x311, &data), Ok(Message::Odometry(expected)));
    assert_eq!(encode(&Message::Odometry(expected)).data, data);
}

#[test]
fn agilex_motion_state_layout() {
    let data = [0x05, 0xdc, 0xff, 0x9c, 0x00, 0x01, 0xfd, 0xc0];
    let Ok(Message::MotionState(m)) = decode(0x221, &data) else {
        panic!("0x221 did not decode as motion state");
    };
    assert_eq!(
        [m.linear, m.angular, m.lateral, m.steering].map(Milli::raw),
        [1500, -100, 1, -576]
    );
    assert!((m.linear.to_f64() - 1.5).abs() < 1e-12);
    assert!((m.steering.to_f64() + 0.576).abs() < 1e-12);
}

#[test]
fn agilex_short_frames_are_errors() {
    for id in [0x111, 0x211, 0x221, 0x311] {
        for len in 0..8 {
            let err = decode(id, &[0u8; 8][..len]);
            let want = DecodeError::ShortFrame {
                id,
                expected: 8,
                actual: len,
            };
            assert_eq!(err, Err(want), "id {id:#x} len {len}");
        }
    }
    for id in [0x131, 0x421, 0x441] {
        let want = DecodeError::ShortFrame {
            id,
            expected: 1,
            actual: 0,
        };
        assert_eq!(decode(id, &[]), Err(want), "id {id:#x}");
    }
}

#[test]
fn agilex_error_messages_name_id_and_lengths() {
    let short = decode(0x211, &[1, 2, 3]).map_err(|e| e.to_string());
    assert_eq!(
        short,
        Err("AgileX frame 0x211 has 3 data bytes, needs at least 8".to_string())
    );
    let unknown = decode(0x7ff, &[]).map_err(|e| e.to_string());
    assert_eq!(
        unknown,
        Err("AgileX frame id 0x7ff is not a known v2 message".to_string())
    );
}

#[test]
fn agilex_unknown_ids_are_errors() {
    for id in [0x000, 0x110, 0x112, 0x121, 0x241, 0x7ff, 0xffff] {
        assert_eq!(
            decode(id, &[0; 8]),
            Err(DecodeError::UnknownId { id }),
            "{id:#x}"
        );
    }
}

#[test]
fn agilex_long_frames_are_errors() {
    let err = decode(0x111, &[0; 9]);
    assert_eq!(
        err,
        Err(DecodeError::LongFrame {
            id: 0x111,
            actual: 9
        })
    );
    let err = decode(0x421, &[1; 64]);
    assert_eq!(
        err,
        Err(DecodeError::LongFrame {
            id: 0x421,
            actual: 64
        })
    );
}

#[test]
fn agilex_undefined_command_values_are_errors() {
    let brake = decode(0x131, &[2]);
    let want = DecodeError::InvalidValue {
        id: 0x131,
        byte: 0,
        value: 2,
    };
    assert_eq!(brake, Err(want));
    let mode = decode(0x421, &[0x05]);
    assert!(matches!(
        mode,
        Err(DecodeError::InvalidValue { value: 5, .. })
    ));
}

#[test]
fn agilex_scaling_truncates_toward_zero() {
    assert_eq!(raw(0.0019), 1);
    assert_eq!(raw(-0.0019), -1);
    assert_eq!(raw(0.0009), 0);
    assert_eq!(raw(-0.0009), 0);
    assert_eq!(raw(1.2345), 1234);
    assert_eq!(raw(-1.2345), -1234);
    assert_eq!(raw(0.4999999), 499);
}

#[test]
fn agilex_scaling_snaps_representation_error() {
    // 1.001 * 1000.0 == 1000.9999999999999 in f64: a bare truncation would send 1000.
    assert!(std::hint::black_box(1.001_f64) * 1000.0 < 1001.0);
    assert_eq!(raw(1.001), 1001);
    assert_eq!(raw(-1.001), -1001);
    // Every bus value survives decode → encode unchanged (744 of them would not with a bare
    // truncation, e.g. -32.763).
    for r in i16::MIN..=i16::MAX {
        assert_eq!(raw(Milli::from_raw(r).to_f64()), r, "raw {r}");
    }
}

#[test]
fn agilex_scaling_saturates() {
    assert_eq!(raw(32.767), i16::MAX);
    assert_eq!(raw(32.7679), i16::MAX);
    assert_eq!(raw(40.0), i16::MAX);
    assert_eq!(raw(-40.0), i16::MIN);
    assert_eq!(raw(f64::MAX), i16::MAX);
    assert_eq!(raw(f64::MIN), i16::MIN);
}

#[test]
fn agilex_non_finite_inputs_are_errors() {
    let e = Motion::new(f64::NAN, 0.0, 0.0, 0.0).map(|_| ());
    assert!(
        matches!(
            e,
            Err(ScaleError {
                field: "linear",
                ..
            })
        ),
        "{e:?}"
    );
    let e = Motion::new(0.0, 0.0, 0.0, f64::INFINITY).map(|_| ());
    assert!(
        matches!(
            e,
            Err(ScaleError {
                field: "steering",
                ..
            })
        ),
        "{e:?}"
    );
    let e = Motion::new(0.0, f64::NEG_INFINITY, 0.0, 0.0).map(|_| ());
    assert!(
        matches!(
            e,
            Err(ScaleError {
                field: "angular",
                ..
            })
        ),
        "{e:?}"
    );
    assert!(Milli::from_f64(f64::NAN).is_err());
    assert!(Decivolts::from_volts(f64::NAN).is_err());
    let msg = Motion::new(0.0, 0.0, f64::NAN, 0.0).map_err(|e| e.to_string());
    assert!(
        matches!(&msg, Err(s) if s.contains("lateral") && s.contains("NaN")),
        "{msg:?}"
    );
}

#[test]
fn agilex_battery_scaling() {
    let dv = |v: f64| Decivolts::from_volts(v).map(Decivolts::raw);
    assert_eq!(dv(25.2), Ok(252));
    assert_eq!(dv(12.34), Ok(123));
    assert_eq!(dv(-1.0), Ok(0));
    assert_eq!(dv(1e9), Ok(u16::MAX));
    assert!((Decivolts::from_raw(252).volts() - 25.2).abs() < 1e-12);
}

#[test]
fn agilex_steering_hunter_numbers() {
    // Known figure: centre 0.461 rad ↔ inner ≈ 0.58 rad on a Hunter 2.0.
    let inner = inner_from_centre(0.461, L, W);
    assert!((inner - 0.58).abs() < 0.01, "inner {inner}");
    let centre = centre_from_inner(HUNTER_MAX_INNER_STEER_RAD, L, W);
    assert!((centre - 0.461).abs() < 0.01, "centre {centre}");
    assert!((inner_from_centre(-0.461, L, W) + inner).abs() < 1e-15);
}

#[test]
fn agilex_steering_matches_closed_forms() {
    for k in 1..100 {
        let phi = f64::from(k) * 0.01;
        let inner = inner_from_centre(phi, L, W);
        let want = (2.0 * L * phi.sin() / (2.0 * L * phi.cos() - W * phi.sin())).atan();
        assert!((inner - want).abs() < 1e-12, "phi {phi}: {inner} vs {want}");
        let back = (2.0 * L * inner.tan() / (2.0 * L + W * inner.tan())).atan();
        assert!((centre_from_inner(inner, L, W) - back).abs() < 1e-12);
    }
}

#[test]
fn agilex_steering_round_trip_and_symmetry() {
    for k in -300..=300 {
        let phi = f64::from(k) * 0.005; // ±1.5 rad, past the inner wheel's 90° point
        let inner = inner_from_centre(phi, L, W);
        assert!(
            (centre_from_inner(inner, L, W) - phi).abs() < 1e-12,
            "phi {phi}"
        );
        assert!(
            inner.abs() >= phi.abs(),
            "inner wheel turns more: {phi} → {inner}"
        );
        assert_eq!(inner_from_centre(-phi, L, W), -inner);
        let centre = centre_from_inner(phi, L, W);
        assert!(
            (inner_from_centre(centre, L, W) - phi).abs() < 1e-12,
            "inner {phi}"
        );
    }
    assert_eq!(inner_from_centre(0.0, L, W), 0.0);
    assert!(
        (inner_from_centre(0.3, L, 0.0) - 0.3).abs() < 1e-15,
        "zero track"
    );
}
