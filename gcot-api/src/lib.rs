//! The wire types of the GCOT service (`serp-gcot serve`), shared by the service and the
//! daemon's client so that the two never disagree on a field.
//!
//! - `POST /v1/plan`: a [`PlanRequest`] in, a [`PlanResponse`] out (HTTP 200), or an
//!   [`ErrorBody`] with an [`ErrorCode`] and the matching HTTP status.
//! - `GET /healthz`: a [`Health`].
//!
//! [`client::GcotClient`] is the daemon's blocking client of both, with retries.
//!
//! All positions are metres in the scene graph's frame (right-handed, z up), which the
//! robot's map frame is registered to. Every type rejects unknown fields, so a typo in a
//! request is an error rather than a silently ignored option.

#![warn(missing_docs)]

use serde::{Deserialize, Serialize};

pub mod client;

/// A point in metres, `[x, y, z]`, z up.
pub type Point = [f64; 3];

/// The path of the planning endpoint.
pub const PLAN_PATH: &str = "/v1/plan";
/// The path of the health endpoint.
pub const HEALTH_PATH: &str = "/healthz";

/// Which planner answers a request.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// Graph chain-of-thought over a distilled subgraph (the paper's method).
    #[default]
    Gcot,
    /// The SayPlan baseline: collapsed graph, expand/contract, plan, verify.
    Sayplan,
}

/// Where the robot is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Pose {
    /// Position, metres.
    pub position: Point,
    /// Heading about z, radians (reported; plans do not depend on it).
    #[serde(default)]
    pub yaw: f64,
}

/// What the robot found when it tried a plan, for the service to fold into its long-term
/// scene graph before it replans.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Feedback {
    /// Semantic failure: object `id` is not where the graph records it (gone).
    ObjectMissing {
        /// Id of the object.
        id: String,
    },
    /// Physical failure: the passage between rooms `from` and `to` cannot be crossed.
    PassageBlocked {
        /// Id of one room.
        from: String,
        /// Id of the other room.
        to: String,
    },
    /// Physical failure where the robot does not know the graph: it could not get past
    /// `position`; the service blocks the passage nearest to it (within its radius).
    StuckAt {
        /// Where the robot gave up, metres.
        position: Point,
    },
}

/// `POST /v1/plan`: plan `task` from `pose`, after applying `feedback`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanRequest {
    /// The instruction, in plain language ("wash the cup, then go to bed").
    pub task: String,
    /// Where the robot is; without it, plans start from the first room of the graph.
    #[serde(default)]
    pub pose: Option<Pose>,
    /// What the robot found since its last plan; applied in order before planning.
    #[serde(default)]
    pub feedback: Vec<Feedback>,
    /// A caller-chosen id that groups the requests of one task (replans after feedback);
    /// echoed back.
    #[serde(default)]
    pub session: Option<String>,
    /// Which planner to use.
    #[serde(default)]
    pub method: Method,
}

/// Whether a plan step's target is a room or an object.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TargetKind {
    /// A room of the graph.
    Room,
    /// An object of the graph.
    Object,
}

/// One step of a plan: go to a node of the graph.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanStep {
    /// The action; `"goto"` is the only one.
    pub action: String,
    /// Id of the target node; always a node of the service's graph.
    pub id: String,
    /// Its tag (category).
    pub tag: String,
    /// Room or object.
    pub kind: TargetKind,
    /// Its recorded centre, metres.
    pub position: Point,
    /// The passages to cross on the way from the previous step (or the pose), in order:
    /// where each is crossed, metres. Empty within one room.
    pub via: Vec<Point>,
    /// Index of the sub-task this step serves, into [`PlanResponse::subtasks`].
    pub subtask: usize,
}

impl PlanStep {
    /// The paper's notation, `goto(id[tag])`.
    pub fn notation(&self) -> String {
        format!("{}({}[{}])", self.action, self.id, self.tag)
    }
}

