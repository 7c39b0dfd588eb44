//! OpenAiClient against a server nobody here wrote: llama.cpp's own HTTP server serving
//! gemma-3-270m (`scripts/llama-server`). A model that small answers poorly; what is checked
//! is the wire: structured output under a strict json_schema, usage, a reply cut off at
//! max_tokens, a timeout.

#[path = "support/llama.rs"]
mod llama;

use serde::Deserialize;
use serde_json::json;
use serp_llm::{
    ChatModel, ChatRequest, LlmError, OpenAiClient, ReplySchema, ResponseFormat, parse_json_reply,
};
use std::time::{Duration, Instant};

/// The reply the schema of [`request`] allows.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Room {
    room: String,
    doors: i64,
    lit: bool,
}

/// Rooms the schema allows.
const ROOMS: [&str; 3] = ["kitchen", "bathroom", "bedroom"];

/// A question whose reply must follow a strict schema of an enum, a bounded integer and a
/// boolean.
fn request(max_tokens: u32) -> ChatRequest {
    ChatRequest {
        system: "You describe rooms of a house as JSON.".to_owned(),
        user: "The robot is in the kitchen. It has two doors and the light is on.".to_owned(),
        image_png: None,
        schema: Some(ReplySchema {
            name: "room".to_owned(),
            schema: json!({
                "type": "object",
                "properties": {
                    "room": {"type": "string", "enum": ROOMS},
                    "doors": {"type": "integer", "minimum": 0, "maximum": 9},
                    "lit": {"type": "boolean"},
                },
                "required": ["room", "doors", "lit"],
                "additionalProperties": false,
            }),
        }),
        max_tokens,
        temperature: 0.0,
    }
}

fn client(tweak: impl FnOnce(&mut serp_llm::OpenAiSettings)) -> Option<OpenAiClient> {
    let mut settings = llama::server()?.settings();
    tweak(&mut settings);
    Some(OpenAiClient::with_api_key(&settings, None).unwrap())
}

#[test]
fn a_strict_json_schema_reply_is_schema_valid_and_its_usage_counted() {
    let Some(client) = client(|_| {}) else { return };
    let done = client.complete(&request(64)).unwrap();
    assert_eq!(
        (done.format, done.attempts),
        (ResponseFormat::JsonSchema, 1)
    );
    assert!(
        !client.json_schema_rejected(),
        "llama.cpp takes strict json_schema"
    );
    let reply: Room = parse_json_reply(&done.content).unwrap();
    eprintln!(
        "{:?} ({} + {} tokens): {} room, {} doors, lit {}",
        done.latency,
        done.usage.prompt_tokens,
        done.usage.completion_tokens,
        reply.room,
        reply.doors,
        reply.lit
    );
    assert!(ROOMS.contains(&reply.room.as_str()), "{reply:?}");
    assert!((0..=9).contains(&reply.doors), "{reply:?}");
    assert!(done.usage.prompt_tokens > 0, "{:?}", done.usage);
    assert!(
        (1..64).contains(&done.usage.completion_tokens),
        "{:?}",
        done.usage
    );
}

#[test]
fn a_reply_cut_off_at_max_tokens_is_an_error() {
    let Some(client) = client(|_| {}) else { return };
    match client.complete(&request(3)) {
        Err(LlmError::Truncated { usage, content }) => {
            assert_eq!(usage.completion_tokens, 3);
            assert!(usage.prompt_tokens > 0, "{usage:?}");
            assert!(
                parse_json_reply::<Room>(&content).is_err(),
                "3 tokens are no reply: {content}"
            );
        }
        other => panic!("expected Truncated, got {other:?}"),
    }
}

#[test]
fn a_request_timeout_is_a_timeout_error_at_once() {
    let Some(client) = client(|s| s.request_timeout = 0.2) else {
        return;
    };
    // A long free-text answer: seconds of generation (or a wait in the queue).
    let long = ChatRequest {
        schema: None,
        user: "Count from 1 to 300, separated by commas.".to_owned(),
        max_tokens: 400,
        ..request(400)
    };
    let started = Instant::now();
    let result = client.complete(&long);
    let took = started.elapsed();
    assert!(
        matches!(
            result,
            Err(LlmError::Transport {
                timeout: true,
                attempts: 1,
                ..
            })
        ),
        "{result:?}"
    );
    assert!(took < Duration::from_secs(2), "took {took:?}");
}
