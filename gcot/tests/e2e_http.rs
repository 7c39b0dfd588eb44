//! The GCOT service end to end over real TCP: [`GcotClient`] → axum service → [`Engine`]
//! → reasoner, and for the model reasoner further → [`OpenAiClient`] → [`LoopbackServer`].
//!
//! Nothing here asserts a duration: "not retried" is the client's attempt count, and the
//! one slow scripted reply only has to outlast the chat client's 0.5 s timeout.

mod common;

use std::sync::Arc;
use std::time::Duration;

use common::Running;
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};
use serde_json::{Value, json};
use serp_embed::HashEmbedder;
use serp_gcot::{
    Encoding, Engine, EngineSettings, GraphView, ModelReasoner, OfflineReasoner, PlanHandler,
    ROOMS_AND_OBJECTS, Reasoner, RetrievalIndex, SceneGraph, ServiceSettings, TokenCounter,
    load_json,
};
use serp_gcot_api::client::{ClientError, ClientSettings, GcotClient};
use serp_gcot_api::{ErrorCode, Feedback, Method, PlanRequest, PlanResponse, Pose};
use serp_llm::loopback::{LoopbackServer, ScriptedResponse, chat_completion, refusal};
use serp_llm::{OpenAiClient, OpenAiSettings, Usage};

/// The paper's example instruction.
const EXAMPLE: &str = "wash hands since hands are dirty, then rest because I lack sleep";
/// A pose in the living room, metres.
const LIVING_ROOM: [f64; 3] = [2.0, 8.0, 0.0];
/// The model name the loopback is asked for and the service reports.
const MODEL: &str = "test-model";
/// The instruction sent to the model-backed service.
const MODEL_TASK: &str = "wash your hands at the bathroom sink";
/// The one sub-task the scripted model splits it into.
const SUBTASK: &str = "wash hands at the bathroom sink";

fn home() -> SceneGraph {
    load_json(&common::fixture("home.json")).unwrap()
}

/// An engine over the home fixture with the hashing embedder and `reasoner`.
fn engine(reasoner: Arc<dyn Reasoner>) -> Engine {
    Engine::new(
        home(),
        Arc::new(HashEmbedder::default()),
        reasoner,
        TokenCounter::new(Encoding::O200kBase),
        EngineSettings::default(),
    )
    .unwrap()
}

/// The offline engine the planning tests use.
fn offline_engine() -> Engine {
    let embedder = Arc::new(HashEmbedder::default());
    engine(Arc::new(OfflineReasoner::new(embedder, Some(0.6))))
}

/// The service, and clients of it.
struct Service(Running);

impl Service {
    fn start(handler: Arc<dyn PlanHandler>, settings: ServiceSettings) -> Self {
        Self(Running::start(handler, settings))
    }

    /// A client of this service with `token` and `retries`.
    fn client(&self, token: Option<&str>, retries: u32) -> GcotClient {
        GcotClient::new(ClientSettings {
            base_url: format!("http://{}", self.0.address),
            token: token.map(str::to_owned),
            timeout: Duration::from_secs(20),
            retries,
            backoff: Duration::from_millis(10),
        })
        .unwrap()
    }
}

fn request(task: &str, pose: Option<[f64; 3]>, session: Option<&str>) -> PlanRequest {
    PlanRequest {
        task: task.to_owned(),
        pose: pose.map(|position| Pose { position, yaw: 0.0 }),
        feedback: vec![],
        session: session.map(str::to_owned),
        method: Method::Gcot,
    }
}

/// Asserts every node the response names — plan steps and distilled graph — is in `graph`.
fn assert_graph_only(graph: &SceneGraph, r: &PlanResponse) {
    for id in r
        .plan
        .iter()
        .map(|s| s.id.as_str())
        .chain(r.graph_ids.iter().map(String::as_str))
    {
        assert!(
            graph.node(id).is_some(),
            "`{id}` is not in the graph: {r:?}"
        );
    }
}

