//! The task suite played end to end with the offline reasoner: floors under the figures
//! `serp-gcot bench` reports (README), so a change that loses ground fails here. The
//! hashing embedder reads no meaning, so it plans the tasks that name their targets and
//! refuses the rest; all-MiniLM-L6-v2 (feature `minilm`) is measured on the label-only
//! houses, the bench's headline, on both splits.

use std::path::PathBuf;
use std::sync::Arc;

use serp_embed::{HashEmbedder, TextEmbedder};
use serp_gcot::bench::{Bench, Episode, Summary, summarise};
use serp_gcot::suite::{Split, TaskKind, Variant, load_suite};
use serp_gcot::{Encoding, EngineSettings, Limits, OfflineReasoner, TokenCounter};
use serp_gcot_api::Method;

fn run(embedder: Arc<dyn TextEmbedder>, variant: Variant) -> (Vec<Episode>, Vec<Summary>) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("suite");
    let suite = load_suite(&dir, variant).unwrap();
    let methods = vec![Method::Gcot, Method::Sayplan];
    let bench = Bench {
        reasoner: Arc::new(OfflineReasoner::new(embedder.clone(), Some(0.6))),
        embedder,
        counter: TokenCounter::new(Encoding::O200kBase),
        settings: EngineSettings {
            limits: Limits {
                robot_width: Some(0.6),
                ..Limits::default()
            },
            ..EngineSettings::default()
        },
        methods: methods.clone(),
    };
    let mut episodes = Vec::new();
    for house in &suite {
        episodes.extend(bench.run_house(house, &mut |_| {}).unwrap());
    }
    let summaries = summarise(&episodes, &methods);
    for s in &summaries {
        println!(
            "{:?} {:?} {:?} {:?}: SR {:.3} RGTR {:.3} tokens/plan {:.0}",
            s.variant, s.split, s.method, s.kind, s.success_rate, s.rgtr, s.graph_tokens_per_plan
        );
    }
    (episodes, summaries)
}

fn find(summaries: &[Summary], split: Split, method: Method, kind: TaskKind) -> &Summary {
    summaries
        .iter()
        .find(|s| (s.split, s.method, s.kind) == (split, method, kind))
        .expect("a summary per split, method and kind")
}

/// What holds whatever the embedder: every task played by both methods, the injected
/// failures met, GCOT sending a small part of the graph and SayPlan far more.
fn check_shape(episodes: &[Episode], summaries: &[Summary]) {
    // 6 houses × 34 tasks × 2 methods.
    assert_eq!(episodes.len(), 408);
    assert!(episodes.iter().filter(|e| !e.feedback.is_empty()).count() >= 40);
    for split in Split::ALL {
        for kind in [TaskKind::Searching, TaskKind::Planning] {
            let g = find(summaries, split, Method::Gcot, kind);
            let s = find(summaries, split, Method::Sayplan, kind);
            assert!(g.rgtr >= 0.85, "GCOT {split:?} {kind:?} RGTR {}", g.rgtr);
            assert!(
                s.graph_tokens_per_plan > 5.0 * g.graph_tokens_per_plan,
                "{split:?} {kind:?}"
            );
        }
    }
}

#[test]
fn with_the_hashing_embedder_named_targets_are_planned_and_nothing_is_guessed() {
    let (episodes, summaries) = run(Arc::new(HashEmbedder::default()), Variant::LabelOnly);
    check_shape(&episodes, &summaries);
    for split in Split::ALL {
        let refused = find(&summaries, split, Method::Gcot, TaskKind::Unservable);
        assert_eq!(refused.success_rate, 1.0, "{split:?}: a hash guessed");
        let s = find(&summaries, split, Method::Gcot, TaskKind::Searching);
        assert!(
            s.success_rate >= 0.45,
            "{split:?} searching SR {}",
            s.success_rate
        );
    }
}

#[cfg(feature = "minilm")]
#[test]
fn with_minilm_label_only_houses_are_planned_by_meaning() {
    let model = serp_embed::MiniLm::load_default().expect("scripts/fetch-minilm was run");
    let (episodes, summaries) = run(Arc::new(model), Variant::LabelOnly);
    check_shape(&episodes, &summaries);
    for split in Split::ALL {
        let floor = |kind, min: f64| {
            let s = find(&summaries, split, Method::Gcot, kind);
            assert!(
                s.success_rate >= min,
                "{split:?} {kind:?} SR {}",
                s.success_rate
            );
        };
        floor(TaskKind::Searching, 0.70);
        floor(TaskKind::Planning, 0.30);
        floor(TaskKind::Unservable, 0.50);
    }
}
