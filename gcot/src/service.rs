//! The GCOT HTTP service: the endpoints the robot daemon calls when local recovery fails.
//!
//! - `POST /v1/plan` ([`PLAN_PATH`]): a JSON [`PlanRequest`] in, a [`PlanResponse`] out
//!   (200). When [`ServiceSettings::token`] is set it needs `Authorization: Bearer <token>`.
//! - `GET /healthz` ([`HEALTH_PATH`]): the planner's [`Health`] (200), without a token.
//!
//! Every error reply is an [`ErrorBody`], `{"error":{"code":…,"message":…}}`, served as
//! `application/json` with the status of its [`ErrorCode`] — except a known path asked with
//! the wrong method, which answers 405 (with `Allow`) and the code `not_found`: the
//! endpoint asked for (method and path) does not exist.
//!
//! The planner behind the service is a [`PlanHandler`]. Planning blocks (a language model
//! may take seconds), so the service runs it on tokio's blocking pool, at most
//! [`ServiceSettings::max_concurrent`] plans at once, each within
//! [`ServiceSettings::plan_timeout`] counted from the moment the request was read (the
//! wait for a free slot included). A panicking planner costs its request a 500; the
//! service goes on serving.
//!
//! Under load the service protects valid clients from hostile or broken ones (it serves
//! HTTP/1 on its own accept loop, `server`, over hyper):
//!
//! - a new connection must send its first request's headers within
//!   [`ServiceSettings::header_timeout`] (5 s), and a keep-alive connection its next
//!   request's headers within [`ServiceSettings::idle_timeout`] (10 s) of its last reply;
//!   else it is closed without a reply;
//! - a request body must arrive in full within [`ServiceSettings::body_timeout`] (10 s)
//!   of its headers; else the reply is 408 `request_timeout` and the connection is closed;
//! - at most [`ServiceSettings::max_connections`] (256) connections are open. A newcomer
//!   beyond that closes the connection that has waited longest for headers (a client
//!   holding a socket with nothing or part of a request sent — slowloris — or an idle
//!   keep-alive one), so it is neither refused nor queued; connections busy with a request
//!   are never closed to make room — when all are, the newcomer waits until one is done;
//! - an accept error (EMFILE/ENFILE: no file descriptor left) does not end the service:
//!   it waits 100 ms and accepts again, logging at most once a second with a count.

use std::future::Future;
use std::io;
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::Router;
use axum::body::{Body, Bytes};
use axum::extract::rejection::BytesRejection;
use axum::extract::{DefaultBodyLimit, FromRequest, Request, State};
use axum::http::header::{
    AUTHORIZATION, CONNECTION, CONTENT_LENGTH, CONTENT_TYPE, WWW_AUTHENTICATE,
};
use axum::http::{HeaderMap, HeaderValue, Method, StatusCode, Uri};
use axum::middleware::{Next, from_fn, from_fn_with_state};
use axum::response::Response;
use axum::routing::{get, post};
use serde::Serialize;
use serp_gcot_api::{
    ApiError, ErrorBody, ErrorCode, HEALTH_PATH, Health, PLAN_PATH, PlanRequest, PlanResponse,
};
use subtle::ConstantTimeEq;
use tokio::sync::Semaphore;
use tokio::task::JoinError;
use tracing::Instrument;

use crate::connections::ConnectionLimits;
use crate::decompose::has_word;
use crate::server;

/// What the service asks of the planner behind it. Blocking (a plan may take seconds
/// with a language model): the service calls it on tokio's blocking pool.
pub trait PlanHandler: Send + Sync + 'static {
    /// Applies the request's feedback to the long-term graph and plans its task.
    fn plan(&self, request: PlanRequest) -> Result<PlanResponse, ApiError>;
    /// What `GET /healthz` reports.
    fn health(&self) -> Health;
}

/// How the service guards and bounds its endpoints.
#[derive(Clone)]
pub struct ServiceSettings {
    /// The bearer token `POST /v1/plan` requires; `None` serves everyone (for a service
    /// reachable only from the robot itself).
    pub token: Option<String>,
    /// The largest request body accepted, bytes; a larger one is refused with 413.
    pub max_body_bytes: usize,
    /// The longest a plan may take, waiting for a free slot included; then 504.
    pub plan_timeout: Duration,
    /// Plans run at once; further requests wait (within `plan_timeout`). 0 counts as 1.
    pub max_concurrent: usize,
    /// The longest a new connection may take, from its accept, to send the complete
    /// headers of its first request; then it is closed without a reply.
    pub header_timeout: Duration,
    /// The longest a request body may take to arrive in full, from the end of its
    /// headers; then 408 `request_timeout`, and the connection is closed.
    pub body_timeout: Duration,
    /// The longest a keep-alive connection may take, from a reply, to send the complete
    /// headers of its next request; then it is closed without a reply.
    pub idle_timeout: Duration,
    /// Connections open at once. When a new one would exceed this, the open connection
    /// that has waited longest for a request's headers is closed; busy ones never are.
    /// 0 counts as 1.
    pub max_connections: usize,
}