/// The service's error code and HTTP attempts of a call that must have failed with one.
fn service_error<T: std::fmt::Debug>(
    result: Result<T, ClientError>,
) -> (u16, ErrorCode, u32, String) {
    match result {
        Err(ClientError::Service {
            status,
            error,
            attempts,
        }) => (status, error.code, attempts, error.message),
        other => panic!("expected a service error, got {other:?}"),
    }
}

/// The index of the first step with tag `tag`.
fn step_tagged(r: &PlanResponse, tag: &str) -> usize {
    r.plan
        .iter()
        .position(|s| s.tag == tag)
        .unwrap_or_else(|| panic!("no {tag} in {}", r.plan_text))
}

#[test]
fn offline_service_plans_replans_after_feedback_and_refuses_unknown_nodes() {
    let engine = Arc::new(offline_engine());
    let graph = engine.graph();
    let service = Service::start(engine.clone(), ServiceSettings::default());
    let client = service.client(None, 3);

    let health = client.health().unwrap();
    assert_eq!(
        (health.status.as_str(), health.scene.as_str()),
        ("ok", "home")
    );
    assert_eq!(health.reasoner, "offline");
    assert_eq!(
        health.nodes,
        (graph.rooms().count() + graph.objects().count()) as u64
    );

    let first = client
        .plan(&request(EXAMPLE, Some(LIVING_ROOM), Some("e2e")))
        .unwrap();
    assert_eq!(first.session.as_deref(), Some("e2e"));
    assert_graph_only(&graph, &first);
    let sink = step_tagged(&first, "sink");
    assert!(sink < step_tagged(&first, "bed"), "{}", first.plan_text);
    let t = &first.tokens;
    assert!(t.rgtr > 0.0 && t.rgtr < 1.0, "{t:?}");
    assert!(
        t.graph_tokens > 0 && t.graph_tokens < t.full_graph_tokens,
        "{t:?}"
    );
    assert_eq!((t.prompt_tokens, t.completion_tokens), (0, 0));
    assert!(first.graph_updates.is_empty());

    let gone = first.plan[sink].id.clone();
    let mut replan = request(EXAMPLE, Some(LIVING_ROOM), Some("e2e"));
    replan.feedback = vec![Feedback::ObjectMissing { id: gone.clone() }];
    let second = client.plan(&replan).unwrap();
    assert_graph_only(&engine.graph(), &second);
    let other = step_tagged(&second, "sink");
    assert_ne!(second.plan[other].id, gone, "{}", second.plan_text);
    assert!(other < step_tagged(&second, "bed"), "{}", second.plan_text);
    assert_eq!(second.graph_updates.len(), 1, "{:?}", second.graph_updates);
    assert!(
        second.graph_updates[0].contains(&gone),
        "{:?}",
        second.graph_updates
    );
    assert!(engine.graph().node(&gone).is_none());
    assert_eq!(client.health().unwrap().nodes, health.nodes - 1);

    // 422 is not retryable: one attempt although the client may retry three times.
    let mut unknown = request(EXAMPLE, Some(LIVING_ROOM), Some("e2e"));
    unknown.feedback = vec![Feedback::ObjectMissing {
        id: "sink_42".into(),
    }];
    let (status, code, attempts, message) = service_error(client.plan(&unknown));
    assert_eq!((status, code, attempts), (422, ErrorCode::UnknownNode, 1));
    assert!(message.contains("sink_42"), "{message}");
    assert_eq!(
        client.health().unwrap().nodes,
        health.nodes - 1,
        "nothing changed"
    );
}

#[test]
fn an_instruction_without_a_goal_is_not_plannable_and_not_retried() {
    let service = Service::start(Arc::new(offline_engine()), ServiceSettings::default());
    let client = service.client(None, 3);
    let (status, code, attempts, message) =
        service_error(client.plan(&request("then", Some(LIVING_ROOM), None)));
    assert_eq!(
        (status, code, attempts),
        (422, ErrorCode::NotPlannable, 1),
        "{message}"
    );
    assert!(message.contains("decomposition"), "{message}");
}

