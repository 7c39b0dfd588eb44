//! ModelReasoner with a real OpenAiClient against the loopback server: every step's
//! request on the wire, its parsed answer, and every way a reply can be unusable.

mod common;

use serde_json::{Value, json};
use serp_gcot::{
    Candidate, Explore, ExploreQuestion, GRAPH_FORMAT, GraphView, MAX_SUBTASKS, ModelReasoner,
    NodeKind, PlanAnswer, PlanQuestion, ReasonError, Reasoner, SceneGraph, SelectQuestion,
    feature_text, load_json,
};
use serp_llm::loopback::{LoopbackServer, RecordedRequest, ScriptedResponse, refusal};
use serp_llm::{LlmError, OpenAiClient, OpenAiSettings, Usage};
use std::time::Duration;

const TASK: &str = "Wash your hands since they are dirty, then make tea.";

fn home() -> SceneGraph {
    load_json(&common::fixture("home.json")).unwrap()
}

/// Client settings for `server`: short timeouts, tiny backoff, no key.
fn settings(server: &LoopbackServer) -> OpenAiSettings {
    OpenAiSettings {
        base_url: server.base_url(),
        model: "test-model".to_string(),
        api_key_env: "SERP_GCOT_TEST_UNSET_KEY".to_string(),
        connect_timeout: 1.0,
        request_timeout: 2.0,
        max_retries: 2,
        backoff_base: 0.01,
        backoff_max: 0.05,
    }
}

/// A server replaying `script` and a reasoner asking it.
fn reasoner(script: Vec<ScriptedResponse>) -> (LoopbackServer, ModelReasoner<OpenAiClient>) {
    let server = LoopbackServer::start(script).unwrap();
    let client = OpenAiClient::with_api_key(&settings(&server), None).unwrap();
    (server, ModelReasoner::new(client, "test-model"))
}

/// A completion whose content is `reply` as JSON.
fn reply(reply: Value) -> ScriptedResponse {
    ScriptedResponse::completion(&reply.to_string())
}

/// The usage every scripted completion reports.
const USAGE: Usage = Usage {
    prompt_tokens: 120,
    completion_tokens: 40,
};

/// The system and user message of a recorded request.
fn messages(r: &RecordedRequest) -> (String, String) {
    let text = |i: usize| {
        r.body["messages"][i]["content"]
            .as_str()
            .unwrap()
            .to_owned()
    };
    (text(0), text(1))
}

/// Asserts what every step sends: the model, temperature 0, a reply budget and a strict
/// json_schema named `name` whose properties are exactly `properties`, all required.
fn assert_strict_request(r: &RecordedRequest, name: &str, properties: &[&str]) {
    let b = &r.body;
    assert_eq!(r.path, "/v1/chat/completions");
    assert_eq!(b["model"], "test-model");
    assert_eq!(b["temperature"], 0.0);
    let max_tokens = b["max_tokens"].as_u64().unwrap();
    assert!((100..=1000).contains(&max_tokens), "{max_tokens}");
    let rf = &b["response_format"];
    assert_eq!(rf["type"], "json_schema");
    assert_eq!(rf["json_schema"]["name"], name);
    assert_eq!(rf["json_schema"]["strict"], true);
    let schema = &rf["json_schema"]["schema"];
    assert_eq!(schema["additionalProperties"], false);
    let mut keys: Vec<&str> = schema["properties"]
        .as_object()
        .unwrap()
        .keys()
        .map(String::as_str)
        .collect();
    let mut required: Vec<&str> = schema["required"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    let mut expected = properties.to_vec();
    keys.sort_unstable();
    required.sort_unstable();
    expected.sort_unstable();
    assert_eq!((keys, required), (expected.clone(), expected));
}

fn candidates(graph: &SceneGraph, ids: &[&str]) -> Vec<Candidate> {
    ids.iter()
        .map(|id| Candidate {
            id: (*id).to_owned(),
            kind: graph.kind(id).unwrap(),
            text: feature_text(graph, id).unwrap(),
            similarity: 0.5,
        })
        .collect()
}

/// The message of an Invalid error; panics on anything else.
fn invalid<T: std::fmt::Debug>(result: Result<T, ReasonError>) -> String {
    match result {
        Err(ReasonError::Invalid(why)) => why,
        other => panic!("expected Invalid, got {other:?}"),
    }
}

/// A plan question for the wash-hands sub-task over `view`.
fn plan_question<'a>(
    graph: &'a SceneGraph,
    view: &'a GraphView,
    context: &'a [String],
) -> PlanQuestion<'a> {
    PlanQuestion {
        task: TASK,
        goal: "wash hands since they are dirty",
        graph,
        view,
        start_room: Some("kitchen"),
        context,
    }
}

