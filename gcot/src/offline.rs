//! The offline reasoner: every planning question answered deterministically from the
//! graph and the embeddings, with no language model.
//!
//! It is the service's default and the bench's reference, so that plans, token figures
//! and success rates are reproducible on any machine. It reads a goal with its main
//! clause and its reason apart ("sit down because you are tired" wants a seat; the reason
//! only speaks when the main clause says nothing), and finds what serves it by one of
//! four rules, which every selection names:
//!
//! - **named**: the goal names a category in any of its names ([`search_intent`]:
//!   `snake_case` split, plurals, household synonyms — "the fridge" finds
//!   `refrigerator`): the objects of those categories, in the rooms and floors it names;
//! - **afforded**: the graph records affordances and the goal says one ("wash" where
//!   sinks afford `wash`): the objects affording it — annotated graphs are read by their
//!   own vocabulary whatever the embedder;
//! - **room**: it names a room and asks for nothing in it: that room;
//! - **meaning**: it names no category but says what it wants ("I want to play some
//!   sports"): the categories [`crate::meaning`] accepts by embedding similarity (within
//!   the rooms it names). When the rule accepts none, nothing serves the goal and it is
//!   not plannable: the offline reasoner does not guess.
//!
//! Its answers:
//!
//! - **decompose**: [`decompose`]'s split on sequence words;
//! - **select**: the candidates that serve the sub-task;
//! - **plan**: per goal of the question, the serving node of the shown graph with the
//!   shortest open route from where the robot is (a room, then the object in it), or
//!   "not plannable" saying what is missing or blocked;
//! - **explore** (SayPlan): contract an expanded room that serves no goal, else expand
//!   the room most likely to serve the first goal not yet served — a room the goal
//!   names, else the unexplored room whose category is most similar to the goal and
//!   what serves it (cosine of embeddings) — else done.
//!
//! Only what a question shows is used for its answer, except passages, which routes
//! always see in full (routes are computed, not reasoned), and the graph's vocabulary of
//! labels, which the meaning rule ranks against.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, PoisonError};

use serp_embed::{TextEmbedder, cosine};

use crate::decompose::{clauses, decompose};
use crate::graph::{Node, NodeKind, SceneGraph};
use crate::intent::{SearchIntent, object_tags, search_intent, words_of};
use crate::meaning::{MeaningRule, Ranked, accept, category_text, rank};
use crate::reason::{
    Answer, Explore, ExploreQuestion, PlanAnswer, PlanQuestion, ReasonError, Reasoner,
    SelectQuestion,
};
use crate::view::GraphView;
use crate::vocabulary::label_words;

/// The memory line SayPlan records when it expands `room` (the offline reasoner reads it
/// back to know which rooms were explored).
pub fn expanded_note(room: &str) -> String {
    format!("expanded {room}")
}

/// The deterministic reasoner (module docs).
pub struct OfflineReasoner {
    embedder: Arc<dyn TextEmbedder>,
    robot_width: Option<f64>,
    rule: MeaningRule,
    /// Embeddings by text (goals, category and room texts): the same few are asked about
    /// often. Emptied when it holds [`VECTOR_CACHE`] texts, so memory stays bounded.
    vectors: Mutex<HashMap<String, Vec<f32>>>,
}

/// Most texts whose embeddings are kept.
const VECTOR_CACHE: usize = 4096;

/// Most candidates one selection keeps (the most similar of the serving ones): an
/// answerer names the few it would use, not every match.
pub const MAX_SELECTED: usize = 2;

/// What serves a goal, and by which rule.
#[derive(Debug, Clone)]
enum Serves {
    /// The objects of the categories the goal names.
    Named,
    /// The objects the graph records as affording this action, which the goal says
    /// ("wash" in "wash your hands" where sinks afford `wash`).
    Afforded(String),
    /// The rooms it names.
    Room,
    /// The categories of the meaning rule.
    Meaning(Vec<Ranked>),
    /// Nothing: the goal names nothing of the graph and the meaning rule accepted no
    /// category; the closest one, for the reason.
    Nothing(Option<Ranked>),
}

