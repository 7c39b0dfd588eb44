//! The parameter memory on the robot (the paper's retrieval of P⁽⁰⁾): where a local
//! replanning episode verified its parameters, the scene is remembered; where the robot
//! fails in a scene like one remembered, it first retries with what worked there.
//!
//! Scenes are captioned by [`SceneDescriber`] from the scan around the failure (corridor
//! width, narrowest gap ahead, clutter, nearest obstacle, speed) and embedded by the
//! deterministic [`HashEmbedder`] (cheap enough for the control thread). The store is
//! `serp_memory`'s crash-safe append-only file, locked so that one daemon owns it; appends
//! (with their fsync) run on a thread of their own, never on the control thread.

use nalgebra::Vector2;
use serp_core::ase::Tunables;
use serp_core::kinematics::Pose;
use serp_core::sensitivity::LossWeights;
use serp_embed::HashEmbedder;
use serp_memory::{CaptionEmbedding, Entry, Outcome, RecallConfig, SceneDescriber, Store};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::{SystemTime, UNIX_EPOCH};
use tracing::{info, warn};

/// A captioned scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Where the robot was (world frame).
    pub pose: Pose,
    /// The caption.
    pub caption: String,
    embedding: CaptionEmbedding,
}

/// Parameters recalled for a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Recalled {
    /// P that was verified there.
    pub params: Tunables,
    /// The loss weights it was verified with.
    pub weights: LossWeights,
    /// Cosine similarity of the two captions' embeddings.
    pub similarity: f32,
}

/// The store, the captioner and the embedder.
pub struct ParamMemory {
    store: Arc<Mutex<Store>>,
    embedder: HashEmbedder,
    describer: SceneDescriber,
    recall: RecallConfig,
    robot_id: String,
}

impl ParamMemory {
    /// Opens (or creates) the store at `path` for robot `robot_id`; a torn last record of
    /// an earlier crash is skipped and reported.
    pub fn open(path: &Path, robot_id: &str) -> Result<Self, String> {
        let store = Store::open(path).map_err(|e| e.to_string())?;
        for d in store.damage() {
            warn!(file = %path.display(), ?d, "parameter memory: damaged record skipped");
        }
        info!(file = %path.display(), entries = store.entries().len(), "parameter memory");
        Ok(ParamMemory {
            store: Arc::new(Mutex::new(store)),
            embedder: HashEmbedder::default(),
            describer: SceneDescriber::default(),
            recall: RecallConfig::default(),
            robot_id: robot_id.to_owned(),
        })
    }

    /// The scene seen from `pose`: `world` are the perceived points (world frame),
    /// `width` the robot's width [m], `speed` its speed [m/s].
    pub fn scene(
        &self,
        pose: Pose,
        world: &[Vector2<f64>],
        width: f64,
        speed: f64,
    ) -> Result<Scene, String> {
        let (s, c) = pose.theta.sin_cos();
        let body: Vec<[f64; 2]> = world
            .iter()
            .map(|p| {
                let (dx, dy) = (p.x - pose.x, p.y - pose.y);
                [c * dx + s * dy, -s * dx + c * dy]
            })
            .collect();
        let caption = self.describer.describe(&body, width, speed);
        let embedding =
            CaptionEmbedding::of(&caption, &self.embedder).map_err(|e| e.to_string())?;
        Ok(Scene {
            pose,
            caption,
            embedding,
        })
    }

    /// What was verified in the most similar remembered scene, if similar enough.
    pub fn recall(&self, scene: &Scene) -> Option<Recalled> {
        let store = crate::state::lock(&self.store);
        let r = store.initial_params(&scene.embedding, Some(&self.embedder), &self.recall)?;
        Some(Recalled {
            params: r.params,
            weights: r.loss_weights,
            similarity: r.similarity,
        })
    }

    /// Remembers that `params` with `weights` were verified in `scene` after `epochs`
    /// epochs; written on a thread of its own (errors are logged).
    pub fn remember(&self, scene: &Scene, params: Tunables, weights: LossWeights, epochs: usize) {
        let entry = Entry {
            time_unix_s: SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map_or(0, |d| d.as_secs()),
            robot_id: self.robot_id.clone(),
            pose: scene.pose,
            caption: scene.caption.clone(),
            params,
            loss_weights: weights,
            outcome: Outcome::Verified {
                epochs: u32::try_from(epochs).unwrap_or(u32::MAX),
            },
            source: "ase".into(),
            embedding: scene.embedding.clone(),
        };
        let store = self.store.clone();
        let spawned = std::thread::Builder::new()
            .name("serpd-memory".into())
            .spawn(move || {
                if let Err(e) = crate::state::lock(&store).append(entry) {
                    warn!(error = %e, "parameter memory: not remembered");
                }
            });
        if let Err(e) = spawned {
            warn!(error = %e, "parameter memory: no thread to write");
        }
    }
}
