//! The task-suite bench: GCOT against SayPlan on every task of every house, with the
//! failures the real world holds in store.
//!
//! An episode plays one task with one method. The engine plans over the recorded graph;
//! the robot then walks the plan in the task's real world ([`Task::truth`]): crossing a
//! passage that is shut there reports `passage_blocked` and stops the robot before it, an
//! object that is gone reports `object_missing` when the robot reaches its place. Either
//! way the engine is asked again, from where the robot stands, with that feedback — up to
//! [`MAX_REPLANS`] times. The episode succeeds when the targets the robot actually
//! reached satisfy the task's accepted groups in order ([`Task::accepts`]). An
//! unservable task succeeds only when the engine refuses it as not plannable.
//!
//! Figures per graph variant (label-only, the headline, and annotated), split (tuned,
//! held-out), method and task kind: success rate, RGTR over all plans (1 − Σ graph
//! tokens sent / Σ full-graph tokens), graph tokens and model calls per plan, and the
//! engine's request latency (median and 95th percentile).

use std::fmt::Write as _;
use std::io::Write as _;
use std::sync::Arc;

use serde::Serialize;
use serp_embed::TextEmbedder;
use serp_gcot_api::{ErrorCode, Feedback, Method, PlanRequest, PlanResponse, Pose, TargetKind};

use crate::engine::{Engine, EngineSettings};
use crate::graph::{EdgeState, SceneGraph};
use crate::reason::Reasoner;
use crate::retrieve::RetrievalIndex;
use crate::suite::{HouseTasks, Split, Task, TaskKind, Variant};
use crate::tokens::TokenCounter;

/// Most replans of one episode after the real world contradicted the plan.
pub const MAX_REPLANS: usize = 3;

/// One task played with one method.
#[derive(Debug, Clone, Serialize)]
pub struct Episode {
    /// The house's scene name.
    pub house: String,
    /// Task id.
    pub task: String,
    /// Which form of the house was planned over.
    pub variant: Variant,
    /// Tuned or held out.
    pub split: Split,
    /// Searching, planning or unservable.
    pub kind: TaskKind,
    /// GCOT or SayPlan.
    pub method: Method,
    /// Whether the reached targets satisfy the task.
    pub success: bool,
    /// Plans asked for (1 + replans).
    pub requests: usize,
    /// Feedback the real world gave.
    pub feedback: Vec<Feedback>,
    /// The targets reached, in order.
    pub reached: Vec<String>,
    /// Graph tokens sent, summed over the plans.
    pub graph_tokens: u64,
    /// Full-graph tokens, summed over the plans.
    pub full_graph_tokens: u64,
    /// Model calls, summed over the plans.
    pub calls: u64,
    /// Engine latency of each request, milliseconds.
    pub latency_ms: Vec<f64>,
    /// Why the episode ended without success, if it did.
    pub error: Option<String>,
}

/// Summary of a set of episodes.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    /// The houses' form.
    pub variant: Variant,
    /// Tuned or held out.
    pub split: Split,
    /// GCOT or SayPlan.
    pub method: Method,
    /// Searching, planning or unservable.
    pub kind: TaskKind,
    /// Episodes.
    pub episodes: usize,
    /// Successful episodes / episodes (for unservable tasks: refused / episodes).
    pub success_rate: f64,
    /// 1 − Σ graph tokens / Σ full-graph tokens over all plans.
    pub rgtr: f64,
    /// Graph tokens per plan, mean.
    pub graph_tokens_per_plan: f64,
    /// Model calls per plan, mean.
    pub calls_per_plan: f64,
    /// Plans per episode, mean.
    pub requests_per_episode: f64,
    /// Median request latency, milliseconds.
    pub latency_p50_ms: f64,
    /// 95th-percentile request latency, milliseconds.
    pub latency_p95_ms: f64,
}

