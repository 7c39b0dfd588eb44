//! [`GcotClient`]: a blocking client of the GCOT service, for the daemon.
//!
//! `POST {base_url}/v1/plan` ([`GcotClient::plan`]) and `GET {base_url}/healthz`
//! ([`GcotClient::health`]), with a `Bearer` token when one is configured. Transport
//! errors, timeouts, 429 and 5xx replies, and every [`ErrorCode::retryable`] code (the 5xx
//! ones and 408 `request_timeout`) are retried up to [`ClientSettings::retries`] times, waiting `backoff · 2ⁿ` (or the
//! service's `Retry-After` seconds), at most [`MAX_BACKOFF`]; any other error reply fails at
//! once and carries the service's [`ApiError`]. The client never panics on what the service
//! sends, and the token never appears in an error, a log line or debug output.
//!
//! The calls block: from async code make them in `tokio::task::spawn_blocking` (reqwest's
//! blocking client panics on a runtime thread).

use crate::{
    ApiError, ErrorBody, ErrorCode, HEALTH_PATH, Health, PLAN_PATH, PlanRequest, PlanResponse,
};
use reqwest::blocking::{Client, RequestBuilder};
use reqwest::header::{AUTHORIZATION, HeaderValue};
use serde::de::DeserializeOwned;
use serp_http::{Failure, Reply, exchange};
use std::fmt;
use std::time::Duration;

/// Longest wait between two attempts, also the cap on a `Retry-After`.
pub const MAX_BACKOFF: Duration = Duration::from_secs(30);

/// Longest excerpt of a reply body kept in an error [bytes].
const SNIPPET_LEN: usize = 200;

/// Where and how to reach the service.
#[derive(Clone, PartialEq)]
pub struct ClientSettings {
    /// The service's root, e.g. `http://127.0.0.1:8080` (the client appends [`PLAN_PATH`]
    /// and [`HEALTH_PATH`]).
    pub base_url: String,
    /// Bearer token sent with every request; `None` or empty: no `Authorization` header.
    pub token: Option<String>,
    /// Time allowed for one whole attempt (connection, request and reply).
    pub timeout: Duration,
    /// Retries after the first attempt.
    pub retries: u32,
    /// Wait before the first retry; doubled for each further one.
    pub backoff: Duration,
}

impl fmt::Debug for ClientSettings {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ClientSettings")
            .field("base_url", &self.base_url)
            .field("token", &self.token.as_ref().map(|_| "…"))
            .field("timeout", &self.timeout)
            .field("retries", &self.retries)
            .field("backoff", &self.backoff)
            .finish()
    }
}

/// Why a call gave no answer.
#[derive(Clone, Debug, PartialEq)]
pub enum ClientError {
    /// The settings cannot make a client (URL, zero timeout, token not a header value).
    Config(String),
    /// The service could not be reached or did not answer in time, after `attempts` tries.
    Transport {
        /// What failed (reqwest's message and its causes).
        message: String,
        /// Whether the last attempt timed out.
        timeout: bool,
        /// HTTP attempts made.
        attempts: u32,
    },
    /// The service answered with its error body (after `attempts` tries when retryable).
    Service {
        /// HTTP status.
        status: u16,
        /// The service's error.
        error: ApiError,
        /// HTTP attempts made.
        attempts: u32,
    },
    /// An error status whose body is not the service's error body (a proxy, say).
    Status {
        /// HTTP status.
        status: u16,
        /// Start of the body.
        body: String,
        /// HTTP attempts made.
        attempts: u32,
    },
    /// A 2xx reply that is not the expected type.
    Malformed {
        /// JSON path of the offending value (`.` for the whole body).
        path: String,
        /// What is wrong there.
        message: String,
        /// Start of the body.
        body: String,
    },
}

impl ClientError {
    /// The service's error code, when it sent one.
    pub fn code(&self) -> Option<ErrorCode> {
        match self {
            ClientError::Service { error, .. } => Some(error.code),
            _ => None,
        }
    }
}

