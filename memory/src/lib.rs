//! serp's parameter memory: the paper's retrieval step that yields P⁽⁰⁾ (Section IV-A).
//!
//! Every time a set of MPC parameters ends a run (verified by ASE, stored by an operator's
//! "memorize", or imported), an [`Entry`] records where it happened — a scene caption, its
//! embedding, the pose — and what was used. At the start of a new run the daemon captions
//! the current scene (a [`SceneCaptioner`]: a VLM's, or the deterministic [`SceneDescriber`]),
//! embeds the caption and
//! asks [`Store::initial_params`] for the parameters of the most similar verified scene; with
//! no similar enough scene it falls back to the config defaults.
//!
//! The [`Store`] is one append-only file, crash-safe record by record (see [`store`]).

mod caption;
mod describe;
mod entry;
mod recall;
pub mod store;

pub use caption::{Caption, DESCRIBER, ScanScene, SceneCaptioner};
pub use describe::{SceneDescriber, SceneSummary};
pub use entry::{CaptionEmbedding, Entry, Outcome};
pub use recall::{Match, Recall, RecallConfig};
pub use serp_journal::JournalError;
pub use store::{Contents, Damage, DamageKind, Store, StoreError};
