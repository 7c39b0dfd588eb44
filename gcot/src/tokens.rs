//! Graph token accounting: how many tokens of scene-graph text a plan sends to the
//! language model, against the full graph — the paper's Reduced Graph Token Ratio
//! (RGTR).
//!
//! Tokens are counted with the byte-pair encodings of OpenAI's models (tiktoken-rs,
//! which embeds the BPE rank files, so counting works offline): `o200k_base` for GPT-4o,
//! GPT-4.1 and the o-series, `cl100k_base` for GPT-4 and GPT-3.5. Models of other
//! vendors (Qwen, Llama, …) have their own tokenisers; they are counted with
//! `cl100k_base`, which makes the RGTR of every method comparable (both of its terms are
//! counted the same way) though not the absolute token counts.
//!
//! # RGTR
//!
//! The paper defines RGTR as the reduction in tokens used for graph information compared
//! with the full scene-graph approach. Here, per plan (one request for a new task plan):
//!
//! - *sent* is the sum, over every language-model call made for that plan (SayPlan's
//!   expand/contract search steps, GCOT's resampling and sub-task planning calls alike),
//!   of the tokens of the graph text ([`GraphView::render`]) in that call;
//! - *full* is the tokens of the full graph rendered once: the full-graph approach plans
//!   in one call with the whole graph, as it was when the plan was requested;
//! - RGTR = 1 − sent / full.
//!
//! Charging the full graph once per plan, not once per call of the method, keeps the
//! distillation cost that the paper holds against SayPlan: a method that makes more calls
//! to find a smaller graph pays for every one, and RGTR is negative for a plan that sent
//! more graph text than the whole graph. Only graph text is counted, as the paper's
//! metric is about graph information: instructions, task text and replies are not.
//!
//! Over several plans, [`Rgtr`] figures add up ([`Rgtr::merge`]), which weighs each plan
//! by its full-graph tokens; the mean of per-plan [`Rgtr::ratio`]s weighs plans equally.

use std::fmt;

use tiktoken_rs::CoreBPE;

use crate::graph::SceneGraph;
use crate::view::GraphView;

/// A byte-pair encoding of OpenAI's models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Encoding {
    /// `o200k_base`: GPT-4o, GPT-4.1, GPT-4.5, GPT-5 and the o-series (o1, o3, o4).
    O200kBase,
    /// `cl100k_base`: GPT-4, GPT-3.5 and the `text-embedding-3` models; also what models
    /// of unknown tokeniser are counted with ([`Encoding::FALLBACK`]).
    Cl100kBase,
}

impl Encoding {
    /// The encoding of a model [`known_for_model`](Self::known_for_model) does not know:
    /// `cl100k_base`, GPT-4's. For another vendor's model either would only approximate
    /// its own tokeniser; fixing one keeps every count of such a model comparable.
    pub const FALLBACK: Encoding = Encoding::Cl100kBase;

    /// The encoding of model `model`, or [`FALLBACK`](Self::FALLBACK) for a model whose
    /// tokeniser is not one of these two.
    pub fn for_model(model: &str) -> Self {
        Self::known_for_model(model).unwrap_or(Self::FALLBACK)
    }

    /// The encoding of model `model` if it is an OpenAI model using one of these two.
    ///
    /// Case-insensitive; a provider prefix (`openai/gpt-4o`) and a fine-tune wrapper
    /// (`ft:gpt-4o-mini:org::id`) are looked through, and dated or sized variants
    /// (`gpt-4o-2024-08-06`, `gpt-4-32k`) follow their family.
    pub fn known_for_model(model: &str) -> Option<Self> {
        let lower = model.trim().to_ascii_lowercase();
        let name = lower.strip_prefix("ft:").unwrap_or(&lower);
        let name = name.split(':').next().unwrap_or(name);
        let name = name.rsplit('/').next().unwrap_or(name);
        let family = |prefix: &str| {
            name.strip_prefix(prefix)
                .is_some_and(|rest| rest.is_empty() || rest.starts_with(['-', '.', '_']))
        };
        if ["gpt-4o", "chatgpt-4o", "gpt-4.1", "gpt-4.5", "gpt-5"]
            .iter()
            .any(|p| family(p))
            || ["o1", "o3", "o4"].iter().any(|p| family(p))
        {
            Some(Self::O200kBase)
        } else if [
            "gpt-4",
            "gpt-3.5",
            "gpt-35",
            "text-embedding-3",
            "text-embedding-ada-002",
        ]
        .iter()
        .any(|p| family(p))
        {
            Some(Self::Cl100kBase)
        } else {
            None
        }
    }