/// One element a selection kept, and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Selection {
    /// Index of the sub-task it was selected for, into [`PlanResponse::subtasks`].
    pub subtask: usize,
    /// Id of the element (a node of the service's graph).
    pub id: String,
    /// The rule that selected it: `named: "…"` (the task names its category),
    /// `named room: "…"`, `meaning: "…" ranked r of n, cosine c, z z` (embedding
    /// similarity, the calibrated rule), or `model` when a language model chose it.
    pub rule: String,
}

/// Tokens a plan cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TokenFigures {
    /// The tiktoken encoding counted with (`"o200k_base"`, `"cl100k_base"`).
    pub encoding: String,
    /// Graph tokens sent over every model call of this plan.
    pub graph_tokens: u64,
    /// Tokens of the full serialised graph, the reference.
    pub full_graph_tokens: u64,
    /// Model calls the plan took.
    pub calls: u64,
    /// Reduction of graph tokens, 1 − graph_tokens / full_graph_tokens (negative when a
    /// method sends more than the full graph once).
    pub rgtr: f64,
    /// Prompt tokens as the model's server counted them (0 for the offline reasoner).
    pub prompt_tokens: u64,
    /// Completion tokens as the model's server counted them (0 offline).
    pub completion_tokens: u64,
}

/// `POST /v1/plan` → 200: the plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanResponse {
    /// The request's session, echoed.
    pub session: Option<String>,
    /// Which planner answered.
    pub method: Method,
    /// The reasoner behind it (`"offline"` or the model name).
    pub reasoner: String,
    /// The sub-tasks the instruction was split into.
    pub subtasks: Vec<String>,
    /// The plan, in order.
    pub plan: Vec<PlanStep>,
    /// The plan in the paper's notation, `[goto(room_6[kitchen]), goto(object_0_6_52[sink])]`.
    pub plan_text: String,
    /// Ids of the distilled graph 𝒢̂ the plan was made over (GCOT), or of the last view
    /// (SayPlan).
    pub graph_ids: Vec<String>,
    /// That graph as the model saw it.
    pub graph_text: String,
    /// What the feedback changed in the long-term graph, one line each.
    pub graph_updates: Vec<String>,
    /// Token figures.
    pub tokens: TokenFigures,
    /// Planning iterations (GCOT resamples, SayPlan replans) used.
    pub iterations: u32,
    /// The elements GCOT's selections kept for the plan, each with the rule that chose
    /// it (empty for SayPlan, which selects nothing: it plans over the rooms it opened).
    #[serde(default)]
    pub selected: Vec<Selection>,
    /// Time spent planning in the service, milliseconds.
    pub latency_ms: f64,
}

/// Why a request failed; each code has one HTTP status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ErrorCode {
    /// 400: the body is not a valid request (JSON, field or value).
    BadRequest,
    /// 401: the bearer token is missing or wrong.
    Unauthorized,
    /// 404: no such endpoint.
    NotFound,
    /// 408: the request body did not arrive in full within the service's body timeout
    /// (the service closes the connection).
    RequestTimeout,
    /// 413: the body is larger than the service accepts.
    PayloadTooLarge,
    /// 422: feedback names a node or passage the graph does not have.
    UnknownNode,
    /// 422: no plan exists (nothing in the graph serves the task, or every way there is
    /// blocked).
    NotPlannable,
    /// 502: the language model failed (after retries) or kept answering invalidly.
    ModelError,
    /// 504: planning did not finish within the service's time limit.
    Timeout,
    /// 500: anything else.
    Internal,
}

impl ErrorCode {
    /// The HTTP status of this code.
    pub fn status(self) -> u16 {
        match self {
            Self::BadRequest => 400,
            Self::Unauthorized => 401,
            Self::NotFound => 404,
            Self::RequestTimeout => 408,
            Self::PayloadTooLarge => 413,
            Self::UnknownNode | Self::NotPlannable => 422,
            Self::ModelError => 502,
            Self::Timeout => 504,
            Self::Internal => 500,
        }
    }

