//! serp-gcot: the global replanner of serp.
//!
//! When local self-evolution (ASE) cannot make a task feasible, the daemon asks this crate
//! for a new task plan. The plan is reasoned over a scene graph 𝒢 — root → floors →
//! rooms → objects, with passages between rooms — of which GCOT (graph chain-of-thought,
//! Section IV-B of the SERP paper) distils a small task-specific subgraph 𝒢̂, and which
//! the SayPlan baseline expands and contracts.
//!
//! The scene graph and what is built on it:
//!
//! - [`graph`]: the model ([`SceneGraph`], [`Node`], [`Edge`]), its queries and the
//!   mutations failure feedback needs (block a passage, remove or move an object);
//! - [`route`]: shortest room-to-room routes through open, wide-enough passages;
//! - [`load`]: the hierarchical JSON format (read and write) and the HOV-SG export
//!   directory layout;
//! - [`error`]: errors that say what was wrong and in which file and field;
//! - [`vocabulary`]: labels as words (`snake_case` split, plurals, household synonyms);
//! - [`intent`]: what a sub-task names — categories, rooms, floors — in those words;
//! - [`meaning`]: the categories that serve a goal naming none, by embedding similarity
//!   and a calibrated acceptance rule;
//! - [`features`]: Element_Feature, one line of semantic attributes per node;
//! - [`retrieve`]: Retrieve_Element, top-k similarity over those lines with any
//!   [`serp_embed::TextEmbedder`] (MiniLM with the `minilm` feature);
//! - [`view`]: the one prompt text of the graph or any part of it (full, collapsed,
//!   distilled, SayPlan's expanded rooms), so every method is charged alike;
//! - [`tokens`]: tiktoken counts of that text and the reduction of graph tokens (RGTR);
//! - [`suite`]: the benchmark houses and their tasks with accepted answers and injected
//!   failures.
//!
//! The planners and who answers their questions:
//!
//! - [`reason`]: the [`Reasoner`] trait — decompose, select, plan, explore — and its
//!   question and answer types;
//! - [`offline`]: [`OfflineReasoner`], every step deterministic from the graph and the
//!   embeddings (the default), with [`decompose`](mod@decompose)'s split of an
//!   instruction, the [`intent`] of each sub-task and the [`meaning`] rule;
//! - [`model_reasoner`]: [`ModelReasoner`], every step asked of a chat model over the
//!   OpenAI-compatible API (strict JSON schemas, answers validated against what was shown);
//! - [`gcot`]: the GCOT loop (retrieve, select, distil 𝒢̂, plan, resample, merge);
//! - [`sayplan`]: the SayPlan baseline (collapse, expand/contract, plan, verify, replan);
//! - [`plan`]: chosen nodes → `goto` steps with the doors on the way, checked against the
//!   graph, so no plan names an unknown node;
//! - [`planner`]: what both planners share (scene, limits, token account, result);
//! - [`engine`]: the long-term graph behind the service: feedback in, plan out;
//! - [`state`]: the graph's updates kept across restarts in a crash-safe file;
//! - [`service`]: the HTTP service over an engine (`POST /v1/plan`, `GET /healthz`), with
//!   its own accept loop that bounds connections and their time under load;
//! - [`query_cache`]: recent embeddings remembered, so a replan embeds nothing new.
//!
//! #![warn(missing_docs)]

pub mod bench;
pub mod calibrate;
mod connections;
pub mod decompose;
pub mod engine;
pub mod error;
pub mod features;
pub mod gcot;
pub mod graph;
pub mod intent;
pub mod load;
pub mod meaning;
pub mod model_reasoner;
pub mod offline;
pub mod plan;
pub mod planner;
pub mod query_cache;
pub mod reason;
pub mod retrieve;
pub mod route;
pub mod sayplan;
mod server;
pub mod service;
pub mod state;
pub mod suite;
pub mod tokens;
pub mod view;
pub mod vocabulary;

pub use decompose::{MAX_SUBTASKS, decompose, has_word};
pub use engine::{Engine, EngineSettings, Replayed};
pub use error::{FileErrorKind, GraphError, GraphFileError};
pub use features::{element_line, feature_text};
pub use gcot::{DEFAULT_TOP_K, Gcot};
pub use graph::{Edge, EdgeState, Node, NodeKind, SceneGraph, Vec3};
pub use intent::{SearchIntent, search_intent};
pub use load::hovsg::{DEFAULT_TOUCH_TOLERANCE, load_hovsg};
pub use load::json::{load_json, parse_json, save_json, to_json};
pub use meaning::{MeaningRule, Ranked};
pub use model_reasoner::ModelReasoner;
pub use offline::OfflineReasoner;
pub use plan::{Infeasible, Visits, assemble, plan_text, room_at};
pub use planner::{Account, Limits, PlanFailure, Planned, Scene};
pub use query_cache::QueryCache;
pub use reason::{
    Answer, Candidate, Explore, ExploreQuestion, PlanAnswer, PlanQuestion, ReasonError, Reasoner,
    SelectQuestion,
};
pub use retrieve::{Hit, ROOMS_AND_OBJECTS, RetrievalIndex, RetrieveError};
pub use route::Route;
pub use sayplan::{MAX_REPLANS, SayPlan};
pub use service::{PlanHandler, ServiceSettings, router, serve};
pub use state::{Change, Kept, StateError, StateFile, Update};
pub use suite::{
    HouseTasks, PhysicalFailure, SemanticFailure, Split, Task, TaskKind, Variant, load_suite,
    load_tasks,
};
pub use tokens::{Encoding, Rgtr, TokenCounter};
pub use view::{GRAPH_FORMAT, GraphView};
