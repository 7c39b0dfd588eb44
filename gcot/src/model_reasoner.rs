//! [`ModelReasoner`]: the planners' questions ([`Reasoner`]) answered by a chat model.
//!
//! Each step is one chat call at temperature 0 with a strict JSON schema (every property
//! required, nothing else allowed) and a `max_tokens` sized for its reply. The schemas carry
//! the rules a server can enforce while it generates: 1 to [`MAX_SUBTASKS`] sub-tasks, and
//! a selection of at most as many ids as there are candidates, each one of them (a
//! selection from no candidates is empty without a call). The reply is parsed with
//! [`parse_json_reply`] and then checked against the question all the same, for servers
//! that do not enforce schemas: sub-tasks must be non-empty and at most [`MAX_SUBTASKS`],
//! selected ids must be candidates, visited ids must be rooms or objects the view showed,
//! and an explored room must be one the view showed that can be expanded or contracted.
//! A reply that breaks a rule is
//! [`ReasonError::Invalid`], never an answer, so nothing the model did not see reaches a
//! plan. Model failures (transport, HTTP status after the client's retries, refusals,
//! replies cut off at `max_tokens`, unparsable content) are [`ReasonError::Model`]; the
//! client retries, this module does not.
//!
//! The graph goes into the prompts only as [`GraphView::render`] text, explained once per
//! system prompt by [`GRAPH_FORMAT`], so a model is charged the same graph tokens as every
//! other answerer.

use std::collections::BTreeSet;
use std::fmt::Write as _;

use serde::Deserialize;
use serde::de::DeserializeOwned;
use serde_json::{Value, json};
use serp_llm::{ChatModel, ChatRequest, ReplySchema, parse_json_reply};

use crate::decompose::MAX_SUBTASKS;
use crate::graph::{NodeKind, SceneGraph};
use crate::reason::{
    Answer, Explore, ExploreQuestion, PlanAnswer, PlanQuestion, ReasonError, Reasoner,
    SelectQuestion,
};
use crate::view::{GRAPH_FORMAT, GraphView};

/// System prompt of [`Reasoner::decompose`]: what a sub-task is.
const DECOMPOSE_PROMPT: &str = "You plan for a mobile robot in a building. Split the \
instruction into its sub-tasks, in order. A sub-task is one atomic goal the robot can reach: \
a room or an object, keeping its reason (e.g. \"wash hands since hands are dirty\"). Keep the \
instruction's words; add nothing it does not ask for.";

/// System prompt of [`Reasoner::select`]: which candidates to keep.
const SELECT_PROMPT: &str = "You plan for a mobile robot in a building. From the \
candidate scene-graph elements, each given as `id: features`, select the ids of those the \
sub-task needs (the room or object to go to, and anything that helps find it). Select only \
listed ids; select none if none fits. Earlier findings say what failed before.";

/// System prompt of [`Reasoner::plan`], before [`GRAPH_FORMAT`]: what to answer.
const PLAN_PROMPT: &str = "You plan for a mobile robot in a building. Using only the \
scene graph given, answer with the ids of the nodes to visit in order to achieve the goal: \
a room, then an object in it, and so on, starting from the start room. Name only rooms and \
objects shown. If the graph lacks what the goal needs, say it is not plannable and what is \
missing. Routes between rooms are computed for you; blocked passages cannot be crossed.";

/// System prompt of [`Reasoner::explore`], before [`GRAPH_FORMAT`]: SayPlan's search.
const EXPLORE_PROMPT: &str = "You search a scene graph for what a mobile robot's \
instruction needs. Rooms whose objects are hidden say how many there are. Each step, answer \
one command: expand a room to show its objects, contract an expanded room that holds \
nothing the instruction needs, or done when the shown graph holds everything needed. The \
memory lists earlier steps and findings.";

