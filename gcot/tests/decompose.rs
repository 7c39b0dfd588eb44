//! Search intents of sub-tasks on the home fixture.

mod common;

use serp_gcot::{NodeKind, SearchIntent, decompose, load_json, search_intent};

fn intent(tags: &[&str], rooms: &[&str], affordances: &[&str]) -> SearchIntent {
    let owned = |v: &[&str]| v.iter().map(|s| s.to_string()).collect();
    SearchIntent {
        tags: owned(tags),
        rooms: owned(rooms),
        affordances: owned(affordances),
        floors: Vec::new(),
    }
}

#[test]
fn intents_use_the_graphs_tags_rooms_and_affordances() {
    let g = load_json(&common::fixture("home.json")).unwrap();
    let cases: [(&str, SearchIntent); 7] = [
        (
            "wash the dishes in the kitchen sink",
            intent(&["sink"], &["kitchen"], &["wash"]),
        ),
        (
            "go to the bedroom",
            intent(&[], &["bedroom_1", "bedroom_2"], &[]),
        ),
        (
            "turn on the lamp in bedroom_1",
            intent(&["lamp"], &["bedroom_1"], &[]),
        ),
        (
            "rest because I lack sleep",
            intent(&[], &[], &["lie", "sleep"]),
        ),
        ("play some sports", intent(&[], &[], &["play"])),
        (
            "bring the remote control and the towels to the living room",
            intent(&["remote control", "towel"], &["living_room"], &[]),
        ),
        ("sing a song", SearchIntent::default()),
    ];
    for (subtask, expected) in cases {
        assert_eq!(search_intent(subtask, &g), expected, "for {subtask:?}");
    }
}

#[test]
fn intents_choose_the_kinds_to_retrieve() {
    let g = load_json(&common::fixture("home.json")).unwrap();
    let kinds = |s: &str| search_intent(s, &g).kinds();
    assert_eq!(kinds("go to the study"), [NodeKind::Room]);
    assert_eq!(kinds("boil water"), [NodeKind::Object]);
    assert_eq!(
        kinds("use the sink in the bathroom"),
        [NodeKind::Room, NodeKind::Object]
    );
    assert_eq!(kinds("sing a song"), [NodeKind::Room, NodeKind::Object]);
    assert!(search_intent("sing a song", &g).is_empty());
}

#[test]
fn every_sub_task_of_an_instruction_gets_an_intent() {
    let g = load_json(&common::fixture("home.json")).unwrap();
    let subtasks = decompose("wash hands since hands are dirty and then rest because I lack sleep");
    let intents: Vec<SearchIntent> = subtasks.iter().map(|s| search_intent(s, &g)).collect();
    assert_eq!(
        intents,
        [
            intent(&[], &[], &["wash"]),
            intent(&[], &[], &["lie", "sleep"])
        ]
    );
}
