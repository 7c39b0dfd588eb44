//! Chat models over the OpenAI-compatible HTTP API, shared by the daemon's ASE advisor and
//! the GCOT service.
//!
//! - [`chat`]: the [`ChatModel`] trait and what goes in and out of it ([`ChatRequest`],
//!   [`Completion`]). The trait is synchronous: callers run it on plain threads or in
//!   `spawn_blocking`, never on the control loop.
//! - [`openai`]: [`OpenAiClient`], `POST {base_url}/chat/completions` as served by OpenAI,
//!   DashScope (Qwen), vLLM, Ollama and llama.cpp's `llama-server`; retries with backoff and
//!   a `json_schema` → `json_object` fallback for servers without structured outputs.
//! - [`reply`]: [`parse_json_reply`], a typed value out of a reply's content.
//! - [`error`]: [`LlmError`]; every bad reply is one of its variants, never a panic.
//! - `loopback` (cargo feature `loopback`): a scripted HTTP server on 127.0.0.1 for tests.

pub mod chat;
pub mod error;
#[cfg(feature = "loopback")]
pub mod loopback;
pub mod openai;
pub mod reply;
mod wire;

pub use chat::{ChatModel, ChatRequest, Completion, ReplySchema, ResponseFormat, Usage};
pub use error::LlmError;
pub use openai::{OpenAiClient, OpenAiSettings};
pub use reply::parse_json_reply;
