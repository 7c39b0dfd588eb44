//! The API key comes from the named environment variable. Alone in its test binary: it sets
//! a variable, which is only sound before any other thread runs.

use serp_llm::loopback::{LoopbackServer, ScriptedResponse};
use serp_llm::{ChatModel, ChatRequest, OpenAiClient, OpenAiSettings};

#[test]
fn the_authorization_header_follows_the_environment_variable() {
    const SET: &str = "SERP_LLM_ENV_KEY_TEST";
    const UNSET: &str = "SERP_LLM_ENV_KEY_TEST_UNSET";
    // SAFETY: the only test of this binary, before it starts any thread.
    unsafe { std::env::set_var(SET, "sk-from-env") };
    let server = LoopbackServer::start(vec![
        ScriptedResponse::completion("a"),
        ScriptedResponse::completion("b"),
    ])
    .unwrap();
    let settings = |var: &str| OpenAiSettings {
        base_url: server.base_url(),
        api_key_env: var.to_string(),
        ..OpenAiSettings::default()
    };
    let request = ChatRequest {
        system: "s".to_string(),
        user: "u".to_string(),
        image_png: None,
        schema: None,
        max_tokens: 8,
        temperature: 0.0,
    };
    let with_key = OpenAiClient::new(&settings(SET)).unwrap();
    let without_key = OpenAiClient::new(&settings(UNSET)).unwrap();
    with_key.complete(&request).unwrap();
    without_key.complete(&request).unwrap();
    let requests = server.requests();
    assert_eq!(
        requests[0].header("authorization"),
        Some("Bearer sk-from-env")
    );
    assert_eq!(requests[1].header("authorization"), None);
    assert!(
        requests[0].body.get("response_format").is_none(),
        "no schema: text"
    );
}
