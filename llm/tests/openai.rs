//! OpenAiClient against the loopback server: real HTTP, exact wire format.

use serde_json::json;
use serp_llm::loopback::{LoopbackServer, ScriptedResponse, cut_off, refusal};
use serp_llm::{
    ChatModel, ChatRequest, Completion, LlmError, OpenAiClient, OpenAiSettings, ReplySchema,
    ResponseFormat, Usage,
};
use std::sync::Arc;
use std::time::Duration;

fn settings(server: &LoopbackServer) -> OpenAiSettings {
    OpenAiSettings {
        base_url: server.base_url(),
        model: "test-model".to_string(),
        api_key_env: "SERP_LLM_TEST_UNSET_KEY".to_string(),
        connect_timeout: 1.0,
        request_timeout: 2.0,
        max_retries: 3,
        backoff_base: 0.01,
        backoff_max: 2.0,
    }
}

fn request() -> ChatRequest {
    ChatRequest {
        system: "You tune a planner.".to_string(),
        user: "The robot is stuck.".to_string(),
        image_png: None,
        schema: Some(ReplySchema {
            name: "advice".to_string(),
            schema: json!({
                "type": "object",
                "properties": {"x": {"type": "number"}},
                "required": ["x"],
                "additionalProperties": false,
            }),
        }),
        max_tokens: 256,
        temperature: 0.1,
    }
}

/// A server with `script`, and the result of one call through a client with `tweak`ed
/// settings and no API key.
fn call(
    script: Vec<ScriptedResponse>,
    tweak: impl FnOnce(&mut OpenAiSettings),
) -> (LoopbackServer, Result<Completion, LlmError>) {
    let server = LoopbackServer::start(script).unwrap();
    let mut s = settings(&server);
    tweak(&mut s);
    let client = OpenAiClient::with_api_key(&s, None).unwrap();
    let result = client.complete(&request());
    (server, result)
}

fn status(code: u16) -> ScriptedResponse {
    ScriptedResponse::json(
        code,
        &json!({"error": {"message": "try later", "code": code}}),
    )
}

