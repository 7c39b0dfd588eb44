//! serp-gcot: the global replanner of serp.
//!
//! When local self-evolution (ASE) cannot make a task feasible, the daemon asks this crate
//! for a new task plan. The plan is reasoned over a scene graph 𝒢 — root → floors →
//! rooms → objects, with passages between rooms — of which GCOT (graph chain-of-thought,
//! Section IV-B of the SERP paper) distils a small task-specific subgraph 𝒢̂, and which
//! the SayPlan baseline expands and contracts.
//!
//! This crate currently provides the scene graph and the first GCOT steps:
//!
//! - [`graph`]: the model ([`SceneGraph`], [`Node`], [`Edge`]), its queries and the
//!   mutations failure feedback needs (block a passage, remove or move an object);
//! - [`route`]: shortest room-to-room routes through open, wide-enough passages;
//! - [`load`]: the hierarchical JSON format (read and write) and the HOV-SG export
//!   directory layout;
//! - [`error`]: errors that say what was wrong and in which file and field;
//! - [`decompose`](mod@decompose): the offline reasoner's split of an instruction into sub-tasks, and what
//!   each needs from the graph;
//! - [`features`]: Element_Feature, one line of semantic attributes per node;
//! - [`retrieve`]: Retrieve_Element, top-k similarity over those lines with any
//!   [`serp_embed::TextEmbedder`] (MiniLM with the `minilm` feature);
//! - [`view`]: the one prompt text of the graph or any part of it (full, collapsed,
//!   distilled, SayPlan's expanded rooms), so every method is charged alike;
//! - [`tokens`]: tiktoken counts of that text and the reduction of graph tokens (RGTR);
//! - [`suite`]: the benchmark houses and their tasks with accepted answers and injected
//!   failures.
//!
//! Still to come: the language-model client, the rest of the offline reasoner, the GCOT
//! loop, the SayPlan baseline, and the HTTP service the daemon calls.

#![warn(missing_docs)]

pub mod decompose;
pub mod error;
pub mod features;
pub mod graph;
pub mod load;
pub mod reason;
pub mod retrieve;
pub mod route;
pub mod suite;
pub mod tokens;
pub mod view;

pub use decompose::{MAX_SUBTASKS, SearchIntent, decompose, search_intent};
pub use error::{FileErrorKind, GraphError, GraphFileError};
pub use features::feature_text;
pub use graph::{Edge, EdgeState, Node, NodeKind, SceneGraph, Vec3};
pub use load::hovsg::{DEFAULT_TOUCH_TOLERANCE, load_hovsg};
pub use load::json::{load_json, parse_json, save_json, to_json};
pub use reason::{
    Answer, Candidate, Explore, ExploreQuestion, PlanAnswer, PlanQuestion, ReasonError, Reasoner,
    SelectQuestion,
};
pub use retrieve::{Hit, ROOMS_AND_OBJECTS, RetrievalIndex, RetrieveError};
pub use route::Route;
pub use suite::{
    HouseTasks, PhysicalFailure, SemanticFailure, Task, TaskKind, load_suite, load_tasks,
};
pub use tokens::{Encoding, Rgtr, TokenCounter};
pub use view::{GRAPH_FORMAT, GraphView};