/// Tasks with no word: before the service checked for words, the dash and the emoji
/// reached the embedder and came back as a retryable 502 `model_error`.
const WORDLESS_TASKS: [&str; 5] = ["", "   ", "...?!", "— –", "🙂"];

#[test]
fn a_task_without_words_is_a_bad_request_and_not_retried() {
    let service = Service::start(Arc::new(offline_engine()), ServiceSettings::default());
    let client = service.client(None, 3);
    for task in WORDLESS_TASKS {
        let (status, code, attempts, message) =
            service_error(client.plan(&request(task, Some(LIVING_ROOM), None)));
        assert_eq!(
            (status, code, attempts),
            (400, ErrorCode::BadRequest, 1),
            "{task:?}: {message}"
        );
        assert!(
            message.contains("`task`") && message.contains("no words"),
            "{message}"
        );
    }
    // A wordless piece of a task with words is dropped, not embedded.
    let plan = client
        .plan(&request("wash your hands, then —", Some(LIVING_ROOM), None))
        .unwrap();
    assert_eq!(plan.subtasks, ["wash your hands"], "{}", plan.plan_text);
}

#[test]
fn a_service_with_a_token_refuses_a_wrong_one_without_retrying() {
    let settings = ServiceSettings {
        token: Some("s3cret".to_owned()),
        ..ServiceSettings::default()
    };
    let service = Service::start(Arc::new(offline_engine()), settings);
    let task = request("go to the bathroom", None, None);
    for token in [Some("wrong"), None] {
        let client = service.client(token, 3);
        let (status, code, attempts, _) = service_error(client.plan(&task));
        assert_eq!(
            (status, code, attempts),
            (401, ErrorCode::Unauthorized, 1),
            "{token:?}"
        );
        // Health needs no token.
        assert_eq!(client.health().unwrap().status, "ok");
    }
    let planned = service.client(Some("s3cret"), 0).plan(&task).unwrap();
    assert!(
        planned.plan.iter().any(|s| s.id == "bathroom"),
        "{}",
        planned.plan_text
    );
}

// ---- The model reasoner behind the service -------------------------------------------

/// A service whose engine asks a chat model at a loopback server replaying `script`.
struct ModelService {
    llm: LoopbackServer,
    service: Service,
    graph: SceneGraph,
}

/// Starts the loopback with `script`, an [`OpenAiClient`] on it (0.5 s per attempt, one
/// retry, 10 ms backoff) and the service in front (10 s per plan, so the model's timeout
/// always comes first).
fn model_service(script: Vec<ScriptedResponse>) -> ModelService {
    let llm = LoopbackServer::start(script).unwrap();
    let settings = OpenAiSettings {
        base_url: llm.base_url(),
        model: MODEL.to_owned(),
        api_key_env: "SERP_GCOT_E2E_UNSET_KEY".to_owned(),
        connect_timeout: 0.5,
        request_timeout: 0.5,
        max_retries: 1,
        backoff_base: 0.01,
        backoff_max: 0.02,
    };
    let client = OpenAiClient::with_api_key(&settings, None).unwrap();
    let engine = engine(Arc::new(ModelReasoner::new(client, MODEL)));
    let graph = engine.graph();
    let settings = ServiceSettings {
        plan_timeout: Duration::from_secs(10),
        ..ServiceSettings::default()
    };
    let service = Service::start(Arc::new(engine), settings);
    ModelService {
        llm,
        service,
        graph,
    }
}

/// A completion whose content is `reply` as JSON, reporting `usage`.
fn completion(reply: &Value, usage: Usage) -> ScriptedResponse {
    ScriptedResponse::json(200, &chat_completion(&reply.to_string(), usage))
}

/// What each reply of [`valid_plan_script`] reports, in order.
const USAGES: [Usage; 3] = [
    Usage {
        prompt_tokens: 101,
        completion_tokens: 11,
    },
    Usage {
        prompt_tokens: 202,
        completion_tokens: 22,
    },
    Usage {
        prompt_tokens: 303,
        completion_tokens: 33,
    },
];

