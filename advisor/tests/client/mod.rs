//! A client of the loopback server, for the tests that talk to a chat model.

use serp_llm::loopback::LoopbackServer;
use serp_llm::{OpenAiClient, OpenAiSettings};

/// A client of `server` with fast retries; `tweak` adjusts the settings.
pub fn client(server: &LoopbackServer, tweak: impl FnOnce(&mut OpenAiSettings)) -> OpenAiClient {
    let mut s = OpenAiSettings {
        base_url: server.base_url(),
        model: "qwen-vl-test".to_string(),
        request_timeout: 2.0,
        max_retries: 1,
        backoff_base: 0.01,
        ..OpenAiSettings::default()
    };
    tweak(&mut s);
    OpenAiClient::with_api_key(&s, None).expect("client")
}
