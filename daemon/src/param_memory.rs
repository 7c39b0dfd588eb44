//! The parameter memory on the robot (the paper's retrieval of P⁽⁰⁾): where a local
//! replanning episode verified its parameters, the scene is remembered; where the robot
//! fails in a scene like one remembered, it first retries with what worked there.
//!
//! Scenes are captioned from the scan around the failure by the configured
//! [`SceneCaptioner`] (`[ase] captions`): the deterministic [`SceneDescriber`] (corridor
//! width, narrowest gap ahead, clutter, nearest obstacle, speed; cheap enough for the control
//! thread), or a VLM ([`VlmCaptioner`], seconds). Captions are embedded by the configured
//! [`TextEmbedder`] (`[ase] embedder`): the deterministic [`HashEmbedder`] (microseconds),
//! or all-MiniLM-L6-v2 (feature `minilm`, ≈ 16 ms). When either takes long,
//! [`ParamMemory::scenes_block`] tells the control loop to caption, embed and recall on the
//! ASE thread. A caption is only ever compared with captions of the same captioner (a VLM's
//! fallback to the describer is labelled the describer's); entries embedded by another
//! embedder are re-embedded for the comparison (once, cached). The store is
//! `serp_memory`'s crash-safe append-only file, locked so that one daemon owns it; appends
//! (with their fsync) run on a thread of their own, never on the control thread.
//!
//! The same captions fill the memory off the robot: `serpd memory memorize` captions the
//! failures of a simulated drive with [`ParamMemory::scene`], exactly as the daemon does at a
//! failure, and `serpd memory import` embeds the captions of a field dump's episodes with
//! [`ParamMemory::captioned`]; both write with [`ParamMemory::add`].

use crate::config::{AseConfig, CaptionsKind, EmbedderKind};
use nalgebra::Vector2;
use serp_advisor::{MapView, VlmCaptionSettings, VlmCaptioner};
use serp_core::ase::Tunables;
use serp_core::footprint::Footprint;
use serp_core::kinematics::Pose;
use serp_core::sensitivity::LossWeights;
use serp_embed::{HashEmbedder, TextEmbedder};
use serp_llm::OpenAiClient;
use serp_memory::{
    Caption, CaptionEmbedding, Entry, Outcome, RecallConfig, ScanScene, SceneCaptioner,
    SceneDescriber, Store,
};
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

impl Scene {
    /// Name of the captioner that wrote the caption.
    pub fn captioner(&self) -> &str {
        &self.embedding.captioner
    }
}

/// A captioner shared by the control and ASE threads.
pub type SharedCaptioner = Arc<dyn SceneCaptioner + Send + Sync>;

/// The captioner `[ase] captions` names; a VLM draws `footprint` (body frame) in its scans.
pub fn captioner(ase: &AseConfig, footprint: &Footprint) -> Result<SharedCaptioner, String> {
    let describer = SceneDescriber::default();
    let openai = match (ase.captions, &ase.openai) {
        (CaptionsKind::Describer, _) => return Ok(Arc::new(describer)),
        (CaptionsKind::Vlm, Some(openai)) => openai,
        (CaptionsKind::Vlm, None) => return Err("ase.captions: vlm needs [ase.openai]".into()),
    };
    let client = OpenAiClient::new(openai).map_err(|e| format!("ase.openai: {e}"))?;
    let name = format!("vlm:{}", openai.model);
    info!(captioner = %name, url = %openai.base_url, "scene captions from a VLM");
    let settings = VlmCaptionSettings::new(name, MapView::new(footprint.clone()));
    Ok(Arc::new(VlmCaptioner::new(client, settings, describer)))
}

/// An embedder shared by the control and ASE threads.
pub type SharedEmbedder = Arc<dyn TextEmbedder>;

/// The embedder `[ase] embedder` names; MiniLM is loaded from `[ase] minilm_dir` here.
pub fn embedder(ase: &AseConfig) -> Result<SharedEmbedder, String> {
    let embedder = match ase.embedder {
        EmbedderKind::Hash => Arc::new(HashEmbedder::default()),
        EmbedderKind::Minilm => minilm(ase.minilm_dir.as_deref())?,
    };
    info!(embedder = embedder.name(), "caption embeddings");
    Ok(embedder)
}

#[cfg(feature = "minilm")]
fn minilm(dir: Option<&Path>) -> Result<SharedEmbedder, String> {
    let model = match dir {
        Some(dir) => serp_embed::MiniLm::load(dir),
        None => serp_embed::MiniLm::load_default(),
    };
    match model {
        Ok(model) => Ok(Arc::new(model)),
        Err(e) => Err(format!("ase.embedder: {e}")),
    }
}