    /// The encoding's name, as OpenAI spells it: `"o200k_base"` or `"cl100k_base"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::O200kBase => "o200k_base",
            Self::Cl100kBase => "cl100k_base",
        }
    }

    /// The encoder, built from the embedded ranks on first use in the process (a few
    /// hundred milliseconds) and shared afterwards.
    fn bpe(self) -> &'static CoreBPE {
        match self {
            Self::O200kBase => tiktoken_rs::o200k_base_singleton(),
            Self::Cl100kBase => tiktoken_rs::cl100k_base_singleton(),
        }
    }
}

impl fmt::Display for Encoding {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// Counts tokens of text under one [`Encoding`].
///
/// Cheap to copy. The encoder is built once per process and encoding, on the first
/// [`TokenCounter::new`] for it; that first call takes a few hundred milliseconds, later
/// ones nothing.
#[derive(Clone, Copy)]
pub struct TokenCounter {
    encoding: Encoding,
    bpe: &'static CoreBPE,
}

impl TokenCounter {
    /// A counter for `encoding`, building its encoder if this process has not yet.
    pub fn new(encoding: Encoding) -> Self {
        Self {
            encoding,
            bpe: encoding.bpe(),
        }
    }

    /// A counter for model `model` ([`Encoding::for_model`]).
    pub fn for_model(model: &str) -> Self {
        Self::new(Encoding::for_model(model))
    }

    /// The encoding counted with.
    pub fn encoding(&self) -> Encoding {
        self.encoding
    }

    /// Number of tokens of `text` as ordinary text: special-token markers such as
    /// `<|endoftext|>` are counted as the characters they are, as in a chat message.
    pub fn count(&self, text: &str) -> usize {
        self.bpe.encode_ordinary(text).len()
    }

    /// Number of tokens of `view` of `graph` as rendered into a prompt.
    pub fn view_tokens(&self, graph: &SceneGraph, view: &GraphView) -> usize {
        self.count(&view.render(graph))
    }
}

impl fmt::Debug for TokenCounter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("TokenCounter")
            .field("encoding", &self.encoding)
            .finish_non_exhaustive()
    }
}

/// Graph token figures of one plan or, [merged](Self::merge), of several: the graph
/// tokens sent, the full-graph tokens they are compared with, and RGTR (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Rgtr {
    sent: usize,
    full: usize,
    calls: usize,
    plans: usize,
}

impl Rgtr {
    /// A plan over a graph whose full rendering is `full_tokens` tokens, before any call.
    pub fn plan(full_tokens: usize) -> Self {
        Self {
            sent: 0,
            full: full_tokens,
            calls: 0,
            plans: 1,
        }
    }

    /// A plan over `graph` as it is now, its full rendering counted with `counter`.
    pub fn plan_for(counter: &TokenCounter, graph: &SceneGraph) -> Self {
        Self::plan(counter.view_tokens(graph, &GraphView::full(graph)))
    }

    /// Records one language-model call of the plan that sent `graph_tokens` tokens of
    /// graph text (zero for a call with no graph in it).
    pub fn record(&mut self, graph_tokens: usize) {
        self.sent += graph_tokens;
        self.calls += 1;
    }

    /// Adds the figures of `other` (further plans) to these.
    pub fn merge(&mut self, other: &Rgtr) {
        self.sent += other.sent;
        self.full += other.full;
        self.calls += other.calls;
        self.plans += other.plans;
    }

    /// Graph tokens sent, summed over all recorded calls.
    pub fn sent(&self) -> usize {
        self.sent
    }

    /// Full-graph tokens: the full graph rendered once per plan, summed over plans.
    pub fn full(&self) -> usize {
        self.full
    }

    /// Number of language-model calls recorded.
    pub fn calls(&self) -> usize {
        self.calls
    }

    /// Number of plans these figures cover.
    pub fn plans(&self) -> usize {
        self.plans
    }

    /// RGTR = 1 − sent / full, as a fraction (0.95 is 95 %); negative when more graph
    /// text was sent than the full graph; `None` when the full graph has no tokens.
    pub fn ratio(&self) -> Option<f64> {
        (self.full > 0).then(|| 1.0 - self.sent as f64 / self.full as f64)
    }
}
