//! The GCOT task suite: the committed houses and tasks, their real worlds, the success
//! check and the loader's errors.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::Command;

use common::Edit;
use serde_json::{Value, json};
use serp_gcot::{
    EdgeState, HouseTasks, NodeKind, SceneGraph, Split, Task, TaskKind, Variant, load_suite,
    load_tasks,
};

/// Robot width the reachability checks use, metres.
const ROBOT_WIDTH: f64 = 0.5;

fn suite_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("suite")
}

fn suite() -> Vec<HouseTasks> {
    load_suite(&suite_dir(), Variant::Annotated).unwrap()
}

/// The room a goal node is or is in.
fn room_of<'g>(graph: &'g SceneGraph, id: &'g str) -> &'g str {
    match graph.kind(id) {
        Some(NodeKind::Room) => id,
        _ => &graph.object_room(id).unwrap().id,
    }
}

fn reachable(graph: &SceneGraph, from: &str, to: &str) -> bool {
    graph.route(from, to, Some(ROBOT_WIDTH)).unwrap().is_some()
}

#[test]
fn the_committed_suite_has_the_promised_houses_and_tasks() {
    let houses = suite();
    assert!(houses.len() >= 6, "{} houses", houses.len());
    for h in &houses {
        let name = h.graph_file.display();
        let objects = h.graph.objects().count();
        assert!((80..=320).contains(&objects), "{name}: {objects} objects");
        let count = |kind| h.tasks.iter().filter(|t| t.kind == kind).count();
        assert_eq!(count(TaskKind::Searching), 15, "{name}");
        assert_eq!(count(TaskKind::Planning), 15, "{name}");
        assert_eq!(count(TaskKind::Unservable), 4, "{name}");
        // ambiguity: some tag has objects in two rooms or more
        let mut rooms_of_tag: BTreeMap<&str, BTreeSet<&str>> = BTreeMap::new();
        for o in h.graph.objects() {
            let room = &h.graph.object_room(&o.id).unwrap().id;
            rooms_of_tag.entry(&o.tag).or_default().insert(room);
        }
        assert!(rooms_of_tag.values().any(|r| r.len() >= 2), "{name}");
        // every room reachable from every other while all passages are open
        let rooms: Vec<&str> = h.graph.rooms().map(|r| r.id.as_str()).collect();
        for r in &rooms[1..] {
            assert!(
                reachable(&h.graph, rooms[0], r),
                "{name}: {} to {r}",
                rooms[0]
            );
        }
        let with = |f: fn(&Task) -> bool| h.tasks.iter().filter(|t| f(t)).count();
        assert!(with(|t| t.semantic_failure.is_some()) >= 8, "{name}");
        assert!(with(|t| t.physical_failure.is_some()) >= 8, "{name}");
    }
    assert!(houses.iter().any(|h| h.graph.floors().count() >= 3));
    assert!(houses.iter().any(|h| h.graph.objects().count() >= 200));
}

#[test]
fn in_every_real_world_each_goal_has_a_reachable_accepted_target() {
    for h in suite() {
        for task in &h.tasks {
            let truth = task.truth(&h.graph).unwrap();
            if let Some(s) = &task.semantic_failure {
                assert!(truth.node(&s.missing).is_none(), "{}", task.id);
                assert!(h.graph.node(&s.missing).is_some(), "{}", task.id);
            }
            for [a, b] in task.physical_failure.iter().flat_map(|p| &p.blocked) {
                assert_eq!(truth.edge(a, b).unwrap().state, EdgeState::Blocked);
                assert_eq!(h.graph.edge(a, b).unwrap().state, EdgeState::Open);
            }
            for (g, group) in task.accepted.iter().enumerate() {
                let ok = group.iter().any(|id| {
                    truth.node(id).is_some()
                        && reachable(&truth, &task.start_room, room_of(&truth, id))
                });
                assert!(ok, "{}: goal {g} has no reachable target", task.id);
            }
        }
    }
}

