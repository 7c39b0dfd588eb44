//! Retrieval: the verified entries nearest to a scene, and P⁽⁰⁾ from them.
//!
//! P⁽⁰⁾ is the parameter set of the **single best match** above the similarity threshold,
//! not a blend of the top matches. A remembered set is a coupled whole that was verified
//! by a successful run (η and d_max trade off against each other, d_min against the
//! footprint); a similarity-weighted mean of several sets is a point no run ever
//! verified, and a geometric mean is undefined for the parameters that may be 0. The best
//! match is also what an operator can check in the log: its caption, time and source are
//! reported with the similarities of the runners-up. ASE adapts P from there anyway.

use std::collections::HashMap;
use std::sync::PoisonError;

use serp_core::ase::Tunables;
use serp_core::sensitivity::LossWeights;
use serp_embed::{TextEmbedder, cosine};

use crate::caption::Caption;
use crate::entry::{CaptionEmbedding, Entry};
use crate::store::Store;

/// One recalled entry and how similar its scene is to the query.
#[derive(Clone, Debug)]
pub struct Match<'a> {
    /// Cosine similarity of the two caption embeddings, in [-1, 1].
    pub similarity: f32,
    /// Position of the entry in [`Store::entries`].
    pub index: usize,
    /// The entry.
    pub entry: &'a Entry,
}

/// How [`Store::initial_params`] decides.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RecallConfig {
    /// Least cosine similarity for a match to be used: it rejects a memory of unrelated
    /// scenes, while the ranking picks among related ones. Captions of the
    /// [`SceneDescriber`](crate::SceneDescriber) share their template, so different kinds
    /// of scene still score high and margins are small. Measured (`tests/recall.rs`, a scene
    /// seen again with 0.1 m / 0.1 m/s changes): the hash embedder gives its own scene
    /// 0.87–0.95 against ≤ 0.85 for other scene kinds, MiniLM 0.990–0.998 against ≤ 0.98;
    /// unrelated text scores far lower with both. The default 0.8 keeps related scenes
    /// for both.
    pub min_similarity: f32,
    /// How many nearest verified entries to report with the chosen one (≥ 1).
    pub k: usize,
}

impl Default for RecallConfig {
    fn default() -> Self {
        RecallConfig {
            min_similarity: 0.8,
            k: 3,
        }
    }
}

/// P⁽⁰⁾ recalled from the memory, with what it was chosen from.
#[derive(Clone, Debug)]
pub struct Recall<'a> {
    /// The parameters to start from: those of `matches[0]`.
    pub params: Tunables,
    /// The loss weights stored with them.
    pub loss_weights: LossWeights,
    /// Similarity of the chosen entry to the query scene.
    pub similarity: f32,
    /// The nearest verified entries, best first (the first is the chosen one); at most
    /// [`RecallConfig::k`], for logging.
    pub matches: Vec<Match<'a>>,
}

impl Store {
    /// The `k` verified entries most similar to `query`, best first (equal similarity:
    /// newer first).
    ///
    /// Only entries whose caption was written by the query's captioner are compared, and
    /// only by the query's embedder (same name and width). Entries embedded by another one are re-embedded from their captions when `embedder`
    /// is the query's embedder (kept in memory for the next call, never written to the
    /// file), and skipped otherwise, as are entries whose caption fails to embed.
    pub fn recall(
        &self,
        query: &CaptionEmbedding,
        k: usize,
        embedder: Option<&dyn TextEmbedder>,
    ) -> Vec<Match<'_>> {
        let reembedder = embedder.filter(|e| e.name() == query.embedder && e.dim() == query.dim);
        let mut cache = self
            .reembedded
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        let mut matches: Vec<Match<'_>> = self
            .entries()
            .iter()
            .enumerate()
            .filter(|(_, entry)| entry.outcome.is_verified())
            .filter(|(_, entry)| entry.embedding.same_captioner(query))
            .filter_map(|(index, entry)| {
                let similarity = if entry.embedding.comparable(query) {
                    cosine(&query.vector, &entry.embedding.vector)
                } else {
                    let own = comparable_embedding(&mut cache, index, entry, query, reembedder?)?;
                    cosine(&query.vector, &own.vector)
                };
                Some(Match {
                    similarity,
                    index,
                    entry,
                })
            })
            .collect();
        matches.sort_by(|a, b| {
            b.similarity
                .total_cmp(&a.similarity)
                .then(b.entry.time_unix_s.cmp(&a.entry.time_unix_s))
        });
        matches.truncate(k);
        matches
    }

    /// P⁽⁰⁾ for the scene `query`: the parameters of the most similar verified entry if its
    /// similarity reaches [`RecallConfig::min_similarity`], else `None` (the caller falls
    /// back to the config defaults). See the module docs for why one entry, not a blend.
    pub fn initial_params(
        &self,
        query: &CaptionEmbedding,
        embedder: Option<&dyn TextEmbedder>,
        config: &RecallConfig,
    ) -> Option<Recall<'_>> {
        let matches = self.recall(query, config.k.max(1), embedder);
        let best = matches.first()?;
        if best.similarity < config.min_similarity {
            return None;
        }
        Some(Recall {
            params: best.entry.params,
            loss_weights: best.entry.loss_weights,
            similarity: best.similarity,
            matches,
        })
    }
}

/// The embedding of `entry`'s caption by `embedder` (the query's), from the cache or made
/// now; `None` if the caption does not embed.
fn comparable_embedding<'c>(
    cache: &'c mut HashMap<usize, CaptionEmbedding>,
    index: usize,
    entry: &Entry,
    query: &CaptionEmbedding,
    embedder: &dyn TextEmbedder,
) -> Option<&'c CaptionEmbedding> {
    if cache.get(&index).is_none_or(|e| !e.comparable(query)) {
        let caption = Caption {
            text: entry.caption.clone(),
            captioner: entry.embedding.captioner.clone(),
        };
        match CaptionEmbedding::of(&caption, embedder) {
            Ok(e) => {
                cache.insert(index, e);
            }
            Err(e) => {
                tracing::warn!(
                    index,
                    "parameter memory: caption of entry {index} not re-embedded: {e}"
                );
                return None;
            }
        }
    }
    cache.get(&index)
}