#[cfg(not(feature = "minilm"))]
fn minilm(_: Option<&Path>) -> Result<SharedEmbedder, String> {
    Err("ase.embedder: \"minilm\" needs serpd built with `--features minilm`".into())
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

/// What a run in a scene ended with, to be remembered there.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    /// P that was used.
    pub params: Tunables,
    /// The loss weights that were used.
    pub weights: LossWeights,
    /// How it ended.
    pub outcome: Outcome,
    /// Where the record comes from: `"ase"`, `"memorize"`, `"import:<file>"`.
    pub source: String,
    /// When it ended [unix seconds, UTC].
    pub time_unix_s: u64,
}

/// Now [unix seconds, UTC] (0 for a clock before 1970).
pub fn now_unix_s() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// `p` in one line for people, `q_s 1 p_v 0.3162 eta 10 d_max 1 d_min 0.1` (at most four
/// decimals).
pub fn params_text(p: &Tunables) -> String {
    let values = Tunables::IDS.iter().zip(p.to_array());
    let fields: Vec<String> = values
        .map(|(id, v)| {
            let text = format!("{v:.4}");
            let short = text.trim_end_matches('0').trim_end_matches('.');
            format!("{} {short}", id.spec().key)
        })
        .collect();
    fields.join(" ")
}

/// Width of `footprint` across its heading [m]: what captions compare gaps with.
pub fn footprint_width(footprint: &Footprint) -> f64 {
    let ys = footprint.vertices().iter().map(|v| v.y);
    let (lo, hi) = ys.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), y| {
        (lo.min(y), hi.max(y))
    });
    if hi > lo { hi - lo } else { 0.0 }
}

/// The store, the captioner and the embedder; clones share them.
#[derive(Clone)]
pub struct ParamMemory {
    store: Arc<Mutex<Store>>,
    embedder: SharedEmbedder,
    captioner: SharedCaptioner,
    recall: RecallConfig,
    robot_id: String,
}

impl ParamMemory {
    /// Opens (or creates) the store at `path` for robot `robot_id`, captioning with the
    /// [`SceneDescriber`], embedding with the [`HashEmbedder`] and recalling at the default
    /// [`RecallConfig`]; a torn last record of an earlier crash is skipped and reported.
    pub fn open(path: &Path, robot_id: &str) -> Result<Self, String> {
        let store = Store::open(path).map_err(|e| e.to_string())?;
        for d in store.damage() {
            warn!(file = %path.display(), ?d, "parameter memory: damaged record skipped");
        }
        info!(file = %path.display(), entries = store.entries().len(), "parameter memory");
        Ok(ParamMemory {
            store: Arc::new(Mutex::new(store)),
            embedder: Arc::new(HashEmbedder::default()),
            captioner: Arc::new(SceneDescriber::default()),
            recall: RecallConfig::default(),
            robot_id: robot_id.to_owned(),
        })
    }

    /// The store at `path` for robot `robot_id` as `ase` configures it: its captioner
    /// (a VLM draws `footprint`), its embedder, its recall threshold.
    pub fn configured(
        path: &Path,
        robot_id: &str,
        ase: &AseConfig,
        footprint: &Footprint,
    ) -> Result<Self, String> {
        let recall = RecallConfig {
            min_similarity: ase.recall_similarity,
            ..RecallConfig::default()
        };
        let memory = ParamMemory::open(path, robot_id)?
            .with_captioner(captioner(ase, footprint)?)
            .with_embedder(embedder(ase)?);
        Ok(ParamMemory { recall, ..memory })
    }

    /// This memory captioning with `captioner`.
    pub fn with_captioner(self, captioner: SharedCaptioner) -> Self {
        ParamMemory { captioner, ..self }
    }

    /// This memory embedding with `embedder`.
    pub fn with_embedder(self, embedder: SharedEmbedder) -> Self {
        ParamMemory { embedder, ..self }
    }

    /// Whether captioning or embedding a scene may take milliseconds or more
    /// ([`SceneCaptioner::blocks`], [`TextEmbedder::blocks`]): never on the control thread
    /// then.
    pub fn scenes_block(&self) -> bool {
        self.captioner.blocks() || self.embedder.blocks()
    }

    /// The scene seen from `pose`: `world` are the perceived points (world frame),
    /// `width` the robot's width [m], `speed` its speed [m/s]. Blocks as long as the
    /// captioner takes.
    pub fn scene(
        &self,
        pose: Pose,
        world: &[Vector2<f64>],
        width: f64,
        speed: f64,
    ) -> Result<Scene, String> {
        let (s, c) = pose.theta.sin_cos();
        let scan = ScanScene {
            points: world
                .iter()
                .map(|p| {
                    let (dx, dy) = (p.x - pose.x, p.y - pose.y);
                    [c * dx + s * dy, -s * dx + c * dy]
                })
                .collect(),
            footprint_width: width,
            speed,
        };
        self.captioned(pose, self.captioner.caption(&scan))
    }

