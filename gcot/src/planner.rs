//! What the two global planners (GCOT and SayPlan) share: the scene they plan in, their
//! limits, the running account of a plan (tokens, model usage, time), and their result.

use std::time::{Duration, Instant};

use serp_embed::TextEmbedder;
use serp_gcot_api::{PlanStep, Selection};
use serp_llm::Usage;

use crate::graph::SceneGraph;
use crate::reason::{Answer, PlanAnswer, PlanQuestion, ReasonError, Reasoner};
use crate::retrieve::RetrievalIndex;
use crate::tokens::{Rgtr, TokenCounter};
use crate::view::GraphView;

/// The long-term graph and what is built on it, as one planning request sees them.
#[derive(Clone, Copy)]
pub struct Scene<'a> {
    /// The long-term scene graph 𝒢 (feedback already applied).
    pub graph: &'a SceneGraph,
    /// Its node features, embedded (up to date with `graph`).
    pub index: &'a RetrievalIndex,
    /// The embedder `index` was built with.
    pub embedder: &'a dyn TextEmbedder,
    /// Counts the graph tokens each call sends.
    pub counter: &'a TokenCounter,
    /// Tokens of `graph`'s full rendering, the RGTR reference.
    pub full_tokens: usize,
}

/// Bounds on one planning request.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    /// Most iterations: GCOT resamples, SayPlan replans after failed verification.
    pub max_iterations: u32,
    /// Most wall time for the whole request.
    pub timeout: Duration,
    /// Narrowest passage the robot fits through, metres (`None`: any).
    pub robot_width: Option<f64>,
}

impl Default for Limits {
    /// 3 iterations, 30 s, any width.
    fn default() -> Self {
        Self {
            max_iterations: 3,
            timeout: Duration::from_secs(30),
            robot_width: None,
        }
    }
}

/// A finished plan.
#[derive(Debug, Clone)]
pub struct Planned {
    /// The sub-tasks of the instruction.
    pub subtasks: Vec<String>,
    /// The plan, checked against the graph ([`crate::plan::assemble`]).
    pub steps: Vec<PlanStep>,
    /// The graph the plan was made over: GCOT's 𝒢̂, SayPlan's last view.
    pub view: GraphView,
    /// Graph tokens sent against the full graph.
    pub rgtr: Rgtr,
    /// Model tokens as the server counted them.
    pub usage: Usage,
    /// Iterations used (1 when the first attempt worked).
    pub iterations: u32,
    /// The elements the selections kept, with their rules (GCOT only).
    pub selected: Vec<Selection>,
}

/// Why a request produced no plan.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanFailure {
    /// No plan exists in the graph for the task; why, as the last iterations found.
    NotPlannable(String),
    /// The language model failed, or answered invalidly every time.
    Model(String),
    /// The request ran out of time after this long.
    Timeout(Duration),
}

impl std::fmt::Display for PlanFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotPlannable(why) => write!(f, "not plannable: {why}"),
            Self::Model(why) => write!(f, "model: {why}"),
            Self::Timeout(after) => write!(f, "no plan within {:.1} s", after.as_secs_f64()),
        }
    }
}

impl std::error::Error for PlanFailure {}

/// The running account of one request: graph tokens per call, model usage, the clock.
pub struct Account {
    /// Graph tokens per call against the full graph.
    pub rgtr: Rgtr,
    /// Model usage summed over calls.
    pub usage: Usage,
    started: Instant,
    timeout: Duration,
}

impl Account {
    /// A new account for a request over `scene`, bounded by `limits`.
    pub fn new(scene: &Scene<'_>, limits: &Limits) -> Self {
        Self {
            rgtr: Rgtr::plan(scene.full_tokens),
            usage: Usage::default(),
            started: Instant::now(),
            timeout: limits.timeout,
        }
    }

    /// Fails once the request is out of time; call before every model call.
    pub fn check_time(&self) -> Result<(), PlanFailure> {
        let spent = self.started.elapsed();
        if spent > self.timeout {
            return Err(PlanFailure::Timeout(spent));
        }
        Ok(())
    }

    /// Books one call that sent `graph_tokens` tokens of graph text and was answered
    /// with `answer`; returns the answer's value.
    pub fn book<T>(&mut self, graph_tokens: usize, answer: Answer<T>) -> T {
        self.rgtr.record(graph_tokens);
        self.usage.prompt_tokens += answer.usage.prompt_tokens;
        self.usage.completion_tokens += answer.usage.completion_tokens;
        answer.value
    }
}

/// A model error ends the request; an invalid answer is for the caller to retry.
pub(crate) fn model_failure(e: ReasonError) -> Result<String, PlanFailure> {
    match e {
        ReasonError::Model(e) => Err(PlanFailure::Model(e.to_string())),
        ReasonError::Invalid(why) => Ok(why),
    }
}

/// Asks `reasoner` the plan question, booking the tokens of the view it shows.
///
/// `Ok(Ok(ids))`: nodes of the view to visit. `Ok(Err(why))`: no usable plan — the
/// reasoner found none, answered invalidly, or named a node the view does not show —
/// for the caller's notes. `Err`: the request ends (time, model failure).
pub(crate) fn ask_plan(
    scene: &Scene<'_>,
    reasoner: &dyn Reasoner,
    question: &PlanQuestion<'_>,
    account: &mut Account,
) -> Result<Result<Vec<String>, String>, PlanFailure> {
    account.check_time()?;
    let tokens = scene.counter.view_tokens(question.graph, question.view);
    let visit = match reasoner.plan(question) {
        Ok(answer) => match account.book(tokens, answer) {
            PlanAnswer::Visit(ids) => ids,
            PlanAnswer::NotPlannable(why) => return Ok(Err(format!("not plannable: {why}"))),
        },
        Err(e) => return Ok(Err(model_failure(e)?)),
    };
    match visit.iter().find(|id| !question.view.contains(id)) {
        Some(unseen) => Ok(Err(format!("{unseen} is not in the graph shown"))),
        None => Ok(Ok(visit)),
    }
}
