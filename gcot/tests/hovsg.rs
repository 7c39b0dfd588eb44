//! The HOV-SG export loader: frame conversion, positions from vertices, derived doors,
//! and errors naming the file.

mod common;

use common::{Edit, copy_mini, fixture};
use serde_json::{Value, json};
use serp_gcot::{DEFAULT_TOUCH_TOLERANCE, FileErrorKind, SceneGraph, load_hovsg};

fn mini() -> SceneGraph {
    load_hovsg(&fixture("hovsg-mini"), DEFAULT_TOUCH_TOLERANCE).unwrap()
}

fn close(a: [f64; 3], b: [f64; 3]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9)
}

#[test]
fn export_loads_with_names_as_tags() {
    let g = mini();
    assert_eq!(g.scene(), "hovsg-mini");
    assert_eq!(g.root().id, "building");
    assert_eq!(g.floors().count(), 1);
    assert_eq!(g.rooms().count(), 3);
    assert_eq!(g.objects().count(), 5);
    assert_eq!(g.node("0").unwrap().tag, "floor_0");
    assert_eq!(g.node("0_0").unwrap().tag, "kitchen");
    assert_eq!(g.node("0_0_1").unwrap().tag, "refrigerator");
    assert_eq!(g.object_room("0_2_1").unwrap().tag, "living room");
    assert_eq!(g.object_floor("0_2_1").unwrap().id, "0");
    // The export directory and its graph/ subdirectory name the same graph.
    let inner = load_hovsg(&fixture("hovsg-mini/graph"), DEFAULT_TOUCH_TOLERANCE).unwrap();
    assert_eq!(inner, g);
}

#[test]
fn y_up_becomes_z_up() {
    let g = mini();
    // Floor box: x 0–8, y (up) 0.1–2.7, z 0–6 → x 0–8, y −6–0, z 0.1–2.7.
    let floor = g.node("0").unwrap();
    assert!(close(floor.position, [4.0, -3.0, 1.4]));
    assert!(close(floor.size, [8.0, 6.0, 2.6]));
    // Room footprint [x, z] points x 0–4, z 0–3, from the zero level 0.1 over 2.6 m.
    let kitchen = g.node("0_0").unwrap();
    assert!(close(kitchen.position, [2.0, -1.5, 1.4]));
    assert!(close(kitchen.size, [4.0, 3.0, 2.6]));
}

#[test]
fn objects_sit_at_the_mean_of_their_vertices() {
    let g = mini();
    // 8 corners x 0.5–1.1, y 0.8–1.0, z 0.2–0.7.
    let sink = g.node("0_0_0").unwrap();
    assert!(close(sink.position, [0.8, -0.45, 0.9]));
    assert!(close(sink.size, [0.6, 0.5, 0.2]));
    // Ground-plane points only: at the room's floor, no height.
    let fridge = g.node("0_0_1").unwrap();
    assert!(close(fridge.position, [3.3, -0.55, 0.1]));
    assert!(close(fridge.size, [0.6, 0.7, 0.0]));
}

#[test]
fn embeddings_are_kept_and_room_views_averaged() {
    let g = mini();
    assert_eq!(g.embedding_dim(), Some(4));
    assert_eq!(
        g.node("0_0").unwrap().embedding.as_deref(),
        Some(&[0.5, 0.5, 0.0, 0.0][..])
    );
    assert_eq!(g.node("0_2").unwrap().embedding, None);
    assert_eq!(
        g.node("0_0_1").unwrap().embedding.as_deref(),
        Some(&[0.0, 0.5, 0.5, 0.0][..])
    );
    // HOV-SG writes "" for an object without an embedding.
    assert_eq!(g.node("0_1_0").unwrap().embedding, None);
}

#[test]
fn doors_are_derived_from_touching_footprints() {
    let g = mini();
    assert_eq!(g.edges().len(), 2);
    // 0_0 (x 0–4) and 0_1 (x 4.1–8) share the wall at x ≈ 4.05 along all 3 m of y.
    let side = g.edge("0_0", "0_1").unwrap();
    assert!(close(side.position, [4.05, -1.5, 0.1]));
    assert!((side.width - 3.0).abs() < 1e-9);
    // 0_0 and 0_2 share the 4 m line at HOV-SG z = 3, i.e. y = −3.
    let back = g.edge("0_2", "0_0").unwrap();
    assert!(close(back.position, [2.0, -3.0, 0.1]));
    assert!((back.width - 4.0).abs() < 1e-9);
    // 0_1 and 0_2 meet only at a corner: no passage, so the way leads through 0_0.
    assert!(g.edge("0_1", "0_2").is_none());
    let r = g.route("0_1", "0_2", None).unwrap().unwrap();
    assert_eq!(r.rooms, ["0_1", "0_0", "0_2"]);
    // A tolerance below the 0.1 m gap separates 0_0 and 0_1.
    let strict = load_hovsg(&fixture("hovsg-mini"), 0.05).unwrap();
    assert!(strict.edge("0_0", "0_1").is_none());
    assert!(strict.edge("0_0", "0_2").is_some());
}