#[test]
fn a_json_schema_request_succeeds_with_the_exact_wire_format() {
    let (server, result) = call(vec![ScriptedResponse::completion(r#"{"x": 1}"#)], |_| {});
    let done = result.unwrap();
    assert_eq!(done.content, r#"{"x": 1}"#);
    let usage = Usage {
        prompt_tokens: 120,
        completion_tokens: 40,
    };
    assert_eq!(
        (done.usage, done.format, done.attempts),
        (usage, ResponseFormat::JsonSchema, 1)
    );
    let requests = server.requests();
    assert_eq!(requests.len(), 1);
    let r = &requests[0];
    assert_eq!(
        (r.method.as_str(), r.path.as_str()),
        ("POST", "/v1/chat/completions")
    );
    assert_eq!(r.header("content-type"), Some("application/json"));
    assert_eq!(r.header("authorization"), None, "no key configured");
    let b = &r.body;
    assert_eq!(b["model"], "test-model");
    assert_eq!(b["max_tokens"], 256);
    assert_eq!(b["temperature"], 0.1);
    assert_eq!(
        b["messages"][0],
        json!({"role": "system", "content": "You tune a planner."})
    );
    assert_eq!(
        b["messages"][1],
        json!({"role": "user", "content": "The robot is stuck."})
    );
    let rf = &b["response_format"];
    assert_eq!(rf["type"], "json_schema");
    assert_eq!(rf["json_schema"]["name"], "advice");
    assert_eq!(rf["json_schema"]["strict"], true);
    assert_eq!(
        rf["json_schema"]["schema"],
        request().schema.unwrap().schema
    );
}

#[test]
fn a_rejected_json_schema_falls_back_to_json_object_and_stays_there() {
    let rejection = ScriptedResponse::json(
        400,
        &json!({"error": {"message": "'response_format.type' json_schema is not supported by this model", "type": "invalid_request_error"}}),
    );
    let server = LoopbackServer::start(vec![
        rejection,
        ScriptedResponse::completion("```json\n{\"x\": 2}\n```"),
        ScriptedResponse::completion(r#"{"x": 3}"#),
    ])
    .unwrap();
    let client = OpenAiClient::with_api_key(&settings(&server), None).unwrap();
    let first = client.complete(&request()).unwrap();
    assert_eq!(
        (first.format, first.attempts),
        (ResponseFormat::JsonObject, 2)
    );
    assert!(client.json_schema_rejected());
    let second = client.complete(&request()).unwrap();
    assert_eq!(
        (second.format, second.attempts),
        (ResponseFormat::JsonObject, 1)
    );
    let types: Vec<_> = server
        .requests()
        .iter()
        .map(|r| {
            r.body["response_format"]["type"]
                .as_str()
                .unwrap_or("")
                .to_string()
        })
        .collect();
    assert_eq!(types, ["json_schema", "json_object", "json_object"]);
    let system = server.requests()[1].body["messages"][0]["content"].clone();
    assert!(system.as_str().unwrap().contains("JSON schema"), "{system}");
}

#[test]
fn too_many_requests_is_retried_after_the_servers_retry_after() {
    let (server, result) = call(
        vec![
            status(429).with_header("Retry-After", "1"),
            ScriptedResponse::completion("{}"),
        ],
        |_| {},
    );
    let done = result.unwrap();
    assert_eq!(done.attempts, 2);
    assert!(done.latency >= Duration::from_secs(1), "{:?}", done.latency);
    assert_eq!(server.requests().len(), 2);
}

#[test]
fn server_errors_are_retried_until_success() {
    let (_, result) = call(
        vec![status(500), status(502), ScriptedResponse::completion("{}")],
        |_| {},
    );
    assert_eq!(result.unwrap().attempts, 3);
}

#[test]
fn retries_run_out() {
    let script = vec![
        status(503),
        status(503),
        status(503),
        ScriptedResponse::completion("{}"),
    ];
    let (server, result) = call(script, |s| s.max_retries = 2);
    match result.unwrap_err() {
        LlmError::Status {
            status,
            body,
            attempts,
        } => {
            assert_eq!((status, attempts), (503, 3));
            assert!(body.contains("try later"), "{body}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(server.requests().len(), 3);
}

#[test]
fn other_client_errors_are_not_retried() {
    let (server, result) = call(
        vec![status(401), ScriptedResponse::completion("{}")],
        |_| {},
    );
    assert!(matches!(
        result,
        Err(LlmError::Status {
            status: 401,
            attempts: 1,
            ..
        })
    ));
    assert_eq!(server.requests().len(), 1);
}

#[test]
fn a_timeout_is_retried_and_then_an_error() {
    let slow = || ScriptedResponse::completion("{}").with_delay(Duration::from_millis(2500));
    let fast = |s: &mut OpenAiSettings| s.request_timeout = 1.0;
    let (_, result) = call(vec![slow(), ScriptedResponse::completion("{}")], fast);
    assert_eq!(result.unwrap().attempts, 2);
    let (_, result) = call(vec![slow(), slow()], |s| {
        fast(s);
        s.max_retries = 1;
    });
    assert!(
        matches!(
            result,
            Err(LlmError::Transport {
                timeout: true,
                attempts: 2,
                ..
            })
        ),
        "{result:?}"
    );
}

#[test]
fn an_unreachable_server_is_a_transport_error() {
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let s = OpenAiSettings {
        base_url: format!("http://127.0.0.1:{port}/v1"),
        max_retries: 1,
        backoff_base: 0.01,
        ..OpenAiSettings::default()
    };
    let result = OpenAiClient::with_api_key(&s, None)
        .unwrap()
        .complete(&request());
    match result {
        Err(LlmError::Transport {
            timeout: false,
            attempts: 2,
            message,
        }) => assert!(message.to_lowercase().contains("refused"), "{message}"),
        other => panic!("{other:?}"),
    }
}

/// The error for a 200 reply with `body`.
fn malformed(body: ScriptedResponse) -> LlmError {
    let (server, result) = call(vec![body], |_| {});
    assert_eq!(server.requests().len(), 1, "bad replies are not retried");
    result.unwrap_err()
}

#[test]
fn malformed_replies_are_errors_naming_what_is_wrong() {
    let err = malformed(ScriptedResponse::text(200, "<html>gateway</html>"));
    assert!(
        matches!(&err, LlmError::Malformed { body, .. } if body.contains("<html>")),
        "{err}"
    );
    let err = malformed(ScriptedResponse::json(200, &json!({"choices": "none"})));
    assert!(err.to_string().contains("choices"), "{err}");
    let err = malformed(ScriptedResponse::json(
        200,
        &json!({"choices": [{"message": {}}]}),
    ));
    assert!(err.to_string().contains("content"), "{err}");
    let mut empty = serp_llm::loopback::chat_completion("x", Usage::default());
    empty["choices"] = json!([]);
    let err = malformed(ScriptedResponse::json(200, &empty));
    assert!(err.to_string().contains("`choices` is empty"), "{err}");
    let err = malformed(ScriptedResponse::json(
        200,
        &refusal("I can't help with that."),
    ));
    assert_eq!(
        err,
        LlmError::Refusal("I can't help with that.".to_string())
    );
}

#[test]
fn a_reply_cut_off_at_max_tokens_is_an_error_even_when_it_parses() {
    let usage = Usage {
        prompt_tokens: 50,
        completion_tokens: 256,
    };
    let (server, result) = call(
        vec![
            ScriptedResponse::json(200, &cut_off(r#"{"x": 1}"#, usage)),
            ScriptedResponse::completion(r#"{"x": 2}"#),
        ],
        |_| {},
    );
    let err = result.unwrap_err();
    assert_eq!(
        err,
        LlmError::Truncated {
            usage,
            content: r#"{"x": 1}"#.to_string(),
        }
    );
    assert!(err.to_string().contains("max_tokens"), "{err}");
    assert_eq!(server.requests().len(), 1, "a cut reply is not retried");
}

#[test]
fn a_key_is_sent_as_bearer_and_an_image_as_a_data_url() {
    let server = LoopbackServer::start(vec![ScriptedResponse::completion("{}")]).unwrap();
    let client = OpenAiClient::with_api_key(&settings(&server), Some("sk-test-123")).unwrap();
    assert!(
        !format!("{client:?}").contains("sk-test"),
        "the key is not in Debug"
    );
    let with_image = ChatRequest {
        image_png: Some(b"\x89PNG".to_vec()),
        ..request()
    };
    client.complete(&with_image).unwrap();
    let r = &server.requests()[0];
    assert_eq!(r.header("Authorization"), Some("Bearer sk-test-123"));
    let content = &r.body["messages"][1]["content"];
    assert_eq!(
        content[0],
        json!({"type": "text", "text": "The robot is stuck."})
    );
    assert_eq!(content[1]["type"], "image_url");
    assert_eq!(
        content[1]["image_url"]["url"],
        "data:image/png;base64,iVBORw=="
    );
}

#[test]
fn async_code_makes_the_client_and_calls_it_in_spawn_blocking() {
    let server = LoopbackServer::start(vec![ScriptedResponse::completion("{}")]).unwrap();
    let s = settings(&server);
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let done = runtime.block_on(async move {
        let client = Arc::new(OpenAiClient::with_api_key(&s, None).unwrap());
        let shared = Arc::clone(&client);
        tokio::task::spawn_blocking(move || shared.complete(&request()))
            .await
            .unwrap()
    });
    assert_eq!(done.unwrap().content, "{}");
}
