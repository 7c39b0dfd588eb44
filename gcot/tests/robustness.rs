//! Malformed input is an error value, never a panic; routes stay sound on random graphs.

mod common;

use std::path::Path;

use common::{copy_mini, fixture};
use proptest::prelude::*;
use serde_json::Value;
use serp_gcot::{
    DEFAULT_TOUCH_TOLERANCE, Edge, EdgeState, Node, SceneGraph, load_hovsg, parse_json, to_json,
};

/// Keys of both file formats, so random objects often look almost right.
const KEYS: &[&str] = &[
    "scene",
    "root",
    "id",
    "tag",
    "floors",
    "rooms",
    "objects",
    "position",
    "size",
    "edges",
    "from",
    "to",
    "width",
    "state",
    "embedding",
    "embeddings",
    "affordances",
    "description",
    "floor_id",
    "room_id",
    "object_id",
    "name",
    "vertices",
    "room_height",
    "floor_height",
];

fn json_value() -> impl Strategy<Value = Value> {
    let leaf = prop_oneof![
        Just(Value::Null),
        any::<bool>().prop_map(Value::Bool),
        any::<f64>()
            .prop_map(|x| serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)),
        any::<i64>().prop_map(|x| Value::Number(x.into())),
        prop_oneof![Just(String::new()), "[a-z_]{1,8}", "open|blocked"].prop_map(Value::String),
    ];
    leaf.prop_recursive(5, 64, 6, |inner| {
        prop_oneof![
            prop::collection::vec(inner.clone(), 0..6).prop_map(Value::Array),
            prop::collection::vec((prop::sample::select(KEYS), inner), 0..6).prop_map(|kv| {
                Value::Object(kv.into_iter().map(|(k, v)| (k.to_owned(), v)).collect())
            }),
        ]
    })
}

/// JSON pointers of every value inside `v`.
fn pointers(v: &Value, at: String, out: &mut Vec<String>) {
    match v {
        Value::Array(a) => a
            .iter()
            .enumerate()
            .for_each(|(i, x)| pointers(x, format!("{at}/{i}"), out)),
        Value::Object(o) => o
            .iter()
            .for_each(|(k, x)| pointers(x, format!("{at}/{k}"), out)),
        _ => {}
    }
    out.push(at);
}

fn home_value() -> Value {
    serde_json::from_str(&std::fs::read_to_string(fixture("home.json")).unwrap()).unwrap()
}

proptest! {
    #[test]
    fn random_bytes_never_panic(bytes in prop::collection::vec(any::<u8>(), 0..512)) {
        let _ = parse_json(&String::from_utf8_lossy(&bytes), Path::new("fuzz.json"));
    }

    #[test]
    fn random_json_never_panics(v in json_value()) {
        let _ = parse_json(&v.to_string(), Path::new("fuzz.json"));
    }

    /// One value of the home fixture replaced by a random one: an error or a graph that
    /// survives its own round trip.
    #[test]
    fn mutated_fixture_never_panics(pick in any::<prop::sample::Index>(), v in json_value()) {
        let mut doc = home_value();
        let mut all = Vec::new();
        pointers(&doc, String::new(), &mut all);
        let at = &all[pick.index(all.len())];
        if let Some(slot) = doc.pointer_mut(at) {
            *slot = v;
        }
        if let Ok(g) = parse_json(&doc.to_string(), Path::new("home.json")) {
            prop_assert_eq!(parse_json(&to_json(&g), Path::new("again.json")).unwrap(), g);
        }
    }

    /// Random rooms on a 4 × 4 grid and random passages between them.
    #[test]
    fn routes_use_only_open_wide_passages(
        edges in prop::collection::vec((0..16usize, 0..16usize, 0.3..1.5f64, any::<bool>()), 0..40),
        from in 0..16usize,
        to in 0..16usize,
        width in prop::option::of(0.3..1.5f64),
    ) {
        let mut g = SceneGraph::new("grid", Node::new("root", "building", [0.0; 3])).unwrap();
        g.add_floor(Node::new("f", "floor", [0.0; 3])).unwrap();
        let centre = |i: usize| [(i % 4) as f64 * 3.0, (i / 4) as f64 * 3.0, 1.0];
        for i in 0..16 {
            g.add_room("f", Node::new(format!("r{i}"), "room", centre(i))).unwrap();
        }
        for (a, b, w, blocked) in edges {
            let (pa, pb) = (centre(a), centre(b));
            let mid = [(pa[0] + pb[0]) / 2.0, (pa[1] + pb[1]) / 2.0, 1.0];
            let mut e = Edge::new(format!("r{a}"), format!("r{b}"), mid, w);
            if blocked {
                e.state = EdgeState::Blocked;
            }
            // Self edges and duplicates are refused; the rest are added.
            let _ = g.add_edge(e);
        }
        let (from, to) = (format!("r{from}"), format!("r{to}"));
        if let Some(r) = g.route(&from, &to, width).unwrap() {
            prop_assert_eq!(r.rooms.first(), Some(&from));
            prop_assert_eq!(r.rooms.last(), Some(&to));
            prop_assert_eq!(r.doors.len() + 1, r.rooms.len());
            for (k, &d) in r.doors.iter().enumerate() {
                let e = &g.edges()[d];
                prop_assert_eq!(e.state, EdgeState::Open);
                prop_assert!(width.is_none_or(|w| e.width >= w));
                prop_assert!(e.joins(&r.rooms[k], &r.rooms[k + 1]));
            }
            let polyline: f64 = r.waypoints.windows(2)
                .map(|w| (0..3).map(|k| (w[1][k] - w[0][k]).powi(2)).sum::<f64>().sqrt())
                .sum();
            prop_assert!((polyline - r.length).abs() < 1e-9);
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    /// One file of the HOV-SG export replaced by random bytes or random JSON.
    #[test]
    fn corrupted_hovsg_export_never_panics(
        file in prop::sample::select(&["floors/0.json", "rooms/0_1.json", "objects/0_2_0.json"][..]),
        content in prop_oneof![
            prop::collection::vec(any::<u8>(), 0..256),
            json_value().prop_map(|v| v.to_string().into_bytes()),
        ],
    ) {
        let dir = tempfile::tempdir().unwrap();
        let graph = copy_mini(dir.path());
        std::fs::write(graph.join(file), content).unwrap();
        let _ = load_hovsg(dir.path(), DEFAULT_TOUCH_TOLERANCE);
    }
}
