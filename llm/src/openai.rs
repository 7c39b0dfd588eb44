//! [`OpenAiClient`]: a [`ChatModel`] over the OpenAI Chat Completions API.
//!
//! One call is `POST {base_url}/chat/completions` with a `Bearer` key (when the configured
//! environment variable holds one; local servers need none). Replies with status 429 or 5xx,
//! timeouts and connection errors are retried up to `max_retries` times, waiting
//! `backoff_base · 2ⁿ` (or the server's `Retry-After` seconds), at most `backoff_max`; other
//! 4xx replies are not retried, nor is a reply cut off at `max_tokens` (an error, never an
//! answer). A server that rejects `json_schema` response formats (DashScope for some models,
//! older local servers) is asked again with `json_object` and the schema in the prompt, and
//! the client remembers that for its later calls.

use crate::chat::{ChatModel, ChatRequest, Completion, ResponseFormat};
use crate::error::{LlmError, snippet};
use crate::wire::{parse_reply, rejects_json_schema, request_body};
use reqwest::blocking::{Client, RequestBuilder};
use reqwest::header::{AUTHORIZATION, HeaderValue};
use serde::{Deserialize, Serialize};
use serp_http::{Failure, Reply, exchange};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Where and how to reach an OpenAI-compatible server. Deserialises from a config table
/// (missing keys take the defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OpenAiSettings {
    /// API base, e.g. `http://127.0.0.1:8000/v1` (vLLM, llama-server) or
    /// `https://api.openai.com/v1`; the client posts to `{base_url}/chat/completions`.
    pub base_url: String,
    /// Model name sent with every request.
    pub model: String,
    /// Name of the environment variable holding the API key (read once, by
    /// [`OpenAiClient::new`]); an unset or empty variable sends no `Authorization` header.
    pub api_key_env: String,
    /// Time allowed to open the connection, in seconds.
    pub connect_timeout: f64,
    /// Time allowed for one whole HTTP attempt, reply body included, in seconds.
    pub request_timeout: f64,
    /// Retries after the first attempt (429, 5xx, timeouts, connection errors).
    pub max_retries: u32,
    /// Wait before the first retry, in seconds; doubled for each further one.
    pub backoff_base: f64,
    /// Longest wait between attempts, also the cap on a server's `Retry-After`, in seconds.
    pub backoff_max: f64,
}

impl Default for OpenAiSettings {
    fn default() -> Self {
        OpenAiSettings {
            base_url: "http://127.0.0.1:8000/v1".to_string(),
            model: "gpt-4o-mini".to_string(),
            api_key_env: "OPENAI_API_KEY".to_string(),
            connect_timeout: 5.0,
            request_timeout: 60.0,
            max_retries: 3,
            backoff_base: 0.5,
            backoff_max: 10.0,
        }
    }
}

impl OpenAiSettings {
    /// A duration setting, checked to be finite and positive (`what` names it in the error).
    fn seconds(what: &str, value: f64) -> Result<Duration, LlmError> {
        Duration::try_from_secs_f64(value)
            .ok()
            .filter(|d| !d.is_zero())
            .ok_or_else(|| LlmError::Config(format!("{what} = {value} s is not a positive time")))
    }

    /// Checks the settings without making a client: the URL scheme, a model name and
    /// positive times. Returns the base URL without a trailing slash and the four times
    /// (connect, request, backoff base, backoff max).
    pub fn check(&self) -> Result<(&str, [Duration; 4]), LlmError> {
        let base = self.base_url.trim_end_matches('/');
        if !(base.starts_with("http://") || base.starts_with("https://")) {
            return Err(LlmError::Config(format!(
                "base_url `{base}` is not an http:// or https:// URL"
            )));
        }
        if self.model.is_empty() {
            return Err(LlmError::Config("model is empty".to_string()));
        }
        Ok((
            base,
            [
                OpenAiSettings::seconds("connect_timeout", self.connect_timeout)?,
                OpenAiSettings::seconds("request_timeout", self.request_timeout)?,
                OpenAiSettings::seconds("backoff_base", self.backoff_base)?,
                OpenAiSettings::seconds("backoff_max", self.backoff_max)?,
            ],
        ))
    }
}