impl fmt::Display for ClientError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ClientError::Config(why) => write!(f, "GCOT client settings: {why}"),
            ClientError::Transport {
                message,
                timeout,
                attempts,
            } => {
                let what = if *timeout { "timed out" } else { "unreachable" };
                write!(f, "GCOT {what} after {attempts} attempts: {message}")
            }
            ClientError::Service {
                status,
                error,
                attempts,
            } => write!(f, "GCOT {status} after {attempts} attempts: {error}"),
            ClientError::Status {
                status,
                body,
                attempts,
            } => write!(f, "GCOT {status} after {attempts} attempts: {body}"),
            ClientError::Malformed {
                path,
                message,
                body,
            } => write!(
                f,
                "GCOT reply malformed at {path}: {message} (body: {body})"
            ),
        }
    }
}

impl std::error::Error for ClientError {}

/// What one attempt came to.
enum Attempt {
    /// 2xx with this body.
    Done(String),
    /// Worth retrying, after the service's `Retry-After` if it gave one.
    Retry(ClientError, Option<Duration>),
    /// Final.
    Fail(ClientError),
}

impl Attempt {
    /// An attempt that got no reply: retried unless the request could not be built.
    fn transport(failure: Failure, attempts: u32) -> Self {
        let error = ClientError::Transport {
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

/// A blocking client of one GCOT service.
pub struct GcotClient {
    http: Client,
    plan_url: String,
    health_url: String,
    /// `Bearer …`, marked sensitive so it never shows in debug output.
    auth: Option<HeaderValue>,
    retries: u32,
    backoff: Duration,
}

impl fmt::Debug for GcotClient {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("GcotClient")
            .field("plan_url", &self.plan_url)
            .field("authorized", &self.auth.is_some())
            .finish_non_exhaustive()
    }
}

impl GcotClient {
    /// A client for `settings`; checks the URL scheme, the timeout and the token.
    pub fn new(settings: ClientSettings) -> Result<Self, ClientError> {
        let base = settings.base_url.trim_end_matches('/');
        if !(base.starts_with("http://") || base.starts_with("https://")) {
            return Err(ClientError::Config(format!(
                "base_url `{base}` is not an http:// or https:// URL"
            )));
        }
        if settings.timeout.is_zero() {
            return Err(ClientError::Config("timeout is zero".to_string()));
        }
        let auth = serp_http::bearer(settings.token.as_deref()).map_err(|_| {
            ClientError::Config("the token is not a valid header value".to_string())
        })?;
        let http = serp_http::blocking_client(settings.timeout, settings.timeout)
            .map_err(ClientError::Config)?;
        Ok(GcotClient {
            http,
            plan_url: format!("{base}{PLAN_PATH}"),
            health_url: format!("{base}{HEALTH_PATH}"),
            auth,
            retries: settings.retries,
            backoff: settings.backoff,
        })
    }

    /// Asks the service for a plan.
    pub fn plan(&self, request: &PlanRequest) -> Result<PlanResponse, ClientError> {
        self.call(|| self.http.post(&self.plan_url).json(request))
    }

    /// Asks the service how it is.
    pub fn health(&self) -> Result<Health, ClientError> {
        self.call(|| self.http.get(&self.health_url))
    }

    /// Makes the request `build` builds, with retries, and parses the reply as `T`.
    fn call<T: DeserializeOwned>(
        &self,
        build: impl Fn() -> RequestBuilder,
    ) -> Result<T, ClientError> {
        let mut attempts = 0;
        loop {
            attempts += 1;
            match self.attempt(build(), attempts) {
                Attempt::Done(body) => return parse(&body),
                Attempt::Retry(error, retry_after) if attempts <= self.retries => {
                    let wait = self.wait(attempts, retry_after);
                    let wait_s = wait.as_secs_f64();
                    tracing::warn!(%error, retry = attempts, wait_s, "GCOT request retried");
                    std::thread::sleep(wait);
                }
                Attempt::Retry(error, _) | Attempt::Fail(error) => return Err(error),
            }
        }
    }

    /// The wait before retry number `retry` (1-based): the service's `Retry-After` if it gave
    /// one, else the exponential backoff; at most [`MAX_BACKOFF`].
    fn wait(&self, retry: u32, retry_after: Option<Duration>) -> Duration {
        let exponential = self.backoff.saturating_mul(1u32 << (retry - 1).min(16));
        retry_after.unwrap_or(exponential).min(MAX_BACKOFF)
    }

    /// One HTTP attempt, classified.
    fn attempt(&self, mut request: RequestBuilder, attempts: u32) -> Attempt {
        if let Some(auth) = &self.auth {
            request = request.header(AUTHORIZATION, auth.clone());
        }
        let reply = match exchange(request) {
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
        let (error, retryable) = match serde_json::from_str::<ErrorBody>(&body) {
            Ok(ErrorBody { error }) => {
                let retryable = error.code.retryable();
                let error = ClientError::Service {
                    status,
                    error,
                    attempts,
                };
                (error, retryable)
            }
            Err(_) => {
                let error = ClientError::Status {
                    status,
                    body: snippet(&body),
                    attempts,
                };
                (error, false)
            }
        };
        if retryable || status == 429 || (500..600).contains(&status) {
            Attempt::Retry(error, retry_after)
        } else {
            Attempt::Fail(error)
        }
    }
}

/// `body` as a `T`, or an error naming the JSON path of what is wrong.
fn parse<T: DeserializeOwned>(body: &str) -> Result<T, ClientError> {
    let mut json = serde_json::Deserializer::from_str(body);
    serde_path_to_error::deserialize(&mut json).map_err(|e| ClientError::Malformed {
        path: e.path().to_string(),
        message: e.inner().to_string(),
        body: snippet(body),
    })
}

/// The start of `text`, at most [`SNIPPET_LEN`] bytes, cut at a character boundary.
fn snippet(text: &str) -> String {
    if text.len() <= SNIPPET_LEN {
        return text.to_string();
    }
    let mut end = SNIPPET_LEN;
    while !text.is_char_boundary(end) {
        end -= 1;
    }
    format!("{}…", &text[..end])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> ClientSettings {
        ClientSettings {
            base_url: "http://127.0.0.1:9".to_string(),
            token: Some("s3cret".to_string()),
            timeout: Duration::from_secs(1),
            retries: 2,
            backoff: Duration::from_millis(100),
        }
    }

    #[test]
    fn bad_settings_are_config_errors_that_never_show_the_token() {
        assert!(GcotClient::new(settings()).is_ok());
        let bad = [
            ClientSettings {
                base_url: "127.0.0.1:9".to_string(),
                ..settings()
            },
            ClientSettings {
                timeout: Duration::ZERO,
                ..settings()
            },
            ClientSettings {
                token: Some("s3cret\nx".to_string()),
                ..settings()
            },
        ];
        for s in bad {
            let e = GcotClient::new(s).unwrap_err();
            assert!(matches!(e, ClientError::Config(_)), "{e}");
            assert!(!e.to_string().contains("s3cret"), "{e}");
        }
        let shown = format!(
            "{:?} {:?}",
            settings(),
            GcotClient::new(settings()).unwrap()
        );
        assert!(!shown.contains("s3cret"), "{shown}");
    }

    #[test]
    fn the_wait_doubles_honours_retry_after_and_is_capped() {
        let c = GcotClient::new(settings()).unwrap();
        let ms =
            |retry, after: Option<u64>| c.wait(retry, after.map(Duration::from_secs)).as_millis();
        assert_eq!([ms(1, None), ms(2, None), ms(3, None)], [100, 200, 400]);
        assert_eq!(ms(1, Some(2)), 2000);
        assert_eq!(ms(1, Some(3600)), MAX_BACKOFF.as_millis());
        assert_eq!(ms(40, None), MAX_BACKOFF.as_millis());
    }

    #[test]
    fn a_malformed_body_names_the_json_path() {
        let e = parse::<Health>(r#"{"status":"ok","scene":"s","nodes":"many"}"#).unwrap_err();
        match e {
            ClientError::Malformed { path, .. } => assert_eq!(path, "nodes"),
            other => panic!("{other}"),
        }
    }
}