    /// The scene at `pose` that `caption` describes (embedded here).
    pub fn captioned(&self, pose: Pose, caption: Caption) -> Result<Scene, String> {
        let embedding =
            CaptionEmbedding::of(&caption, &*self.embedder).map_err(|e| e.to_string())?;
        Ok(Scene {
            pose,
            caption: caption.text,
            embedding,
        })
    }

    /// What was verified in the most similar remembered scene, if similar enough.
    pub fn recall(&self, scene: &Scene) -> Option<Recalled> {
        let store = crate::state::lock(&self.store);
        let r = store.initial_params(&scene.embedding, Some(&*self.embedder), &self.recall)?;
        Some(Recalled {
            params: r.params,
            weights: r.loss_weights,
            similarity: r.similarity,
        })
    }

    /// Remembers that `params` with `weights` were verified in `scene` after `epochs`
    /// epochs; written on a thread of its own (errors are logged).
    pub fn remember(&self, scene: &Scene, params: Tunables, weights: LossWeights, epochs: usize) {
        let entry = self.entry(
            scene,
            Record {
                params,
                weights,
                outcome: Outcome::Verified {
                    epochs: u32::try_from(epochs).unwrap_or(u32::MAX),
                },
                source: "ase".into(),
                time_unix_s: now_unix_s(),
            },
        );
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

    /// Appends `record` for `scene` now (durably, on this thread), unless an entry with the
    /// same caption (by the same captioner), parameters and source is there already:
    /// `Ok(false)` then.
    pub fn add(&self, scene: &Scene, record: Record) -> Result<bool, String> {
        let mut store = crate::state::lock(&self.store);
        let present = store.entries().iter().any(|e| {
            e.caption == scene.caption
                && e.embedding.captioner == scene.captioner()
                && e.params == record.params
                && e.source == record.source
        });
        if present {
            return Ok(false);
        }
        store
            .append(self.entry(scene, record))
            .map_err(|e| e.to_string())?;
        Ok(true)
    }

    fn entry(&self, scene: &Scene, record: Record) -> Entry {
        Entry {
            time_unix_s: record.time_unix_s,
            robot_id: self.robot_id.clone(),
            pose: scene.pose,
            caption: scene.caption.clone(),
            params: record.params,
            loss_weights: record.weights,
            outcome: record.outcome,
            source: record.source,
            embedding: scene.embedding.clone(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn add_skips_an_entry_already_there_and_what_it_adds_is_recalled() {
        let dir = tempfile::tempdir().unwrap();
        let memory = ParamMemory::open(&dir.path().join("m.mem"), "r").unwrap();
        let caption = "narrow corridor 1.6 m wide; clear ahead; speed 0.8 m/s";
        let scene = memory
            .captioned(
                Pose::new(1.0, 2.0, 0.5),
                Caption::by_describer(caption.into()),
            )
            .unwrap();
        let record = Record {
            params: Tunables {
                eta: 0.3,
                ..Tunables::default()
            },
            weights: LossWeights::default(),
            outcome: Outcome::Verified { epochs: 0 },
            source: "memorize".into(),
            time_unix_s: 7,
        };
        assert_eq!(memory.add(&scene, record.clone()), Ok(true));
        assert_eq!(
            memory.add(&scene, record.clone()),
            Ok(false),
            "same caption, P, source"
        );
        let elsewhere = Record {
            source: "import:d.json".into(),
            ..record.clone()
        };
        assert_eq!(memory.add(&scene, elsewhere), Ok(true));
        let recalled = memory.recall(&scene).unwrap();
        assert_eq!(recalled.params, record.params);
        assert!(recalled.similarity > 0.999, "{}", recalled.similarity);
        let store = crate::state::lock(&memory.store);
        let entry = &store.entries()[0];
        assert_eq!((entry.time_unix_s, entry.robot_id.as_str()), (7, "r"));
        assert_eq!((entry.pose, entry.caption.as_str()), (scene.pose, caption));
    }

    #[test]
    fn parameters_read_in_one_short_line() {
        let p = Tunables {
            p_v: 0.316_227_766,
            eta: 10.0,
            ..Tunables::default()
        };
        assert_eq!(
            params_text(&p),
            "q_s 1 p_v 0.3162 eta 10 d_max 0.5 d_min 0.1"
        );
    }
}
