//! `serpd memory import DUMP.json`: the verified local-replanning episodes of a field dump
//! (`serpd params dump --format json`, its `ase_history`) into the parameter memory.
//!
//! Each episode that ended `verified` with a scene caption becomes one entry: the P and loss
//! weights of its verified epoch (the last), `Verified { epochs: n }` with its n epochs, the
//! pose of its first failure, the time it started, the dump's robot id and the source
//! `import:<file name>`. The caption is embedded as the daemon embeds its own
//! ([`ParamMemory::captioned`], the config's `[ase] embedder`), labelled with the episode's captioner (the describer for
//! dumps that do not name one).
//!
//! Skipped and counted: episodes that did not verify, episodes without a caption (no memory
//! on the robot), episodes verified with recalled parameters and no epoch (the dump does not
//! carry their loss weights; the memory they came from has them), and entries already in
//! the store (same caption, P and source), so importing a dump twice adds nothing. An
//! episode without a pose — a dump of a serpd from before episodes had one — is imported at
//! (0, 0, 0) and counted; the pose is for the operator, recall reads the caption.
//!
//! The whole dump is read and checked before the store is opened: JSON syntax, the fields
//! read (by their JSON path), each imported P against the parameter table, each weight within
//! `WEIGHT_BOUNDS`, the start time. A malformed dump is an error naming the file and what is
//! wrong, and nothing is written. Only a regular file of at most 16 MiB is read
//! ([`regular_file`]).

use crate::dump::parse_rfc3339;
use crate::param_memory::{ParamMemory, Record, Scene, SharedEmbedder};
use crate::recovery::EpisodeEnd;
use crate::regular_file;
use serde::Deserialize;
use serde::de::IgnoredAny;
use serp_core::ase::{Tunables, WEIGHT_BOUNDS, WEIGHT_NAMES, weights_to_array};
use serp_core::kinematics::Pose;
use serp_core::params::PlannerParams;
use serp_core::sensitivity::LossWeights;
use serp_memory::{Caption, DESCRIBER, Outcome};
use std::fmt;
use std::path::Path;

/// Largest dump an import reads [bytes] (16 MiB): a JSON field dump with the whole ASE history
/// ([`EPISODES_KEPT`](crate::recovery::EPISODES_KEPT) episodes and their epochs) is a few
/// hundred kB.
const DUMP_LIMIT: u64 = 16 << 20;

/// The fields of a JSON dump that an import reads.
#[derive(Deserialize)]
struct Dump {
    robot_id: String,
    ase_history: Vec<Episode>,
}

/// The fields of one [`EpisodeReport`](crate::recovery::EpisodeReport) that an import reads.
#[derive(Deserialize)]
struct Episode {
    started: String,
    #[serde(default)]
    pose: Option<Pose>,
    scene: Option<String>,
    /// Who wrote `scene`; dumps of older versions lack it (the describer's, then).
    #[serde(default)]
    captioner: Option<String>,
    epochs: Vec<Epoch>,
    end: EpisodeEnd,
}

/// The fields of one epoch that an import reads.
#[derive(Deserialize)]
struct Epoch {
    params: Tunables,
    weights: LossWeights,
    outcome: Option<EpochOutcome>,
}

/// An epoch's outcome as dumped: `"verified"` or `{"failed": kind}`.
#[derive(Deserialize)]
#[serde(rename_all = "snake_case")]
enum EpochOutcome {
    Verified,
    Failed(IgnoredAny),
}

/// What an import did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Imported {
    /// The dump's file name.
    pub file: String,
    /// Episodes in the dump.
    pub episodes: usize,
    /// Entries appended.
    pub added: usize,
    /// Entries the store had already.
    pub present: usize,
    /// Episodes that did not end verified.
    pub not_verified: usize,
    /// Verified episodes without a scene caption.
    pub no_caption: usize,
    /// Verified episodes with no epoch (recalled parameters).
    pub no_epoch: usize,
    /// Imported episodes without a pose, stored at (0, 0, 0).
    pub no_pose: usize,
}

/// Why an import did not complete.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum ImportError {
    /// The dump cannot be read or is malformed (names the file and what is wrong); nothing
    /// was written.
    Dump(String),
    /// The store cannot be opened or appended to; entries appended before stay (a repeated
    /// import skips them).
    Store(String),
}

impl fmt::Display for ImportError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ImportError::Dump(e) | ImportError::Store(e) => f.write_str(e),
        }
    }
}

impl std::error::Error for ImportError {}

/// One entry to append, checked.
struct Pending {
    pose: Pose,
    caption: Caption,
    record: Record,
}