/// What one attempt came to.
enum Attempt {
    /// 2xx with this body.
    Done(String),
    /// Worth retrying (429, 5xx, timeout, connection), after the server's `Retry-After`.
    Retry(LlmError, Option<Duration>),
    /// The server rejected `json_schema`: ask again with `json_object`.
    Downgrade(LlmError),
    /// Final.
    Fail(LlmError),
}

impl Attempt {
    /// An attempt that got no reply: retried unless the request could not be built.
    fn transport(failure: Failure, attempts: u32) -> Self {
        let error = LlmError::Transport {
            message: failure.message,
            timeout: failure.timeout,
            attempts,
        };
        if failure.retryable {
            Attempt::Retry(error, None)
        } else {
            Attempt::Fail(error)
        }
    }
}

/// A blocking client of one OpenAI-compatible server and model. It may be made and dropped
/// anywhere, but [`ChatModel::complete`] blocks: from async code call it in
/// `tokio::task::spawn_blocking` (reqwest panics when it blocks a runtime thread).
pub struct OpenAiClient {
    http: Client,
    url: String,
    model: String,
    /// `Bearer …`, marked sensitive so it never shows in debug output.
    auth: Option<HeaderValue>,
    max_retries: u32,
    backoff_base: Duration,
    backoff_max: Duration,
    /// Set once the server rejected a `json_schema` request.
    json_object_only: AtomicBool,
}

impl std::fmt::Debug for OpenAiClient {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OpenAiClient")
            .field("url", &self.url)
            .field("model", &self.model)
            .field("authorized", &self.auth.is_some())
            .finish_non_exhaustive()
    }
}

impl OpenAiClient {
    /// A client for `settings`, with the API key read from the environment variable
    /// `settings.api_key_env`.
    pub fn new(settings: &OpenAiSettings) -> Result<Self, LlmError> {
        let key = std::env::var(&settings.api_key_env).ok();
        OpenAiClient::with_api_key(settings, key.as_deref())
    }

    /// A client for `settings` with this API key (`None` or empty: no `Authorization`
    /// header); `settings.api_key_env` is not read.
    pub fn with_api_key(settings: &OpenAiSettings, key: Option<&str>) -> Result<Self, LlmError> {
        let (base, [connect, request, backoff_base, backoff_max]) = settings.check()?;
        let auth = serp_http::bearer(key).map_err(|_| {
            LlmError::Config(format!(
                "the API key in {} is not a valid header value",
                settings.api_key_env
            ))
        })?;
        let http = serp_http::blocking_client(connect, request).map_err(LlmError::Config)?;
        Ok(OpenAiClient {
            http,
            url: format!("{base}/chat/completions"),
            model: settings.model.clone(),
            auth,
            max_retries: settings.max_retries,
            backoff_base,
            backoff_max,
            json_object_only: AtomicBool::new(false),
        })
    }

    /// Whether the server rejected `json_schema` and later calls use `json_object`.
    pub fn json_schema_rejected(&self) -> bool {
        self.json_object_only.load(Ordering::Relaxed)
    }

    /// The format to ask for: `json_schema` with a schema unless the server rejected it.
    fn format_for(&self, request: &ChatRequest) -> ResponseFormat {
        match request.schema {
            None => ResponseFormat::Text,
            Some(_) if self.json_schema_rejected() => ResponseFormat::JsonObject,
            Some(_) => ResponseFormat::JsonSchema,
        }
    }

    /// One HTTP attempt.
    fn post(&self, request: &ChatRequest, format: ResponseFormat) -> RequestBuilder {
        let post = self
            .http
            .post(&self.url)
            .json(&request_body(&self.model, request, format));
        match &self.auth {
            Some(auth) => post.header(AUTHORIZATION, auth.clone()),
            None => post,
        }
    }

    /// The wait before retry number `retry` (1-based): the server's `Retry-After` seconds if
    /// it gave any, else the exponential backoff; at most `backoff_max`.
    fn backoff(&self, retry: u32, retry_after: Option<Duration>) -> Duration {
        let exponential = self
            .backoff_base
            .saturating_mul(1u32 << (retry - 1).min(16));
        retry_after.unwrap_or(exponential).min(self.backoff_max)
    }