impl Default for ServiceSettings {
    /// No token, 64 KiB bodies (a request with a long feedback list is a few KiB), 30 s
    /// per plan (a few model calls with retries), 2 plans at once (one per CPU core of a
    /// companion computer; the planners are CPU-bound between model calls); 5 s for
    /// headers and 10 s for a body (a client sends both at once: a few KiB even over a
    /// poor wireless link), 10 s idle (the daemon asks seldom; a new connection costs one
    /// handshake), 256 connections (a few file descriptors and at most a read buffer
    /// each, far under the usual limit of 1024 descriptors a process).
    fn default() -> Self {
        Self {
            token: None,
            max_body_bytes: 64 * 1024,
            plan_timeout: Duration::from_secs(30),
            max_concurrent: 2,
            header_timeout: Duration::from_secs(5),
            body_timeout: Duration::from_secs(10),
            idle_timeout: Duration::from_secs(10),
            max_connections: 256,
        }
    }
}

impl std::fmt::Debug for ServiceSettings {
    /// Like a derived `Debug`, but says only whether a token is set, so settings can be
    /// logged without leaking it.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ServiceSettings")
            .field("token", &self.token.as_ref().map(|_| "<set>"))
            .field("max_body_bytes", &self.max_body_bytes)
            .field("plan_timeout", &self.plan_timeout)
            .field("max_concurrent", &self.max_concurrent)
            .field("header_timeout", &self.header_timeout)
            .field("body_timeout", &self.body_timeout)
            .field("idle_timeout", &self.idle_timeout)
            .field("max_connections", &self.max_connections)
            .finish()
    }
}

/// The state the endpoints share.
#[derive(Clone)]
struct Service {
    handler: Arc<dyn PlanHandler>,
    /// One permit per plan that may run at once.
    slots: Arc<Semaphore>,
    plan_timeout: Duration,
    max_body_bytes: usize,
    body_timeout: Duration,
}

/// The service's routes: `POST /v1/plan`, `GET /healthz`, JSON 404 and 405 replies, the
/// body limit and a tracing span per request (method, path; then status and latency).
pub fn router(handler: Arc<dyn PlanHandler>, settings: ServiceSettings) -> Router {
    let service = Service {
        handler,
        slots: Arc::new(Semaphore::new(settings.max_concurrent.max(1))),
        plan_timeout: settings.plan_timeout,
        max_body_bytes: settings.max_body_bytes,
        body_timeout: settings.body_timeout,
    };
    let plan_route = post(plan_endpoint);
    let plan_route = match settings.token {
        Some(token) => {
            plan_route.route_layer(from_fn_with_state(Arc::<str>::from(token), require_token))
        }
        None => plan_route,
    };
    Router::new()
        .route(PLAN_PATH, plan_route)
        .route(HEALTH_PATH, get(health_endpoint))
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(settings.max_body_bytes))
        .layer(from_fn(trace_request))
        .with_state(service)
}

