//! One remembered parameter set and the scene it was used in.

use serde::{Deserialize, Serialize};
use serp_core::ase::Tunables;
use serp_core::kinematics::Pose;
use serp_core::sensitivity::LossWeights;
use serp_embed::{EmbedError, TextEmbedder};

/// How the run with these parameters ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "result", rename_all = "snake_case")]
pub enum Outcome {
    /// The task succeeded with these parameters after `epochs` ASE epochs (0: the initial
    /// parameters worked at once). Only verified entries are recalled.
    Verified {
        /// ASE epochs used before success.
        epochs: u32,
    },
    /// The run failed with these parameters after `epochs` ASE epochs; kept as a record
    /// of what did not work, never recalled as P⁽⁰⁾.
    Failed {
        /// ASE epochs used before giving up.
        epochs: u32,
    },
}

impl Outcome {
    /// Whether the parameters were verified by a successful run.
    pub fn is_verified(&self) -> bool {
        matches!(self, Outcome::Verified { .. })
    }
}

/// A caption's embedding together with what produced it, so vectors of different
/// embedders (or widths) are never compared.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaptionEmbedding {
    /// [`TextEmbedder::name`] of the embedder.
    pub embedder: String,
    /// Vector length ([`TextEmbedder::dim`]).
    pub dim: usize,
    /// The L2-normalised vector.
    pub vector: Vec<f32>,
}

impl CaptionEmbedding {
    /// Embeds `caption` with `embedder`.
    pub fn of(caption: &str, embedder: &dyn TextEmbedder) -> Result<Self, EmbedError> {
        Ok(CaptionEmbedding {
            embedder: embedder.name().to_owned(),
            dim: embedder.dim(),
            vector: embedder.embed(caption)?,
        })
    }

    /// Whether `other` comes from the same embedder with the same width (so a cosine of
    /// the two means something).
    pub fn comparable(&self, other: &CaptionEmbedding) -> bool {
        self.embedder == other.embedder && self.dim == other.dim && self.vector.len() == self.dim
    }
}

/// One remembered parameter set: the record type of the [`Store`](crate::Store).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// When the outcome was recorded [unix seconds, UTC].
    pub time_unix_s: u64,
    /// Which robot ran it (the config's robot id): entries from other robots are still
    /// recalled, the id is for the operator's records.
    pub robot_id: String,
    /// World pose of the robot where the scene was captioned [m, m, rad].
    pub pose: Pose,
    /// The scene caption the embedding was made from.
    pub caption: String,
    /// The MPC parameters P that were used.
    pub params: Tunables,
    /// The loss weights (α, β, γ, ω) that were used.
    pub loss_weights: LossWeights,
    /// How the run ended.
    pub outcome: Outcome,
    /// Where the entry came from: `"ase"`, `"memorize"`, `"import:<file>"`.
    pub source: String,
    /// The caption's embedding.
    pub embedding: CaptionEmbedding,
}