/// Reply budget of a decomposition: up to eight short sub-tasks, in tokens.
const DECOMPOSE_MAX_TOKENS: u32 = 300;
/// Reply budget of a selection: a list of ids and a one-sentence reason, in tokens.
const SELECT_MAX_TOKENS: u32 = 300;
/// Reply budget of a plan: a visiting order of ids and a reason, in tokens.
const PLAN_MAX_TOKENS: u32 = 400;
/// Reply budget of a search step: one command, a room and a reason, in tokens.
const EXPLORE_MAX_TOKENS: u32 = 150;

/// The reasoning steps answered by a chat model; see the [module docs](self).
pub struct ModelReasoner<M: ChatModel> {
    /// The chat model asked, e.g. an [`serp_llm::OpenAiClient`].
    model: M,
    /// The model's name, for reports.
    name: String,
}

/// A decomposition reply.
#[derive(Deserialize)]
struct DecomposeReply {
    subtasks: Vec<String>,
}

/// A selection reply; the reason is only the model's working.
#[derive(Deserialize)]
struct SelectReply {
    selected: Vec<String>,
}

/// A plan reply.
#[derive(Deserialize)]
struct PlanReply {
    plannable: bool,
    visit: Vec<String>,
    reason: String,
}

/// A search command as the model writes it.
#[derive(Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum Command {
    Expand,
    Contract,
    Done,
}

/// A search-step reply; the room is ignored for `done`.
#[derive(Deserialize)]
struct ExploreReply {
    command: Command,
    room: String,
}

impl<M: ChatModel> ModelReasoner<M> {
    /// A reasoner asking `model`, reported as `name` (the model's name).
    pub fn new(model: M, name: impl Into<String>) -> Self {
        Self {
            model,
            name: name.into(),
        }
    }

    /// Asks the model once with `system`, `user` and the strict `schema`; the parsed reply
    /// and the tokens it cost.
    fn ask<T: DeserializeOwned>(
        &self,
        system: String,
        user: String,
        schema: ReplySchema,
        max_tokens: u32,
    ) -> Result<Answer<T>, ReasonError> {
        let request = ChatRequest {
            system,
            user,
            image_png: None,
            schema: Some(schema),
            max_tokens,
            temperature: 0.0,
        };
        let completion = self.model.complete(&request)?;
        let value = parse_json_reply(&completion.content)?;
        Ok(Answer {
            value,
            usage: completion.usage,
        })
    }
}

impl<M: ChatModel> Reasoner for ModelReasoner<M> {
    fn name(&self) -> String {
        self.name.clone()
    }

    fn decompose(&self, task: &str) -> Result<Answer<Vec<String>>, ReasonError> {
        let schema = strict_schema(
            "gcot_decompose",
            json!({"subtasks": {
                "type": "array",
                "items": {"type": "string"},
                "minItems": 1,
                "maxItems": MAX_SUBTASKS,
            }}),
        );
        let user = format!("Instruction: {}", one_line(task));
        let system = format!("{DECOMPOSE_PROMPT} At most {MAX_SUBTASKS} sub-tasks.");
        let reply: Answer<DecomposeReply> = self.ask(system, user, schema, DECOMPOSE_MAX_TOKENS)?;
        let subtasks = valid_subtasks(reply.value.subtasks)?;
        Ok(Answer {
            value: subtasks,
            usage: reply.usage,
        })
    }

    fn select(&self, question: &SelectQuestion<'_>) -> Result<Answer<Vec<String>>, ReasonError> {
        let ids: Vec<&str> = question.candidates.iter().map(|c| c.id.as_str()).collect();
        if ids.is_empty() {
            return Ok(Answer::free(Vec::new()));
        }
        let schema = strict_schema(
            "gcot_select",
            json!({
                "selected": {
                    "type": "array",
                    "items": {"type": "string", "enum": ids},
                    "maxItems": ids.len(),
                },
                "reason": {"type": "string"},
            }),
        );
        let mut user = format!(
            "Instruction: {}\nSub-task: {}\n",
            one_line(question.task),
            one_line(question.subtask)
        );
        push_section(&mut user, "Earlier findings", question.context);
        user.push_str("Candidates:\n");
        for c in question.candidates {
            let _ = writeln!(user, "{}: {}", c.id, one_line(&c.text));
        }
        let reply: Answer<SelectReply> =
            self.ask(SELECT_PROMPT.to_owned(), user, schema, SELECT_MAX_TOKENS)?;
        let offered: BTreeSet<&str> = ids.into_iter().collect();
        let selected = valid_selection(reply.value.selected, &offered)?;
        Ok(Answer {
            value: selected,
            usage: reply.usage,
        })
    }