/// A goal as the offline reasoner reads it: what it names, and what serves it.
struct Goal {
    intent: SearchIntent,
    serves: Serves,
}

impl Goal {
    /// Whether nothing serves the goal.
    fn is_empty(&self) -> bool {
        matches!(self.serves, Serves::Nothing(_))
    }

    /// Whether `node` serves the goal.
    fn serves(&self, graph: &SceneGraph, node: &Node) -> bool {
        let intent = &self.intent;
        match (graph.kind(&node.id), &self.serves) {
            (Some(NodeKind::Room), Serves::Room) => intent.rooms.contains(&node.id),
            (Some(NodeKind::Object), Serves::Named) => {
                intent.tags.contains(&node.tag) && within(graph, intent, node)
            }
            (Some(NodeKind::Object), Serves::Afforded(action)) => {
                node.affordances.contains(action) && within(graph, intent, node)
            }
            (Some(NodeKind::Object), Serves::Meaning(accepted)) => {
                accepted.iter().any(|r| r.tag == node.tag) && within(graph, intent, node)
            }
            _ => false,
        }
    }

    /// Which rule makes `node` serve the goal, for the response.
    fn rule(&self, node: &Node) -> String {
        match &self.serves {
            Serves::Named => format!("named: \"{}\"", label_words(&node.tag)),
            Serves::Room => format!("named room: \"{}\"", label_words(&node.tag)),
            Serves::Afforded(action) => format!("afforded: \"{action}\""),
            Serves::Meaning(accepted) => accepted
                .iter()
                .find(|r| r.tag == node.tag)
                .map_or_else(|| "meaning".to_owned(), Ranked::rule_text),
            Serves::Nothing(_) => "none".to_owned(),
        }
    }

    /// What the goal asks for, in words, for a "not plannable" reason.
    fn describe(&self) -> String {
        let intent = &self.intent;
        let what = match &self.serves {
            Serves::Named => format!("is a {}", words_list(&intent.tags)),
            Serves::Room => format!("is {}", intent.rooms.join(" or ")),
            Serves::Afforded(action) => format!("affords {action}"),
            Serves::Meaning(accepted) => {
                let tags: Vec<String> = accepted.iter().map(|r| r.tag.clone()).collect();
                format!("serves it (a {})", words_list(&tags))
            }
            Serves::Nothing(_) => "serves it".to_owned(),
        };
        match (&self.serves, intent.rooms.is_empty()) {
            (Serves::Room, _) | (_, true) => what,
            (_, false) => format!("{what} in {}", intent.rooms.join(" or ")),
        }
    }
}

/// The first of `words` that says an affordance the graph records ("washing"
/// says `wash`), if any: the graph's own vocabulary, so annotated graphs are read by it
/// whatever the embedder.
fn said_affordance(words: &[String], graph: &SceneGraph) -> Option<String> {
    let mut vocabulary: Vec<&str> = Vec::new();
    for node in graph.rooms().chain(graph.objects()) {
        for a in &node.affordances {
            if !vocabulary.contains(&a.as_str()) {
                vocabulary.push(a);
            }
        }
    }
    words.iter().find_map(|word| {
        vocabulary
            .iter()
            .find(|a| inflects(word, a))
            .map(|a| (*a).to_owned())
    })
}

/// Whether `word` is `base` or an inflection of it ("-s", "-es", "-ed", "-d", "-ing").
fn inflects(word: &str, base: &str) -> bool {
    let Some(rest) = word.strip_prefix(base) else {
        return base
            .strip_suffix('e')
            .and_then(|stem| word.strip_prefix(stem))
            .is_some_and(|rest| rest == "ing");
    };
    matches!(rest, "" | "s" | "es" | "ed" | "d" | "ing")
}

