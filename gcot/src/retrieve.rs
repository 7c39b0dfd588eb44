//! Retrieve_Element: top-k similarity search over the rooms and objects of a scene graph.
//!
//! For each sub-task of an instruction GCOT (Section IV-B of the SERP paper) retrieves the
//! k graph elements most similar to it before reasoning over their attributes. A
//! [`RetrievalIndex`] embeds the [feature text](crate::features) of every room and object
//! once, with one [`TextEmbedder`]; a query embeds the sub-task with the same embedder and
//! ranks nodes by cosine similarity.
//!
//! Embeddings stored in the graph itself ([`Node::embedding`](crate::Node)) are not used:
//! they come from whatever produced the graph (e.g. a vision-language model in an HOV-SG
//! export) and live in a different space from text embeddings, even when their length
//! happens to match. Comparing them with a text query would need both to declare the same
//! model, which the graph format does not record yet.
//!
//! When failure feedback changes the graph (an object removed or moved, a passage
//! blocked), [`RetrievalIndex::refresh`] rewrites every feature text and re-embeds only
//! the nodes whose text changed.

use std::collections::HashMap;
use std::fmt;

use serp_embed::{EmbedError, TextEmbedder, cosine};

use crate::features::feature_text;
use crate::graph::{NodeKind, SceneGraph};

/// The node kinds retrieval searches by default: rooms and objects.
pub const ROOMS_AND_OBJECTS: [NodeKind; 2] = [NodeKind::Room, NodeKind::Object];

/// Why an index could not be built, refreshed or queried.
#[derive(Debug)]
pub enum RetrieveError {
    /// The embedder failed, or the query text has no word to embed.
    Embed(EmbedError),
    /// The index was built with one embedder and used with another; vectors of different
    /// embedders are not comparable.
    EmbedderMismatch {
        /// Name of the embedder the index was built with.
        index: String,
        /// Name of the embedder passed now.
        given: String,
    },
    /// The embedder returned vectors of another length than it declares, or a different
    /// number of vectors than texts.
    BadVectors {
        /// Name of the embedder.
        embedder: String,
    },
}

impl fmt::Display for RetrieveError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::Embed(e) => write!(f, "embedding failed: {e}"),
            Self::EmbedderMismatch { index, given } => write!(
                f,
                "the retrieval index was built with embedder `{index}` but is used with `{given}`"
            ),
            Self::BadVectors { embedder } => write!(
                f,
                "embedder `{embedder}` returned vectors that do not match its texts or its dimension"
            ),
        }
    }
}

impl std::error::Error for RetrieveError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Embed(e) => Some(e),
            _ => None,
        }
    }
}

impl From<EmbedError> for RetrieveError {
    fn from(e: EmbedError) -> Self {
        Self::Embed(e)
    }
}

/// One retrieved node.
#[derive(Debug, Clone, PartialEq)]
pub struct Hit {
    /// Id of the node.
    pub id: String,
    /// Its level ([`NodeKind::Room`] or [`NodeKind::Object`]).
    pub kind: NodeKind,
    /// Cosine similarity between the query and the node's feature text, in [-1, 1].
    pub similarity: f32,
    /// The node's feature text, as embedded.
    pub text: String,
}

/// An indexed node: its feature text and that text's embedding.
#[derive(Debug, Clone)]
struct Entry {
    id: String,
    kind: NodeKind,
    text: String,
    vector: Vec<f32>,
}

/// The embedded feature texts of every room and object of one graph.
///
/// Entries follow the graph's order (rooms, then objects, each in insertion order), which
/// breaks ties between equal similarities, so results are deterministic.
#[derive(Debug, Clone)]
pub struct RetrievalIndex {
    embedder: String,
    dim: usize,
    entries: Vec<Entry>,
}

impl RetrievalIndex {
    /// Embeds the feature text of every room and object of `graph` with `embedder`, in one
    /// [`embed_batch`](TextEmbedder::embed_batch) call.
    pub fn build(graph: &SceneGraph, embedder: &dyn TextEmbedder) -> Result<Self, RetrieveError> {
        let mut index = Self {
            embedder: embedder.name().to_owned(),
            dim: embedder.dim(),
            entries: Vec::new(),
        };
        index.refresh(graph, embedder)?;
        Ok(index)
    }

