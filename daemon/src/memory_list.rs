//! `serpd memory list`: what a parameter memory holds — one line per entry (time, source,
//! outcome, P, caption), then the damaged byte ranges — or the same as JSON. The store is
//! read without locking ([`Store::read`]), so it can be listed beside a running daemon.

use crate::dump::rfc3339;
use crate::param_memory::params_text;
use serde::Serialize;
use serp_core::ase::Tunables;
use serp_core::kinematics::Pose;
use serp_core::sensitivity::LossWeights;
use serp_memory::{Contents, Damage, DamageKind, Entry, Outcome, Store};
use std::path::Path;
use std::time::{Duration, UNIX_EPOCH};

/// Output format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum Format {
    /// One line per entry and per damaged range.
    #[default]
    Text,
    /// `{file, entries: [...], damage: [...]}`, pretty-printed.
    Json,
}

/// One entry as listed in JSON: the store's record without its embedding vector.
#[derive(Serialize)]
struct Listed<'a> {
    /// RFC 3339 UTC.
    time: String,
    time_unix_s: u64,
    robot_id: &'a str,
    source: &'a str,
    outcome: Outcome,
    params: Tunables,
    loss_weights: LossWeights,
    pose: Pose,
    caption: &'a str,
    /// Which embedder made the stored embedding.
    embedder: &'a str,
    /// Which captioner wrote the caption (`describer`, `vlm:<model>`).
    captioner: &'a str,
}

/// The JSON listing.
#[derive(Serialize)]
struct Listing<'a> {
    file: String,
    entries: Vec<Listed<'a>>,
    damage: &'a [Damage],
}

/// The listing of the store at `path` in `format` (ends with a newline). Errors: the file
/// cannot be read.
pub fn list(path: &Path, format: Format) -> Result<String, String> {
    let contents = Store::read(path).map_err(|e| e.to_string())?;
    Ok(match format {
        Format::Text => text(path, &contents),
        Format::Json => json(path, &contents),
    })
}

fn text(path: &Path, contents: &Contents) -> String {
    let mut out = String::new();
    for e in &contents.entries {
        out.push_str(&format!(
            "{}  {:<16} {:<12} {}  {}\n",
            time(e.time_unix_s),
            e.source,
            outcome(e.outcome),
            params_text(&e.params),
            e.caption
        ));
    }
    for d in &contents.damage {
        out.push_str(&format!(
            "damaged: bytes {}..{}: {}\n",
            d.start,
            d.end,
            damage(d.kind)
        ));
    }
    out.push_str(&format!(
        "{}: {} entries, {} damaged ranges\n",
        path.display(),
        contents.entries.len(),
        contents.damage.len()
    ));
    out
}

fn json(path: &Path, contents: &Contents) -> String {
    let listing = Listing {
        file: path.display().to_string(),
        entries: contents.entries.iter().map(listed).collect(),
        damage: &contents.damage,
    };
    let mut text = serde_json::to_string_pretty(&listing)
        .expect("strings, numbers and finite-or-null floats always serialise");
    text.push('\n');
    text
}

fn listed(e: &Entry) -> Listed<'_> {
    Listed {
        time: time(e.time_unix_s),
        time_unix_s: e.time_unix_s,
        robot_id: &e.robot_id,
        source: &e.source,
        outcome: e.outcome,
        params: e.params,
        loss_weights: e.loss_weights,
        pose: e.pose,
        caption: &e.caption,
        embedder: &e.embedding.embedder,
        captioner: &e.embedding.captioner,
    }
}

fn time(unix_s: u64) -> String {
    rfc3339(UNIX_EPOCH + Duration::from_secs(unix_s))
}

/// `verified 2`, `failed 0`: how it ended, after how many epochs.
fn outcome(o: Outcome) -> String {
    match o {
        Outcome::Verified { epochs } => format!("verified {epochs}"),
        Outcome::Failed { epochs } => format!("failed {epochs}"),
    }
}

fn damage(kind: DamageKind) -> &'static str {
    match kind {
        DamageKind::TornTail => "torn last record (cut off before the next append)",
        DamageKind::Corrupt => "corrupt record (skipped)",
        DamageKind::Undecodable => "record this version cannot decode (kept)",
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::param_memory::{ParamMemory, Record};
    use serp_memory::Caption;

    /// A store with a memorized and an imported entry, and a torn third record.
    fn store(dir: &Path) -> std::path::PathBuf {
        let path = dir.join("params.mem");
        let memory = ParamMemory::open(&path, "hunter-7").unwrap();
        let record = |source: &str, outcome, eta| Record {
            params: Tunables {
                eta,
                ..Tunables::default()
            },
            weights: LossWeights::default(),
            outcome,
            source: source.into(),
            time_unix_s: 1_790_000_000,
        };
        for (caption, r) in [
            (
                "corridor 2.4 m wide",
                record("memorize", Outcome::Verified { epochs: 0 }, 0.3162),
            ),
            (
                "tight gap ahead",
                record("import:f.json", Outcome::Failed { epochs: 20 }, 10.0),
            ),
        ] {
            let scene = memory.captioned(
                Pose::new(4.0, 0.0, 0.0),
                Caption::by_describer(caption.into()),
            );
            memory.add(&scene.unwrap(), r).unwrap();
        }
        drop(memory);
        // A crash half-way through a third record: half of the first one's bytes.
        let mut bytes = std::fs::read(&path).unwrap();
        let torn = bytes[..bytes.len() / 4].to_vec();
        bytes.extend(torn);
        std::fs::write(&path, bytes).unwrap();
        path
    }

    #[test]
    fn entries_and_damage_are_listed_one_line_each() {
        let dir = tempfile::tempdir().unwrap();
        let path = store(dir.path());
        let _daemon = Store::open(&path).unwrap();
        let text = list(&path, Format::Text).unwrap();
        print!("{text}");
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines.len(), 4, "{text}");
        assert!(
            lines[0].starts_with("2026-09-21T14:13:20Z  memorize"),
            "{}",
            lines[0]
        );
        assert!(lines[0].contains("verified 0") && lines[0].contains("eta 0.3162"));
        assert!(lines[0].ends_with("corridor 2.4 m wide"));
        assert!(lines[1].contains("import:f.json") && lines[1].contains("failed 20"));
        assert!(lines[2].starts_with("damaged: bytes") && lines[2].contains("torn"));
        assert!(lines[3].ends_with("params.mem: 2 entries, 1 damaged ranges"));
    }

    #[test]
    fn the_json_listing_has_every_field_but_the_vectors() {
        let dir = tempfile::tempdir().unwrap();
        let path = store(dir.path());
        let doc: serde_json::Value =
            serde_json::from_str(&list(&path, Format::Json).unwrap()).unwrap();
        let first = &doc["entries"][0];
        assert_eq!(first["source"], "memorize");
        assert_eq!(
            first["outcome"],
            serde_json::json!({"result": "verified", "epochs": 0})
        );
        assert_eq!(first["params"]["eta"], 0.3162);
        assert_eq!(first["robot_id"], "hunter-7");
        assert!(first["embedder"].as_str().is_some() && first.get("vector").is_none());
        assert_eq!(first["captioner"], serp_memory::DESCRIBER);
        assert_eq!(doc["damage"][0]["kind"], "torn_tail");
        let missing = list(&dir.path().join("none.mem"), Format::Text).unwrap_err();
        assert!(missing.contains("none.mem"), "{missing}");
    }
}
