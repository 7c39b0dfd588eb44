//! The [`ChatModel`] trait and its request and reply types.

use crate::error::LlmError;
use serde::Serialize;
use std::sync::Arc;
use std::time::Duration;

/// A chat model: one system + user turn in, one reply out.
///
/// Synchronous on purpose: a call takes seconds, so callers put it on its own thread (or
/// tokio's `spawn_blocking`), and the trait stays usable from plain threads.
pub trait ChatModel: Send + Sync {
    /// Asks the model once (the implementation may retry transport failures inside).
    fn complete(&self, request: &ChatRequest) -> Result<Completion, LlmError>;
}

impl<M: ChatModel + ?Sized> ChatModel for Arc<M> {
    fn complete(&self, request: &ChatRequest) -> Result<Completion, LlmError> {
        (**self).complete(request)
    }
}

/// One question to a chat model.
#[derive(Clone, Debug, PartialEq)]
pub struct ChatRequest {
    /// The system message: role, rules, output format.
    pub system: String,
    /// The user message: the situation to answer for.
    pub user: String,
    /// A PNG image sent with the user message (for vision-language models), as raw bytes.
    pub image_png: Option<Vec<u8>>,
    /// The JSON schema the reply must follow; `None` asks for free text.
    pub schema: Option<ReplySchema>,
    /// Most tokens the reply may have.
    pub max_tokens: u32,
    /// Sampling temperature (0 = most deterministic).
    pub temperature: f64,
}

/// A named JSON schema for a structured reply (OpenAI `response_format.json_schema`).
#[derive(Clone, Debug, PartialEq)]
pub struct ReplySchema {
    /// Schema name: letters, digits, `_` and `-`, at most 64 characters (OpenAI's rule).
    pub name: String,
    /// The JSON Schema; with strict mode every property must be `required` and
    /// `additionalProperties` false.
    pub schema: serde_json::Value,
}

/// How the reply's format was requested.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ResponseFormat {
    /// No `response_format`: free text.
    Text,
    /// `{"type": "json_object"}`: any JSON object, the schema only in the prompt.
    JsonObject,
    /// `{"type": "json_schema", …, "strict": true}`: the server enforces the schema.
    JsonSchema,
}

/// Tokens a call used, as the server counted them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Usage {
    /// Tokens of the prompt (messages and image).
    pub prompt_tokens: u64,
    /// Tokens of the reply.
    pub completion_tokens: u64,
}

/// A model's reply.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Completion {
    /// The reply text (`choices[0].message.content`).
    pub content: String,
    /// Tokens used by the successful attempt.
    pub usage: Usage,
    /// The response format the successful attempt asked for (after any fallback).
    pub format: ResponseFormat,
    /// HTTP attempts made, the successful one included.
    pub attempts: u32,
    /// Wall time of the whole call, retries and backoff included.
    pub latency: Duration,
}