/// Whether object `node` lies in the rooms and on the floors `intent` names.
fn within(graph: &SceneGraph, intent: &SearchIntent, node: &Node) -> bool {
    let Ok(room) = graph.object_room(&node.id) else {
        return false;
    };
    let on_floor = || {
        graph
            .room_floor(&room.id)
            .is_ok_and(|f| intent.floors.contains(&f.id))
    };
    (intent.rooms.is_empty() || intent.rooms.contains(&room.id))
        && (intent.floors.is_empty() || on_floor())
}

/// Tags as words, "a or b".
fn words_list(tags: &[String]) -> String {
    let words: Vec<String> = tags.iter().map(|t| label_words(t)).collect();
    words.join(" or ")
}

impl OfflineReasoner {
    /// A reasoner that embeds with `embedder`, accepts meanings by the rule calibrated
    /// for it ([`MeaningRule::for_embedder`]: none for an embedder without a calibration)
    /// and routes through passages at least `robot_width` metres wide (`None`: any).
    pub fn new(embedder: Arc<dyn TextEmbedder>, robot_width: Option<f64>) -> Self {
        let rule = MeaningRule::for_embedder(embedder.name());
        Self::with_rule(embedder, robot_width, rule)
    }

    /// [`OfflineReasoner::new`] with another meaning rule (calibration).
    pub fn with_rule(
        embedder: Arc<dyn TextEmbedder>,
        robot_width: Option<f64>,
        rule: MeaningRule,
    ) -> Self {
        Self {
            embedder,
            robot_width,
            rule,
            vectors: Mutex::new(HashMap::new()),
        }
    }

    /// Reads goal `text` against `graph`.
    fn read(&self, text: &str, graph: &SceneGraph) -> Result<Goal, ReasonError> {
        let (intent, ranking) = self.understand(text, graph)?;
        // The action is said in the main clause, else in the reason ("rest because I
        // lack sleep").
        let (main, reason) = clauses(text);
        let mut said = words_of(&main);
        said.extend(words_of(&reason));
        let action = said_affordance(&said, graph);
        let serves = match (ranking, action) {
            (None, _) if !intent.tags.is_empty() => Serves::Named,
            (_, Some(action)) => Serves::Afforded(action),
            (None, None) if intent.is_room_goal() => Serves::Room,
            (None, None) => Serves::Nothing(None),
            (Some(ranking), None) => {
                let eligible: Vec<&str> = ranking
                    .iter()
                    .filter(|(_, e)| *e)
                    .map(|(r, _)| r.tag.as_str())
                    .collect();
                let ranked: Vec<Ranked> = ranking.iter().map(|(r, _)| r.clone()).collect();
                let accepted = accept(&ranked, |t| eligible.contains(&t), &self.rule);
                match (accepted.is_empty(), intent.rooms.is_empty()) {
                    (false, _) => Serves::Meaning(accepted),
                    // "relax in the living room" with nothing that stands out: the room.
                    (true, false) => Serves::Room,
                    (true, true) => Serves::Nothing(ranked.into_iter().next()),
                }
            }
        };
        Ok(Goal { intent, serves })
    }

    /// What goal `text` names in `graph`, and — when it names no category and asks for
    /// more than a room — the graph's categories ranked by meaning against it, each
    /// marked whether it may serve (has an object in the rooms and floors named).
    #[allow(clippy::type_complexity)]
    pub fn understand(
        &self,
        text: &str,
        graph: &SceneGraph,
    ) -> Result<(SearchIntent, Option<Vec<(Ranked, bool)>>), ReasonError> {
        let (main, reason) = clauses(text);
        let (said, intent) = match search_intent(&main, graph) {
            intent if intent.is_empty() => (reason.clone(), search_intent(&reason, graph)),
            intent => (main, intent),
        };
        if !intent.tags.is_empty() || intent.is_room_goal() || intent.content.is_empty() {
            return Ok((intent, None));
        }
        let ranking = self
            .rank(&said, graph)?
            .into_iter()
            .map(|r| {
                let eligible = graph
                    .objects()
                    .any(|o| o.tag == r.tag && within(graph, &intent, o));
                (r, eligible)
            })
            .collect();
        Ok((intent, Some(ranking)))
    }