/// The candidates GCOT offers for [`SUBTASK`] when it asks for `k` and has `rejected`
/// these (its retrieval over the same embedder and graph, which the select reply must
/// draw from).
fn offered(graph: &SceneGraph, k: usize, rejected: &[String]) -> Vec<String> {
    let embedder = HashEmbedder::default();
    let index = RetrievalIndex::build(graph, &embedder).unwrap();
    index
        .retrieve(&embedder, SUBTASK, k + rejected.len(), &ROOMS_AND_OBJECTS)
        .unwrap()
        .into_iter()
        .map(|h| h.id)
        .filter(|id| !rejected.contains(id))
        .take(k)
        .collect()
}

/// Decompose into [`SUBTASK`], select the bathroom sink, visit the bathroom and it.
fn valid_plan_script(graph: &SceneGraph) -> Vec<ScriptedResponse> {
    let candidates = offered(graph, serp_gcot::DEFAULT_TOP_K, &[]);
    assert!(
        candidates.iter().any(|c| c == "bathroom_sink"),
        "{candidates:?}"
    );
    vec![
        completion(&json!({"subtasks": [SUBTASK]}), USAGES[0]),
        completion(
            &json!({"selected": ["bathroom_sink"], "reason": "hands are washed at a sink"}),
            USAGES[1],
        ),
        completion(
            &json!({"plannable": true, "visit": ["bathroom", "bathroom_sink"], "reason": "r"}),
            USAGES[2],
        ),
    ]
}

/// Asserts `r` is the scripted plan: the bathroom, then its sink.
fn assert_scripted_plan(r: &PlanResponse) {
    let ids: Vec<&str> = r.plan.iter().map(|s| s.id.as_str()).collect();
    assert_eq!(ids, ["bathroom", "bathroom_sink"], "{}", r.plan_text);
    assert_eq!(r.subtasks, [SUBTASK]);
    assert_eq!(r.reasoner, MODEL);
}

#[test]
fn a_model_plan_goes_through_the_service_with_the_wire_format_and_usage() {
    let graph = home();
    let m = model_service(valid_plan_script(&graph));
    let client = m.service.client(None, 0);
    assert_eq!(client.health().unwrap().reasoner, MODEL);

    let r = client
        .plan(&request(MODEL_TASK, Some([1.0, 1.0, 0.0]), None))
        .unwrap();
    assert_scripted_plan(&r);
    assert_graph_only(&m.graph, &r);
    assert_eq!(
        r.plan[0].via.len(),
        2,
        "kitchen → corridor → bathroom: {:?}",
        r.plan[0]
    );
    let prompt: u64 = USAGES.iter().map(|u| u.prompt_tokens).sum();
    let completion: u64 = USAGES.iter().map(|u| u.completion_tokens).sum();
    assert_eq!(
        (r.tokens.prompt_tokens, r.tokens.completion_tokens),
        (prompt, completion)
    );

    let requests = m.llm.requests();
    assert_eq!(r.tokens.calls, requests.len() as u64);
    let names: Vec<&str> = requests
        .iter()
        .map(|q| {
            assert_eq!(
                (q.method.as_str(), q.path.as_str()),
                ("POST", "/v1/chat/completions")
            );
            assert!(
                q.header("content-type")
                    .unwrap()
                    .starts_with("application/json")
            );
            assert!(q.header("authorization").is_none(), "no key is configured");
            assert_eq!(q.body["model"], MODEL);
            let format = &q.body["response_format"];
            assert_eq!(format["type"], "json_schema", "{format}");
            assert_eq!(format["json_schema"]["strict"], true, "{format}");
            format["json_schema"]["name"].as_str().unwrap()
        })
        .collect();
    assert_eq!(names, ["gcot_decompose", "gcot_select", "gcot_plan"]);
    let user = requests[2].body["messages"][1]["content"].as_str().unwrap();
    assert!(
        user.contains(&r.graph_text),
        "the plan call shows 𝒢̂: {user}"
    );
}

