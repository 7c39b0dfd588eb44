//! The replanning engine behind the service: the long-term scene graph, its retrieval
//! index, the reasoner, and one request at a time through them.
//!
//! A request first folds its feedback into the long-term graph — all of it or none: a
//! request naming an unknown node changes nothing — drops removed nodes from the
//! retrieval index, then plans with GCOT or SayPlan from the room of the robot's pose.
//! The nodes whose feature text the feedback changed (a room with a blocked door, the
//! neighbours of a removed object) are re-embedded on a thread of their own once the
//! request is answered, so a replan costs no embedding time (≈ 12 ms a text with
//! MiniLM); the next request waits for that refresh, so every later plan sees a fully
//! current index and results do not depend on timing. Sessions remember what their earlier requests learnt (the feedback lines), so a
//! replan starts with that context. Requests are serialised on the graph's lock: each
//! plans against one consistent graph.
//!
//! With a state file ([`Engine::keep_state`]) every change feedback makes to the graph is
//! appended to it, synced, before the change is made and the request planned; at start the
//! file's updates are replayed onto the graph in order (see [`crate::state`]).

use std::collections::{BTreeSet, VecDeque};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};
use std::thread::JoinHandle;
use std::time::Instant;

use serp_embed::TextEmbedder;
use serp_gcot_api::{
    ApiError, ErrorCode, Feedback, Health, Method, PlanRequest, PlanResponse, Point, TokenFigures,
};

use crate::error::GraphError;
use crate::gcot::{DEFAULT_TOP_K, Gcot};
use crate::graph::{EdgeState, SceneGraph};
use crate::plan::{distance, plan_text, room_at};
use crate::planner::{Limits, PlanFailure, Planned, Scene};
use crate::query_cache::QueryCache;
use crate::reason::Reasoner;
use crate::retrieve::{RetrievalIndex, RetrieveError};
use crate::sayplan::SayPlan;
use crate::state::{Change, StateFile, Update};
use crate::tokens::TokenCounter;
use crate::view::GraphView;

/// Texts whose embeddings the engine remembers (sub-task queries, feature texts).
pub const QUERY_CACHE: usize = 1024;

/// Most sessions remembered; the oldest is forgotten first.
pub const MAX_SESSIONS: usize = 64;
/// Most context lines a session keeps (the newest).
pub const MAX_SESSION_NOTES: usize = 16;

/// How the engine plans.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineSettings {
    /// Iterations, time and robot width of each request.
    pub limits: Limits,
    /// GCOT's candidates per sub-task on the first attempt.
    pub top_k: usize,
    /// A `stuck_at` report blocks the nearest passage within this many metres.
    pub stuck_radius: f64,
}

impl Default for EngineSettings {
    /// [`Limits::default`], [`DEFAULT_TOP_K`], 1.5 m.
    fn default() -> Self {
        Self {
            limits: Limits::default(),
            top_k: DEFAULT_TOP_K,
            stuck_radius: 1.5,
        }
    }
}

/// The long-term graph and what is derived from it.
struct State {
    graph: SceneGraph,
    index: RetrievalIndex,
    full_tokens: usize,
    /// Objects removed by feedback, so a repeated report is not an error.
    removed: BTreeSet<String>,
    sessions: VecDeque<(String, Vec<String>)>,
    /// Where the graph's updates are kept, if anywhere.
    state_file: Option<StateFile>,
}

/// What [`Engine::keep_state`] replayed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Replayed {
    /// Updates made to the graph.
    pub applied: usize,
    /// Updates that no longer fit the graph (an unknown node), skipped with a warning.
    pub skipped: usize,
}

/// The engine (module docs).
pub struct Engine {
    state: Arc<Mutex<State>>,
    /// The re-embedding started by the last request with feedback, if any.
    refresh: Mutex<Option<JoinHandle<()>>>,
    embedder: Arc<dyn TextEmbedder>,
    reasoner: Arc<dyn Reasoner>,
    counter: TokenCounter,
    settings: EngineSettings,
    /// The scene's name, for health (fixed).
    scene: String,
    /// Rooms and objects in the graph now, for health without waiting for a plan.
    nodes: AtomicU64,
}

impl Engine {
    /// An engine over `graph`, embedding its node features with `embedder` now.
    pub fn new(
        graph: SceneGraph,
        embedder: Arc<dyn TextEmbedder>,
        reasoner: Arc<dyn Reasoner>,
        counter: TokenCounter,
        settings: EngineSettings,
    ) -> Result<Self, RetrieveError> {
        let index = RetrievalIndex::build(&graph, embedder.as_ref())?;
        Ok(Self::with_index(
            graph, index, embedder, reasoner, counter, settings,
        ))
    }

