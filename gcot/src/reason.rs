//! The reasoning steps of the global planners, as one trait with two kinds of answerer.
//!
//! GCOT and the SayPlan baseline ask a language model the same few kinds of question:
//! split an instruction into sub-tasks ([`Reasoner::decompose`]), pick the relevant
//! candidates among the retrieved elements ([`Reasoner::select`]), name the nodes a goal
//! needs in a part of the graph ([`Reasoner::plan`]), and — SayPlan only — say which room
//! to expand or contract next ([`Reasoner::explore`]). Each question carries the graph
//! part it shows ([`GraphView`] or candidate feature lines), so the planners count the
//! same graph tokens whoever answers.
//!
//! The answerers are the offline reasoner (deterministic, from the graph and the
//! embeddings; the default) and a chat model over the OpenAI-compatible API. An answer
//! may only name nodes the question showed: answerers validate that and return
//! [`ReasonError::Invalid`] otherwise, so nothing unseen reaches a plan.

use serp_llm::{LlmError, Usage};

use crate::graph::{NodeKind, SceneGraph};
use crate::view::GraphView;

/// A retrieved element offered for selection: its id, level, Element_Feature text and
/// retrieval similarity.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Node id.
    pub id: String,
    /// Room or object.
    pub kind: NodeKind,
    /// Its feature text ([`crate::feature_text`]), what the answerer reads.
    pub text: String,
    /// Cosine similarity to the sub-task, in [-1, 1].
    pub similarity: f32,
}

/// Select the candidates a sub-task needs.
#[derive(Debug, Clone, Copy)]
pub struct SelectQuestion<'a> {
    /// The whole instruction.
    pub task: &'a str,
    /// The sub-task to select for.
    pub subtask: &'a str,
    /// The retrieved candidates, most similar first.
    pub candidates: &'a [Candidate],
    /// What earlier iterations learnt ("not plannable: …", feedback), oldest first.
    pub context: &'a [String],
    /// The long-term graph, for answerers that reason from its vocabulary (the offline
    /// reasoner); a model sees only the candidates' texts.
    pub graph: &'a SceneGraph,
}

/// Name the nodes, in visiting order, that achieve `goal` within the shown part of the
/// graph.
#[derive(Debug, Clone, Copy)]
pub struct PlanQuestion<'a> {
    /// The whole instruction.
    pub task: &'a str,
    /// What to plan for: a sub-task (GCOT) or the whole instruction (SayPlan).
    pub goal: &'a str,
    /// The long-term graph the view is of.
    pub graph: &'a SceneGraph,
    /// What the answerer is shown ([`GraphView::render`] of `graph`); answers name only
    /// nodes of this view.
    pub view: &'a GraphView,
    /// The room the robot will be in when this goal starts, if known.
    pub start_room: Option<&'a str>,
    /// What earlier iterations learnt, oldest first.
    pub context: &'a [String],
}

/// What a plan question's answer says.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanAnswer {
    /// Visit these nodes of the view, in order (a room, then an object in it, …).
    Visit(Vec<String>),
    /// The view does not hold what the goal needs; why, for the next iteration.
    NotPlannable(String),
}

/// Which room to look into next (SayPlan's semantic search).
#[derive(Debug, Clone, Copy)]
pub struct ExploreQuestion<'a> {
    /// The whole instruction.
    pub task: &'a str,
    /// The long-term graph the view is of.
    pub graph: &'a SceneGraph,
    /// The current view: the collapsed graph with some rooms expanded.
    pub view: &'a GraphView,
    /// The room the robot starts the task in, if known.
    pub start_room: Option<&'a str>,
    /// Rooms expanded so far and what they held or lacked, oldest first (SayPlan's
    /// memory), plus verification feedback.
    pub memory: &'a [String],
}

/// One step of SayPlan's semantic search.
#[derive(Debug, Clone, PartialEq)]
pub enum Explore {
    /// Show this room's objects.
    Expand(String),
    /// Hide this room's objects again (it holds nothing the task needs).
    Contract(String),
    /// The view holds what the task needs: plan now.
    Done,
}

/// An answer and the tokens it cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Answer<T> {
    /// The answer.
    pub value: T,
    /// Tokens the model's server counted (zero for the offline reasoner).
    pub usage: Usage,
}

