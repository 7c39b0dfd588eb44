//! The offline reasoner: every planning question answered deterministically from the
//! graph and the embeddings, with no language model.
//!
//! It is the service's default and the bench's reference, so that plans, token figures
//! and success rates are reproducible on any machine. It reads a goal the way
//! [`search_intent`] does — the object categories, rooms, floors and affordances of the
//! graph that the words name — with its main clause and its reason apart ("sit down
//! because you are tired" wants a seat; the reason only ranks the seats), and answers:
//!
//! - **decompose**: [`decompose`]'s split on sequence words;
//! - **select**: the candidates whose category the goal names, else those affording what
//!   it asks, kept to the rooms it names; a goal naming only rooms selects those rooms;
//!   a goal naming nothing the graph knows selects nothing (it is not plannable: the
//!   offline reasoner does not guess);
//! - **plan**: per goal of the question, the matching node of the shown graph with the
//!   shortest open route from where the robot is (a room, then the object in it), or
//!   "not plannable" saying what is missing or blocked;
//! - **explore** (SayPlan): contract an expanded room that serves no goal, else expand
//!   the room most likely to serve the first goal not yet served — a room the goal
//!   names, else the unexplored room whose category is most similar to the goal (cosine
//!   of embeddings) — else done.
//!
//! Only what a question shows is used for its answer, except passages, which routes
//! always see in full (routes are computed, not reasoned).

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};

use serp_embed::{TextEmbedder, cosine};

use crate::decompose::{SearchIntent, decompose, search_intent};
use crate::graph::{Node, NodeKind, SceneGraph};
use crate::reason::{
    Answer, Candidate, Explore, ExploreQuestion, PlanAnswer, PlanQuestion, ReasonError, Reasoner,
    SelectQuestion,
};
use crate::view::GraphView;

/// The memory line SayPlan records when it expands `room` (the offline reasoner reads it
/// back to know which rooms were explored).
pub fn expanded_note(room: &str) -> String {
    format!("expanded {room}")
}

/// The deterministic reasoner (module docs).
pub struct OfflineReasoner {
    embedder: Arc<dyn TextEmbedder>,
    robot_width: Option<f64>,
    /// Embeddings of room categories, by text: SayPlan asks about the same rooms often.
    tag_vectors: Mutex<HashMap<String, Vec<f32>>>,
}

/// How well a node serves a goal; higher is better, `None` not at all.
type Score = Option<u16>;

/// The score of an object whose category the goal names: above any count of afforded
/// actions.
const TAG_MATCH: u16 = 1000;

/// Most candidates one selection keeps (the most similar of the best-serving ones): an
/// answerer names the few it would use, not every match.
pub const MAX_SELECTED: usize = 2;

/// Words that open a reason clause.
const REASON_WORDS: [&str; 3] = ["since", "because", "cause"];

/// A goal read as what it asks (its main clause) and why (its reason clause): "find
/// somewhere to sit because your legs are tired" asks for a seat, not a bed. A node must
/// serve the main clause; the reason only ranks the nodes that do.
struct Goal {
    main: SearchIntent,
    reason: SearchIntent,
}

impl Goal {
    /// Reads `text` against `graph`'s vocabulary.
    fn read(text: &str, graph: &SceneGraph) -> Self {
        let words: Vec<&str> = text.split_whitespace().collect();
        let bare = |w: &str| {
            w.trim_matches(|c: char| !c.is_alphanumeric())
                .to_lowercase()
        };
        let at = words
            .iter()
            .position(|w| REASON_WORDS.contains(&bare(w).as_str()));
        let (main, reason) = match at {
            None => (words.join(" "), String::new()),
            // "since lunch has gone cold, warm up the leftovers": the reason ends at the comma.
            Some(0) => match words.iter().position(|w| w.ends_with(',')) {
                Some(comma) => (words[comma + 1..].join(" "), words[..=comma].join(" ")),
                None => (words.join(" "), String::new()),
            },
            Some(i) => (words[..i].join(" "), words[i..].join(" ")),
        };
        let main = search_intent(&main, graph);
        let reason = search_intent(&reason, graph);
        if main.is_empty() {
            Self {
                main: reason,
                reason: SearchIntent::default(),
            }
        } else {
            Self { main, reason }
        }
    }