    /// An engine over `graph` whose node features `index` already holds, embedded with
    /// `embedder` (the bench builds one index per house and an engine per episode). The
    /// engine embeds through a [`QueryCache`] of [`QUERY_CACHE`] texts.
    pub fn with_index(
        graph: SceneGraph,
        index: RetrievalIndex,
        embedder: Arc<dyn TextEmbedder>,
        reasoner: Arc<dyn Reasoner>,
        counter: TokenCounter,
        settings: EngineSettings,
    ) -> Self {
        let embedder: Arc<dyn TextEmbedder> = Arc::new(QueryCache::new(embedder, QUERY_CACHE));
        let full_tokens = counter.view_tokens(&graph, &GraphView::full(&graph));
        let scene = graph.scene().to_owned();
        let nodes = AtomicU64::new(node_count(&graph));
        Self {
            refresh: Mutex::new(None),
            state: Arc::new(Mutex::new(State {
                graph,
                index,
                full_tokens,
                removed: BTreeSet::new(),
                sessions: VecDeque::new(),
                state_file: None,
            })),
            embedder,
            reasoner,
            counter,
            settings,
            scene,
            nodes,
        }
    }

    /// Replays `kept` (the updates read from `file`) onto the graph in order, then keeps
    /// every later change in `file`; call it before serving. An update that no longer fits
    /// the graph (it names a node or passage the graph does not have) is skipped with a
    /// warning naming it. Logs how many were replayed.
    ///
    /// Errors: re-embedding the feature texts the replay changed failed; the engine then
    /// holds the replayed graph with its old vectors and keeps nothing: do not serve it.
    pub fn keep_state(&self, file: StateFile, kept: &[Update]) -> Result<Replayed, RetrieveError> {
        let mut guard = self.lock();
        let state = &mut *guard;
        let mut replayed = Replayed {
            applied: 0,
            skipped: 0,
        };
        for (i, update) in kept.iter().enumerate() {
            match fold(&mut state.graph, &mut state.removed, &update.change) {
                Ok(_) => replayed.applied += 1,
                Err(e) => {
                    replayed.skipped += 1;
                    tracing::warn!(
                        file = %file.path().display(),
                        update = i,
                        "GCOT state: update {i} `{update}` no longer fits the graph ({e}); skipped"
                    );
                }
            }
        }
        if replayed.applied > 0 {
            self.graph_changed(state);
            state.index.refresh(&state.graph, self.embedder.as_ref())?;
        }
        tracing::info!(
            file = %file.path().display(),
            replayed = replayed.applied,
            skipped = replayed.skipped,
            "GCOT state: replayed {} of {} kept updates onto the graph",
            replayed.applied,
            kept.len()
        );
        state.state_file = Some(file);
        Ok(replayed)
    }

    /// A copy of the long-term graph as it is now.
    pub fn graph(&self) -> SceneGraph {
        self.lock().graph.clone()
    }

    /// What `GET /healthz` reports; answers at once, even while a plan holds the graph.
    pub fn health(&self) -> Health {
        Health {
            status: "ok".to_owned(),
            scene: self.scene.clone(),
            nodes: self.nodes.load(Ordering::Relaxed),
            embedder: self.embedder.name().to_owned(),
            reasoner: self.reasoner.name(),
        }
    }

    /// Applies the request's feedback and plans its task.
    pub fn plan(&self, request: PlanRequest) -> Result<PlanResponse, ApiError> {
        let started = Instant::now();
        if request.task.trim().is_empty() {
            return Err(ApiError::new(ErrorCode::BadRequest, "task: empty"));
        }
        self.await_refresh();
        let mut state = self.lock();
        let updates =
            self.apply_feedback(&mut state, &request.feedback, request.session.as_deref())?;
        if !updates.is_empty() {
            self.start_refresh();
        }
        let notes = remember(&mut state.sessions, request.session.as_deref(), &updates);
        let start = request
            .pose
            .and_then(|p| room_at(&state.graph, p.position))
            .or_else(|| state.graph.rooms().next().map(|r| r.id.clone()))
            .ok_or_else(|| ApiError::new(ErrorCode::NotPlannable, "the graph has no room"))?;
        let scene = Scene {
            graph: &state.graph,
            index: &state.index,
            embedder: self.embedder.as_ref(),
            counter: &self.counter,
            full_tokens: state.full_tokens,
        };
        let planned = self
            .run(scene, request.method, &request.task, &start, &notes)
            .map_err(failure)?;
        Ok(self.response(&state.graph, request, planned, updates, started))
    }