    /// Whether a client may retry the same request and hope for another answer (a body
    /// that arrived too slowly may arrive in time on a new connection).
    pub fn retryable(self) -> bool {
        matches!(
            self,
            Self::RequestTimeout | Self::ModelError | Self::Timeout | Self::Internal
        )
    }
}

/// The body of every error reply: `{"error": {"code": …, "message": …}}`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorBody {
    /// The error.
    pub error: ApiError,
}

/// An error: its code and a message for people.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ApiError {
    /// Machine-readable code.
    pub code: ErrorCode,
    /// What was wrong, naming the field or node.
    pub message: String,
}

impl ApiError {
    /// An error with this code and message.
    pub fn new(code: ErrorCode, message: impl Into<String>) -> Self {
        Self {
            code,
            message: message.into(),
        }
    }
}

impl std::fmt::Display for ApiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{:?}: {}", self.code, self.message)
    }
}

impl std::error::Error for ApiError {}

/// `GET /healthz` → 200.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Health {
    /// `"ok"`.
    pub status: String,
    /// The scene graph's scene name.
    pub scene: String,
    /// Rooms and objects in the long-term graph now.
    pub nodes: u64,
    /// The embedder retrieval uses (its name says when it is the hashing fallback).
    pub embedder: String,
    /// The reasoner (`"offline"` or the model name).
    pub reasoner: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_minimal_request_takes_defaults() {
        let r: PlanRequest = serde_json::from_str(r#"{"task":"find the cup"}"#).unwrap();
        assert_eq!(r.method, Method::Gcot);
        assert!(r.pose.is_none() && r.feedback.is_empty() && r.session.is_none());
    }

    #[test]
    fn feedback_is_tagged_by_kind() {
        let r: PlanRequest = serde_json::from_str(
            r#"{"task":"t","feedback":[{"kind":"object_missing","id":"cup_1"},
                {"kind":"passage_blocked","from":"a","to":"b"},
                {"kind":"stuck_at","position":[1,2,0]}]}"#,
        )
        .unwrap();
        assert_eq!(
            r.feedback[0],
            Feedback::ObjectMissing { id: "cup_1".into() }
        );
        assert_eq!(
            r.feedback[2],
            Feedback::StuckAt {
                position: [1.0, 2.0, 0.0]
            }
        );
    }

    #[test]
    fn unknown_fields_and_kinds_are_refused() {
        assert!(serde_json::from_str::<PlanRequest>(r#"{"task":"t","tsak":1}"#).is_err());
        assert!(
            serde_json::from_str::<PlanRequest>(r#"{"task":"t","feedback":[{"kind":"gone"}]}"#)
                .is_err()
        );
        assert!(serde_json::from_str::<PlanRequest>(r#"{"feedback":[]}"#).is_err());
    }

    #[test]
    fn error_codes_map_to_their_statuses() {
        let body = ErrorBody {
            error: ApiError::new(ErrorCode::PayloadTooLarge, "body over 64 KiB"),
        };
        let text = serde_json::to_string(&body).unwrap();
        assert_eq!(
            text,
            r#"{"error":{"code":"payload_too_large","message":"body over 64 KiB"}}"#
        );
        assert_eq!(ErrorCode::PayloadTooLarge.status(), 413);
        assert!(ErrorCode::Timeout.retryable() && !ErrorCode::BadRequest.retryable());
        let slow: ErrorCode = serde_json::from_str(r#""request_timeout""#).unwrap();
        assert_eq!((slow.status(), slow.retryable()), (408, true));
    }

    #[test]
    fn steps_write_the_papers_notation() {
        let step = PlanStep {
            action: "goto".into(),
            id: "object_0_6_52".into(),
            tag: "sink".into(),
            kind: TargetKind::Object,
            position: [1.0, 2.0, 0.9],
            via: vec![],
            subtask: 0,
        };
        assert_eq!(step.notation(), "goto(object_0_6_52[sink])");
    }
}