    /// Whether the goal names nothing the graph knows.
    fn is_empty(&self) -> bool {
        self.main.is_empty()
    }

    /// How well `node` serves the goal: twice its main-clause score plus its reason
    /// score, or `None` when it does not serve the main clause.
    fn score(&self, graph: &SceneGraph, node: &Node) -> Score {
        let main = score(graph, &self.main, node)?;
        Some(2 * main + score(graph, &self.reason, node).unwrap_or(0))
    }
}

impl OfflineReasoner {
    /// A reasoner that ranks rooms with `embedder` and routes through passages at least
    /// `robot_width` metres wide (`None`: any).
    pub fn new(embedder: Arc<dyn TextEmbedder>, robot_width: Option<f64>) -> Self {
        Self {
            embedder,
            robot_width,
            tag_vectors: Mutex::new(HashMap::new()),
        }
    }

    /// The shown node serving `intent` best with the shortest route from `here`, and
    /// the room the robot is in once there; or why there is none.
    fn best_target(
        &self,
        graph: &SceneGraph,
        shown: &[&Node],
        goal: &Goal,
        here: &str,
    ) -> Result<(String, String), String> {
        let intent = &goal.main;
        let scored: Vec<(u16, &Node)> = shown
            .iter()
            .filter_map(|n| goal.score(graph, n).map(|s| (s, *n)))
            .collect();
        let Some(best) = scored.iter().map(|(s, _)| *s).max() else {
            return Err(format!(
                "the graph shown has nothing that {}",
                describe(intent)
            ));
        };
        let mut nearest: Option<(f64, String, String)> = None;
        for (_, node) in scored.iter().filter(|(s, _)| *s == best) {
            let Some(room) = room_of(graph, &node.id) else {
                continue;
            };
            let route = graph.route(here, &room, self.robot_width).ok().flatten();
            if let Some(r) = route
                && nearest.as_ref().is_none_or(|(len, _, _)| r.length < *len)
            {
                nearest = Some((r.length, node.id.clone(), room));
            }
        }
        nearest.map(|(_, id, room)| (id, room)).ok_or_else(|| {
            format!(
                "every node that {} is behind a blocked passage",
                describe(intent)
            )
        })
    }

    /// The unexplored room to expand for `intent` (text `goal`), most promising first.
    fn room_to_expand(
        &self,
        graph: &SceneGraph,
        goal: &str,
        intent: &SearchIntent,
        explored: &dyn Fn(&str) -> bool,
    ) -> Result<Option<String>, ReasonError> {
        if let Some(room) = intent.rooms.iter().find(|r| !explored(r)) {
            return Ok(Some(room.clone()));
        }
        let open: Vec<&Node> = graph.rooms().filter(|r| !explored(&r.id)).collect();
        if open.is_empty() {
            return Ok(None);
        }
        // What the goal is about, in the words a room's category would share.
        let about = [
            goal.to_owned(),
            intent.tags.join(" "),
            intent.affordances.join(" "),
        ];
        let g = self.vector(about.join(" ").trim())?;
        let mut best: Option<(f32, &Node)> = None;
        for room in open {
            let s = cosine(&g, &self.vector(&room.tag)?);
            if best.is_none_or(|(b, _)| s > b) {
                best = Some((s, room));
            }
        }
        Ok(best.map(|(_, r)| r.id.clone()))
    }

    /// The embedding of `text`, cached.
    fn vector(&self, text: &str) -> Result<Vec<f32>, ReasonError> {
        let mut cache = self
            .tag_vectors
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if let Some(v) = cache.get(text) {
            return Ok(v.clone());
        }
        let v = self
            .embedder
            .embed(text)
            .map_err(|e| ReasonError::Invalid(format!("cannot embed {text:?}: {e}")))?;
        cache.insert(text.to_owned(), v.clone());
        Ok(v)
    }
}