    fn run(
        &self,
        scene: Scene<'_>,
        method: Method,
        task: &str,
        start: &str,
        notes: &[String],
    ) -> Result<Planned, PlanFailure> {
        let reasoner = self.reasoner.as_ref();
        let limits = self.settings.limits;
        match method {
            Method::Gcot => Gcot {
                scene,
                reasoner,
                limits,
                top_k: self.settings.top_k,
            }
            .plan(task, start, notes),
            Method::Sayplan => SayPlan {
                scene,
                reasoner,
                limits,
            }
            .plan(task, start, notes),
        }
    }

    /// Folds `feedback` into the graph, all or nothing; returns a line per report. The
    /// changes are kept in the state file, if there is one, before they are made.
    fn apply_feedback(
        &self,
        state: &mut State,
        feedback: &[Feedback],
        session: Option<&str>,
    ) -> Result<Vec<String>, ApiError> {
        if feedback.is_empty() {
            return Ok(Vec::new());
        }
        let mut graph = state.graph.clone();
        let mut removed = state.removed.clone();
        let mut lines = Vec::new();
        let mut updates = Vec::new();
        for (i, f) in feedback.iter().enumerate() {
            let (line, change) = self.apply_one(&mut graph, &mut removed, f).map_err(|why| {
                ApiError::new(ErrorCode::UnknownNode, format!("feedback[{i}]: {why}"))
            })?;
            lines.push(line);
            updates.extend(change.map(|c| Update::now(session, c)));
        }
        if let Some(file) = state.state_file.as_mut()
            && !updates.is_empty()
        {
            file.append(&updates).map_err(|e| {
                tracing::error!(error = %e, "GCOT state: the feedback could not be kept");
                ApiError::new(
                    ErrorCode::Internal,
                    format!("the feedback was not applied: keeping it failed: {e}"),
                )
            })?;
        }
        state.graph = graph;
        state.removed = removed;
        self.graph_changed(state);
        Ok(lines)
    }

    /// Brings what is derived from the graph up to date with it, at once: drops removed
    /// nodes from the index, recounts the full graph's tokens and the nodes.
    fn graph_changed(&self, state: &mut State) {
        state.index.retain(&state.graph);
        state.full_tokens = self
            .counter
            .view_tokens(&state.graph, &GraphView::full(&state.graph));
        self.nodes
            .store(node_count(&state.graph), Ordering::Relaxed);
    }

    /// Applies one report; returns its line and the change it made, if any.
    fn apply_one(
        &self,
        graph: &mut SceneGraph,
        removed: &mut BTreeSet<String>,
        feedback: &Feedback,
    ) -> Result<(String, Option<Change>), GraphError> {
        let change = match feedback {
            Feedback::ObjectMissing { id } if removed.contains(id) => {
                return Ok((format!("{id} was already removed"), None));
            }
            Feedback::ObjectMissing { id } => Change::ObjectRemoved { id: id.clone() },
            Feedback::PassageBlocked { from, to } => Change::PassageBlocked {
                from: from.clone(),
                to: to.clone(),
                stuck_at: None,
            },
            Feedback::StuckAt { position } => match self.nearest_open(graph, *position) {
                Some((from, to)) => Change::PassageBlocked {
                    from,
                    to,
                    stuck_at: Some(*position),
                },
                None => {
                    let line = format!(
                        "stuck at {}, no open passage within {:.1} m: graph unchanged",
                        place(*position),
                        self.settings.stuck_radius
                    );
                    return Ok((line, None));
                }
            },
        };
        let line = fold(graph, removed, &change)?;
        Ok((line, Some(change)))
    }

