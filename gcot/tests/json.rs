//! The hierarchical JSON format: the fixtures, every validation error, the round trip.

mod common;

use std::path::Path;

use common::{Edit, fixture};
use serde_json::{Value, json};
use serp_gcot::{
    EdgeState, FileErrorKind, GraphError, Node, SceneGraph, load_json, parse_json, save_json,
    to_json,
};

fn home() -> SceneGraph {
    load_json(&fixture("home.json")).unwrap()
}

fn rooms_of(g: &SceneGraph, from: &str, to: &str, width: Option<f64>) -> Option<Vec<String>> {
    g.route(from, to, width).unwrap().map(|r| r.rooms)
}

#[test]
fn home_fixture_loads() {
    let g = home();
    assert_eq!(g.scene(), "home");
    assert_eq!(g.root().id, "house");
    assert_eq!(g.floors().count(), 1);
    assert_eq!(g.rooms().count(), 7);
    assert_eq!(g.objects().count(), 34);
    assert_eq!(g.edges().len(), 7);
    assert!(
        g.edges()
            .iter()
            .all(|e| (0.8..=1.2).contains(&e.width) && e.state == EdgeState::Open)
    );
    assert_eq!(g.object_room("fridge").unwrap().id, "kitchen");
    assert_eq!(g.object_floor("fridge").unwrap().id, "ground_floor");
    let sink = g.node("kitchen_sink").unwrap();
    assert_eq!(
        (sink.tag.as_str(), sink.position, sink.size),
        ("sink", [0.4, 1.0, 0.9], [0.6, 0.8, 0.2])
    );
    assert_eq!(sink.affordances, ["wash", "fill"]);
    assert_eq!(sink.description, "steel sink under the window");
    assert_eq!(g.object_room("bathroom_sink").unwrap().tag, "bathroom");
    let bedrooms = g.rooms().filter(|r| r.tag == "bedroom").count();
    assert_eq!(bedrooms, 2);
    assert_eq!(g.room_objects("kitchen").unwrap().len(), 8);
    assert_eq!(g.neighbours("corridor").unwrap().len(), 5);
    assert_eq!(g.node("kettle").unwrap().description, "");
    assert!(g.objects().all(|o| o.embedding.is_none()));
}