#[test]
fn decompose_returns_the_models_subtasks_and_usage() {
    let (server, r) = reasoner(vec![reply(json!({"subtasks": [
        "wash hands since they are dirty",
        "  make tea\nin the kitchen ",
    ]}))]);
    let answer = r.decompose(TASK).unwrap();
    assert_eq!(
        answer.value,
        ["wash hands since they are dirty", "make tea in the kitchen"]
    );
    assert_eq!(answer.usage, USAGE);
    assert_eq!(r.name(), "test-model");
    let requests = server.requests();
    assert_eq!(requests.len(), 1);
    assert_strict_request(&requests[0], "gcot_decompose", &["subtasks"]);
    let subtasks =
        &requests[0].body["response_format"]["json_schema"]["schema"]["properties"]["subtasks"];
    assert_eq!(
        (&subtasks["minItems"], &subtasks["maxItems"]),
        (&json!(1), &json!(MAX_SUBTASKS)),
        "the server is told the count rule"
    );
    let (system, user) = messages(&requests[0]);
    assert!(
        system.contains("sub-task") && system.contains("At most 8"),
        "{system}"
    );
    assert!(user.contains(TASK), "{user}");
}

#[test]
fn decompose_rejects_no_too_many_and_empty_subtasks() {
    let nine: Vec<String> = (0..9).map(|i| format!("go to room {i}")).collect();
    let (_server, r) = reasoner(vec![
        reply(json!({"subtasks": []})),
        reply(json!({"subtasks": nine})),
        reply(json!({"subtasks": ["wash hands", "  "]})),
    ]);
    assert!(invalid(r.decompose(TASK)).contains("0 sub-tasks"));
    assert!(invalid(r.decompose(TASK)).contains("9 sub-tasks"));
    assert!(invalid(r.decompose(TASK)).contains("sub-task 1 is empty"));
}

#[test]
fn select_keeps_candidates_once_in_the_models_order() {
    let graph = home();
    let offered = candidates(&graph, &["kitchen_sink", "bathroom_sink", "bathroom"]);
    let context = vec!["not plannable: the kitchen sink is for dishes".to_owned()];
    let (server, r) = reasoner(vec![reply(json!({
        "selected": ["bathroom_sink", "bathroom", "bathroom_sink"],
        "reason": "hands are washed in the bathroom",
    }))]);
    let question = SelectQuestion {
        task: TASK,
        subtask: "wash hands since they are dirty",
        candidates: &offered,
        context: &context,
        graph: &graph,
    };
    let answer = r.select(&question).unwrap();
    assert_eq!(answer.value, ["bathroom_sink", "bathroom"]);
    assert_eq!(answer.usage, USAGE);
    let requests = server.requests();
    assert_strict_request(&requests[0], "gcot_select", &["selected", "reason"]);
    let selected =
        &requests[0].body["response_format"]["json_schema"]["schema"]["properties"]["selected"];
    assert_eq!(
        selected["items"]["enum"],
        json!(["kitchen_sink", "bathroom_sink", "bathroom"]),
        "only candidates can be selected"
    );
    assert_eq!(selected["maxItems"], 3);
    let (_, user) = messages(&requests[0]);
    for c in &offered {
        assert!(user.contains(&format!("{}: {}\n", c.id, c.text)), "{user}");
    }
    assert!(user.contains(&context[0]), "{user}");
    assert!(user.contains("wash hands since they are dirty"), "{user}");
}

#[test]
fn select_from_no_candidates_is_empty_without_asking() {
    let graph = home();
    let (server, r) = reasoner(vec![]);
    let question = SelectQuestion {
        task: TASK,
        subtask: "wash hands",
        candidates: &[],
        context: &[],
        graph: &graph,
    };
    assert_eq!(
        r.select(&question).unwrap(),
        serp_gcot::Answer::free(vec![])
    );
    assert!(server.requests().is_empty());
}

#[test]
fn select_naming_an_id_that_was_not_offered_is_invalid() {
    let graph = home();
    let offered = candidates(&graph, &["kitchen_sink", "bathroom_sink"]);
    let (_server, r) = reasoner(vec![reply(json!({
        "selected": ["bathroom_sink", "bathtub"],
        "reason": "",
    }))]);
    let question = SelectQuestion {
        task: TASK,
        subtask: "wash hands",
        candidates: &offered,
        context: &[],
        graph: &graph,
    };
    let why = invalid(r.select(&question));
    assert!(why.contains("`bathtub`"), "{why}");
}