    fn plan(&self, question: &PlanQuestion<'_>) -> Result<Answer<PlanAnswer>, ReasonError> {
        let schema = strict_schema(
            "gcot_plan",
            json!({
                "plannable": {"type": "boolean"},
                "visit": {"type": "array", "items": {"type": "string"}},
                "reason": {"type": "string"},
            }),
        );
        let mut user = format!(
            "Instruction: {}\nGoal: {}\nStart room: {}\n",
            one_line(question.task),
            one_line(question.goal),
            question.start_room.unwrap_or("unknown")
        );
        push_section(&mut user, "Earlier findings", question.context);
        user.push_str("Scene graph:\n");
        user.push_str(&question.view.render(question.graph));
        let system = format!("{PLAN_PROMPT}\n{GRAPH_FORMAT}");
        let reply: Answer<PlanReply> = self.ask(system, user, schema, PLAN_MAX_TOKENS)?;
        let answer = valid_plan(reply.value, question.graph, question.view)?;
        Ok(Answer {
            value: answer,
            usage: reply.usage,
        })
    }

    fn explore(&self, question: &ExploreQuestion<'_>) -> Result<Answer<Explore>, ReasonError> {
        let schema = strict_schema(
            "sayplan_explore",
            json!({
                "command": {"type": "string", "enum": ["expand", "contract", "done"]},
                "room": {"type": "string", "description": "the room to expand or contract; empty for done"},
                "reason": {"type": "string"},
            }),
        );
        let mut user = format!(
            "Instruction: {}\nStart room: {}\n",
            one_line(question.task),
            question.start_room.unwrap_or("unknown")
        );
        push_section(&mut user, "Memory", question.memory);
        user.push_str("Scene graph:\n");
        user.push_str(&question.view.render(question.graph));
        let system = format!("{EXPLORE_PROMPT}\n{GRAPH_FORMAT}");
        let reply: Answer<ExploreReply> = self.ask(system, user, schema, EXPLORE_MAX_TOKENS)?;
        let step = valid_explore(&reply.value, question.graph, question.view)?;
        Ok(Answer {
            value: step,
            usage: reply.usage,
        })
    }
}

/// A strict reply schema named `name`: an object with exactly `properties`, all required.
fn strict_schema(name: &str, properties: Value) -> ReplySchema {
    let required: Vec<&str> = properties
        .as_object()
        .map(|p| p.keys().map(String::as_str).collect())
        .unwrap_or_default();
    ReplySchema {
        name: name.to_owned(),
        schema: json!({
            "type": "object",
            "properties": properties,
            "required": required,
            "additionalProperties": false,
        }),
    }
}

/// Appends `title:` and `lines`, one per line, unless there are none (tokens cost money).
fn push_section(out: &mut String, title: &str, lines: &[String]) {
    if lines.is_empty() {
        return;
    }
    let _ = writeln!(out, "{title}:");
    for line in lines {
        let _ = writeln!(out, "- {}", one_line(line));
    }
}

