//! The API key comes from the named environment variable. Alone in its test binary: it
//! changes the process environment, which is only sound while no other thread runs.

use serp_llm::loopback::{LoopbackServer, ScriptedResponse};
use serp_llm::{ChatModel, ChatRequest, OpenAiClient, OpenAiSettings};

#[test]
fn the_authorization_header_follows_the_environment_variable() {
    const VAR: &str = "SERP_LLM_ENV_KEY_TEST";
    let server = LoopbackServer::start(vec![
        ScriptedResponse::completion("a"),
        ScriptedResponse::completion("b"),
    ])
    .unwrap();
    let s = OpenAiSettings {
        base_url: server.base_url(),
        api_key_env: VAR.to_string(),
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
    // SAFETY: the only test of this binary; no other thread reads the environment now.
    unsafe { std::env::set_var(VAR, "sk-from-env") };
    let with_key = OpenAiClient::new(&s).unwrap();
    // SAFETY: as above.
    unsafe { std::env::remove_var(VAR) };
    let without_key = OpenAiClient::new(&s).unwrap();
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