#[test]
fn plan_visits_shown_nodes_and_sends_the_graph_text() {
    let graph = home();
    let view = GraphView::subset(&graph, ["bathroom_sink", "kitchen"]).unwrap();
    let context = vec!["feedback: the corridor door is narrow".to_owned()];
    let (server, r) = reasoner(vec![reply(json!({
        "plannable": true,
        "visit": ["bathroom", "bathroom_sink"],
        "reason": "the bathroom sink affords wash",
    }))]);
    let answer = r.plan(&plan_question(&graph, &view, &context)).unwrap();
    let visit = vec!["bathroom".to_owned(), "bathroom_sink".to_owned()];
    assert_eq!(answer.value, PlanAnswer::Visit(visit));
    assert_eq!(answer.usage, USAGE);
    let requests = server.requests();
    assert_strict_request(&requests[0], "gcot_plan", &["plannable", "visit", "reason"]);
    let (system, user) = messages(&requests[0]);
    assert_eq!(system.matches(GRAPH_FORMAT).count(), 1, "{system}");
    assert!(user.contains(&view.render(&graph)), "{user}");
    assert!(user.contains("Start room: kitchen"), "{user}");
    assert!(user.contains(&context[0]), "{user}");
}

#[test]
fn plan_can_say_the_view_lacks_what_is_needed() {
    let graph = home();
    let view = GraphView::subset(&graph, ["kitchen"]).unwrap();
    let (_server, r) = reasoner(vec![reply(json!({
        "plannable": false,
        "visit": [],
        "reason": "no sink for hands is shown",
    }))]);
    let answer = r.plan(&plan_question(&graph, &view, &[])).unwrap();
    assert_eq!(
        answer.value,
        PlanAnswer::NotPlannable("no sink for hands is shown".to_owned())
    );
}

#[test]
fn plan_naming_unseen_nodes_floors_or_nothing_is_invalid() {
    let graph = home();
    let view = GraphView::subset(&graph, ["kitchen_sink"]).unwrap();
    let plan = |visit: &[&str]| reply(json!({"plannable": true, "visit": visit, "reason": "r"}));
    let (server, r) = reasoner(vec![
        plan(&["kitchen", "bathroom_sink"]),
        plan(&["ground_floor", "kitchen_sink"]),
        plan(&["house"]),
        plan(&["garage"]),
        plan(&[]),
    ]);
    let question = plan_question(&graph, &view, &[]);
    assert!(!view.contains("bathroom_sink") && graph.node("bathroom_sink").is_some());
    let why = invalid(r.plan(&question));
    assert!(why.contains("`bathroom_sink`"), "{why}");
    let why = invalid(r.plan(&question));
    assert!(why.contains("`ground_floor`, a floor"), "{why}");
    let why = invalid(r.plan(&question));
    assert!(why.contains("`house`, a root"), "{why}");
    let why = invalid(r.plan(&question));
    assert!(why.contains("`garage`"), "{why}");
    let why = invalid(r.plan(&question));
    assert!(why.contains("no node to visit"), "{why}");
    assert_eq!(server.requests().len(), 5, "no call is retried");
}

#[test]
fn explore_expands_contracts_and_finishes_over_the_view() {
    let graph = home();
    let mut view = GraphView::collapsed(&graph);
    view.expand(&graph, "kitchen").unwrap();
    let memory = vec!["expanded kitchen: a kettle, no hand soap".to_owned()];
    let step =
        |command: &str, room: &str| reply(json!({"command": command, "room": room, "reason": "r"}));
    let (server, r) = reasoner(vec![
        step("expand", "bathroom"),
        step("contract", "kitchen"),
        step("done", ""),
    ]);
    let question = ExploreQuestion {
        start_room: None,
        task: TASK,
        graph: &graph,
        view: &view,
        memory: &memory,
    };
    let first = r.explore(&question).unwrap();
    assert_eq!(first.value, Explore::Expand("bathroom".to_owned()));
    assert_eq!(first.usage, USAGE);
    assert_eq!(
        r.explore(&question).unwrap().value,
        Explore::Contract("kitchen".to_owned())
    );
    assert_eq!(r.explore(&question).unwrap().value, Explore::Done);
    let requests = server.requests();
    assert_strict_request(
        &requests[0],
        "sayplan_explore",
        &["command", "room", "reason"],
    );
    let enumerated = &requests[0].body["response_format"]["json_schema"]["schema"]["properties"]["command"]
        ["enum"];
    assert_eq!(*enumerated, json!(["expand", "contract", "done"]));
    let (system, user) = messages(&requests[0]);
    assert_eq!(system.matches(GRAPH_FORMAT).count(), 1, "{system}");
    assert!(user.contains(&view.render(&graph)), "{user}");
    assert!(user.contains(&memory[0]), "{user}");
}

