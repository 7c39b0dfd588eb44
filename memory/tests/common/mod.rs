//! Entries for the store and recall tests.

use serp_core::ase::Tunables;
use serp_core::kinematics::Pose;
use serp_core::sensitivity::LossWeights;
use serp_embed::TextEmbedder;
use serp_memory::{Caption, CaptionEmbedding, Entry, Outcome};

/// Parameters told apart by `q_s`.
pub fn params(q_s: f64) -> Tunables {
    Tunables {
        q_s,
        p_v: 1.0,
        eta: 10.0,
        d_max: 1.0,
        d_min: 0.1,
    }
}

/// A verified entry of `caption` with [`params`]`(q_s)`, embedded by `embedder`.
pub fn entry(caption: &str, q_s: f64, embedder: &dyn TextEmbedder) -> Entry {
    Entry {
        time_unix_s: 1_765_000_000 + q_s as u64,
        robot_id: "hunter2-test".into(),
        pose: Pose {
            x: q_s,
            y: -1.5,
            theta: 0.25,
        },
        caption: caption.into(),
        params: params(q_s),
        loss_weights: LossWeights {
            alpha: 1.0,
            beta: 0.5,
            gamma: 2.0,
            omega: 1.0,
        },
        outcome: Outcome::Verified { epochs: 2 },
        source: "ase".into(),
        embedding: CaptionEmbedding::of(&Caption::by_describer(caption.into()), embedder)
            .expect("test captions embed"),
    }
}