#[test]
fn blocked_passages_lie_on_the_shortest_route_to_the_nearest_first_target() {
    for h in suite() {
        for task in &h.tasks {
            let Some(p) = &task.physical_failure else {
                continue;
            };
            let missing = task.semantic_failure.as_ref().map(|s| s.missing.as_str());
            let nearest = task.accepted[0]
                .iter()
                .filter(|id| Some(id.as_str()) != missing)
                .map(|id| {
                    let to = room_of(&h.graph, id);
                    h.graph.route(&task.start_room, to, None).unwrap().unwrap()
                })
                .min_by(|a, b| a.length.total_cmp(&b.length))
                .unwrap();
            for [a, b] in &p.blocked {
                let on_route = nearest
                    .rooms
                    .windows(2)
                    .any(|w| w.contains(a) && w.contains(b));
                assert!(on_route, "{}: {a}-{b} is off {:?}", task.id, nearest.rooms);
            }
        }
    }
}

fn task(accepted: &[&[&str]]) -> Task {
    Task {
        id: "t".into(),
        kind: TaskKind::Planning,
        split: Split::Tuned,
        instruction: "wash your hands, then rest".into(),
        start_room: "hall".into(),
        accepted: accepted
            .iter()
            .map(|g| g.iter().map(|s| s.to_string()).collect())
            .collect(),
        semantic_failure: None,
        physical_failure: None,
    }
}

#[test]
fn accepts_needs_the_groups_in_order_as_a_subsequence() {
    let t = task(&[&["sink_1", "sink_2"], &["bed_1"]]);
    assert!(t.accepts(&["hall", "sink_2", "hall", "bed_1"]));
    assert!(t.accepts(&["sink_1", "bed_1"]));
    assert!(!t.accepts(&["bed_1", "sink_1"]), "goals out of order");
    assert!(
        !t.accepts(&["sink_1", "sink_2"]),
        "second goal never reached"
    );
    assert!(!t.accepts(&[]));
    assert!(
        t.accepts(&["bed_1", "sink_1", "hall", "bed_1"]),
        "a later pass counts"
    );
}

#[test]
fn accepts_matches_each_group_at_its_earliest_visit() {
    // "find a chair, then a chair in the kitchen": chair_k is in both groups. Matching
    // group 1 at chair_k (a later visit) would leave nothing for group 2; the earliest
    // match, chair_l, leaves chair_k for it.
    let t = task(&[&["chair_l", "chair_k"], &["chair_k"]]);
    assert!(t.accepts(&["chair_l", "chair_k"]));
    // One visit cannot serve two goals.
    assert!(!t.accepts(&["chair_k"]));
    assert!(t.accepts(&["chair_k", "chair_k"]));
}

/// A suite in `dir` holding the committed apartment and, as `tasks/bad.json`, its task
/// file changed by `edit`; returns the task file's path.
fn write_suite(dir: &Path, edit: impl FnOnce(&mut Value)) -> PathBuf {
    let houses = dir.join("houses");
    let tasks = dir.join("tasks");
    std::fs::create_dir_all(&houses).unwrap();
    std::fs::create_dir_all(&tasks).unwrap();
    let src = suite_dir();
    std::fs::copy(
        src.join("houses/apartment.json"),
        houses.join("apartment.json"),
    )
    .unwrap();
    let text = std::fs::read_to_string(src.join("tasks/apartment.json")).unwrap();
    let mut doc: Value = serde_json::from_str(&text).unwrap();
    edit(&mut doc);
    let bad = tasks.join("bad.json");
    std::fs::write(&bad, doc.to_string()).unwrap();
    bad
}

/// The error loading the apartment's tasks changed by `edit`.
fn error_after(dir: &Path, edit: impl FnOnce(&mut Value)) -> String {
    load_tasks(&write_suite(dir, edit), Variant::Annotated)
        .unwrap_err()
        .to_string()
}