/// Serves [`router`] on `listener` under the connection limits of `settings` (see the
/// module doc) until `shutdown` completes, then stops accepting, waits for the requests in
/// flight to be answered and closes the idle connections.
pub async fn serve(
    listener: tokio::net::TcpListener,
    handler: Arc<dyn PlanHandler>,
    settings: ServiceSettings,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> io::Result<()> {
    tracing::info!(address = %listener.local_addr()?, settings = ?settings, "GCOT service listening");
    let limits = ConnectionLimits {
        header_timeout: settings.header_timeout,
        idle_timeout: settings.idle_timeout,
        max_connections: settings.max_connections,
    };
    server::run(listener, router(handler, settings), limits, shutdown).await;
    tracing::info!("GCOT service stopped");
    Ok(())
}

/// `POST /v1/plan`. A body that came too slowly closes the connection after the 408: what
/// is left of it would otherwise be read as the next request.
async fn plan_endpoint(State(service): State<Service>, request: Request) -> Response {
    match plan(&service, request).await {
        Ok(response) => json_reply(StatusCode::OK, &response),
        Err(error) if error.code == ErrorCode::RequestTimeout => {
            let mut reply = error_reply(error);
            reply
                .headers_mut()
                .insert(CONNECTION, HeaderValue::from_static("close"));
            reply
        }
        Err(error) => error_reply(error),
    }
}

/// Reads, checks and plans one request.
async fn plan(service: &Service, request: Request) -> Result<PlanResponse, ApiError> {
    require_json(request.headers())?;
    require_declared_length(request.headers(), service.max_body_bytes)?;
    let body = tokio::time::timeout(service.body_timeout, Bytes::from_request(request, &()))
        .await
        .map_err(|_| body_timeout(service.body_timeout))?
        .map_err(|rejection| body_error(&rejection, service.max_body_bytes))?;
    let request = parse_plan_request(&body)?;
    let handler = Arc::clone(&service.handler);
    let slots = Arc::clone(&service.slots);
    let planned = async move {
        let slot = slots
            .acquire_owned()
            .await
            .map_err(|_| ApiError::new(ErrorCode::Internal, "the plan slots are closed"))?;
        // The slot goes with the blocking call: a plan that outlives its timeout still
        // occupies a thread, so it still counts against `max_concurrent`.
        on_blocking_pool(move || {
            let _slot = slot;
            handler.plan(request)
        })
        .await?
    };
    tokio::time::timeout(service.plan_timeout, planned)
        .await
        .map_err(|_| {
            ApiError::new(
                ErrorCode::Timeout,
                format!(
                    "planning did not finish within {:.1} s",
                    service.plan_timeout.as_secs_f64()
                ),
            )
        })?
}

/// `GET /healthz`: the planner's health, asked on the blocking pool (the planner may
/// hold its graph while planning) within the plan timeout.
async fn health_endpoint(State(service): State<Service>) -> Response {
    let handler = Arc::clone(&service.handler);
    let health = tokio::time::timeout(
        service.plan_timeout,
        on_blocking_pool(move || handler.health()),
    )
    .await;
    match health {
        Ok(Ok(health)) => json_reply(StatusCode::OK, &health),
        Ok(Err(error)) => error_reply(error),
        Err(_) => error_reply(ApiError::new(
            ErrorCode::Timeout,
            "the planner did not report its health in time",
        )),
    }
}

/// Runs `work` on tokio's blocking pool; a panic becomes a 500 `internal` error (its
/// message goes to the log, not to the client).
async fn on_blocking_pool<T: Send + 'static>(
    work: impl FnOnce() -> T + Send + 'static,
) -> Result<T, ApiError> {
    tokio::task::spawn_blocking(work).await.map_err(join_error)
}

/// The error for a blocking call that did not return.
fn join_error(error: JoinError) -> ApiError {
    if !error.is_panic() {
        return ApiError::new(ErrorCode::Internal, "the planner's task was cancelled");
    }
    let payload = error.into_panic();
    let what = payload
        .downcast_ref::<&str>()
        .map(|text| text.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "(no message)".to_string());
    tracing::error!(panic = %what, "the planner panicked");
    ApiError::new(
        ErrorCode::Internal,
        "the planner failed unexpectedly (it panicked; see the service log)",
    )
}

/// Refuses a body that is not declared as JSON (`application/json`, any parameters).
fn require_json(headers: &HeaderMap) -> Result<(), ApiError> {
    let Some(value) = headers.get(CONTENT_TYPE) else {
        return Err(bad_request(
            "header `Content-Type` is missing; expected `application/json`",
        ));
    };
    let essence = value
        .to_str()
        .ok()
        .and_then(|text| text.split(';').next())
        .map(str::trim);
    match essence {
        Some(essence) if essence.eq_ignore_ascii_case("application/json") => Ok(()),
        _ => Err(bad_request(format!(
            "header `Content-Type` is `{}`; expected `application/json`",
            String::from_utf8_lossy(value.as_bytes())
        ))),
    }
}

/// Refuses a body whose `Content-Length` is over `limit` bytes before reading any of it
/// (reading stops at the limit anyway; this answers without waiting for the body).
fn require_declared_length(headers: &HeaderMap, limit: usize) -> Result<(), ApiError> {
    let declared = headers
        .get(CONTENT_LENGTH)
        .and_then(|value| value.to_str().ok())
        .and_then(|value| value.trim().parse::<u64>().ok());
    match declared {
        Some(length) if length > limit as u64 => Err(too_large(limit)),
        _ => Ok(()),
    }
}

/// The 413 error for a body over `limit` bytes.
fn too_large(limit: usize) -> ApiError {
    ApiError::new(
        ErrorCode::PayloadTooLarge,
        format!("the request body is larger than {limit} bytes"),
    )
}

/// The 408 error for a body that did not arrive within `limit`.
fn body_timeout(limit: Duration) -> ApiError {
    ApiError::new(
        ErrorCode::RequestTimeout,
        format!(
            "the request body did not arrive within {:.1} s",
            limit.as_secs_f64()
        ),
    )
}

/// The error for a body that could not be read: too large (413) or broken off (400).
fn body_error(rejection: &BytesRejection, limit: usize) -> ApiError {
    if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE {
        too_large(limit)
    } else {
        bad_request(format!(
            "the request body could not be read: {}",
            rejection.body_text()
        ))
    }
}