/// The model keeps planning a visit to `named`, which the distilled graph never shows:
/// the service answers 422 `not_plannable` after asking every iteration.
fn assert_unshown_node_is_not_plannable(named: &str) {
    let graph = home();
    let iterations = EngineSettings::default().limits.max_iterations as usize;
    let mut script = vec![completion(&json!({"subtasks": [SUBTASK]}), USAGES[0])];
    let mut rejected = Vec::new();
    for n in 1..=iterations {
        // GCOT offers k·n candidates minus those that failed; select one that does not
        // bring `named` into view.
        let choice = offered(&graph, serp_gcot::DEFAULT_TOP_K * n, &rejected)
            .into_iter()
            .find(|id| !GraphView::subset(&graph, [id]).unwrap().contains(named))
            .expect("a candidate that does not show it");
        script.push(completion(
            &json!({"selected": [choice], "reason": "r"}),
            USAGES[1],
        ));
        script.push(completion(
            &json!({"plannable": true, "visit": [named], "reason": "r"}),
            USAGES[2],
        ));
        rejected.push(choice);
    }
    let m = model_service(script);
    let client = m.service.client(None, 2);
    let (status, code, attempts, message) =
        service_error(client.plan(&request(MODEL_TASK, None, None)));
    assert_eq!(
        (status, code, attempts),
        (422, ErrorCode::NotPlannable, 1),
        "{message}"
    );
    assert!(message.contains(named), "{message}");
    let plans = m
        .llm
        .requests()
        .iter()
        .filter(|q| q.body["response_format"]["json_schema"]["name"] == "gcot_plan")
        .count();
    assert_eq!(plans, iterations, "the plan was asked every iteration");
}

#[test]
fn a_model_naming_a_node_outside_the_graph_is_not_plannable() {
    assert!(home().node("sink_42").is_none());
    assert_unshown_node_is_not_plannable("sink_42");
}

#[test]
fn a_model_naming_a_real_room_it_was_not_shown_is_not_plannable() {
    assert!(home().node("study").is_some());
    assert_unshown_node_is_not_plannable("study");
}

/// An OpenAI-style error reply with HTTP status `code`.
fn status(code: u16) -> ScriptedResponse {
    ScriptedResponse::json(
        code,
        &json!({"error": {"message": "scripted", "code": code}}),
    )
}