    /// Brings the index up to date with `graph` after it changed: rewrites every feature
    /// text, drops nodes that are gone, and re-embeds (in one batch) only the nodes that
    /// are new or whose text changed — a moved object, the rooms it left and entered, and
    /// the objects whose neighbours changed. Returns how many texts were embedded.
    ///
    /// Errors: [`RetrieveError::EmbedderMismatch`] when `embedder` is not the one the
    /// index was built with; embedder failures (the index is then left unchanged).
    pub fn refresh(
        &mut self,
        graph: &SceneGraph,
        embedder: &dyn TextEmbedder,
    ) -> Result<usize, RetrieveError> {
        self.check_embedder(embedder)?;
        let old: HashMap<&str, &Entry> = self.entries.iter().map(|e| (e.id.as_str(), e)).collect();
        let nodes = graph
            .rooms()
            .map(|n| (n, NodeKind::Room))
            .chain(graph.objects().map(|n| (n, NodeKind::Object)));
        let mut entries = Vec::new();
        let mut stale = Vec::new();
        for (node, kind) in nodes {
            // Every room and object of a valid graph has a feature text.
            let text = feature_text(graph, &node.id).expect("a node of the graph");
            match old.get(node.id.as_str()) {
                Some(e) if e.kind == kind && e.text == text => entries.push((*e).clone()),
                _ => {
                    stale.push(entries.len());
                    entries.push(Entry {
                        id: node.id.clone(),
                        kind,
                        text,
                        vector: Vec::new(),
                    });
                }
            }
        }
        let texts: Vec<&str> = stale.iter().map(|&i| entries[i].text.as_str()).collect();
        let vectors = if texts.is_empty() {
            Vec::new()
        } else {
            embedder.embed_batch(&texts)?
        };
        if vectors.len() != texts.len() || vectors.iter().any(|v| v.len() != self.dim) {
            return Err(self.bad_vectors());
        }
        for (&i, vector) in stale.iter().zip(vectors) {
            entries[i].vector = vector;
        }
        self.entries = entries;
        Ok(stale.len())
    }

    /// Drops the nodes that are no longer in `graph` (an object reported gone), at once and
    /// without embedding anything; the others keep their vectors until the next
    /// [`refresh`](Self::refresh). Returns how many were dropped.
    pub fn retain(&mut self, graph: &SceneGraph) -> usize {
        let before = self.entries.len();
        self.entries.retain(|e| graph.node(&e.id).is_some());
        before - self.entries.len()
    }

    /// The `k` nodes of a kind in `kinds` most similar to `query`, most similar first
    /// (ties in graph order). Fewer than `k` when fewer nodes match; none for `k == 0`.
    ///
    /// Errors: [`RetrieveError::EmbedderMismatch`]; [`EmbedError::EmptyText`] (wrapped)
    /// for a query without words; embedder failures.
    pub fn retrieve(
        &self,
        embedder: &dyn TextEmbedder,
        query: &str,
        k: usize,
        kinds: &[NodeKind],
    ) -> Result<Vec<Hit>, RetrieveError> {
        self.check_embedder(embedder)?;
        if k == 0 {
            return Ok(Vec::new());
        }
        let q = embedder.embed(query)?;
        self.retrieve_embedded(&q, k, kinds)
    }

    /// [`retrieve`](Self::retrieve) for a query already embedded with the index's
    /// embedder (several sub-tasks embedded in one batch, or one query asked again with
    /// a larger `k`).
    ///
    /// Errors: [`RetrieveError::BadVectors`] when `query` is not of the index's length.
    pub fn retrieve_embedded(
        &self,
        query: &[f32],
        k: usize,
        kinds: &[NodeKind],
    ) -> Result<Vec<Hit>, RetrieveError> {
        if query.len() != self.dim {
            return Err(self.bad_vectors());
        }
        let q = query;
        let mut scored: Vec<(f32, &Entry)> = self
            .entries
            .iter()
            .filter(|e| kinds.contains(&e.kind))
            .map(|e| (cosine(q, &e.vector), e))
            .collect();
        // Stable sort: equal similarities keep the graph order.
        scored.sort_by(|a, b| b.0.total_cmp(&a.0));
        Ok(scored
            .into_iter()
            .take(k)
            .map(|(similarity, e)| Hit {
                id: e.id.clone(),
                kind: e.kind,
                similarity,
                text: e.text.clone(),
            })
            .collect())
    }

    /// Name of the embedder the index was built with, for reports: e.g. the hashing
    /// fallback's name says it is not a language model.
    pub fn embedder(&self) -> &str {
        &self.embedder
    }

    /// Number of indexed nodes (rooms and objects).
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether the index holds no node.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The indexed feature text of node `id`, if it is a room or object of the graph.
    pub fn text(&self, id: &str) -> Option<&str> {
        self.entries
            .iter()
            .find(|e| e.id == id)
            .map(|e| e.text.as_str())
    }

    fn check_embedder(&self, embedder: &dyn TextEmbedder) -> Result<(), RetrieveError> {
        if embedder.name() != self.embedder || embedder.dim() != self.dim {
            return Err(RetrieveError::EmbedderMismatch {
                index: self.embedder.clone(),
                given: embedder.name().to_owned(),
            });
        }
        Ok(())
    }

    fn bad_vectors(&self) -> RetrieveError {
        RetrieveError::BadVectors {
            embedder: self.embedder.clone(),
        }
    }
}