impl<T> Answer<T> {
    /// An answer that cost no model tokens.
    pub fn free(value: T) -> Self {
        Self {
            value,
            usage: Usage::default(),
        }
    }
}

/// Why a question got no usable answer.
#[derive(Debug)]
pub enum ReasonError {
    /// The model could not be asked or did not answer (after its client's retries).
    Model(LlmError),
    /// The answer broke the rules: a node not shown, an empty list, a bad room.
    Invalid(String),
}

impl std::fmt::Display for ReasonError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Model(e) => write!(f, "language model: {e}"),
            Self::Invalid(why) => write!(f, "invalid answer: {why}"),
        }
    }
}

impl std::error::Error for ReasonError {}

impl From<LlmError> for ReasonError {
    fn from(e: LlmError) -> Self {
        Self::Model(e)
    }
}

/// Answers the planners' questions.
pub trait Reasoner: Send + Sync {
    /// Who answers, for reports: `"offline"` or the model name.
    fn name(&self) -> String;

    /// Splits `task` into its sub-tasks, in order (at least one).
    fn decompose(&self, task: &str) -> Result<Answer<Vec<String>>, ReasonError>;

    /// The text a sub-task's candidates are retrieved with (Retrieve_Element's query):
    /// the sub-task itself unless the reasoner reads more into it ("warm up the
    /// leftovers" → also "heat"). No model call; `graph` gives the vocabulary.
    fn retrieval_query(&self, subtask: &str, graph: &SceneGraph) -> String {
        let _ = graph;
        subtask.to_owned()
    }

    /// Ids of the candidates the sub-task needs (a subset of the question's candidates;
    /// may be empty when none fits).
    fn select(&self, question: &SelectQuestion<'_>) -> Result<Answer<Vec<String>>, ReasonError>;

    /// Which rule made `select` choose element `id` for `subtask`, for the response
    /// ("named: \"sink\"", "meaning: … cosine 0.55"); `None` when the answerer cannot
    /// say (a model chose it). No model call.
    fn selection_rule(&self, subtask: &str, id: &str, graph: &SceneGraph) -> Option<String> {
        let _ = (subtask, id, graph);
        None
    }

    /// Why nothing in `graph` can serve `subtask`, when the answerer knows it whatever
    /// the candidates (the offline reasoner: its meaning rule accepted no category); `None`
    /// otherwise. Said in the "not plannable" answer. No model call.
    fn unserved(&self, subtask: &str, graph: &SceneGraph) -> Option<String> {
        let _ = (subtask, graph);
        None
    }

    /// The nodes of the view that achieve the goal, or why the view cannot.
    fn plan(&self, question: &PlanQuestion<'_>) -> Result<Answer<PlanAnswer>, ReasonError>;

    /// SayPlan's next search step over the view.
    fn explore(&self, question: &ExploreQuestion<'_>) -> Result<Answer<Explore>, ReasonError>;
}

impl<R: Reasoner + ?Sized> Reasoner for std::sync::Arc<R> {
    fn name(&self) -> String {
        (**self).name()
    }
    fn decompose(&self, task: &str) -> Result<Answer<Vec<String>>, ReasonError> {
        (**self).decompose(task)
    }
    fn retrieval_query(&self, subtask: &str, graph: &SceneGraph) -> String {
        (**self).retrieval_query(subtask, graph)
    }
    fn select(&self, question: &SelectQuestion<'_>) -> Result<Answer<Vec<String>>, ReasonError> {
        (**self).select(question)
    }
    fn selection_rule(&self, subtask: &str, id: &str, graph: &SceneGraph) -> Option<String> {
        (**self).selection_rule(subtask, id, graph)
    }
    fn unserved(&self, subtask: &str, graph: &SceneGraph) -> Option<String> {
        (**self).unserved(subtask, graph)
    }
    fn plan(&self, question: &PlanQuestion<'_>) -> Result<Answer<PlanAnswer>, ReasonError> {
        (**self).plan(question)
    }
    fn explore(&self, question: &ExploreQuestion<'_>) -> Result<Answer<Explore>, ReasonError> {
        (**self).explore(question)
    }
}