/// One house's figures for one method, over all its tasks.
#[derive(Debug, Clone, Serialize)]
pub struct HouseRow {
    /// The house's scene name.
    pub house: String,
    /// The house's form.
    pub variant: Variant,
    /// GCOT or SayPlan.
    pub method: Method,
    /// Successful episodes / episodes.
    pub success_rate: f64,
    /// 1 − Σ graph tokens / Σ full-graph tokens.
    pub rgtr: f64,
    /// Full-graph tokens of the house: the mean reference of its first task's plans.
    pub full_graph_tokens: u64,
    /// 95th-percentile request latency, milliseconds.
    pub latency_p95_ms: f64,
}

/// Per house, variant and method, in the order houses were run.
pub fn by_house(episodes: &[Episode], methods: &[Method]) -> Vec<HouseRow> {
    let mut houses: Vec<(&str, Variant)> = Vec::new();
    for e in episodes {
        if !houses.contains(&(e.house.as_str(), e.variant)) {
            houses.push((&e.house, e.variant));
        }
    }
    let mut rows = Vec::new();
    for (house, variant) in houses {
        for &method in methods {
            let set: Vec<&Episode> = episodes
                .iter()
                .filter(|e| e.house == house && e.variant == variant && e.method == method)
                .collect();
            let Some(first) = set.first() else { continue };
            let s = summary(first, &set);
            rows.push(HouseRow {
                house: house.to_owned(),
                variant,
                method,
                success_rate: s.success_rate,
                rgtr: s.rgtr,
                full_graph_tokens: first.full_graph_tokens / first.requests.max(1) as u64,
                latency_p95_ms: s.latency_p95_ms,
            });
        }
    }
    rows
}

/// The per-house rows as a markdown table.
pub fn house_markdown(rows: &[HouseRow]) -> String {
    let mut out = String::from(
        "| house | graphs | full graph tokens | method | SR | RGTR | latency p95 |\n|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {:.1} % | {:.1} % | {:.1} ms |",
            r.house,
            r.variant.name(),
            r.full_graph_tokens,
            method_name(r.method),
            100.0 * r.success_rate,
            100.0 * r.rgtr,
            r.latency_p95_ms
        );
    }
    out
}

/// What one bench run needs besides the suite.
pub struct Bench {
    /// Embeds node features and sub-tasks.
    pub embedder: Arc<dyn TextEmbedder>,
    /// Answers the planners' questions.
    pub reasoner: Arc<dyn Reasoner>,
    /// Counts graph tokens.
    pub counter: TokenCounter,
    /// The engine's limits.
    pub settings: EngineSettings,
    /// Methods to compare.
    pub methods: Vec<Method>,
}

impl Bench {
    /// Plays every task of `house` with every method; `done` is called after each
    /// episode (for a progress bar).
    pub fn run_house(
        &self,
        house: &HouseTasks,
        done: &mut dyn FnMut(&Episode),
    ) -> Result<Vec<Episode>, String> {
        let index = RetrievalIndex::build(&house.graph, self.embedder.as_ref())
            .map_err(|e| format!("{}: {e}", house.graph_file.display()))?;
        let mut episodes = Vec::new();
        for task in &house.tasks {
            for &method in &self.methods {
                let engine = Engine::with_index(
                    house.graph.clone(),
                    index.clone(),
                    self.embedder.clone(),
                    self.reasoner.clone(),
                    self.counter,
                    self.settings,
                );
                let mut episode = play(&engine, &house.graph, task, method)?;
                episode.variant = house.variant;
                engine.await_refresh();
                done(&episode);
                episodes.push(episode);
            }
        }
        Ok(episodes)
    }
}