/// Index in the apartment's tasks of the first task matching `pred`.
fn first(doc: &Value, pred: impl Fn(&Value) -> bool) -> usize {
    doc["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .position(pred)
        .unwrap()
}

#[test]
fn malformed_task_files_give_errors_naming_the_file_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let cases: Vec<(Edit, &str, &str)> = vec![
        (
            Box::new(|d| d["tasks"][2]["goal"] = json!("sink")),
            "tasks[2]",
            "unknown field `goal`",
        ),
        (
            Box::new(|d| d["tasks"][1]["accepted"] = json!([[]])),
            "tasks[1].accepted[0]",
            "empty accepted group",
        ),
        (
            Box::new(|d| d["tasks"][9]["accepted"] = json!([])),
            "tasks[9].accepted",
            "no accepted group",
        ),
        (
            Box::new(|d| d["tasks"][3]["accepted"][0][0] = json!("cup_nowhere_9")),
            "tasks[3].accepted[0][0]",
            "unknown node \"cup_nowhere_9\"",
        ),
        (
            Box::new(|d| d["tasks"][0]["accepted"] = json!([["kitchen_1"], ["bath_1"]])),
            "tasks[0].accepted",
            "exactly one group, this one has 2",
        ),
        (
            Box::new(|d| d["tasks"][20]["accepted"] = json!([["kitchen_1"]])),
            "tasks[20].accepted",
            "two or more groups",
        ),
        (
            Box::new(|d| {
                let i = first(d, |t| t["kind"] == "planning");
                let later = d["tasks"][i]["accepted"][1][0].clone();
                d["tasks"][i]["semantic_failure"] = json!({"missing": later});
                d["tasks"][i]["accepted"][0] = json!(["kitchen_1", "bath_1"]);
            }),
            "semantic_failure.missing",
            "not in the first accepted group",
        ),
        (
            Box::new(|d| {
                d["tasks"][0]["accepted"] = json!([["sink_kitchen_1_1"]]);
                d["tasks"][0]["semantic_failure"] = json!({"missing": "sink_kitchen_1_1"});
            }),
            "tasks[0].semantic_failure.missing",
            "only member",
        ),
        (
            Box::new(|d| {
                d["tasks"][4]["physical_failure"] = json!({"blocked": [["kitchen_1", "bath_1"]]})
            }),
            "tasks[4].physical_failure.blocked[0]",
            "no edge between \"kitchen_1\" and \"bath_1\"",
        ),
        (
            Box::new(|d| d["tasks"][5]["start_room"] = json!("sink_kitchen_1_1")),
            "tasks[5].start_room",
            "is not a room",
        ),
        (
            Box::new(|d| d["tasks"][6]["id"] = d["tasks"][0]["id"].clone()),
            "tasks[6].id",
            "duplicate task id",
        ),
        (
            Box::new(|d| d["tasks"][7]["instruction"] = json!("  ")),
            "tasks[7].instruction",
            "empty",
        ),
        (
            Box::new(|d| d["tasks"][8]["kind"] = json!("wandering")),
            "tasks[8].kind",
            "unknown variant",
        ),
        (
            Box::new(|d| d["house"] = json!("../apartment.json")),
            "house",
            "not a file name",
        ),
    ];
    for (edit, field, message) in cases {
        let e = error_after(dir.path(), edit);
        assert!(e.contains("bad.json: "), "{e}");
        assert!(e.contains(field), "{e} (wanted {field})");
        assert!(e.contains(message), "{e} (wanted {message})");
    }
    let e = error_after(dir.path(), |d| d["house"] = json!("nowhere.json"));
    assert!(e.contains("nowhere.json"), "{e}");
}

