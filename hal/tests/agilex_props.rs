//! Property tests of the AgileX v2 codec: decoding never panics and classifies its errors,
//! encoding round-trips exactly for bus values and within one LSB for physical values.

use proptest::collection::vec;
use proptest::prelude::*;
use serp_hal::agilex::{
    self, Brake, ControlMode, ControlModeRequest, Decivolts, DecodeError, ErrorBits, ErrorClear,
    Message, Milli, Motion, Odometry, SystemState, VehicleState, ids,
};

/// One LSB of a 0.001-scaled signal, with room for f64 rounding.
const MILLI_LSB: f64 = 0.001 + 1e-12;

fn any_id() -> impl Strategy<Value = u16> {
    prop_oneof![proptest::sample::select(ids::ALL.to_vec()), any::<u16>()]
}

fn any_milli() -> impl Strategy<Value = Milli> {
    any::<i16>().prop_map(Milli::from_raw)
}

fn any_motion() -> impl Strategy<Value = Motion> {
    (any_milli(), any_milli(), any_milli(), any_milli()).prop_map(|(a, b, c, d)| Motion {
        linear: a,
        angular: b,
        lateral: c,
        steering: d,
    })
}

fn any_state() -> impl Strategy<Value = SystemState> {
    any::<(u8, u8, u16, u16, u8)>().prop_map(|(v, m, b, e, count)| SystemState {
        vehicle_state: VehicleState::from_raw(v),
        control_mode: ControlMode::from_raw(m),
        battery: Decivolts::from_raw(b),
        errors: ErrorBits::from_bits(e),
        count,
    })
}

fn any_message() -> impl Strategy<Value = Message> {
    prop_oneof![
        any_motion().prop_map(Message::MotionCommand),
        any_motion().prop_map(Message::MotionState),
        any_state().prop_map(Message::SystemState),
        any::<(i32, i32)>().prop_map(|(l, r)| Message::Odometry(Odometry {
            left_mm: l,
            right_mm: r
        })),
        prop_oneof![Just(Brake::Lock), Just(Brake::Release)].prop_map(Message::Brake),
        prop_oneof![
            Just(ControlModeRequest::Can),
            Just(ControlModeRequest::Standby)
        ]
        .prop_map(Message::ControlModeRequest),
        any::<u8>().prop_map(|code| Message::ErrorClear(ErrorClear { code })),
    ]
}

/// Turns a codec error into a proptest failure carrying its message.
fn fail(e: impl std::fmt::Display) -> TestCaseError {
    TestCaseError::fail(e.to_string())
}

/// Truncation toward zero within one LSB: not larger in magnitude (but for the 1e-9 snap of
/// `fixed::SNAP_COUNTS`), less than 1 LSB off.
fn truncated_within_lsb(input: f64, sent: Milli) -> bool {
    let out = sent.to_f64();
    let clamped = input.clamp(-32.768, 32.767);
    (out - clamped).abs() < MILLI_LSB && out.abs() <= clamped.abs() + 1.1e-9
}

proptest! {
    #[test]
    fn agilex_decode_never_panics(id in any_id(), data in vec(any::<u8>(), 0..=16)) {
        match agilex::decode(id, &data) {
            Ok(msg) => {
                prop_assert_eq!(msg.id(), id);
                prop_assert!((1..=8).contains(&data.len()));
                // What we decode, we re-encode to a frame that decodes the same.
                let f = agilex::encode(&msg);
                prop_assert_eq!(agilex::decode(f.id, f.payload()), Ok(msg));
            }
            Err(DecodeError::UnknownId { id: e }) => {
                prop_assert_eq!(e, id);
                prop_assert!(!ids::ALL.contains(&id));
            }
            Err(DecodeError::LongFrame { actual, .. }) => prop_assert!(actual > 8),
            Err(DecodeError::ShortFrame { expected, actual, .. }) => {
                prop_assert!(actual < expected);
                prop_assert_eq!(actual, data.len());
            }
            Err(DecodeError::InvalidValue { byte, value, .. }) => {
                prop_assert_eq!(data.get(byte), Some(&value));
            }
        }
    }

    #[test]
    fn agilex_encode_decode_exact_for_bus_values(msg in any_message()) {
        let f = agilex::encode(&msg);
        prop_assert_eq!(f.len, 8);
        prop_assert!(f.data[f.len..].iter().all(|&b| b == 0), "padding not zero: {:?}", f);
        prop_assert_eq!(agilex::decode(f.id, f.payload()), Ok(msg));
    }

    #[test]
    fn agilex_motion_round_trip_within_one_lsb(
        v in -40.0f64..40.0, w in -40.0f64..40.0, y in -40.0f64..40.0, d in -1.0f64..1.0,
    ) {
        let cmd = Motion::new(v, w, y, d).map_err(fail)?;
        let f = agilex::encode(&Message::MotionCommand(cmd));
        let back = agilex::decode(f.id, f.payload()).map_err(fail)?;
        let Message::MotionCommand(m) = back else {
            return Err(TestCaseError::fail(format!("decoded as {back:?}")));
        };
        for (input, sent) in [(v, m.linear), (w, m.angular), (y, m.lateral), (d, m.steering)] {
            prop_assert!(truncated_within_lsb(input, sent), "{} → {:?}", input, sent);
        }
    }

    #[test]
    fn agilex_battery_within_one_lsb(volts in 0.0f64..6553.5) {
        let dv = Decivolts::from_volts(volts).map_err(fail)?;
        prop_assert!(dv.volts() <= volts + 1e-9 && volts - dv.volts() < 0.1 + 1e-9);
    }
}
