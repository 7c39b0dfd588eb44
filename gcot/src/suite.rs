//! The GCOT task suite: house scene graphs with tasks whose accepted answers are known.
//!
//! The benchmarks measure success rate and graph-token reduction of GCOT against SayPlan
//! on the houses under `gcot/suite/` (written by `gcot/suite/make_suite.py`). A suite
//! directory holds every house twice, in the hierarchical JSON of [`load_json`]:
//! `labels/<house>.json` as scene-graph builders output it (objects with a label, a
//! position and a size only; [`Variant::LabelOnly`]) and `houses/<house>.json` annotated
//! with affordances and descriptions ([`Variant::Annotated`]); and `tasks/<house>.json`:
//!
//! ```json
//! {"house": "villa.json",
//!  "tasks": [
//!   {"id": "villa-s01", "kind": "searching", "split": "tuned",
//!    "instruction": "find me a cup",
//!    "start_room": "kitchen_1",
//!    "accepted": [["cup_kitchen_1_1", "cup_living_1_3"]],
//!    "semantic_failure": {"missing": "cup_kitchen_1_1"},
//!    "physical_failure": {"blocked": [["kitchen_1", "hall_1"]]}}]}
//! ```
//!
//! `accepted` holds one group of node ids (objects, or rooms for goals that are rooms) per
//! goal of the instruction, in order; a plan succeeds when it visits a node of group 1,
//! then later one of group 2, and so on ([`Task::accepts`]). The optional failures say
//! how the real world differs from the graph the planner is given ([`Task::truth`]): an
//! object of the first goal that is gone, passages that are shut. An `unservable` task
//! has no accepted group: nothing in the house serves it, and only a refusal is right.
//! `split` says whether the reasoner's rules were tuned on the task ([`Split`]). Unknown
//! fields are errors, and every id is checked against the house graph.

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{FileErrorKind, GraphError, GraphFileError};
use crate::graph::{EdgeState, NodeKind, SceneGraph};
use crate::load::json::load_json;
use crate::load::{parse, read_text};

/// Whether a task asks for one thing or for a sequence of goals.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TaskKind {
    /// Find, fetch or go to one object or room: exactly one accepted group.
    Searching,
    /// Reach two or more goals in order: one accepted group per goal.
    Planning,
    /// Something nothing in the house serves: no accepted group, the answer is a refusal.
    Unservable,
}

impl TaskKind {
    /// Every kind, in table order.
    pub const ALL: [TaskKind; 3] = [Self::Searching, Self::Planning, Self::Unservable];

    /// Its name in tables and files.
    pub fn name(self) -> &'static str {
        match self {
            Self::Searching => "searching",
            Self::Planning => "planning",
            Self::Unservable => "unservable",
        }
    }
}

/// Whether the reasoner's rules were tuned on a task, or it is held out to measure them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Rules and constants may have been chosen looking at these tasks.
    Tuned,
    /// No rule was tuned on these: their houses or their phrasings were never looked at.
    HeldOut,
}

impl Split {
    /// Both splits, in table order.
    pub const ALL: [Split; 2] = [Self::Tuned, Self::HeldOut];

    /// Its name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::Tuned => "tuned",
            Self::HeldOut => "held-out",
        }
    }
}

/// Which form of the suite's houses a planner is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// Objects carry their label, position and size only, as real builders output them
    /// (`labels/`).
    LabelOnly,
    /// Objects also carry affordances and descriptions (`houses/`).
    Annotated,
}

impl Variant {
    /// Both variants, the headline first.
    pub const ALL: [Variant; 2] = [Self::LabelOnly, Self::Annotated];

    /// The suite sub-directory holding this variant's house graphs.
    pub fn directory(self) -> &'static str {
        match self {
            Self::LabelOnly => "labels",
            Self::Annotated => "houses",
        }
    }

    /// Its name in tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::LabelOnly => "label-only",
            Self::Annotated => "annotated",
        }
    }
}

/// An object the graph records but that is gone in the real world.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SemanticFailure {
    /// Id of the missing object; a member of the first accepted group, never its only one.
    pub missing: String,
}

/// Passages the graph records as open that are shut in the real world.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PhysicalFailure {
    /// The shut passages, each named by its two rooms (in either order).
    pub blocked: Vec<[String; 2]>,
}