impl Reasoner for OfflineReasoner {
    fn name(&self) -> String {
        "offline".to_owned()
    }

    fn decompose(&self, task: &str) -> Result<Answer<Vec<String>>, ReasonError> {
        let parts = decompose(task);
        if parts.is_empty() {
            return Err(ReasonError::Invalid(format!("no sub-task in {task:?}")));
        }
        Ok(Answer::free(parts))
    }

    /// The elements the sub-task's main clause asks for, as the paper's decomposition
    /// names them ("[bathroom, sink]"): its categories, rooms, the categories of the
    /// graph that afford its actions, "affords …" and its floors — the words of the
    /// feature texts — or the sub-task itself when it names none.
    fn retrieval_query(&self, subtask: &str, graph: &SceneGraph) -> String {
        let main = Goal::read(subtask, graph).main;
        if main.is_empty() {
            return subtask.to_owned();
        }
        let mut query = main.tags.clone();
        query.extend(
            main.rooms
                .iter()
                .filter_map(|r| graph.node(r))
                .map(|r| r.tag.clone()),
        );
        // The categories that afford the action, as a reader who knows the house would
        // think of them ("put on the match" → television).
        for object in graph.objects() {
            let affords = object
                .affordances
                .iter()
                .any(|a| main.affordances.contains(a));
            if affords && !query.contains(&object.tag) {
                query.push(object.tag.clone());
            }
        }
        if !main.affordances.is_empty() {
            query.push(format!("affords {}", main.affordances.join(", ")));
        }
        query.extend(main.floors.iter().map(|f| format!("on {f}")));
        query.join(", ")
    }

    fn select(&self, q: &SelectQuestion<'_>) -> Result<Answer<Vec<String>>, ReasonError> {
        let goal = Goal::read(q.subtask, q.graph);
        if goal.is_empty() {
            // Nothing the graph knows is named: no candidate is chosen by a guess.
            return Ok(Answer::free(Vec::new()));
        }
        let scored: Vec<(u16, &Candidate)> = q
            .candidates
            .iter()
            .filter_map(|c| {
                let node = q.graph.node(&c.id)?;
                goal.score(q.graph, node).map(|s| (s, c))
            })
            .collect();
        let best = scored.iter().map(|(s, _)| *s).max();
        let selected = scored
            .iter()
            .filter(|(s, _)| Some(*s) == best)
            .take(MAX_SELECTED)
            .map(|(_, c)| c.id.clone())
            .collect();
        Ok(Answer::free(selected))
    }

    fn plan(&self, q: &PlanQuestion<'_>) -> Result<Answer<PlanAnswer>, ReasonError> {
        let shown: Vec<&Node> = shown_targets(q.graph, q.view);
        let Some(mut here) = q
            .start_room
            .map(str::to_owned)
            .or_else(|| q.graph.rooms().next().map(|r| r.id.clone()))
        else {
            return Ok(Answer::free(PlanAnswer::NotPlannable(
                "the graph has no room".into(),
            )));
        };
        let mut visit = Vec::new();
        for part in decompose(q.goal) {
            let goal = Goal::read(&part, q.graph);
            if goal.is_empty() {
                return Ok(not_plannable(format!(
                    "{part:?} names nothing the graph has"
                )));
            }
            let (id, room) = match self.best_target(q.graph, &shown, &goal, &here) {
                Ok(found) => found,
                Err(why) => return Ok(not_plannable(format!("{part}: {why}"))),
            };
            if room != id {
                visit.push(room.clone());
            }
            visit.push(id);
            here = room;
        }
        Ok(Answer::free(PlanAnswer::Visit(visit)))
    }