    /// The graph's object categories ranked by meaning against `text`.
    fn rank(&self, text: &str, graph: &SceneGraph) -> Result<Vec<Ranked>, ReasonError> {
        let goal = self.vector(text)?;
        let mut cosines = Vec::new();
        for tag in object_tags(graph) {
            let v = self.vector(&category_text(graph, tag))?;
            cosines.push((tag.to_owned(), cosine(&goal, &v)));
        }
        Ok(rank(cosines))
    }

    /// The shown node serving `goal` with the shortest route from `here`, and the room
    /// the robot is in once there; or why there is none.
    fn best_target(
        &self,
        graph: &SceneGraph,
        shown: &[&Node],
        goal: &Goal,
        here: &str,
    ) -> Result<(String, String), String> {
        let serving: Vec<&Node> = shown
            .iter()
            .copied()
            .filter(|n| goal.serves(graph, n))
            .collect();
        if serving.is_empty() {
            return Err(format!(
                "the graph shown has nothing that {}",
                goal.describe()
            ));
        }
        let mut nearest: Option<(f64, String, String)> = None;
        for node in serving {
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
                goal.describe()
            )
        })
    }

    /// The unexplored room to expand for `goal` (text `text`), most promising first.
    fn room_to_expand(
        &self,
        graph: &SceneGraph,
        text: &str,
        goal: &Goal,
        explored: &dyn Fn(&str) -> bool,
    ) -> Result<Option<String>, ReasonError> {
        if let Some(room) = goal.intent.rooms.iter().find(|r| !explored(r)) {
            return Ok(Some(room.clone()));
        }
        let open: Vec<&Node> = graph.rooms().filter(|r| !explored(&r.id)).collect();
        if open.is_empty() {
            return Ok(None);
        }
        // What the goal is about, in the words a room's category would share.
        let mut about = vec![text.to_owned()];
        about.extend(goal.intent.tags.iter().map(|t| label_words(t)));
        if let Serves::Meaning(accepted) = &goal.serves {
            about.extend(accepted.iter().map(|r| label_words(&r.tag)));
        }
        let g = self.vector(about.join(" ").trim())?;
        let mut best: Option<(f32, &Node)> = None;
        for room in open {
            let s = cosine(&g, &self.vector(&label_words(&room.tag))?);
            if best.is_none_or(|(b, _)| s > b) {
                best = Some((s, room));
            }
        }
        Ok(best.map(|(_, r)| r.id.clone()))
    }

    /// The embedding of `text`, cached.
    fn vector(&self, text: &str) -> Result<Vec<f32>, ReasonError> {
        let mut cache = self.vectors.lock().unwrap_or_else(PoisonError::into_inner);
        if let Some(v) = cache.get(text) {
            return Ok(v.clone());
        }
        let v = self
            .embedder
            .embed(text)
            .map_err(|e| ReasonError::Invalid(format!("cannot embed {text:?}: {e}")))?;
        if cache.len() >= VECTOR_CACHE {
            cache.clear();
        }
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

    /// The elements that serve the sub-task, as the paper's decomposition names them
    /// ("[bathroom, sink]"): the serving categories in words, the rooms named and "on"
    /// the floors named — the words of the feature texts — or the sub-task itself when
    /// nothing serves it.
    fn retrieval_query(&self, subtask: &str, graph: &SceneGraph) -> String {
        let Ok(goal) = self.read(subtask, graph) else {
            return subtask.to_owned();
        };
        let mut query: Vec<String> = match &goal.serves {
            Serves::Named => goal.intent.tags.iter().map(|t| label_words(t)).collect(),
            Serves::Meaning(accepted) => accepted.iter().map(|r| label_words(&r.tag)).collect(),
            Serves::Afforded(action) => {
                let mut tags: Vec<String> = Vec::new();
                for object in graph.objects().filter(|o| o.affordances.contains(action)) {
                    let words = label_words(&object.tag);
                    if !tags.contains(&words) {
                        tags.push(words);
                    }
                }
                tags.push(format!("affords {action}"));
                tags
            }
            Serves::Room => Vec::new(),
            Serves::Nothing(_) => return subtask.to_owned(),
        };
        query.extend(
            goal.intent
                .rooms
                .iter()
                .filter_map(|r| graph.node(r))
                .map(|r| label_words(&r.tag)),
        );
        query.extend(goal.intent.floors.iter().map(|f| format!("on {f}")));
        query.join(", ")
    }

    fn select(&self, q: &SelectQuestion<'_>) -> Result<Answer<Vec<String>>, ReasonError> {
        let goal = self.read(q.subtask, q.graph)?;
        let selected = q
            .candidates
            .iter()
            .filter(|c| q.graph.node(&c.id).is_some_and(|n| goal.serves(q.graph, n)))
            .take(MAX_SELECTED)
            .map(|c| c.id.clone())
            .collect();
        Ok(Answer::free(selected))
    }

    fn selection_rule(&self, subtask: &str, id: &str, graph: &SceneGraph) -> Option<String> {
        let goal = self.read(subtask, graph).ok()?;
        graph.node(id).map(|node| goal.rule(node))
    }

    fn unserved(&self, subtask: &str, graph: &SceneGraph) -> Option<String> {
        match self.read(subtask, graph).ok()?.serves {
            Serves::Nothing(closest) => Some(nothing_serves(subtask, closest.as_ref())),
            _ => None,
        }
    }

    fn plan(&self, q: &PlanQuestion<'_>) -> Result<Answer<PlanAnswer>, ReasonError> {
        let shown: Vec<&Node> = shown_targets(q.graph, q.view);
        let Some(mut here) = q
            .start_room
            .map(str::to_owned)
            .or_else(|| q.graph.rooms().next().map(|r| r.id.clone()))
        else {
            return Ok(not_plannable("the graph has no room".into()));
        };
        let mut visit = Vec::new();
        for part in decompose(q.goal) {
            let goal = self.read(&part, q.graph)?;
            if let Serves::Nothing(closest) = &goal.serves {
                return Ok(not_plannable(nothing_serves(&part, closest.as_ref())));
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
        let goals = parts
            .iter()
            .map(|p| self.read(p, q.graph))
            .collect::<Result<Vec<Goal>, _>>()?;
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
        let serves = |node: &Node| goals.iter().any(|g| g.serves(q.graph, node));
        for room in &expanded {
            let objects = q.graph.room_objects(&room.id).unwrap_or_default();
            if !objects.iter().any(|o| serves(o)) {
                return Ok(Answer::free(Explore::Contract(room.id.clone())));
            }
        }
        let here = q.start_room.unwrap_or_default();
        let explored = |room: &str| q.memory.contains(&expanded_note(room));
        for (part, goal) in parts.iter().zip(&goals) {
            if goal.is_empty() || self.best_target(q.graph, &shown, goal, here).is_ok() {
                continue;
            }
            if let Some(room) = self.room_to_expand(q.graph, part, goal, &explored)? {
                return Ok(Answer::free(Explore::Expand(room)));
            }
        }
        Ok(Answer::free(Explore::Done))
    }
}

fn not_plannable(why: String) -> Answer<PlanAnswer> {
    Answer::free(PlanAnswer::NotPlannable(why))
}

/// Why nothing serves goal `part`: what came closest, and that the rule did not accept it.
fn nothing_serves(part: &str, closest: Option<&Ranked>) -> String {
    match closest {
        Some(r) => format!(
            "nothing in the graph serves {part:?} (closest by meaning: {}, below the \
             acceptance rule)",
            r.rule_text().trim_start_matches("meaning: ")
        ),
        None => format!("{part:?} names nothing the graph has"),
    }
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
