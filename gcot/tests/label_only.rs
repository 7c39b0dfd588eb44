//! GCOT and SayPlan on a label-only graph none of the reasoner's rules were tuned on: a
//! two-floor HOV-SG export (`graphs/hovsg-house`, objects with only the label HOV-SG gave
//! them, room footprints, no doors), planned end to end through the engine. Labels are
//! found in the user's words (synonyms, `snake_case`); with MiniLM, needs that name no
//! label are planned to an object that serves them, and what nothing serves is refused.

mod common;

use std::sync::Arc;

use serp_embed::{HashEmbedder, TextEmbedder};
use serp_gcot::{
    DEFAULT_TOUCH_TOLERANCE, Encoding, Engine, EngineSettings, Limits, OfflineReasoner, SceneGraph,
    TokenCounter, load_hovsg,
};
use serp_gcot_api::{ApiError, ErrorCode, Method, PlanRequest, PlanResponse, Pose};

fn house() -> SceneGraph {
    load_hovsg(&common::fixture("hovsg-house"), DEFAULT_TOUCH_TOLERANCE).unwrap()
}

fn engine(embedder: Arc<dyn TextEmbedder>) -> Engine {
    let reasoner = Arc::new(OfflineReasoner::new(embedder.clone(), Some(0.6)));
    let settings = EngineSettings {
        limits: Limits {
            robot_width: Some(0.6),
            ..Limits::default()
        },
        ..EngineSettings::default()
    };
    Engine::new(
        house(),
        embedder,
        reasoner,
        TokenCounter::new(Encoding::O200kBase),
        settings,
    )
    .unwrap()
}

/// Plans `task` with `method` from the centre of room `room`.
fn plan(engine: &Engine, task: &str, room: &str, method: Method) -> Result<PlanResponse, ApiError> {
    let graph = engine.graph();
    let centre = graph.node(room).unwrap();
    let mut position = centre.position;
    position[2] -= centre.size[2] / 2.0;
    engine.plan(PlanRequest {
        task: task.to_owned(),
        pose: Some(Pose { position, yaw: 0.0 }),
        feedback: vec![],
        session: None,
        method,
    })
}

/// The labels the plan's object steps go to, in order.
fn labels(r: &PlanResponse) -> Vec<String> {
    r.plan
        .iter()
        .filter(|s| s.id.matches('_').count() == 2)
        .map(|s| s.tag.clone())
        .collect()
}

#[test]
fn the_export_has_two_floors_of_label_only_objects_and_derived_passages() {
    let g = house();
    assert_eq!(g.floors().count(), 2);
    assert_eq!(g.rooms().count(), 10);
    assert!(
        g.objects()
            .all(|o| o.affordances.is_empty() && o.description.is_empty())
    );
    assert!(
        g.edge("0_0", "0_1").is_some(),
        "kitchen and living room share a wall"
    );
    assert!(g.edge("0_2", "1_0").is_none(), "HOV-SG keeps no stairs");
}

#[test]
fn labels_are_found_by_synonym_and_in_snake_case_by_both_methods() {
    let e = engine(Arc::new(HashEmbedder::default()));
    let cases = [
        ("open the fridge", "0_1", "refrigerator"),
        ("sit on the sofa", "0_0", "couch"),
        ("turn on the TV", "0_0", "tv_monitor"),
        ("water the potted plant", "0_3", "potted_plant"),
        ("go to the coffee table", "0_4", "coffee_table"),
        ("find the teddy bear", "1_1", "teddy_bear"),
    ];
    for method in [Method::Gcot, Method::Sayplan] {
        for (task, room, label) in cases {
            let r = plan(&e, task, room, method).unwrap_or_else(|err| panic!("{task:?}: {err:?}"));
            assert_eq!(labels(&r), [label], "{task:?}: {}", r.plan_text);
        }
    }
    let r = plan(&e, "open the fridge", "0_1", Method::Gcot).unwrap();
    assert_eq!(r.selected.len(), 1, "{:?}", r.selected);
    assert_eq!(r.selected[0].rule, "named: \"refrigerator\"");
}

#[test]
fn the_hashing_embedder_reads_no_meaning_and_refuses_loudly() {
    let e = engine(Arc::new(HashEmbedder::default()));
    let err = plan(&e, "I want to play some sports", "1_4", Method::Gcot).unwrap_err();
    assert_eq!(err.code, ErrorCode::NotPlannable);
    assert!(
        err.message.contains("nothing in the graph serves"),
        "{}",
        err.message
    );
}

#[test]
fn a_target_on_another_floor_is_not_plannable_without_stairs() {
    let e = engine(Arc::new(HashEmbedder::default()));
    let err = plan(&e, "go to the bed", "0_0", Method::Gcot).unwrap_err();
    assert_eq!(err.code, ErrorCode::NotPlannable, "{}", err.message);
}

#[cfg(feature = "minilm")]
mod by_meaning {
    use super::*;

    fn minilm() -> Engine {
        let model = serp_embed::MiniLm::load_default().expect("scripts/fetch-minilm was run");
        engine(Arc::new(model))
    }

    #[test]
    fn needs_that_name_no_label_are_planned_to_an_object_that_serves_them() {
        let e = minilm();
        let cases: [(&str, &str, &[&[&str]]); 3] = [
            ("I want to play some sports", "1_4", &[&["basketball"]]),
            ("I'm thirsty", "0_0", &[&["mug", "sink", "refrigerator"]]),
            (
                "I want to play some sports and then go to bed",
                "1_4",
                &[&["basketball"], &["bed"]],
            ),
        ];
        for method in [Method::Gcot, Method::Sayplan] {
            for (task, room, groups) in cases {
                let r = plan(&e, task, room, method)
                    .unwrap_or_else(|err| panic!("{method:?} {task:?}: {}", err.message));
                let got = labels(&r);
                assert_eq!(got.len(), groups.len(), "{task:?}: {}", r.plan_text);
                for (label, group) in got.iter().zip(groups) {
                    assert!(group.contains(&label.as_str()), "{task:?}: {}", r.plan_text);
                }
                if method == Method::Gcot {
                    assert!(
                        r.selected.iter().any(|s| s.rule.starts_with("meaning: ")),
                        "{task:?}: {:?}",
                        r.selected
                    );
                }
            }
        }
    }

    #[test]
    fn what_nothing_in_the_house_serves_is_refused() {
        let e = minilm();
        for task in ["swim some laps in the pool", "feed the goldfish"] {
            for method in [Method::Gcot, Method::Sayplan] {
                let err = plan(&e, task, "0_2", method).unwrap_err();
                assert_eq!(
                    err.code,
                    ErrorCode::NotPlannable,
                    "{task:?}: {}",
                    err.message
                );
            }
        }
    }
}
