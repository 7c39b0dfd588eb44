//! GcotClient against serp-llm's loopback server: real HTTP, the exact request, and the
//! retry policy (what is retried, what fails at once).

use serde_json::{Value, json};
use serp_gcot_api::client::{ClientError, ClientSettings, GcotClient};
use serp_gcot_api::{ErrorCode, Feedback, Method, PlanRequest, Pose};
use serp_llm::loopback::{LoopbackServer, ScriptedResponse};
use std::time::Duration;

const TOKEN: &str = "gcot-test-token";

/// The service's root on `server` (the loopback's base URL ends in `/v1`, the API's paths
/// carry their own).
fn root(server: &LoopbackServer) -> String {
    server.base_url().trim_end_matches("/v1").to_string()
}

fn client(base_url: String, retries: u32) -> GcotClient {
    GcotClient::new(ClientSettings {
        base_url,
        token: Some(TOKEN.to_string()),
        timeout: Duration::from_millis(500),
        retries,
        backoff: Duration::from_millis(10),
    })
    .unwrap()
}

fn request() -> PlanRequest {
    PlanRequest {
        task: "wash the cup".to_string(),
        pose: Some(Pose {
            position: [1.0, 2.0, 0.0],
            yaw: 0.5,
        }),
        feedback: vec![Feedback::StuckAt {
            position: [1.0, 2.0, 0.0],
        }],
        session: Some("s-1".to_string()),
        method: Method::Gcot,
    }
}

/// A plan reply as the service sends it.
fn plan_body() -> Value {
    json!({
        "session": "s-1",
        "method": "gcot",
        "reasoner": "offline",
        "subtasks": ["wash the cup"],
        "plan": [{
            "action": "goto", "id": "room_6", "tag": "kitchen", "kind": "room",
            "position": [4.0, 1.0, 0.0], "via": [[2.5, 1.5, 0.0]], "subtask": 0
        }],
        "plan_text": "[goto(room_6[kitchen])]",
        "graph_ids": ["room_6"],
        "graph_text": "room_6 kitchen",
        "graph_updates": [],
        "tokens": {
            "encoding": "o200k_base", "graph_tokens": 10, "full_graph_tokens": 100,
            "calls": 1, "rgtr": 0.9, "prompt_tokens": 0, "completion_tokens": 0
        },
        "iterations": 1,
        "latency_ms": 3.5
    })
}

fn error_body(code: &str, message: &str) -> Value {
    json!({"error": {"code": code, "message": message}})
}

#[test]
fn a_plan_is_posted_with_the_token_and_parsed() {
    let server = LoopbackServer::start(vec![ScriptedResponse::json(200, &plan_body())]).unwrap();
    let plan = client(root(&server), 2).plan(&request()).unwrap();
    assert_eq!(plan.session.as_deref(), Some("s-1"));
    assert_eq!(plan.plan[0].via, vec![[2.5, 1.5, 0.0]]);
    assert_eq!(plan.plan[0].notation(), "goto(room_6[kitchen])");
    let requests = server.requests();
    assert_eq!(requests.len(), 1);
    let r = &requests[0];
    assert_eq!((r.method.as_str(), r.path.as_str()), ("POST", "/v1/plan"));
    assert_eq!(
        r.header("authorization").map(String::from),
        Some(format!("Bearer {TOKEN}"))
    );
    assert_eq!(
        r.body,
        json!({
            "task": "wash the cup",
            "pose": {"position": [1.0, 2.0, 0.0], "yaw": 0.5},
            "feedback": [{"kind": "stuck_at", "position": [1.0, 2.0, 0.0]}],
            "session": "s-1",
            "method": "gcot"
        })
    );
}

#[test]
fn health_is_a_get_of_healthz() {
    let health = json!({"status": "ok", "scene": "house", "nodes": 42,
                        "embedder": "hash", "reasoner": "offline"});
    let server = LoopbackServer::start(vec![ScriptedResponse::json(200, &health)]).unwrap();
    let h = client(root(&server), 0).health().unwrap();
    assert_eq!((h.scene.as_str(), h.nodes), ("house", 42));
    let r = &server.requests()[0];
    assert_eq!((r.method.as_str(), r.path.as_str()), ("GET", "/healthz"));
}