/// Imports the dump at `dump` into the store at `store`, embedding with `embedder` (see
/// the module doc).
pub fn import(
    dump: &Path,
    store: &Path,
    embedder: &SharedEmbedder,
) -> Result<Imported, ImportError> {
    let file = dump.file_name().map_or_else(
        || dump.display().to_string(),
        |n| n.to_string_lossy().into(),
    );
    let bad = |e: String| ImportError::Dump(format!("{}: {e}", dump.display()));
    let text = regular_file::read_to_string(dump, DUMP_LIMIT)
        .map_err(|e| bad(format!("cannot read: {e}")))?;
    let (robot_id, pending, mut done) = check(&text, &file).map_err(bad)?;
    let memory = ParamMemory::open(store, &robot_id)
        .map_err(ImportError::Store)?
        .with_embedder(embedder.clone());
    let scenes: Vec<Scene> = pending
        .iter()
        .map(|p| memory.captioned(p.pose, p.caption.clone()))
        .collect::<Result<_, _>>()
        .map_err(|e| bad(format!("a caption does not embed: {e}")))?;
    for (p, scene) in pending.into_iter().zip(&scenes) {
        if memory.add(scene, p.record).map_err(ImportError::Store)? {
            done.added += 1;
        } else {
            done.present += 1;
        }
    }
    Ok(done)
}

/// The robot id and the entries of dump `text` (file name `file`), with the counts of what
/// is skipped; errors name the JSON path.
fn check(text: &str, file: &str) -> Result<(String, Vec<Pending>, Imported), String> {
    let mut de = serde_json::Deserializer::from_str(text);
    let dump: Dump = serde_path_to_error::deserialize(&mut de).map_err(|e| {
        let path = e.path().to_string();
        let at = if path == "." {
            String::new()
        } else {
            format!("{path}: ")
        };
        format!("not a JSON field dump: {at}{}", e.inner())
    })?;
    let mut done = Imported {
        file: file.to_owned(),
        episodes: dump.ase_history.len(),
        ..Imported::default()
    };
    let source = format!("import:{file}");
    let mut pending = Vec::new();
    for (i, episode) in dump.ase_history.iter().enumerate() {
        let at = format!("ase_history[{i}]");
        if let Some(p) = entry(episode, &source, &mut done).map_err(|e| format!("{at}.{e}"))? {
            pending.push(p);
        }
    }
    Ok((dump.robot_id, pending, done))
}

/// The entry of `episode`, or `None` if it is skipped (counted in `done`); errors start
/// with the field's path within the episode.
fn entry(episode: &Episode, source: &str, done: &mut Imported) -> Result<Option<Pending>, String> {
    let caption = episode.scene.as_deref().filter(|c| !c.trim().is_empty());
    let (caption, last) = match (&episode.end, caption, episode.epochs.last()) {
        (EpisodeEnd::Verified, Some(c), Some(last)) => (c, last),
        (EpisodeEnd::Verified, None, _) => return skip(&mut done.no_caption),
        (EpisodeEnd::Verified, Some(_), None) => return skip(&mut done.no_epoch),
        _ => return skip(&mut done.not_verified),
    };
    let k = episode.epochs.len() - 1;
    if !matches!(last.outcome, Some(EpochOutcome::Verified)) {
        return Err(format!(
            "epochs[{k}].outcome: the episode verified, its last epoch did not"
        ));
    }
    last.params
        .apply(&PlannerParams::default())
        .map_err(|e| format!("epochs[{k}].params: {e}"))?;
    check_weights(&last.weights).map_err(|e| format!("epochs[{k}].weights.{e}"))?;
    let time_unix_s = parse_rfc3339(&episode.started).ok_or_else(|| {
        format!(
            "started: {:?} is not a time like 2026-12-13T17:05:09Z",
            episode.started
        )
    })?;
    if episode.pose.is_none() {
        done.no_pose += 1;
    }
    Ok(Some(Pending {
        pose: episode.pose.unwrap_or_default(),
        caption: Caption {
            text: caption.to_owned(),
            captioner: episode.captioner.as_deref().unwrap_or(DESCRIBER).to_owned(),
        },
        record: Record {
            params: last.params,
            weights: last.weights,
            outcome: Outcome::Verified {
                epochs: u32::try_from(episode.epochs.len()).unwrap_or(u32::MAX),
            },
            source: source.to_owned(),
            time_unix_s,
        },
    }))
}

fn skip(count: &mut usize) -> Result<Option<Pending>, String> {
    *count += 1;
    Ok(None)
}

/// Every weight finite and within [`WEIGHT_BOUNDS`]; the error names the first that is not.
fn check_weights(w: &LossWeights) -> Result<(), String> {
    let (lo, hi) = WEIGHT_BOUNDS;
    match WEIGHT_NAMES
        .iter()
        .zip(weights_to_array(w))
        .find(|(_, v)| !(lo..=hi).contains(v))
    {
        Some((name, v)) => Err(format!("{name}: {v} is outside [{lo}, {hi}]")),
        None => Ok(()),
    }
}