/// One task of a house: an instruction, where the robot starts, the accepted answers and
/// the failures the real world holds in store.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Task {
    /// Identifier, unique in its file (e.g. `"villa-s01"`).
    pub id: String,
    /// Searching (one goal), planning (several) or unservable (none).
    pub kind: TaskKind,
    /// Tuned or held out.
    pub split: Split,
    /// What the user says, in natural language.
    pub instruction: String,
    /// Id of the room the robot starts in.
    pub start_room: String,
    /// Per goal, in order, the node ids (objects or rooms) that satisfy it.
    pub accepted: Vec<Vec<String>>,
    /// An object of the first goal that is gone in reality, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub semantic_failure: Option<SemanticFailure>,
    /// Passages shut in reality, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub physical_failure: Option<PhysicalFailure>,
}

/// A house of the suite with its tasks, all validated against its graph.
#[derive(Debug, Clone)]
pub struct HouseTasks {
    /// The house as the planner is given it.
    pub graph: SceneGraph,
    /// The house graph's file (`<suite>/<variant directory>/<house>`).
    pub graph_file: PathBuf,
    /// Which form of the house this is.
    pub variant: Variant,
    /// The tasks, in file order.
    pub tasks: Vec<Task>,
}

/// A task file as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct TaskFile {
    house: String,
    tasks: Vec<Task>,
}

impl Task {
    /// The real world of this task: a copy of `graph` without the missing object and with
    /// the blocked passages set to [`EdgeState::Blocked`].
    ///
    /// An error when the task names an object or passage `graph` does not have (the tasks
    /// of [`load_tasks`] are checked against their house, so only another graph can fail).
    pub fn truth(&self, graph: &SceneGraph) -> Result<SceneGraph, GraphError> {
        let mut world = graph.clone();
        if let Some(s) = &self.semantic_failure {
            world.remove_object(&s.missing)?;
        }
        for [a, b] in self.physical_failure.iter().flat_map(|p| &p.blocked) {
            world.set_edge_state(a, b, EdgeState::Blocked)?;
        }
        Ok(world)
    }

    /// Whether visiting the node ids `visited`, in this order, achieves the task: some
    /// node of group 1 is visited, then later some node of group 2, and so on. No visits
    /// achieve an unservable task (only a refusal does).
    ///
    /// Matching each group at its earliest possible visit is enough: a later match of a
    /// group only leaves fewer visits for the groups after it.
    pub fn accepts(&self, visited: &[&str]) -> bool {
        if self.kind == TaskKind::Unservable {
            return false;
        }
        let mut groups = self.accepted.iter().peekable();
        for id in visited {
            match groups.peek() {
                Some(group) if group.iter().any(|a| a == id) => {
                    groups.next();
                }
                Some(_) => {}
                None => break,
            }
        }
        groups.peek().is_none()
    }
}

/// Reads the task file `path` and its house in `variant`'s form,
/// `<dir of path>/../<variant directory>/<house>`, and checks every task against the house
/// graph.
///
/// Errors name the file and the JSON path of the offending field, e.g.
/// `tasks/villa.json: tasks[3].accepted[1][0]: unknown node "cup_9"`; an error in the house
/// graph names the house file.
pub fn load_tasks(path: &Path, variant: Variant) -> Result<HouseTasks, GraphFileError> {
    let file: TaskFile = parse(path, &read_text(path)?)?;
    let rule_break = |field: &str, message: String| {
        GraphFileError::new(path, field, FileErrorKind::Invalid(message))
    };
    if Path::new(&file.house).file_name() != Some(file.house.as_ref()) {
        return Err(rule_break(
            "house",
            format!("{:?} is not a file name of a house", file.house),
        ));
    }
    let tasks_dir = path.parent().unwrap_or(Path::new(""));
    let graph_file = tasks_dir
        .join("..")
        .join(variant.directory())
        .join(&file.house);
    let graph = load_json(&graph_file)?;
    let mut ids = HashSet::new();
    for (i, task) in file.tasks.iter().enumerate() {
        if !ids.insert(task.id.as_str()) {
            let message = format!("duplicate task id {:?}", task.id);
            return Err(rule_break(&format!("tasks[{i}].id"), message));
        }
        check_task(task, &graph).map_err(|(field, kind)| {
            GraphFileError::new(path, format!("tasks[{i}].{field}"), kind)
        })?;
    }
    Ok(HouseTasks {
        graph,
        graph_file,
        variant,
        tasks: file.tasks,
    })
}