#[test]
fn a_503_then_a_plan_is_retried() {
    let server = LoopbackServer::start(vec![
        ScriptedResponse::json(503, &error_body("internal", "warming up")),
        ScriptedResponse::json(200, &plan_body()),
    ])
    .unwrap();
    let plan = client(root(&server), 2).plan(&request()).unwrap();
    assert_eq!(plan.plan.len(), 1);
    let requests = server.requests();
    assert_eq!(requests.len(), 2);
    assert_eq!(requests[0].body, requests[1].body, "the same request again");
}

#[test]
fn a_429_then_a_plan_is_retried() {
    let server = LoopbackServer::start(vec![
        ScriptedResponse::text(429, "slow down").with_header("Retry-After", "0"),
        ScriptedResponse::json(200, &plan_body()),
    ])
    .unwrap();
    client(root(&server), 1).plan(&request()).unwrap();
    assert_eq!(server.requests().len(), 2);
}

#[test]
fn retryable_errors_give_up_after_the_retries_with_the_last_error() {
    let server = LoopbackServer::start(vec![
        ScriptedResponse::json(502, &error_body("model_error", "model down")),
        ScriptedResponse::json(504, &error_body("timeout", "planning took too long")),
    ])
    .unwrap();
    let e = client(root(&server), 1).plan(&request()).unwrap_err();
    assert_eq!(e.code(), Some(ErrorCode::Timeout), "{e}");
    assert!(
        matches!(
            e,
            ClientError::Service {
                status: 504,
                attempts: 2,
                ..
            }
        ),
        "{e}"
    );
    assert_eq!(server.requests().len(), 2);
}

#[test]
fn timeouts_are_retried_then_reported_as_timeouts() {
    let slow = ScriptedResponse::json(200, &plan_body()).with_delay(Duration::from_secs(2));
    let server = LoopbackServer::start(vec![slow.clone(), slow]).unwrap();
    let e = client(root(&server), 1).plan(&request()).unwrap_err();
    assert!(
        matches!(
            e,
            ClientError::Transport {
                timeout: true,
                attempts: 2,
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("timed out"), "{e}");
}

#[test]
fn not_plannable_fails_at_once_with_the_services_error() {
    let server = LoopbackServer::start(vec![
        ScriptedResponse::json(422, &error_body("not_plannable", "every way is blocked")),
        ScriptedResponse::json(200, &plan_body()),
    ])
    .unwrap();
    let e = client(root(&server), 3).plan(&request()).unwrap_err();
    match &e {
        ClientError::Service {
            status,
            error,
            attempts,
        } => {
            assert_eq!(
                (*status, error.code, *attempts),
                (422, ErrorCode::NotPlannable, 1)
            );
            assert_eq!(error.message, "every way is blocked");
        }
        other => panic!("{other}"),
    }
    assert_eq!(server.requests().len(), 1, "no retry");
    assert!(!e.to_string().contains(TOKEN));
}

#[test]
fn an_error_status_without_the_error_body_keeps_the_body() {
    let server =
        LoopbackServer::start(vec![ScriptedResponse::text(403, "<h1>Forbidden</h1>")]).unwrap();
    let e = client(root(&server), 3).plan(&request()).unwrap_err();
    let forbidden = |body: &str| body.contains("Forbidden");
    assert!(
        matches!(&e, ClientError::Status { status: 403, body, attempts: 1 } if forbidden(body)),
        "{e}"
    );
}

#[test]
fn a_malformed_plan_names_the_json_path() {
    let mut body = plan_body();
    body["plan"][0]["position"] = json!("kitchen");
    let server = LoopbackServer::start(vec![ScriptedResponse::json(200, &body)]).unwrap();
    let e = client(root(&server), 2).plan(&request()).unwrap_err();
    match &e {
        ClientError::Malformed { path, .. } => assert_eq!(path, "plan[0].position"),
        other => panic!("{other}"),
    }
    assert_eq!(
        server.requests().len(),
        1,
        "a malformed reply is not retried"
    );
    let server = LoopbackServer::start(vec![ScriptedResponse::text(200, "not json")]).unwrap();
    let e = client(root(&server), 0).plan(&request()).unwrap_err();
    assert!(matches!(e, ClientError::Malformed { .. }), "{e}");
}

#[test]
fn a_refused_connection_is_retried_then_reported() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let e = client(format!("http://127.0.0.1:{port}"), 2)
        .plan(&request())
        .unwrap_err();
    assert!(
        matches!(
            &e,
            ClientError::Transport {
                timeout: false,
                attempts: 3,
                ..
            }
        ),
        "{e}"
    );
    assert!(!e.to_string().contains(TOKEN), "{e}");
}