#[test]
fn a_task_file_finds_its_house_in_the_sibling_houses_directory() {
    let dir = tempfile::tempdir().unwrap();
    let file = write_suite(dir.path(), |d| d["tasks"][0]["id"] = json!("renamed"));
    let h = load_tasks(&file, Variant::Annotated).unwrap();
    assert_eq!(
        h.graph_file,
        dir.path().join("tasks/../houses/apartment.json")
    );
    assert_eq!(h.graph.scene(), "apartment");
    assert_eq!(h.tasks[0].id, "renamed");
    assert_eq!(h.tasks.len(), 34);
    let suite = load_suite(dir.path(), Variant::Annotated).unwrap();
    assert_eq!(suite.len(), 1);
    assert_eq!(suite[0].tasks, h.tasks);
}

#[test]
fn regenerating_the_suite_reproduces_the_committed_files() {
    let out = tempfile::tempdir().unwrap();
    let status = Command::new("python3")
        .arg(suite_dir().join("make_suite.py"))
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    assert!(
        status.status.success(),
        "{}",
        String::from_utf8_lossy(&status.stderr)
    );
    for sub in ["houses", "labels", "tasks"] {
        let names = |dir: &Path| -> BTreeSet<String> {
            std::fs::read_dir(dir.join(sub))
                .unwrap()
                .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
                .collect()
        };
        let committed = names(&suite_dir());
        assert_eq!(names(out.path()), committed);
        for name in committed {
            let a = std::fs::read(suite_dir().join(sub).join(&name)).unwrap();
            let b = std::fs::read(out.path().join(sub).join(&name)).unwrap();
            assert!(a == b, "{sub}/{name} differs from a fresh run");
        }
    }
}

#[test]
fn label_only_houses_are_the_annotated_ones_without_affordances_or_descriptions() {
    let labels = load_suite(&suite_dir(), Variant::LabelOnly).unwrap();
    let annotated = suite();
    assert_eq!(labels.len(), annotated.len());
    for (l, a) in labels.iter().zip(&annotated) {
        assert!(l.graph_file.to_string_lossy().contains("labels"));
        assert_eq!(l.tasks, a.tasks);
        let ids = |g: &SceneGraph| -> Vec<(String, String)> {
            g.rooms()
                .chain(g.objects())
                .map(|n| (n.id.clone(), n.tag.clone()))
                .collect()
        };
        assert_eq!(ids(&l.graph), ids(&a.graph));
        for n in l.graph.rooms().chain(l.graph.objects()) {
            assert!(
                n.affordances.is_empty() && n.description.is_empty(),
                "{}",
                n.id
            );
        }
        assert!(a.graph.objects().any(|o| !o.affordances.is_empty()));
    }
}

/// The lower-case words of `text`.
fn words(text: &str) -> BTreeSet<String> {
    text.split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(str::to_lowercase)
        .collect()
}

#[test]
fn a_third_of_the_tasks_share_no_word_with_their_answers_and_a_third_are_held_out() {
    let houses = load_suite(&suite_dir(), Variant::LabelOnly).unwrap();
    let (mut goals, mut wordless, mut held, mut all) = (0, 0, 0, 0);
    let mut held_houses = BTreeSet::new();
    for h in &houses {
        let mut house_held = true;
        for task in &h.tasks {
            all += 1;
            held += usize::from(task.split == Split::HeldOut);
            house_held &= task.split == Split::HeldOut;
            if task.kind == TaskKind::Unservable {
                continue;
            }
            goals += 1;
            let said = words(&task.instruction);
            let shares = task.accepted.iter().flatten().any(|id| {
                let tag = &h.graph.node(id).unwrap().tag;
                words(tag)
                    .iter()
                    .any(|w| said.contains(w) || said.contains(&format!("{w}s")))
            });
            wordless += usize::from(!shares);
        }
        if house_held {
            held_houses.insert(h.graph.scene().to_owned());
        }
    }
    assert!(3 * wordless >= goals, "{wordless} of {goals} share no word");
    assert!(3 * held >= all, "{held} of {all} held out");
    assert_eq!(held_houses.len(), 2, "{held_houses:?}");
}