/// The error after changing one file of a copy of the mini export, with the file's path
/// relative to `graph/` in place of the temporary directory.
fn error_after(file: &str, edit: impl FnOnce(&mut Value)) -> String {
    let dir = tempfile::tempdir().unwrap();
    let graph = copy_mini(dir.path());
    let path = graph.join(file);
    let mut doc: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    edit(&mut doc);
    std::fs::write(&path, doc.to_string()).unwrap();
    let e = load_hovsg(dir.path(), DEFAULT_TOUCH_TOLERANCE).unwrap_err();
    e.to_string().replace(&format!("{}/", graph.display()), "")
}

#[test]
fn errors_name_the_file_and_field() {
    let cases: Vec<(&str, Edit, &str)> = vec![
        (
            "objects/0_0_0.json",
            Box::new(|d| d["vertices"][2] = json!([1, 2, 3, 4])),
            "objects/0_0_0.json: vertices[2]: expected 2 or 3 numbers, found 4",
        ),
        (
            "objects/0_0_0.json",
            Box::new(|d| d["vertices"] = json!([])),
            "objects/0_0_0.json: vertices: expected at least one vertex",
        ),
        (
            "objects/0_2_1.json",
            Box::new(|d| d["room_id"] = json!("0_9")),
            "objects/0_2_1.json: unknown node \"0_9\"",
        ),
        (
            "objects/0_2_1.json",
            Box::new(|d| d["object_id"] = json!("0_0")),
            "objects/0_2_1.json: duplicate node id \"0_0\"",
        ),
        (
            "objects/0_1_0.json",
            Box::new(|d| d["embedding"] = json!("n/a")),
            "objects/0_1_0.json: embedding: expected a vector or \"\", found \"n/a\"",
        ),
        (
            "objects/0_1_0.json",
            Box::new(|d| d["embedding"] = json!([1.0, 2.0])),
            "objects/0_1_0.json: node \"0_1_0\" has a 2-d embedding, the graph's are 4-d",
        ),
        (
            "rooms/0_1.json",
            Box::new(|d| {
                d.as_object_mut().unwrap().remove("floor_id");
            }),
            "rooms/0_1.json: missing field `floor_id`",
        ),
        (
            "rooms/0_1.json",
            Box::new(|d| d["vertices"][0] = json!(["x", 0])),
            "rooms/0_1.json: vertices[0][0]: invalid type: string \"x\"",
        ),
        (
            "rooms/0_0.json",
            Box::new(|d| d["embeddings"] = json!([[1, 0, 0, 0], [1, 0]])),
            "rooms/0_0.json: embeddings[1]: a 2-d view embedding, the first is 4-d",
        ),
        (
            "floors/0.json",
            Box::new(|d| d["floor_height"] = json!("tall")),
            "floors/0.json: floor_height: invalid type: string \"tall\"",
        ),
    ];
    for (file, edit, expected) in cases {
        let message = error_after(file, edit);
        assert!(message.starts_with(expected), "{message}");
    }
}

#[test]
fn ids_may_be_numbers_and_blank_names_fall_back() {
    let dir = tempfile::tempdir().unwrap();
    let graph = copy_mini(dir.path());
    let edit = |file: &str, f: &dyn Fn(&mut Value)| {
        let path = graph.join(file);
        let mut doc: Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        f(&mut doc);
        std::fs::write(&path, doc.to_string()).unwrap();
    };
    edit("floors/0.json", &|d| d["floor_id"] = json!(0));
    edit("rooms/0_1.json", &|d| d["floor_id"] = json!(0));
    edit("rooms/0_0.json", &|d| d["name"] = json!(" "));
    edit("objects/0_1_0.json", &|d| d["name"] = Value::Null);
    let g = load_hovsg(dir.path(), DEFAULT_TOUCH_TOLERANCE).unwrap();
    assert_eq!(g.floor_rooms("0").unwrap().len(), 3);
    assert_eq!(g.node("0_0").unwrap().tag, "room");
    assert_eq!(g.node("0_1_0").unwrap().tag, "object");
}

#[test]
fn missing_directories_and_bad_json_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let e = load_hovsg(dir.path(), DEFAULT_TOUCH_TOLERANCE).unwrap_err();
    assert!(matches!(e.kind, FileErrorKind::Io(_)));
    assert!(e.file.ends_with("floors"), "{e}");

    let graph = copy_mini(dir.path());
    std::fs::write(graph.join("rooms/0_2.json"), "{ not json").unwrap();
    let e = load_hovsg(dir.path(), DEFAULT_TOUCH_TOLERANCE).unwrap_err();
    assert!(e.file.ends_with("rooms/0_2.json"), "{e}");
    assert!(matches!(e.kind, FileErrorKind::Json(_)));
}