    /// The open passage nearest `at` within the stuck radius, if any.
    fn nearest_open(&self, graph: &SceneGraph, at: Point) -> Option<(String, String)> {
        graph
            .edges()
            .iter()
            .filter(|e| e.state == EdgeState::Open)
            .map(|e| (distance(e.position, at), e))
            .filter(|(d, _)| *d <= self.settings.stuck_radius)
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, e)| (e.from.clone(), e.to.clone()))
    }

    fn response(
        &self,
        graph: &SceneGraph,
        request: PlanRequest,
        planned: Planned,
        updates: Vec<String>,
        started: Instant,
    ) -> PlanResponse {
        let rgtr = planned.rgtr;
        PlanResponse {
            session: request.session,
            method: request.method,
            reasoner: self.reasoner.name(),
            subtasks: planned.subtasks,
            plan_text: plan_text(&planned.steps),
            plan: planned.steps,
            graph_ids: planned.view.ids().map(str::to_owned).collect(),
            graph_text: planned.view.render(graph),
            graph_updates: updates,
            tokens: TokenFigures {
                encoding: self.counter.encoding().name().to_owned(),
                graph_tokens: rgtr.sent() as u64,
                full_graph_tokens: rgtr.full() as u64,
                calls: rgtr.calls() as u64,
                rgtr: rgtr.ratio().unwrap_or(0.0),
                prompt_tokens: planned.usage.prompt_tokens,
                completion_tokens: planned.usage.completion_tokens,
            },
            iterations: planned.iterations,
            selected: planned.selected,
            latency_ms: started.elapsed().as_secs_f64() * 1e3,
        }
    }

    /// Re-embeds the changed feature texts on a thread of its own; it takes the graph's
    /// lock once the current request lets go of it.
    fn start_refresh(&self) {
        let state = Arc::clone(&self.state);
        let embedder = Arc::clone(&self.embedder);
        let handle = std::thread::spawn(move || {
            let mut state = state.lock().unwrap_or_else(PoisonError::into_inner);
            let state = &mut *state;
            if let Err(e) = state.index.refresh(&state.graph, embedder.as_ref()) {
                // The index keeps its vectors; the next feedback tries again.
                tracing::warn!(error = %e, "re-embedding after feedback failed");
            }
        });
        *self.refresh.lock().unwrap_or_else(PoisonError::into_inner) = Some(handle);
    }

    /// Waits for the last request's re-embedding, if it is still running (the next
    /// request does so itself; a bench calls it so that one engine's refresh never runs
    /// during another's request).
    pub fn await_refresh(&self) {
        let pending = self
            .refresh
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take();
        if let Some(handle) = pending
            && handle.join().is_err()
        {
            tracing::warn!("the re-embedding thread panicked; the index keeps its vectors");
        }
    }

    fn lock(&self) -> MutexGuard<'_, State> {
        // A panic mid-request leaves the graph as the last complete request left it:
        // feedback is applied to a copy and swapped in whole.
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Makes `change` to `graph` (noting a removed object in `removed`); returns the line that
/// says what changed. The one way feedback and a replay change the graph.
fn fold(
    graph: &mut SceneGraph,
    removed: &mut BTreeSet<String>,
    change: &Change,
) -> Result<String, GraphError> {
    match change {
        Change::ObjectRemoved { id } => {
            let object = graph.remove_object(id)?;
            removed.insert(id.clone());
            Ok(format!(
                "{id}[{}] is gone from where it was recorded: removed",
                object.tag
            ))
        }
        Change::PassageBlocked { from, to, stuck_at } => {
            graph.set_edge_state(from, to, EdgeState::Blocked)?;
            Ok(match (stuck_at, graph.edge(from, to)) {
                (Some(at), Some(edge)) => format!(
                    "stuck at {}, {:.1} m from passage {from}~{to}: blocked",
                    place(*at),
                    distance(edge.position, *at)
                ),
                _ => format!("passage {from}~{to} is blocked"),
            })
        }
    }
}

/// A position as feedback lines show it, metres: `(1.0, 2.0, 0.0)`.
fn place(at: Point) -> String {
    format!("({:.1}, {:.1}, {:.1})", at[0], at[1], at[2])
}

/// Rooms and objects of `graph`.
fn node_count(graph: &SceneGraph) -> u64 {
    (graph.rooms().count() + graph.objects().count()) as u64
}

/// Adds `updates` to session `id`'s context and returns that context (just `updates`
/// without a session).
fn remember(
    sessions: &mut VecDeque<(String, Vec<String>)>,
    id: Option<&str>,
    updates: &[String],
) -> Vec<String> {
    let Some(id) = id else {
        return updates.to_vec();
    };
    let at = match sessions.iter().position(|(s, _)| s == id) {
        Some(at) => at,
        None => {
            if sessions.len() == MAX_SESSIONS {
                sessions.pop_front();
            }
            sessions.push_back((id.to_owned(), Vec::new()));
            sessions.len() - 1
        }
    };
    let notes = &mut sessions[at].1;
    notes.extend(updates.iter().cloned());
    let excess = notes.len().saturating_sub(MAX_SESSION_NOTES);
    notes.drain(..excess);
    notes.clone()
}

/// The API error of a planning failure.
fn failure(f: PlanFailure) -> ApiError {
    let code = match f {
        PlanFailure::NotPlannable(_) => ErrorCode::NotPlannable,
        PlanFailure::Model(_) => ErrorCode::ModelError,
        PlanFailure::Timeout(_) => ErrorCode::Timeout,
    };
    ApiError::new(code, f.to_string())
}

impl crate::service::PlanHandler for Engine {
    fn plan(&self, request: PlanRequest) -> Result<PlanResponse, ApiError> {
        Engine::plan(self, request)
    }

    fn health(&self) -> Health {
        Engine::health(self)
    }
}