impl fmt::Display for Imported {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "import {}: episodes {}, entries added {}, already remembered {}",
            self.file, self.episodes, self.added, self.present
        )?;
        let skipped = [
            (self.not_verified, "not verified"),
            (self.no_caption, "no scene caption"),
            (self.no_epoch, "recalled parameters, no epoch"),
        ];
        for (why, n) in skipped.iter().filter(|(n, _)| *n > 0).map(|(n, w)| (w, n)) {
            write!(f, "; skipped ({why}) {n}")?;
        }
        if self.no_pose > 0 {
            write!(f, "; no pose, stored at (0, 0, 0): {}", self.no_pose)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dump::{DumpInfo, to_json};
    use crate::recovery::{EpisodeReport, EpochReport};
    use crate::state::Goal;
    use serp_core::ase::{EpochKind, EpochRecord, FailureKind, Outcome as EpochResult};
    use serp_memory::Store;
    use std::path::PathBuf;
    use std::time::{Duration, UNIX_EPOCH};

    const CAPTION: &str = "corridor 2.4 m wide; tight gap ahead 1.2 m at 1.5 m; speed 0 m/s";
    const STARTED: u64 = 1_790_000_000;

    /// An epoch proposing η = `eta`, with its retry's outcome.
    fn epoch(k: usize, eta: f64, outcome: EpochResult) -> EpochReport {
        EpochReport {
            record: EpochRecord {
                k,
                kind: EpochKind::Ad,
                failure: FailureKind::Stationary,
                loss: 3.0,
                gradient: Default::default(),
                params: Tunables {
                    eta,
                    ..Tunables::default()
                },
                weights: LossWeights {
                    gamma: 0.5,
                    ..LossWeights::default()
                },
                outcome: Some(outcome),
                reason: "AD".into(),
            },
            compute_ms: 1.0,
            advisor_ms: 0.0,
        }
    }

    /// The captioner of the episodes' scenes.
    const VLM: &str = "vlm:qwen-vl";

    /// An episode that ended `end` after `epochs`, captioned `scene` by [`VLM`].
    fn episode(scene: Option<&str>, epochs: Vec<EpochReport>, end: EpisodeEnd) -> EpisodeReport {
        EpisodeReport {
            started: crate::dump::rfc3339(UNIX_EPOCH + Duration::from_secs(STARTED)),
            goal: Goal {
                x: 16.0,
                y: 0.0,
                yaw: None,
            },
            failure: "stationary at …".into(),
            pose: Pose::new(4.2, 0.1, 0.05),
            scene: scene.map(Into::into),
            captioner: scene.map(|_| VLM.into()),
            recalled: None,
            initial: Tunables::default(),
            epochs,
            end,
            layer: serp_core::ase::Layer::Local,
            plan_margin: None,
        }
    }

    /// The JSON dump text of `serpd params dump --format json` with `episodes`.
    fn dump_text(episodes: &[EpisodeReport]) -> String {
        dump_of(serde_json::to_value(episodes).unwrap())
    }

    /// The JSON dump text with the ASE history `history`.
    fn dump_of(history: serde_json::Value) -> String {
        let info = DumpInfo {
            robot_id: "hunter-7",
            time: UNIX_EPOCH + Duration::from_secs(STARTED + 100),
            config_hash: 1,
            ase_history: &history,
        };
        to_json(&PlannerParams::default(), &info)
    }

    /// A verified episode (η 10 → 5 failed → 2 verified), an exhausted one, one without a
    /// caption.
    fn field_dump() -> Vec<EpisodeReport> {
        let failed = EpochResult::Failed(FailureKind::Stationary);
        let repaired = vec![epoch(0, 5.0, failed), epoch(1, 2.0, EpochResult::Verified)];
        vec![
            episode(Some(CAPTION), repaired.clone(), EpisodeEnd::Verified),
            episode(
                Some(CAPTION),
                vec![epoch(0, 5.0, failed)],
                EpisodeEnd::Exhausted,
            ),
            episode(None, repaired, EpisodeEnd::Verified),
        ]
    }

    /// The embedder of a default config.
    fn hash() -> SharedEmbedder {
        crate::param_memory::embedder(&crate::config::AseConfig::default()).unwrap()
    }

    /// `text` written to `name` in a new directory; also returns the store path there.
    fn files(text: &str, name: &str) -> (tempfile::TempDir, PathBuf, PathBuf) {
        let dir = tempfile::tempdir().unwrap();
        let dump = dir.path().join(name);
        std::fs::write(&dump, text).unwrap();
        let store = dir.path().join("params.mem");
        (dir, dump, store)
    }

    #[test]
    fn a_verified_episode_becomes_an_entry_once() {
        let (_dir, dump, store) = files(&dump_text(&field_dump()), "field.json");
        let done = import(&dump, &store, &hash()).unwrap();
        println!("{done}");
        let counts = (done.episodes, done.added, done.present);
        assert_eq!(counts, (3, 1, 0));
        assert_eq!(
            (done.not_verified, done.no_caption, done.no_pose),
            (1, 1, 0)
        );
        let again = import(&dump, &store, &hash()).unwrap();
        assert_eq!((again.added, again.present), (0, 1), "idempotent");
        let entries = Store::open(&store).unwrap().entries().to_vec();
        assert_eq!(entries.len(), 1);
        let e = &entries[0];
        assert_eq!(
            (e.caption.as_str(), e.source.as_str()),
            (CAPTION, "import:field.json")
        );
        assert_eq!(e.embedding.captioner, VLM, "labelled as in the dump");
        assert_eq!(e.params.eta, 2.0, "the verified epoch's P");
        assert_eq!(e.loss_weights.gamma, 0.5);
        assert_eq!(e.outcome, Outcome::Verified { epochs: 2 });
        assert_eq!(
            (e.pose, e.time_unix_s),
            (Pose::new(4.2, 0.1, 0.05), STARTED)
        );
        assert_eq!(e.robot_id, "hunter-7");
    }

    #[test]
    fn a_dump_of_an_older_serpd_without_poses_or_captioners_imports_at_the_origin_as_described() {
        let mut history = serde_json::to_value(field_dump()).unwrap();
        for episode in history.as_array_mut().unwrap() {
            let fields = episode.as_object_mut().unwrap();
            fields.remove("pose");
            fields.remove("captioner");
        }
        let (_dir, dump, store) = files(&dump_of(history), "old.json");
        let done = import(&dump, &store, &hash()).unwrap();
        assert_eq!((done.added, done.no_pose), (1, 1), "{done}");
        let entries = Store::open(&store).unwrap().entries().to_vec();
        assert_eq!(entries[0].pose, Pose::default());
        assert_eq!(entries[0].embedding.captioner, DESCRIBER);
    }

    #[test]
    fn a_malformed_dump_names_the_file_and_the_field_and_writes_nothing() {
        let good = dump_text(&field_dump());
        let (_dir, dump, store) = files(&good, "good.json");
        import(&dump, &store, &hash()).unwrap();
        let before = std::fs::read(&store).unwrap();
        let started = &field_dump()[0].started;
        let mut nan = field_dump();
        nan[0].epochs[1].record.params.eta = f64::NAN;
        let mut wild = field_dump();
        wild[0].epochs[1].record.params.eta = 1e9;
        let mut weightless = field_dump();
        weightless[0].epochs[1].record.weights.omega = 0.0;
        let cases = [
            (good[..good.len() / 2].to_owned(), "EOF while parsing"),
            (
                good.replace("\"end\"", "\"ending\""),
                "ase_history[0]: missing field `end`",
            ),
            (
                dump_text(&nan),
                "ase_history[0].epochs[1].params.eta: invalid type: null",
            ),
            (
                dump_text(&wild),
                "epochs[1].params: MPC_ETA: 1000000000 is outside",
            ),
            (
                dump_text(&weightless),
                "epochs[1].weights.omega: 0 is outside [0.1, 10]",
            ),
            (
                good.replace(started, &started.replace('T', " ")),
                "ase_history[0].started",
            ),
            ("[]".into(), "expected struct Dump"),
        ];
        for (text, words) in cases {
            std::fs::write(&dump, &text).unwrap();
            let Err(ImportError::Dump(e)) = import(&dump, &store, &hash()) else {
                panic!("{words}: not a dump error");
            };
            assert!(
                e.contains("good.json") && e.contains(words),
                "{e}\nwanted: {words}"
            );
            assert_eq!(
                std::fs::read(&store).unwrap(),
                before,
                "{e}: store unchanged"
            );
        }
        let fresh = store.with_file_name("fresh.mem");
        assert!(import(&dump, &fresh, &hash()).is_err());
        assert!(!fresh.exists(), "a malformed dump creates no store");
        let zero = dump.with_file_name("zero.json");
        std::os::unix::fs::symlink("/dev/zero", &zero).unwrap();
        let Err(ImportError::Dump(e)) = import(&zero, &store, &hash()) else {
            panic!("/dev/zero: not a dump error");
        };
        assert!(
            e.contains("zero.json: cannot read: not a regular file"),
            "{e}"
        );
    }
}