    fn explore(&self, q: &ExploreQuestion<'_>) -> Result<Answer<Explore>, ReasonError> {
        let parts = decompose(q.task);
        let goals: Vec<Goal> = parts.iter().map(|p| Goal::read(p, q.graph)).collect();
        let shown = shown_targets(q.graph, q.view);
        let expanded: Vec<&Node> = q
            .graph
            .rooms()
            .filter(|r| {
                q.graph
                    .room_objects(&r.id)
                    .is_ok_and(|objs| objs.iter().any(|o| q.view.contains(&o.id)))
            })
            .collect();
        let serves = |node: &Node| goals.iter().any(|g| g.score(q.graph, node).is_some());
        for room in &expanded {
            let objects = q.graph.room_objects(&room.id).unwrap_or_default();
            if !objects.iter().any(|o| serves(o)) {
                return Ok(Answer::free(Explore::Contract(room.id.clone())));
            }
        }
        let here = q.start_room.unwrap_or_default();
        let explored = |room: &str| q.memory.contains(&expanded_note(room));
        for (part, goal) in parts.iter().zip(&goals) {
            let served = !goal.is_empty() && self.best_target(q.graph, &shown, goal, here).is_ok();
            if served || goal.is_empty() {
                continue;
            }
            if let Some(room) = self.room_to_expand(q.graph, part, &goal.main, &explored)? {
                return Ok(Answer::free(Explore::Expand(room)));
            }
        }
        Ok(Answer::free(Explore::Done))
    }
}

fn not_plannable(why: String) -> Answer<PlanAnswer> {
    Answer::free(PlanAnswer::NotPlannable(why))
}

/// The rooms and objects a view shows, in text order.
fn shown_targets<'g>(graph: &'g SceneGraph, view: &GraphView) -> Vec<&'g Node> {
    view.nodes(graph)
        .into_iter()
        .filter(|n| matches!(graph.kind(&n.id), Some(NodeKind::Room | NodeKind::Object)))
        .collect()
}

/// The room the robot must be in to reach node `id` (itself for a room).
fn room_of(graph: &SceneGraph, id: &str) -> Option<String> {
    match graph.kind(id)? {
        NodeKind::Room => Some(id.to_owned()),
        NodeKind::Object => graph.object_room(id).ok().map(|r| r.id.clone()),
        _ => None,
    }
}

/// How well `node` serves `intent`: [`TAG_MATCH`] for an object of a named category
/// (when categories are named, only those serve), plus one per named action it affords
/// (two for the first one said); objects only within the named rooms and floors, when
/// those are named; a named room 1, only when the goal names no category or action.
fn score(graph: &SceneGraph, intent: &SearchIntent, node: &Node) -> Score {
    let wants_object = !intent.tags.is_empty() || !intent.affordances.is_empty();
    match graph.kind(&node.id)? {
        NodeKind::Object if wants_object => {
            let room = graph.object_room(&node.id).ok()?;
            if !intent.rooms.is_empty() && !intent.rooms.contains(&room.id) {
                return None;
            }
            let floor = graph.room_floor(&room.id).ok()?;
            if !intent.floors.is_empty() && !intent.floors.contains(&floor.id) {
                return None;
            }
            // The first affordance the goal says is its action ("boil water"): it counts double.
            let afforded: u16 = intent
                .affordances
                .iter()
                .enumerate()
                .filter(|(_, a)| node.affordances.contains(a))
                .map(|(i, _)| if i == 0 { 2 } else { 1 })
                .sum();
            // A goal that names categories wants one of them ("find the shelf").
            match (intent.tags.is_empty(), intent.tags.contains(&node.tag)) {
                (false, false) => None,
                (false, true) => Some(TAG_MATCH + afforded),
                (true, _) => Some(afforded).filter(|&s| s > 0),
            }
        }
        NodeKind::Room if !wants_object && intent.rooms.contains(&node.id) => Some(1),
        _ => None,
    }
}

/// What the intent asks for, in words.
fn describe(intent: &SearchIntent) -> String {
    let mut parts = Vec::new();
    if !intent.tags.is_empty() {
        parts.push(format!("is a {}", intent.tags.join(" or ")));
    }
    if !intent.affordances.is_empty() {
        parts.push(format!("affords {}", intent.affordances.join(" or ")));
    }
    if !intent.rooms.is_empty() {
        parts.push(format!("is in {}", intent.rooms.join(" or ")));
    }
    parts.join(" and ")
}
