//! ASE's LLM/VLM advisor: at the IL epochs `k ∈ X` of the paper's Algorithm 1 (Section IV-A)
//! it shows a chat model the failure context, the recent trajectory, the current P = {q_s,
//! p_v, η} with the clearance band, the loss weights (α, β, γ, ω), the loss and its gradient
//! and the epoch history, and asks for new P and loss weights as a JSON reply.
//!
//! - [`prompt`]: the system and user messages and the reply schema.
//! - [`map`]: the local map PNG shown to a vision-language model.
//! - [`llm_advisor`]: [`LlmAdvisor`], the [`serp_core::ase::Advisor`] over any
//!   [`serp_llm::ChatModel`]; any failure of the model falls back to the
//!   [`serp_core::ase::OfflineAdvisor`].
//! - [`caption`]: [`VlmCaptioner`], scene captions for the parameter memory from a VLM,
//!   falling back to the deterministic [`serp_memory::SceneDescriber`].

pub mod caption;
pub mod llm_advisor;
pub mod map;
pub mod prompt;

pub use caption::{VlmCaptionSettings, VlmCaptioner};
pub use llm_advisor::{CallRecord, LlmAdvisor, LlmAdvisorSettings};
pub use map::{MapError, MapView, render_local_map, render_scan};