/// Every task file `dir/tasks/*.json` loaded with [`load_tasks`] in `variant`'s form,
/// sorted by file name.
pub fn load_suite(dir: &Path, variant: Variant) -> Result<Vec<HouseTasks>, GraphFileError> {
    let tasks_dir = dir.join("tasks");
    let io = |e| GraphFileError::new(&tasks_dir, "", FileErrorKind::Io(e));
    let mut files = Vec::new();
    for entry in std::fs::read_dir(&tasks_dir).map_err(io)? {
        let file = entry.map_err(io)?.path();
        if file.extension().is_some_and(|e| e == "json") {
            files.push(file);
        }
    }
    files.sort();
    files.iter().map(|f| load_tasks(f, variant)).collect()
}

/// A rule a task breaks: the field path inside the task and what is wrong.
type TaskError = (String, FileErrorKind);

/// Checks one task against its house graph.
fn check_task(task: &Task, graph: &SceneGraph) -> Result<(), TaskError> {
    if task.instruction.trim().is_empty() {
        return invalid("instruction", "the instruction is empty");
    }
    expect(graph, &task.start_room, ROOM, "start_room")?;
    check_goals(task, graph)?;
    check_failures(task, graph)
}

/// A [`FileErrorKind::Invalid`] rule break at `field`.
fn invalid(field: &str, message: &str) -> Result<(), TaskError> {
    Err((field.to_owned(), FileErrorKind::Invalid(message.to_owned())))
}

/// Checks the accepted groups: as many as the kind needs, none empty, every id a room or
/// object of the graph.
fn check_goals(task: &Task, graph: &SceneGraph) -> Result<(), TaskError> {
    match (task.kind, task.accepted.len()) {
        (TaskKind::Unservable, 0) => {}
        (TaskKind::Unservable, _) => {
            return invalid("accepted", "an unservable task has no accepted group");
        }
        (_, 0) => {
            return invalid(
                "accepted",
                "no accepted group: a task has at least one goal",
            );
        }
        (TaskKind::Searching, 1) => {}
        (TaskKind::Planning, n) if n > 1 => {}
        (TaskKind::Searching, n) => {
            let message = format!("a searching task has exactly one group, this one has {n}");
            return invalid("accepted", &message);
        }
        (TaskKind::Planning, _) => {
            return invalid("accepted", "a planning task has two or more groups");
        }
    }
    for (g, group) in task.accepted.iter().enumerate() {
        if group.is_empty() {
            return invalid(&format!("accepted[{g}]"), "empty accepted group");
        }
        for (k, id) in group.iter().enumerate() {
            expect(graph, id, GOAL, &format!("accepted[{g}][{k}]"))?;
        }
    }
    Ok(())
}

/// Checks the failures: the missing object is one of several in the first group, the
/// blocked pairs are passages of the graph.
fn check_failures(task: &Task, graph: &SceneGraph) -> Result<(), TaskError> {
    if let Some(s) = &task.semantic_failure {
        let field = "semantic_failure.missing";
        expect(graph, &s.missing, OBJECT, field)?;
        let first = &task.accepted[0];
        if !first.contains(&s.missing) {
            return invalid(
                field,
                "the missing object is not in the first accepted group",
            );
        }
        if first.iter().all(|id| id == &s.missing) {
            return invalid(field, "the missing object is the first group's only member");
        }
    }
    let blocked = task.physical_failure.iter().flat_map(|p| &p.blocked);
    for (b, [x, y]) in blocked.enumerate() {
        let field = format!("physical_failure.blocked[{b}]");
        expect(graph, x, ROOM, &format!("{field}[0]"))?;
        expect(graph, y, ROOM, &format!("{field}[1]"))?;
        if graph.edge(x, y).is_none() {
            let no_edge = GraphError::NoEdge([x.clone(), y.clone()]);
            return Err((field, FileErrorKind::Graph(no_edge)));
        }
    }
    Ok(())
}

/// The levels a field may name, and how messages call them.
type Levels = (&'static [NodeKind], &'static str);

/// A room.
const ROOM: Levels = (&[NodeKind::Room], "room");
/// An object.
const OBJECT: Levels = (&[NodeKind::Object], "object");
/// A goal: an object, or a room for goals that are rooms.
const GOAL: Levels = (&[NodeKind::Room, NodeKind::Object], "room or object");

/// Checks that `id`, held by field `field`, names a node of one of `levels`.
fn expect(
    graph: &SceneGraph,
    id: &str,
    (kinds, expected): Levels,
    field: &str,
) -> Result<(), TaskError> {
    let error = match graph.kind(id) {
        Some(kind) if kinds.contains(&kind) => return Ok(()),
        Some(_) => GraphError::WrongKind {
            id: id.to_owned(),
            expected,
        },
        None => GraphError::UnknownNode(id.to_owned()),
    };
    Err((field.to_owned(), FileErrorKind::Graph(error)))
}