#[test]
fn explore_naming_a_wrong_room_is_invalid() {
    let graph = home();
    let mut view = GraphView::collapsed(&graph);
    view.expand(&graph, "kitchen").unwrap();
    assert_eq!(graph.kind("kettle"), Some(NodeKind::Object));
    let step =
        |command: &str, room: &str| reply(json!({"command": command, "room": room, "reason": "r"}));
    let (_server, r) = reasoner(vec![
        step("expand", "kitchen"),
        step("contract", "bathroom"),
        step("expand", "kettle"),
        step("expand", "garage"),
        step("jump", "bathroom"),
    ]);
    let question = ExploreQuestion {
        start_room: None,
        task: TASK,
        graph: &graph,
        view: &view,
        memory: &[],
    };
    assert!(invalid(r.explore(&question)).contains("expand `kitchen`"));
    assert!(invalid(r.explore(&question)).contains("contract `bathroom`"));
    assert!(invalid(r.explore(&question)).contains("`kettle` is not a room"));
    assert!(invalid(r.explore(&question)).contains("`garage` is not a room"));
    let bad_command = r.explore(&question);
    assert!(
        matches!(&bad_command, Err(ReasonError::Model(LlmError::Content { path, .. })) if path == "command"),
        "{bad_command:?}"
    );
}

#[test]
fn malformed_content_and_refusals_are_model_errors() {
    let (_server, r) = reasoner(vec![
        ScriptedResponse::completion("Sure! The sub-tasks are: wash hands, make tea."),
        ScriptedResponse::completion(r#"{"subtasks": "wash hands"}"#),
        ScriptedResponse::json(200, &refusal("I can't help with that.")),
    ]);
    let not_json = r.decompose(TASK);
    assert!(
        matches!(&not_json, Err(ReasonError::Model(LlmError::Content { content, .. })) if content.contains("Sure!")),
        "{not_json:?}"
    );
    let wrong_type = r.decompose(TASK);
    assert!(
        matches!(&wrong_type, Err(ReasonError::Model(LlmError::Content { path, .. })) if path == "subtasks"),
        "{wrong_type:?}"
    );
    let refused = r.decompose(TASK);
    assert!(
        matches!(&refused, Err(ReasonError::Model(LlmError::Refusal(text))) if text.contains("can't")),
        "{refused:?}"
    );
}

fn status(code: u16) -> ScriptedResponse {
    ScriptedResponse::json(
        code,
        &json!({"error": {"message": "try later", "code": code}}),
    )
}

#[test]
fn too_many_requests_is_retried_by_the_client() {
    let (server, r) = reasoner(vec![status(429), reply(json!({"subtasks": ["make tea"]}))]);
    assert_eq!(r.decompose(TASK).unwrap().value, ["make tea"]);
    assert_eq!(server.requests().len(), 2);
}

#[test]
fn server_errors_until_the_script_ends_are_a_model_error() {
    // Every request is answered 500: the scripted one, then the exhausted script's.
    let (server, r) = reasoner(vec![status(500)]);
    let result = r.decompose(TASK);
    assert!(
        matches!(
            result,
            Err(ReasonError::Model(LlmError::Status {
                status: 500,
                attempts: 3,
                ..
            }))
        ),
        "{result:?}"
    );
    assert_eq!(server.requests().len(), 3);
}

#[test]
fn a_reply_slower_than_the_client_timeout_is_a_model_error() {
    let slow = reply(json!({"subtasks": ["make tea"]})).with_delay(Duration::from_millis(1500));
    let server = LoopbackServer::start(vec![slow]).unwrap();
    let s = OpenAiSettings {
        request_timeout: 0.5,
        max_retries: 0,
        ..settings(&server)
    };
    let r = ModelReasoner::new(OpenAiClient::with_api_key(&s, None).unwrap(), "test-model");
    let result = r.decompose(TASK);
    assert!(
        matches!(
            result,
            Err(ReasonError::Model(LlmError::Transport {
                timeout: true,
                ..
            }))
        ),
        "{result:?}"
    );
}

#[test]
fn a_server_rejecting_json_schema_is_asked_with_json_object() {
    let graph = home();
    let view = GraphView::subset(&graph, ["bathroom_sink"]).unwrap();
    let rejection = ScriptedResponse::json(
        400,
        &json!({"error": {"message": "response_format json_schema is not supported", "type": "invalid_request_error"}}),
    );
    let fenced =
        "```json\n{\"plannable\": true, \"visit\": [\"bathroom_sink\"], \"reason\": \"r\"}\n```";
    let (server, r) = reasoner(vec![rejection, ScriptedResponse::completion(fenced)]);
    let answer = r.plan(&plan_question(&graph, &view, &[])).unwrap();
    assert_eq!(
        answer.value,
        PlanAnswer::Visit(vec!["bathroom_sink".to_owned()])
    );
    let requests = server.requests();
    let types: Vec<&str> = requests
        .iter()
        .map(|q| q.body["response_format"]["type"].as_str().unwrap())
        .collect();
    assert_eq!(types, ["json_schema", "json_object"]);
    let (system, user) = messages(&requests[1]);
    assert!(
        system.contains("JSON schema") && system.contains("\"plannable\""),
        "{system}"
    );
    assert!(user.contains(&view.render(&graph)), "{user}");
}