    /// One HTTP attempt, classified.
    fn attempt(&self, request: &ChatRequest, format: ResponseFormat, attempts: u32) -> Attempt {
        let reply = match exchange(self.post(request, format)) {
            Ok(reply) => reply,
            Err(failure) => return Attempt::transport(failure, attempts),
        };
        let Reply {
            status,
            retry_after,
            body,
        } = reply;
        if (200..300).contains(&status) {
            return Attempt::Done(body);
        }
        let error = LlmError::Status {
            status,
            body: snippet(&body),
            attempts,
        };
        if format == ResponseFormat::JsonSchema && rejects_json_schema(status, &body) {
            Attempt::Downgrade(error)
        } else if status == 429 || (500..600).contains(&status) {
            Attempt::Retry(error, retry_after)
        } else {
            Attempt::Fail(error)
        }
    }
}

impl ChatModel for OpenAiClient {
    fn complete(&self, request: &ChatRequest) -> Result<Completion, LlmError> {
        let start = Instant::now();
        let mut format = self.format_for(request);
        let (mut attempts, mut retries) = (0, 0);
        loop {
            attempts += 1;
            tracing::debug!(url = %self.url, model = %self.model, ?format, attempts, "chat");
            match self.attempt(request, format, attempts) {
                Attempt::Done(body) => {
                    let (content, usage) = parse_reply(&body)?;
                    return Ok(Completion {
                        content,
                        usage,
                        format,
                        attempts,
                        latency: start.elapsed(),
                    });
                }
                Attempt::Downgrade(error) => {
                    tracing::warn!(
                        %error,
                        "server rejects json_schema: using json_object from now on"
                    );
                    self.json_object_only.store(true, Ordering::Relaxed);
                    format = ResponseFormat::JsonObject;
                }
                Attempt::Retry(error, retry_after) if retries < self.max_retries => {
                    retries += 1;
                    let wait = self.backoff(retries, retry_after);
                    tracing::warn!(
                        %error,
                        retry = retries,
                        wait_s = wait.as_secs_f64(),
                        "chat request retried"
                    );
                    std::thread::sleep(wait);
                }
                Attempt::Retry(error, _) | Attempt::Fail(error) => return Err(error),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_settings_are_config_errors() {
        let good = OpenAiSettings::default();
        assert!(OpenAiClient::with_api_key(&good, None).is_ok());
        let cases = [
            OpenAiSettings {
                base_url: "127.0.0.1:8000/v1".to_string(),
                ..good.clone()
            },
            OpenAiSettings {
                model: String::new(),
                ..good.clone()
            },
            OpenAiSettings {
                request_timeout: 0.0,
                ..good.clone()
            },
            OpenAiSettings {
                backoff_max: f64::NAN,
                ..good.clone()
            },
        ];
        for s in cases {
            let err = OpenAiClient::with_api_key(&s, None).unwrap_err();
            assert!(matches!(err, LlmError::Config(_)), "{err}");
        }
        let err = OpenAiClient::with_api_key(&good, Some("bad\nkey")).unwrap_err();
        assert!(
            !err.to_string().contains("bad"),
            "the key is never shown: {err}"
        );
    }

    #[test]
    fn backoff_doubles_honours_retry_after_and_is_capped() {
        let s = OpenAiSettings {
            backoff_base: 0.5,
            backoff_max: 3.0,
            ..OpenAiSettings::default()
        };
        let c = OpenAiClient::with_api_key(&s, None).unwrap();
        let secs = |retry, after: Option<u64>| {
            c.backoff(retry, after.map(Duration::from_secs))
                .as_secs_f64()
        };
        assert_eq!(
            [secs(1, None), secs(2, None), secs(3, None)],
            [0.5, 1.0, 2.0]
        );
        assert_eq!(secs(4, None), 3.0);
        assert_eq!(secs(40, None), 3.0);
        assert_eq!(secs(1, Some(2)), 2.0);
        assert_eq!(secs(1, Some(3600)), 3.0);
    }

    #[test]
    fn settings_deserialise_with_defaults() {
        let s: OpenAiSettings =
            serde_json::from_str(r#"{"model": "qwen-plus", "max_retries": 1}"#).unwrap();
        assert_eq!((s.model.as_str(), s.max_retries), ("qwen-plus", 1));
        assert_eq!(s.base_url, OpenAiSettings::default().base_url);
        assert!(serde_json::from_str::<OpenAiSettings>(r#"{"modle": "x"}"#).is_err());
    }
}
