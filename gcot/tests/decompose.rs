//! What sub-tasks name on the home fixture.

mod common;

use serp_gcot::{SearchIntent, decompose, load_json, search_intent};

fn intent(tags: &[&str], rooms: &[&str], content: &[&str]) -> SearchIntent {
    let owned = |v: &[&str]| v.iter().map(|s| s.to_string()).collect();
    SearchIntent {
        tags: owned(tags),
        rooms: owned(rooms),
        floors: Vec::new(),
        content: owned(content),
    }
}

#[test]
fn intents_name_the_graphs_tags_and_rooms_and_keep_what_else_is_said() {
    let g = load_json(&common::fixture("home.json")).unwrap();
    let cases: [(&str, SearchIntent); 6] = [
        (
            "wash the dishes in the kitchen sink",
            intent(&["sink"], &["kitchen"], &["wash", "dishes"]),
        ),
        (
            "go to the bedroom",
            intent(&[], &["bedroom_1", "bedroom_2"], &[]),
        ),
        (
            "turn on the lamp in bedroom_1",
            intent(&["lamp"], &["bedroom_1"], &["turn"]),
        ),
        (
            "rest because I lack sleep",
            intent(&[], &[], &["rest", "because", "lack", "sleep"]),
        ),
        (
            "bring the remote control and the towels to the living room",
            intent(&["remote control", "towel"], &["living_room"], &["bring"]),
        ),
        ("please go there", SearchIntent::default()),
    ];
    for (subtask, expected) in cases {
        assert_eq!(search_intent(subtask, &g), expected, "for {subtask:?}");
    }
}

#[test]
fn only_a_room_said_is_a_room_goal() {
    let g = load_json(&common::fixture("home.json")).unwrap();
    assert!(search_intent("could you go to the study?", &g).is_room_goal());
    assert!(!search_intent("read in the study", &g).is_room_goal());
    assert!(!search_intent("use the sink in the bathroom", &g).is_room_goal());
    assert!(search_intent("— then", &g).is_empty());
}

#[test]
fn every_sub_task_of_an_instruction_gets_an_intent() {
    let g = load_json(&common::fixture("home.json")).unwrap();
    let subtasks = decompose("wash hands since hands are dirty and then go to the kitchen");
    let intents: Vec<SearchIntent> = subtasks.iter().map(|s| search_intent(s, &g)).collect();
    assert_eq!(
        intents,
        [
            intent(&[], &[], &["wash", "hands", "since", "hands", "dirty"]),
            intent(&[], &["kitchen"], &[])
        ]
    );
}