/// `s` on one line: runs of whitespace (newlines included) become one space, so text from
/// the caller cannot break the message's line structure.
fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The sub-tasks trimmed, checked to be 1..=[`MAX_SUBTASKS`] and non-empty.
fn valid_subtasks(subtasks: Vec<String>) -> Result<Vec<String>, ReasonError> {
    if subtasks.is_empty() || subtasks.len() > MAX_SUBTASKS {
        return Err(ReasonError::Invalid(format!(
            "{} sub-tasks, expected 1 to {MAX_SUBTASKS}",
            subtasks.len()
        )));
    }
    subtasks
        .into_iter()
        .enumerate()
        .map(|(i, s)| {
            let s = one_line(&s);
            if s.is_empty() {
                Err(ReasonError::Invalid(format!("sub-task {i} is empty")))
            } else {
                Ok(s)
            }
        })
        .collect()
}

/// The selected ids in the model's order without repeats, each checked to be `offered`.
fn valid_selection(
    selected: Vec<String>,
    offered: &BTreeSet<&str>,
) -> Result<Vec<String>, ReasonError> {
    let mut seen = BTreeSet::new();
    let mut out = Vec::new();
    for id in selected {
        if !offered.contains(id.as_str()) {
            return Err(ReasonError::Invalid(format!(
                "selected `{id}` is not among the candidates"
            )));
        }
        if seen.insert(id.clone()) {
            out.push(id);
        }
    }
    Ok(out)
}

/// The plan reply as an answer: a non-empty visit of rooms and objects shown in `view`, or
/// not plannable with the model's reason.
fn valid_plan(
    reply: PlanReply,
    graph: &SceneGraph,
    view: &GraphView,
) -> Result<PlanAnswer, ReasonError> {
    if !reply.plannable {
        return Ok(PlanAnswer::NotPlannable(one_line(&reply.reason)));
    }
    if reply.visit.is_empty() {
        return Err(ReasonError::Invalid(
            "plannable but no node to visit".to_owned(),
        ));
    }
    for id in &reply.visit {
        let kind = graph.kind(id).filter(|_| view.contains(id));
        match kind {
            Some(NodeKind::Room | NodeKind::Object) => {}
            Some(other) => {
                return Err(ReasonError::Invalid(format!(
                    "visit names `{id}`, a {}, not a room or object",
                    other.name()
                )));
            }
            None => {
                return Err(ReasonError::Invalid(format!(
                    "visit names `{id}`, not a node of the graph shown"
                )));
            }
        }
    }
    Ok(PlanAnswer::Visit(reply.visit))
}

/// The search step of `reply`: `expand` needs a shown room with objects not shown yet,
/// `contract` a shown room with objects shown.
fn valid_explore(
    reply: &ExploreReply,
    graph: &SceneGraph,
    view: &GraphView,
) -> Result<Explore, ReasonError> {
    let room = reply.room.trim();
    match reply.command {
        Command::Done => Ok(Explore::Done),
        Command::Expand => {
            let (shown, total) = shown_objects(room, graph, view)?;
            if shown == total {
                return Err(ReasonError::Invalid(format!(
                    "expand `{room}`: no objects of it are hidden"
                )));
            }
            Ok(Explore::Expand(room.to_owned()))
        }
        Command::Contract => {
            let (shown, _) = shown_objects(room, graph, view)?;
            if shown == 0 {
                return Err(ReasonError::Invalid(format!(
                    "contract `{room}`: it is not expanded"
                )));
            }
            Ok(Explore::Contract(room.to_owned()))
        }
    }
}

/// How many objects of room `room` the view shows, and how many it has; Invalid unless
/// `room` is a room the view shows.
fn shown_objects(
    room: &str,
    graph: &SceneGraph,
    view: &GraphView,
) -> Result<(usize, usize), ReasonError> {
    let not_shown = || ReasonError::Invalid(format!("`{room}` is not a room of the graph shown"));
    if graph.kind(room) != Some(NodeKind::Room) || !view.contains(room) {
        return Err(not_shown());
    }
    let objects = graph.room_objects(room).map_err(|_| not_shown())?;
    let shown = objects.iter().filter(|o| view.contains(&o.id)).count();
    Ok((shown, objects.len()))
}
