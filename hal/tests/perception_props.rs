//! Property tests of the perception feed codec: arbitrary frames round-trip, arbitrary bytes
//! never panic the decoder.

use proptest::prelude::*;
use serp_core::kinematics::Pose;
use serp_hal::perception::{Object, Perception};

fn name() -> impl Strategy<Value = heapless::String<32>> {
    "[a-z0-9_]{0,32}".prop_map(|s| heapless::String::try_from(s.as_str()).unwrap_or_default())
}

fn object() -> impl Strategy<Value = Object> {
    (name(), name(), -50.0f32..50.0, -50.0f32..50.0).prop_map(|(id, tag, x, y)| Object {
        id,
        tag,
        at: [x, y],
    })
}

fn frame() -> impl Strategy<Value = Perception> {
    (
        any::<u32>(),
        any::<u64>(),
        proptest::option::of((-1e3f64..1e3, -1e3f64..1e3, -10.0f64..10.0)),
        proptest::collection::vec((-30.0f32..30.0, -30.0f32..30.0), 0..300),
        proptest::collection::vec(object(), 0..8),
    )
        .prop_map(|(seq, stamp_us, pose, points, objects)| Perception {
            seq,
            stamp_us,
            pose: pose.map(|(x, y, t)| Pose::new(x, y, t)),
            points: points.into_iter().map(|(x, y)| [x, y]).collect(),
            objects,
        })
}

proptest! {
    #[test]
    fn frames_round_trip(p in frame()) {
        let mut bytes = Vec::new();
        p.encode(&mut bytes).unwrap();
        prop_assert_eq!(Perception::decode(&bytes).unwrap(), p);
    }

    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..600)) {
        let _ = Perception::decode(&bytes);
        let mut with_magic = b"SRPF\x01".to_vec();
        with_magic.extend_from_slice(&bytes);
        let _ = Perception::decode(&with_magic);
    }
}