#[test]
fn model_failures_are_model_errors_and_leave_the_service_serving() {
    let graph = home();
    let slow = ScriptedResponse::completion(r#"{"subtasks": ["too late"]}"#)
        .with_delay(Duration::from_millis(1000));
    let mut script = vec![
        ScriptedResponse::completion("Sure! First wash your hands."),
        ScriptedResponse::json(200, &refusal("I can't help with that.")),
        status(429),
    ];
    script.extend(valid_plan_script(&graph));
    // The chat client tries twice (one retry) per call.
    script.extend([status(500), status(500), slow.clone(), slow]);
    script.extend(valid_plan_script(&graph));
    let m = model_service(script);
    // No retries here: each case is exactly one service request.
    let client = m.service.client(None, 0);
    let task = request(MODEL_TASK, None, None);
    let expect_model_error = |what: &str, says: &str, llm_requests: usize| {
        let before = m.llm.requests().len();
        let (status, code, attempts, message) = service_error(client.plan(&task));
        assert_eq!(
            (status, code, attempts),
            (502, ErrorCode::ModelError, 1),
            "{what}"
        );
        assert!(message.contains(says), "{what}: {message}");
        assert_eq!(m.llm.requests().len() - before, llm_requests, "{what}");
    };

    expect_model_error("malformed content", "Sure!", 1);
    expect_model_error("refusal", "refused", 1);
    // 429 is retried by the chat client and the plan succeeds.
    let planned = client.plan(&task).unwrap();
    assert_scripted_plan(&planned);
    assert_eq!(planned.tokens.calls, 3, "the retried call counts once");
    expect_model_error("500 twice", "HTTP 500 after 2 attempt(s)", 2);
    expect_model_error(
        "slower than the chat timeout",
        "timed out after 2 attempt(s)",
        2,
    );

    assert_eq!(client.health().unwrap().status, "ok");
    assert_scripted_plan(&client.plan(&task).unwrap());
    // The script is used up now: every further call is answered 500.
    expect_model_error("script exhausted", "loopback script exhausted", 2);
    assert_eq!(client.health().unwrap().status, "ok");
}

#[test]
fn the_client_retries_a_model_error_and_the_retry_plans() {
    let graph = home();
    let mut script = vec![status(500), status(503)];
    script.extend(valid_plan_script(&graph));
    let m = model_service(script);
    let planned = m
        .service
        .client(None, 1)
        .plan(&request(MODEL_TASK, None, None))
        .unwrap();
    assert_scripted_plan(&planned);
    // Two chat attempts for the failed service attempt, three calls for the plan.
    assert_eq!(m.llm.requests().len(), 5);
    // The failed attempt's tokens are not charged to the plan that succeeded.
    let prompt: u64 = USAGES.iter().map(|u| u.prompt_tokens).sum();
    assert_eq!(planned.tokens.prompt_tokens, prompt);
}

// ---- Random requests -------------------------------------------------------------------

const WORDS: &[&str] = &[
    "wash", "hands", "sink", "bed", "rest", "sleep", "the", "a", "go", "to", "kitchen", "find",
    "cup", "tea", "watch", "tv", "then", "because", "dirty", "bathroom", "study", "read", "book",
    "sofa", "quickly", "upstairs", "garage", "fridge", "cold", "drink",
];

fn random_feedback() -> impl Strategy<Value = Feedback> {
    let ghost = "ghost_[a-z0-9]{1,8}";
    prop_oneof![
        ghost.prop_map(|id| Feedback::ObjectMissing { id }),
        (ghost, ghost).prop_map(|(from, to)| Feedback::PassageBlocked { from, to }),
        ghost.prop_map(|id| Feedback::PassageBlocked {
            from: "kitchen".into(),
            to: id
        }),
    ]
}

fn random_request() -> impl Strategy<Value = PlanRequest> {
    let task = proptest::collection::vec(proptest::sample::select(WORDS), 1..10)
        .prop_map(|words| words.join(" "));
    let pose = proptest::option::of((-2.0..15.0f64, -2.0..12.0f64)).prop_map(|p| {
        p.map(|(x, y)| Pose {
            position: [x, y, 0.0],
            yaw: 0.0,
        })
    });
    let feedback = proptest::collection::vec(random_feedback(), 0..3);
    let method = prop_oneof![Just(Method::Gcot), Just(Method::Sayplan)];
    let session = proptest::option::of("s[0-9]");
    (task, pose, feedback, session, method).prop_map(|(task, pose, feedback, session, method)| {
        PlanRequest {
            task,
            pose,
            feedback,
            session,
            method,
        }
    })
}

#[test]
fn random_requests_get_graph_only_plans_or_known_errors() {
    let engine = Arc::new(offline_engine());
    let graph = engine.graph();
    let service = Service::start(engine.clone(), ServiceSettings::default());
    let client = service.client(None, 0);
    let mut runner = TestRunner::new(Config::with_cases(20));
    runner
        .run(&random_request(), |request| {
            match client.plan(&request) {
                Ok(r) => {
                    prop_assert!(
                        request.feedback.is_empty(),
                        "unknown feedback planned: {r:?}"
                    );
                    assert_graph_only(&graph, &r);
                    prop_assert_eq!(r.session, request.session);
                }
                Err(ClientError::Service { status, error, .. }) => {
                    // Unknown feedback is refused first; otherwise only "no plan".
                    let expected = if request.feedback.is_empty() {
                        ErrorCode::NotPlannable
                    } else {
                        ErrorCode::UnknownNode
                    };
                    prop_assert_eq!(error.code, expected, "{}", error.message);
                    prop_assert_eq!(status, expected.status());
                }
                Err(other) => prop_assert!(false, "not a JSON error reply: {other}"),
            }
            Ok(())
        })
        .unwrap();
    // Unknown feedback never changed the long-term graph.
    assert_eq!(engine.graph().objects().count(), graph.objects().count());
    assert_eq!(client.health().unwrap().status, "ok");
}
