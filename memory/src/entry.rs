//! One remembered parameter set and the scene it was used in.

use serde::{Deserialize, Serialize};
use serp_core::ase::Tunables;
use serp_core::kinematics::Pose;
use serp_core::sensitivity::LossWeights;
use serp_embed::{EmbedError, TextEmbedder};

use crate::caption::{Caption, DESCRIBER};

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
/// embedders (or widths), or of captions by different captioners, are never compared.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CaptionEmbedding {
    /// [`TextEmbedder::name`] of the embedder.
    pub embedder: String,
    /// Vector length ([`TextEmbedder::dim`]).
    pub dim: usize,
    /// The L2-normalised vector.
    pub vector: Vec<f32>,
    /// [`SceneCaptioner::name`](crate::SceneCaptioner::name) of the caption's captioner;
    /// entries written before captions were labelled are the describer's.
    #[serde(default = "describer")]
    pub captioner: String,
}

fn describer() -> String {
    DESCRIBER.into()
}

impl CaptionEmbedding {
    /// Embeds `caption` with `embedder`.
    pub fn of(caption: &Caption, embedder: &dyn TextEmbedder) -> Result<Self, EmbedError> {
        Ok(CaptionEmbedding {
            embedder: embedder.name().to_owned(),
            dim: embedder.dim(),
            vector: embedder.embed(&caption.text)?,
            captioner: caption.captioner.clone(),
        })
    }

    /// Whether `other` embeds a caption of the same captioner by the same embedder with the
    /// same width (so a cosine of the two means something).
    pub fn comparable(&self, other: &CaptionEmbedding) -> bool {
        self.same_captioner(other)
            && self.embedder == other.embedder
            && self.dim == other.dim
            && self.vector.len() == self.dim
    }

    /// Whether `other`'s caption was written by the same captioner (whose captions can be
    /// compared at all, by any one embedder).
    pub fn same_captioner(&self, other: &CaptionEmbedding) -> bool {
        self.captioner == other.captioner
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_embedding_without_a_captioner_is_the_describers() {
        let old = r#"{"embedder": "hash-256", "dim": 1, "vector": [1.0]}"#;
        let e: CaptionEmbedding = serde_json::from_str(old).unwrap();
        assert_eq!(e.captioner, DESCRIBER);
        let vlm = CaptionEmbedding {
            captioner: "vlm:m".into(),
            ..e.clone()
        };
        assert!(e.comparable(&e.clone()) && !e.comparable(&vlm));
    }
}