/// Plays `task` with `method` on `engine`, whose graph starts as `recorded`.
fn play(
    engine: &Engine,
    recorded: &SceneGraph,
    task: &Task,
    method: Method,
) -> Result<Episode, String> {
    let truth = task
        .truth(recorded)
        .map_err(|e| format!("{}: {e}", task.id))?;
    let mut episode = Episode {
        house: recorded.scene().to_owned(),
        task: task.id.clone(),
        variant: Variant::Annotated,
        split: task.split,
        kind: task.kind,
        method,
        success: false,
        requests: 0,
        feedback: Vec::new(),
        reached: Vec::new(),
        graph_tokens: 0,
        full_graph_tokens: 0,
        calls: 0,
        latency_ms: Vec::new(),
        error: None,
    };
    let mut room = task.start_room.clone();
    let mut pending = Vec::new();
    while episode.requests <= MAX_REPLANS {
        let request = PlanRequest {
            task: task.instruction.clone(),
            pose: Some(pose_in(recorded, &room)),
            feedback: std::mem::take(&mut pending),
            session: Some(task.id.clone()),
            method,
        };
        episode.requests += 1;
        let response = match engine.plan(request) {
            Ok(r) => r,
            Err(e) => {
                let refused = e.code == ErrorCode::NotPlannable;
                episode.success = refused && task.kind == TaskKind::Unservable;
                if !episode.success {
                    episode.error = Some(e.to_string());
                }
                return Ok(episode);
            }
        };
        book(&mut episode, &response);
        if task.kind == TaskKind::Unservable {
            episode.error = Some(format!(
                "planned {} for what nothing serves",
                response.plan_text
            ));
            return Ok(episode);
        }
        match walk(
            &engine.graph(),
            &truth,
            &response,
            &mut room,
            &mut episode.reached,
        ) {
            None => {
                let reached: Vec<&str> = episode.reached.iter().map(String::as_str).collect();
                episode.success = task.accepts(&reached);
                if !episode.success {
                    episode.error = Some(format!("plan {} misses the task", response.plan_text));
                }
                return Ok(episode);
            }
            Some(f) => {
                episode.feedback.push(f.clone());
                pending.push(f);
            }
        }
    }
    episode.error = Some(format!("still failing after {MAX_REPLANS} replans"));
    Ok(episode)
}

fn book(episode: &mut Episode, r: &PlanResponse) {
    episode.graph_tokens += r.tokens.graph_tokens;
    episode.full_graph_tokens += r.tokens.full_graph_tokens;
    episode.calls += r.tokens.calls;
    episode.latency_ms.push(r.latency_ms);
}

/// A pose at the centre of `room` (on its floor).
fn pose_in(graph: &SceneGraph, room: &str) -> Pose {
    let mut position = graph.node(room).map_or([0.0; 3], |n| n.position);
    if let Some(n) = graph.node(room) {
        position[2] -= n.size[2] / 2.0;
    }
    Pose { position, yaw: 0.0 }
}

/// Walks the plan in the real world from `room`, recording reached targets; returns
/// the feedback that stopped the robot, or `None` when the whole plan was walked.
/// Routes are those the planner's graph gives (the plan's `via` doors).
fn walk(
    planned: &SceneGraph,
    truth: &SceneGraph,
    response: &PlanResponse,
    room: &mut String,
    reached: &mut Vec<String>,
) -> Option<Feedback> {
    for step in &response.plan {
        let target_room = match step.kind {
            TargetKind::Room => step.id.clone(),
            TargetKind::Object => planned.object_room(&step.id).ok()?.id.clone(),
        };
        let route = planned.route(room, &target_room, None).ok().flatten()?;
        for pair in route.rooms.windows(2) {
            if truth
                .edge(&pair[0], &pair[1])
                .is_none_or(|e| e.state == EdgeState::Blocked)
            {
                return Some(Feedback::PassageBlocked {
                    from: pair[0].clone(),
                    to: pair[1].clone(),
                });
            }
            room.clone_from(&pair[1]);
        }
        if step.kind == TargetKind::Object && truth.node(&step.id).is_none() {
            return Some(Feedback::ObjectMissing {
                id: step.id.clone(),
            });
        }
        reached.push(step.id.clone());
    }
    None
}

