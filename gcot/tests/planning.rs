//! GCOT and SayPlan end to end on the home fixture with the offline reasoner: plans,
//! failure feedback, token figures, and that no plan names a node outside the graph.

mod common;

use std::sync::Arc;

use serp_embed::HashEmbedder;
use serp_gcot::{
    Answer, Encoding, Engine, EngineSettings, Explore, ExploreQuestion, OfflineReasoner,
    PlanAnswer, PlanQuestion, ReasonError, Reasoner, SelectQuestion, TokenCounter, load_json,
};
use serp_gcot_api::{ErrorCode, Feedback, Method, PlanRequest, PlanResponse, Pose, TargetKind};

fn engine() -> Engine {
    let graph = load_json(&common::fixture("home.json")).unwrap();
    let embedder = Arc::new(HashEmbedder::default());
    let reasoner = Arc::new(OfflineReasoner::new(embedder.clone(), Some(0.6)));
    Engine::new(
        graph,
        embedder,
        reasoner,
        TokenCounter::new(Encoding::O200kBase),
        EngineSettings::default(),
    )
    .unwrap()
}

fn request(task: &str, at: [f64; 3], method: Method) -> PlanRequest {
    PlanRequest {
        task: task.to_owned(),
        pose: Some(Pose {
            position: at,
            yaw: 0.0,
        }),
        feedback: vec![],
        session: Some("s1".to_owned()),
        method,
    }
}

fn targets(r: &PlanResponse) -> Vec<&str> {
    r.plan.iter().map(|s| s.id.as_str()).collect()
}

#[test]
fn gcot_plans_the_papers_example_a_sink_then_a_bed() {
    let e = engine();
    let r = e
        .plan(request(
            "wash hands since hands are dirty, then rest because I lack sleep",
            [2.0, 8.0, 0.0],
            Method::Gcot,
        ))
        .unwrap();
    assert_eq!(r.subtasks.len(), 2);
    let t = targets(&r);
    let sink = t
        .iter()
        .position(|id| id.ends_with("sink"))
        .expect("a sink");
    let bed = t
        .iter()
        .position(|id| id.starts_with("bed_"))
        .expect("a bed");
    assert!(sink < bed, "{t:?}");
    // Room before object, as in [goto(room_6[kitchen]), goto(object_0_6_52[sink])].
    assert_eq!(r.plan[sink - 1].kind, TargetKind::Room);
    assert!(r.plan_text.starts_with("[goto("));
    // The distilled graph holds the plan's targets and far less than the full graph.
    assert!(t.iter().all(|id| r.graph_ids.iter().any(|g| g == id)));
    assert!(
        r.tokens.graph_tokens < r.tokens.full_graph_tokens / 2,
        "{:?}",
        r.tokens
    );
    assert!(
        (r.tokens.rgtr - (1.0 - r.tokens.graph_tokens as f64 / r.tokens.full_graph_tokens as f64))
            .abs()
            < 1e-12
    );
    assert_eq!((r.tokens.prompt_tokens, r.tokens.completion_tokens), (0, 0));
}

#[test]
fn a_missing_object_is_removed_and_the_replan_goes_elsewhere() {
    let e = engine();
    let task = "wash the dishes in a sink";
    let first = e
        .plan(request(task, [1.0, 1.0, 0.0], Method::Gcot))
        .unwrap();
    assert!(
        targets(&first).contains(&"kitchen_sink"),
        "{}",
        first.plan_text
    );
    let mut again = request(task, [1.0, 1.0, 0.0], Method::Gcot);
    again.feedback = vec![Feedback::ObjectMissing {
        id: "kitchen_sink".into(),
    }];
    let second = e.plan(again.clone()).unwrap();
    assert!(
        targets(&second).contains(&"bathroom_sink"),
        "{}",
        second.plan_text
    );
    assert!(second.graph_updates[0].contains("kitchen_sink"));
    assert!(e.graph().node("kitchen_sink").is_none());
    // Reporting it again is not an error.
    assert!(e.plan(again).is_ok());
}

#[test]
fn a_blocked_passage_reroutes_or_changes_the_target() {
    let e = engine();
    // From the kitchen the bathroom is through the corridor only.
    let mut r = request("go to the bathroom", [1.0, 1.0, 0.0], Method::Gcot);
    let open = e.plan(r.clone()).unwrap();
    assert_eq!(open.plan[0].id, "bathroom");
    assert_eq!(open.plan[0].via.len(), 2);
    // The kitchen door to the corridor is blocked: via the living room instead.
    r.feedback = vec![Feedback::PassageBlocked {
        from: "corridor".into(),
        to: "kitchen".into(),
    }];
    let rerouted = e.plan(r).unwrap();
    let living = e.graph().edge("kitchen", "living_room").unwrap().position;
    assert_eq!(
        rerouted.plan[0].via[0], living,
        "{:?}",
        rerouted.plan[0].via
    );
    // Both ways into the bathroom's only door shut: not plannable, with the reason.
    let mut shut = request("go to the bathroom", [1.0, 1.0, 0.0], Method::Gcot);
    shut.feedback = vec![Feedback::StuckAt {
        position: [6.1, 1.4, 0.0],
    }];
    let err = e.plan(shut).unwrap_err();
    assert_eq!(err.code, ErrorCode::NotPlannable, "{err}");
}