/// Parses a plan request, naming the JSON path of whatever is wrong, and refuses a task
/// without a word (empty, spaces, punctuation only): there is nothing to plan, and asking
/// again would not change that, so it is the client's 400, not a planner's error.
fn parse_plan_request(body: &[u8]) -> Result<PlanRequest, ApiError> {
    let mut json = serde_json::Deserializer::from_slice(body);
    let request: PlanRequest = serde_path_to_error::deserialize(&mut json).map_err(|error| {
        let path = error.path().to_string();
        if path == "." {
            bad_request(format!("request body: {}", error.inner()))
        } else {
            bad_request(format!("request body at `{path}`: {}", error.inner()))
        }
    })?;
    json.end()
        .map_err(|error| bad_request(format!("request body: after the request: {error}")))?;
    if !has_word(&request.task) {
        return Err(bad_request(
            "request body at `task`: the task has no words (it is empty, or only spaces, \
             punctuation or symbols); say what to do, e.g. \"go to the kitchen\"",
        ));
    }
    Ok(request)
}

/// Lets a request with the right bearer token through; answers 401 otherwise.
async fn require_token(State(token): State<Arc<str>>, request: Request, next: Next) -> Response {
    let presented = request
        .headers()
        .get(AUTHORIZATION)
        .and_then(|value| value.to_str().ok())
        .and_then(|value| value.split_once(' '))
        .filter(|(scheme, _)| scheme.eq_ignore_ascii_case("bearer"))
        .map(|(_, credentials)| credentials.trim());
    let (message, challenge) = match presented {
        None => (
            "header `Authorization: Bearer <token>` is missing",
            r#"Bearer realm="serp-gcot""#,
        ),
        Some(presented) if bool::from(presented.as_bytes().ct_eq(token.as_bytes())) => {
            return next.run(request).await;
        }
        Some(_) => (
            "the bearer token is wrong",
            r#"Bearer realm="serp-gcot", error="invalid_token""#,
        ),
    };
    let mut reply = error_reply(ApiError::new(ErrorCode::Unauthorized, message));
    reply
        .headers_mut()
        .insert(WWW_AUTHENTICATE, HeaderValue::from_static(challenge));
    reply
}

/// Unknown paths: 404 `not_found`.
async fn not_found(method: Method, uri: Uri) -> Response {
    error_reply(ApiError::new(
        ErrorCode::NotFound,
        format!("no endpoint {method} {}", uri.path()),
    ))
}

/// Known paths with another method: 405 with code `not_found` (axum adds `Allow`).
async fn method_not_allowed(method: Method, uri: Uri) -> Response {
    error_status_reply(
        StatusCode::METHOD_NOT_ALLOWED,
        ApiError::new(
            ErrorCode::NotFound,
            format!("{} does not take {method}", uri.path()),
        ),
    )
}

/// Wraps every request in a span with its method and path, and logs its status and
/// latency (milliseconds) when answered.
async fn trace_request(request: Request, next: Next) -> Response {
    let span = tracing::info_span!(
        "gcot_request",
        method = %request.method(),
        path = %request.uri().path()
    );
    let started = Instant::now();
    let response = next.run(request).instrument(span.clone()).await;
    let latency_ms = started.elapsed().as_secs_f64() * 1e3;
    span.in_scope(|| {
        tracing::info!(
            status = response.status().as_u16(),
            latency_ms,
            "request answered"
        );
    });
    response
}

/// A 400 `bad_request` error.
fn bad_request(message: impl Into<String>) -> ApiError {
    ApiError::new(ErrorCode::BadRequest, message)
}

/// An error reply with the status of its code.
fn error_reply(error: ApiError) -> Response {
    let status =
        StatusCode::from_u16(error.code.status()).unwrap_or(StatusCode::INTERNAL_SERVER_ERROR);
    error_status_reply(status, error)
}

/// An error reply with this status.
fn error_status_reply(status: StatusCode, error: ApiError) -> Response {
    tracing::warn!(code = ?error.code, message = %error.message, "request refused");
    json_reply(status, &ErrorBody { error })
}

/// A JSON reply.
fn json_reply(status: StatusCode, body: &impl Serialize) -> Response {
    let (status, bytes) = match serde_json::to_vec(body) {
        Ok(bytes) => (status, bytes),
        Err(error) => {
            tracing::error!(%error, "a reply could not be serialised");
            let fallback =
                r#"{"error":{"code":"internal","message":"the reply could not be serialised"}}"#;
            (
                StatusCode::INTERNAL_SERVER_ERROR,
                fallback.as_bytes().to_vec(),
            )
        }
    };
    let mut reply = Response::new(Body::from(bytes));
    *reply.status_mut() = status;
    reply
        .headers_mut()
        .insert(CONTENT_TYPE, HeaderValue::from_static("application/json"));
    reply
}