/// Summaries per variant (label-only first), split, method and task kind, methods in the
/// order they were run.
pub fn summarise(episodes: &[Episode], methods: &[Method]) -> Vec<Summary> {
    let mut out = Vec::new();
    for variant in Variant::ALL {
        for split in Split::ALL {
            for &method in methods {
                for kind in TaskKind::ALL {
                    let set: Vec<&Episode> = episodes
                        .iter()
                        .filter(|e| {
                            (e.variant, e.split, e.method, e.kind) == (variant, split, method, kind)
                        })
                        .collect();
                    if let Some(first) = set.first() {
                        out.push(summary(first, &set));
                    }
                }
            }
        }
    }
    out
}

/// The figures of `set`, named as its `first` episode.
fn summary(first: &Episode, set: &[&Episode]) -> Summary {
    let n = set.len() as f64;
    let plans: usize = set.iter().map(|e| e.latency_ms.len()).sum();
    let sent: u64 = set.iter().map(|e| e.graph_tokens).sum();
    let full: u64 = set.iter().map(|e| e.full_graph_tokens).sum();
    let calls: u64 = set.iter().map(|e| e.calls).sum();
    let mut latency: Vec<f64> = set
        .iter()
        .flat_map(|e| e.latency_ms.iter().copied())
        .collect();
    latency.sort_by(f64::total_cmp);
    let per_plan = |x: u64| {
        if plans == 0 {
            0.0
        } else {
            x as f64 / plans as f64
        }
    };
    Summary {
        variant: first.variant,
        split: first.split,
        method: first.method,
        kind: first.kind,
        episodes: set.len(),
        success_rate: set.iter().filter(|e| e.success).count() as f64 / n,
        rgtr: if full == 0 {
            0.0
        } else {
            1.0 - sent as f64 / full as f64
        },
        graph_tokens_per_plan: per_plan(sent),
        calls_per_plan: per_plan(calls),
        requests_per_episode: set.iter().map(|e| e.requests).sum::<usize>() as f64 / n,
        latency_p50_ms: percentile(&latency, 0.5),
        latency_p95_ms: percentile(&latency, 0.95),
    }
}

/// The `q`-quantile of sorted `values` (nearest rank); 0 for none.
fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    sorted[rank - 1]
}

/// The summaries as a markdown table.
pub fn markdown(summaries: &[Summary]) -> String {
    let mut out = String::from(
        "| graphs | split | method | tasks | n | SR | RGTR | graph tokens / plan | calls / plan | plans / task | latency p50 | p95 |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for s in summaries {
        let _ = writeln!(
            out,
            "| {} | {} | {} | {} | {} | {:.1} % | {:.1} % | {:.0} | {:.1} | {:.2} | {:.1} ms | {:.1} ms |",
            s.variant.name(),
            s.split.name(),
            method_name(s.method),
            s.kind.name(),
            s.episodes,
            100.0 * s.success_rate,
            100.0 * s.rgtr,
            s.graph_tokens_per_plan,
            s.calls_per_plan,
            s.requests_per_episode,
            s.latency_p50_ms,
            s.latency_p95_ms,
        );
    }
    out
}

/// A method's name in tables.
pub fn method_name(method: Method) -> &'static str {
    match method {
        Method::Gcot => "GCOT",
        Method::Sayplan => "SayPlan",
    }
}

/// A one-line progress bar on stderr: `[#####.....] 45/360 house-s03 GCOT`.
pub struct Progress {
    total: usize,
    done: usize,
}

impl Progress {
    /// A bar for `total` episodes.
    pub fn new(total: usize) -> Self {
        Self { total, done: 0 }
    }

    /// One more episode finished.
    pub fn tick(&mut self, episode: &Episode) {
        self.done += 1;
        let width = 30;
        let filled = (width * self.done).checked_div(self.total).unwrap_or(width);
        let bar: String = (0..width)
            .map(|i| if i < filled { '#' } else { '.' })
            .collect();
        let mut err = std::io::stderr().lock();
        let _ = write!(
            err,
            "\r[{bar}] {}/{} {:<14} {:<7}",
            self.done,
            self.total,
            episode.task,
            method_name(episode.method)
        );
        if self.done == self.total {
            let _ = writeln!(err);
        }
    }
}