#[test]
fn home_routes_go_through_the_expected_doors_and_avoid_blocked_ones() {
    let mut g = home();
    // Kitchen → bedroom_2: the kitchen–living opening and the wide living-room door are
    // shorter than the length of the corridor.
    let r = g.route("kitchen", "bedroom_2", None).unwrap().unwrap();
    assert_eq!(r.rooms, ["kitchen", "living_room", "corridor", "bedroom_2"]);
    let doors: Vec<_> = r.doors.iter().map(|&d| g.edges()[d].position).collect();
    assert_eq!(doors, [[2.0, 4.0, 1.0], [4.0, 7.0, 1.0], [6.0, 8.25, 1.0]]);
    assert_eq!(r.waypoints.first(), Some(&[2.0, 2.0, 1.3]));
    assert_eq!(r.waypoints.last(), Some(&[8.0, 8.25, 1.3]));
    let polyline: f64 = r
        .waypoints
        .windows(2)
        .map(|w| {
            (0..3)
                .map(|k| (w[1][k] - w[0][k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum();
    assert!((polyline - r.length).abs() < 1e-9);

    // Feedback: the opening is blocked; the kitchen's corridor door is next best.
    g.set_edge_state("living_room", "kitchen", EdgeState::Blocked)
        .unwrap();
    assert_eq!(
        rooms_of(&g, "kitchen", "bedroom_2", None).unwrap(),
        ["kitchen", "corridor", "bedroom_2"]
    );
    // The study has one door; blocking it makes the study unreachable.
    g.set_edge_state("bedroom_2", "study", EdgeState::Blocked)
        .unwrap();
    assert_eq!(rooms_of(&g, "kitchen", "study", None), None);
    // The 0.8 m bathroom door admits a 0.8 m robot, not a 0.85 m one.
    assert!(rooms_of(&g, "bedroom_1", "bathroom", Some(0.8)).is_some());
    assert_eq!(rooms_of(&g, "bedroom_1", "bathroom", Some(0.85)), None);
}

#[test]
fn office_fixture_has_two_floors_joined_by_stairs() {
    let mut g = load_json(&fixture("office.json")).unwrap();
    assert_eq!(g.floors().count(), 2);
    assert_eq!(g.rooms().count(), 9);
    assert_eq!(g.floor_rooms("level_1").unwrap().len(), 4);
    assert_eq!(g.object_floor("printer").unwrap().id, "level_1");
    assert_eq!(g.object_room("laptop").unwrap().id, "open_office");
    assert_eq!(
        rooms_of(&g, "lobby", "open_office", None).unwrap(),
        ["lobby", "corridor_1", "corridor_2", "open_office"]
    );
    // The server room's door is recorded as blocked.
    assert_eq!(
        g.edge("server_room", "corridor_2").unwrap().state,
        EdgeState::Blocked
    );
    assert_eq!(rooms_of(&g, "lobby", "server_room", None), None);
    g.set_edge_state("corridor_2", "server_room", EdgeState::Open)
        .unwrap();
    assert_eq!(
        rooms_of(&g, "lobby", "server_room", None).unwrap(),
        ["lobby", "corridor_1", "corridor_2", "server_room"]
    );
}

#[test]
fn round_trip_preserves_the_graph() {
    for name in ["home.json", "office.json"] {
        let g = load_json(&fixture(name)).unwrap();
        assert_eq!(parse_json(&to_json(&g), Path::new(name)).unwrap(), g);
    }
    // Mutations, embeddings and a blocked passage survive a file round trip too.
    let mut g = home();
    g.remove_object("remote").unwrap();
    g.move_object("basketball", "living_room", [1.5, 6.0, 0.12])
        .unwrap();
    g.set_edge_state("corridor", "bathroom", EdgeState::Blocked)
        .unwrap();
    let mut ball = Node::new("tennis_ball", "ball", [8.0, 9.0, 0.03]);
    ball.embedding = Some(vec![0.1, -2.5e-7, 3.0e12, 1.0 / 3.0]);
    ball.size = [0.07; 3];
    g.add_object("bedroom_2", ball).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("mutated.json");
    save_json(&g, &file).unwrap();
    assert_eq!(load_json(&file).unwrap(), g);
}

/// The home fixture as a JSON value, changed by `edit`, parsed as `home.json`; the error
/// message.
fn error_after(edit: impl FnOnce(&mut Value)) -> String {
    let text = std::fs::read_to_string(fixture("home.json")).unwrap();
    let mut doc: Value = serde_json::from_str(&text).unwrap();
    edit(&mut doc);
    parse_json(&doc.to_string(), Path::new("home.json"))
        .unwrap_err()
        .to_string()
}

fn room(doc: &mut Value, r: usize) -> &mut Value {
    &mut doc["root"]["floors"][0]["rooms"][r]
}

#[test]
fn shape_errors_name_the_file_and_field() {
    let cases: Vec<(Edit, &str)> = vec![
        (
            Box::new(|d| room(d, 2)["objects"][1]["position"] = json!([1.0, 2.0])),
            "home.json: root.floors[0].rooms[2].objects[1].position: expected 3 numbers, found 2",
        ),
        (
            Box::new(|d| room(d, 0)["size"] = json!([1, "two", 3])),
            "home.json: root.floors[0].rooms[0].size[1]: invalid type: string \"two\"",
        ),
        (
            Box::new(|d| {
                room(d, 0)["objects"][3]
                    .as_object_mut()
                    .unwrap()
                    .remove("tag");
            }),
            "home.json: root.floors[0].rooms[0].objects[3]: missing field `tag`",
        ),
        (
            Box::new(|d| room(d, 1)["postion"] = json!([0, 0, 0])),
            "home.json: root.floors[0].rooms[1].postion: unknown field `postion`",
        ),
        (
            Box::new(|d| room(d, 1)["objects"][0]["objects"] = json!([])),
            "home.json: root.floors[0].rooms[1].objects[0].objects: an object cannot contain objects",
        ),
        (
            Box::new(|d| d["edges"][2]["state"] = json!("ajar")),
            "home.json: edges[2].state: unknown variant `ajar`",
        ),
        (
            Box::new(|d| d["edges"][0]["width"] = json!(null)),
            "home.json: edges[0].width: invalid type: null",
        ),
        (
            Box::new(|d| {
                d.as_object_mut().unwrap().remove("scene");
            }),
            "home.json: missing field `scene`",
        ),
    ];
    for (edit, expected) in cases {
        let message = error_after(edit);
        assert!(message.starts_with(expected), "{message}");
    }
}

#[test]
fn semantic_errors_name_the_file_and_node() {
    let cases: Vec<(Edit, &str)> = vec![
        (
            Box::new(|d| room(d, 0)["objects"][1]["id"] = json!("kitchen")),
            "home.json: root.floors[0].rooms[0].objects[1]: duplicate node id \"kitchen\"",
        ),
        (
            Box::new(|d| room(d, 3)["id"] = json!("house")),
            "home.json: root.floors[0].rooms[3]: duplicate node id \"house\"",
        ),
        (
            Box::new(|d| d["edges"][1]["to"] = json!("garage")),
            "home.json: edges[1]: unknown node \"garage\"",
        ),
        (
            Box::new(|d| d["edges"][1]["to"] = json!("fridge")),
            "home.json: edges[1]: node \"fridge\" is not a room",
        ),
        (
            Box::new(|d| d["edges"][1]["to"] = json!("kitchen")),
            "home.json: edges[1]: edge joins room \"kitchen\" to itself",
        ),
        (
            Box::new(|d| d["edges"][2]["from"] = json!("kitchen")),
            "home.json: edges[2]: second edge between \"kitchen\" and \"corridor\"",
        ),
        (
            Box::new(|d| d["edges"][4]["width"] = json!(-0.9)),
            "home.json: edges[4]: passage \"corridor\"-\"bedroom_1\" has a width that is not positive",
        ),
        (
            Box::new(|d| room(d, 5)["objects"][0]["size"] = json!([1, -1, 1])),
            "home.json: root.floors[0].rooms[5].objects[0]: node \"bed_2\" has a negative size",
        ),
        (
            Box::new(|d| room(d, 2)["id"] = json!("")),
            "home.json: root.floors[0].rooms[2]: empty node id",
        ),
        (
            Box::new(|d| d["root"]["floors"][0]["id"] = json!("")),
            "home.json: root.floors[0]: empty node id",
        ),
        (
            Box::new(|d| d["root"]["id"] = json!("")),
            "home.json: root: empty node id",
        ),
        (
            Box::new(|d| room(d, 2)["objects"][0]["tag"] = json!("")),
            "home.json: root.floors[0].rooms[2].objects[0]: node \"shoe_rack\" has an empty tag",
        ),
        (
            // 1e39 does not fit an f32: it becomes infinite.
            // Beyond f32: refused where it is read, never stored as an infinity.
            Box::new(|d| room(d, 0)["objects"][0]["embedding"] = json!([0.5, 1e39])),
            "home.json: root.floors[0].rooms[0].objects[0].embedding[1]: number out of range",
        ),
        (
            Box::new(|d| {
                room(d, 0)["objects"][0]["embedding"] = json!([0.5, 1.0]);
                room(d, 0)["objects"][1]["embedding"] = json!([0.5]);
            }),
            "home.json: root.floors[0].rooms[0].objects[1]: node \"fridge\" has a 1-d embedding, the graph's are 2-d",
        ),
        (
            Box::new(|d| room(d, 0)["embedding"] = json!([])),
            "home.json: root.floors[0].rooms[0]: node \"kitchen\" has an empty embedding",
        ),
    ];
    for (edit, expected) in cases {
        let e = error_after(edit);
        assert!(e.starts_with(expected), "{e}\nexpected: {expected}");
    }
}

#[test]
fn unreadable_text_and_files_are_errors_naming_the_file() {
    let bad = |text: &str| parse_json(text, Path::new("x.json")).unwrap_err();
    // serde_json cannot represent 1e400: an error at the field, not an infinity.
    let e = bad(
        r#"{"scene":"s","root":{"id":"r","floors":[{"id":"f","rooms":[{"id":"a","tag":"t","position":[1e400,0,0]}]}]}}"#,
    );
    assert_eq!(e.field, "root.floors[0].rooms[0].position[0]");
    assert!(matches!(e.kind, FileErrorKind::Json(_)));
    for text in ["", "{", "[]", "null", "{\"scene\":\"s\"", "{} {}"] {
        let e = bad(text);
        assert!(e.to_string().starts_with("x.json: "), "{e}");
    }
    // Trailing garbage after a valid document is an error too.
    let ok = r#"{"scene":"s","root":{"id":"r","floors":[]}}"#;
    assert!(parse_json(ok, Path::new("x.json")).is_ok());
    assert!(bad(&format!("{ok} x")).to_string().starts_with("x.json: "));

    let missing = Path::new("/nonexistent/home.json");
    let e = load_json(missing).unwrap_err();
    assert!(matches!(e.kind, FileErrorKind::Io(_)));
    assert!(e.to_string().starts_with("/nonexistent/home.json: "));
}

#[test]
fn minimal_documents_get_the_documented_defaults() {
    let text = r#"{"scene": "tiny", "root": {"id": "r", "floors": [{"id": "f", "rooms": [
        {"id": "a", "tag": "hall", "position": [0, 0, 1]},
        {"id": "b", "tag": "den", "position": [3, 0, 1],
         "objects": [{"id": "o", "tag": "lamp", "position": [3, 0.5, 1]}]}]}]},
        "edges": [{"from": "a", "to": "b", "position": [1.5, 0, 1], "width": 0.9}]}"#;
    let g = parse_json(text, Path::new("tiny.json")).unwrap();
    assert_eq!(g.root().tag, "building");
    let f = g.node("f").unwrap();
    assert_eq!(
        (f.tag.as_str(), f.position, f.size),
        ("floor", [0.0; 3], [0.0; 3])
    );
    let o = g.node("o").unwrap();
    assert_eq!(o.size, [0.0; 3]);
    assert!(o.affordances.is_empty() && o.description.is_empty() && o.embedding.is_none());
    assert_eq!(g.edges()[0].state, EdgeState::Open);
    assert!(g.room_objects("a").unwrap().is_empty());
    // No edges at all is fine too.
    let bare = r#"{"scene":"s","root":{"id":"r","floors":[]}}"#;
    assert!(
        parse_json(bare, Path::new("s.json"))
            .unwrap()
            .edges()
            .is_empty()
    );
    assert!(matches!(
        parse_json(
            r#"{"scene":"s","root":{"id":"r","floors":[{"id":"r","rooms":[]}]}}"#,
            Path::new("s.json")
        )
        .unwrap_err()
        .kind,
        FileErrorKind::Graph(GraphError::DuplicateId(_))
    ));
}