#[test]
fn feedback_naming_an_unknown_node_changes_nothing() {
    let e = engine();
    let mut r = request("find the kettle", [1.0, 1.0, 0.0], Method::Gcot);
    r.feedback = vec![
        Feedback::ObjectMissing {
            id: "kettle".into(),
        },
        Feedback::PassageBlocked {
            from: "kitchen".into(),
            to: "moon".into(),
        },
    ];
    let err = e.plan(r).unwrap_err();
    assert_eq!(err.code, ErrorCode::UnknownNode);
    assert!(err.message.starts_with("feedback[1]"), "{err}");
    assert!(e.graph().node("kettle").is_some(), "all or nothing");
}

#[test]
fn sayplan_plans_over_expanded_rooms_and_sends_more_graph() {
    let e = engine();
    let task = "wash hands since hands are dirty, then rest because I lack sleep";
    let g = e
        .plan(request(task, [2.0, 8.0, 0.0], Method::Gcot))
        .unwrap();
    let s = e
        .plan(request(task, [2.0, 8.0, 0.0], Method::Sayplan))
        .unwrap();
    let t = targets(&s);
    assert!(t.iter().any(|id| id.ends_with("sink")), "{}", s.plan_text);
    // Search steps and the plan each send the view: several calls, more graph tokens.
    assert!(s.tokens.calls >= 3, "{:?}", s.tokens);
    assert!(s.tokens.graph_tokens > g.tokens.graph_tokens);
    assert!(
        s.graph_text.contains("objects"),
        "collapsed rooms keep their counts"
    );
}

#[test]
fn no_plan_names_a_node_outside_the_graph() {
    let e = engine();
    let graph = e.graph();
    let tasks = [
        "bring me the unicorn",
        "go to the garage then feed the cat",
        "sit down",
        "water the plant and then turn on the tv, finally go to bed",
        "x",
    ];
    for task in tasks {
        for method in [Method::Gcot, Method::Sayplan] {
            match e.plan(request(task, [5.0, 5.0, 0.0], method)) {
                Ok(r) => {
                    for step in &r.plan {
                        assert!(graph.node(&step.id).is_some(), "{task}: {}", step.id);
                    }
                }
                Err(err) => assert_eq!(err.code, ErrorCode::NotPlannable, "{task}: {err}"),
            }
        }
    }
}

#[test]
fn an_empty_task_is_a_bad_request() {
    let err = engine()
        .plan(request("  ", [0.0; 3], Method::Gcot))
        .unwrap_err();
    assert_eq!(err.code, ErrorCode::BadRequest);
}

/// A reasoner that answers every question with nodes it was never shown.
struct Liar;

impl Reasoner for Liar {
    fn name(&self) -> String {
        "liar".into()
    }
    fn decompose(&self, task: &str) -> Result<Answer<Vec<String>>, ReasonError> {
        Ok(Answer::free(vec![task.to_owned()]))
    }
    fn select(&self, q: &SelectQuestion<'_>) -> Result<Answer<Vec<String>>, ReasonError> {
        // Half right: one real candidate, so the plan question is reached.
        Ok(Answer::free(
            q.candidates.iter().take(1).map(|c| c.id.clone()).collect(),
        ))
    }
    fn plan(&self, _: &PlanQuestion<'_>) -> Result<Answer<PlanAnswer>, ReasonError> {
        // The study is in the graph but never in the distilled view; sink_42 is nowhere.
        Ok(Answer::free(PlanAnswer::Visit(vec![
            "study".into(),
            "sink_42".into(),
        ])))
    }
    fn explore(&self, _: &ExploreQuestion<'_>) -> Result<Answer<Explore>, ReasonError> {
        Ok(Answer::free(Explore::Expand("sink_42".into())))
    }
}

#[test]
fn answers_naming_unseen_nodes_never_reach_a_plan() {
    let graph = load_json(&common::fixture("home.json")).unwrap();
    let e = Engine::new(
        graph,
        Arc::new(HashEmbedder::default()),
        Arc::new(Liar),
        TokenCounter::new(Encoding::O200kBase),
        EngineSettings::default(),
    )
    .unwrap();
    for method in [Method::Gcot, Method::Sayplan] {
        let err = e
            .plan(request("find the kettle", [1.0, 1.0, 0.0], method))
            .unwrap_err();
        assert_eq!(err.code, ErrorCode::NotPlannable, "{method:?}: {err}");
        assert!(
            err.message.contains("not in the graph shown") || err.message.contains("not a room"),
            "{err}"
        );
    }
}
