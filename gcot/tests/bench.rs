//! The task suite played end to end with the offline reasoner: the figures the issue
//! asks of GCOT, and SayPlan's on the same graphs for contrast. With the `minilm`
//! feature the same run uses all-MiniLM-L6-v2 retrieval.

use std::path::PathBuf;
use std::sync::Arc;

use serp_embed::{HashEmbedder, TextEmbedder};
use serp_gcot::bench::{Bench, Episode, Summary, summarise};
use serp_gcot::suite::{TaskKind, load_suite};
use serp_gcot::{Encoding, EngineSettings, Limits, OfflineReasoner, TokenCounter};
use serp_gcot_api::Method;

fn run(embedder: Arc<dyn TextEmbedder>) -> (Vec<Episode>, Vec<Summary>) {
    let suite = load_suite(&PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("suite")).unwrap();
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
    (episodes, summaries)
}

fn find(summaries: &[Summary], method: Method, kind: TaskKind) -> &Summary {
    summaries
        .iter()
        .find(|s| s.method == method && s.kind == kind)
        .expect("a summary per method and kind")
}

fn check(episodes: &[Episode], summaries: &[Summary]) {
    for s in summaries {
        println!(
            "{:?} {:?}: SR {:.3} RGTR {:.3} tokens/plan {:.0}",
            s.method, s.kind, s.success_rate, s.rgtr, s.graph_tokens_per_plan
        );
    }
    // 6 houses × 30 tasks × 2 methods, and the injected failures were met and reported.
    assert_eq!(episodes.len(), 360);
    assert!(episodes.iter().filter(|e| !e.feedback.is_empty()).count() >= 60);
    let gs = find(summaries, Method::Gcot, TaskKind::Searching);
    let gp = find(summaries, Method::Gcot, TaskKind::Planning);
    assert!(
        gs.success_rate >= 0.95,
        "GCOT searching SR {}",
        gs.success_rate
    );
    assert!(
        gp.success_rate >= 0.90,
        "GCOT planning SR {}",
        gp.success_rate
    );
    assert!(gs.rgtr >= 0.95, "GCOT searching RGTR {}", gs.rgtr);
    assert!(gp.rgtr >= 0.85, "GCOT planning RGTR {}", gp.rgtr);
    // SayPlan expands whole rooms at every step: far more graph text per plan.
    for kind in [TaskKind::Searching, TaskKind::Planning] {
        let s = find(summaries, Method::Sayplan, kind);
        let g = find(summaries, Method::Gcot, kind);
        assert!(
            s.graph_tokens_per_plan > 5.0 * g.graph_tokens_per_plan,
            "{kind:?}"
        );
    }
}

#[test]
fn gcot_meets_its_targets_on_the_suite_with_the_hashing_embedder() {
    let (episodes, summaries) = run(Arc::new(HashEmbedder::default()));
    check(&episodes, &summaries);
}

#[cfg(feature = "minilm")]
#[test]
fn gcot_meets_its_targets_on_the_suite_with_minilm() {
    let model = serp_embed::MiniLm::load_default().expect("scripts/fetch-minilm was run");
    let (episodes, summaries) = run(Arc::new(model));
    check(&episodes, &summaries);
}
