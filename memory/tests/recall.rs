//! Retrieval of P⁽⁰⁾ from scenes captioned by the SceneDescriber.

mod common;

use serp_embed::{HashEmbedder, TextEmbedder};
use serp_memory::{Caption, CaptionEmbedding, Outcome, RecallConfig, SceneDescriber, Store};

/// Points every 5 cm along a segment.
fn line(from: [f64; 2], to: [f64; 2]) -> Vec<[f64; 2]> {
    let n = ((to[0] - from[0]).hypot(to[1] - from[1]) / 0.05).round() as usize;
    (0..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            [
                from[0] + t * (to[0] - from[0]),
                from[1] + t * (to[1] - from[1]),
            ]
        })
        .collect()
}

/// Captions of four kinds of scene: corridors of two widths, a door, open space; `bump`
/// [m, m/s] widens the corridors and the door and speeds the robot up, for a scene seen
/// again a little differently.
fn scenes(bump: f64) -> [(&'static str, String); 4] {
    let d = SceneDescriber::default();
    let corridor = |half: f64| {
        let mut pts = line([-2.0, half + bump], [3.5, half + bump]);
        pts.extend(line([-2.0, -half], [3.5, -half]));
        pts
    };
    let mut door = corridor(1.4);
    door.extend(line([2.0, 0.5 + bump], [2.0, 1.5 + bump]));
    door.extend(line([2.0, -1.4], [2.0, -0.4]));
    let open = vec![[3.8, 1.0 + bump], [-2.5, -2.0]];
    [
        (
            "narrow corridor",
            d.describe(&corridor(0.6), 0.6, 0.4 + bump),
        ),
        ("wide corridor", d.describe(&corridor(1.6), 0.6, 1.3 + bump)),
        ("door", d.describe(&door, 0.6, 0.8 + bump)),
        ("open", d.describe(&open, 0.6, 1.8 + bump)),
    ]
}

/// A store holding the four scenes (q_s = 1, 2, 3, 4) and a failed run in the narrow
/// corridor with q_s = 99, embedded by `embedder`.
fn memory(dir: &std::path::Path, embedder: &dyn TextEmbedder) -> Store {
    let mut store = Store::open(dir.join("memory.serp")).unwrap();
    for (i, (_, caption)) in scenes(0.0).iter().enumerate() {
        store
            .append(common::entry(caption, i as f64 + 1.0, embedder))
            .unwrap();
    }
    let mut failed = common::entry(&scenes(0.0)[0].1, 99.0, embedder);
    failed.outcome = Outcome::Failed { epochs: 5 };
    store.append(failed).unwrap();
    store
}

/// Each scene, seen again a little differently, recalls its own P: it is the nearest, and
/// above `config`'s threshold.
fn nearest_scene_gives_its_params(embedder: &dyn TextEmbedder, config: &RecallConfig) {
    let dir = tempfile::tempdir().unwrap();
    let store = memory(dir.path(), embedder);
    for (i, (name, caption)) in scenes(0.1).iter().enumerate() {
        let query =
            CaptionEmbedding::of(&Caption::by_describer(caption.clone()), embedder).unwrap();
        let matches = store.recall(&query, config.k, None);
        println!(
            "{}: {name}: similarities {:?}\n  query {caption}\n  match {}",
            embedder.name(),
            matches.iter().map(|m| m.similarity).collect::<Vec<_>>(),
            matches[0].entry.caption,
        );
        assert_eq!(matches.len(), config.k);
        assert!(matches.iter().all(|m| m.entry.outcome.is_verified()));
        assert!(
            matches[0].similarity > matches[1].similarity,
            "{name}: a tie"
        );
        let recall = store.initial_params(&query, None, config).expect(name);
        assert_eq!(
            recall.params,
            common::params(i as f64 + 1.0),
            "{name}: {caption}"
        );
        assert_eq!(recall.similarity, matches[0].similarity);
    }
}

#[test]
fn the_nearest_scene_gives_its_params_with_the_hash_embedder() {
    nearest_scene_gives_its_params(&HashEmbedder::default(), &RecallConfig::default());
}

#[test]
fn no_params_below_the_threshold() {
    let embedder = HashEmbedder::default();
    let dir = tempfile::tempdir().unwrap();
    let store = memory(dir.path(), &embedder);
    let query = CaptionEmbedding::of(
        &Caption::by_describer("a kitchen with a red chair".into()),
        &embedder,
    )
    .unwrap();
    assert!(
        store
            .initial_params(&query, None, &RecallConfig::default())
            .is_none()
    );
    assert_eq!(
        store.recall(&query, 10, None).len(),
        4,
        "failed entries are never recalled"
    );
}

#[test]
fn entries_of_another_embedder_are_re_embedded_or_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let store = memory(dir.path(), &HashEmbedder::new(64));
    let embedder = HashEmbedder::default();
    let query =
        CaptionEmbedding::of(&Caption::by_describer(scenes(0.0)[2].1.clone()), &embedder).unwrap();
    assert!(store.recall(&query, 3, None).is_empty());
    for _ in 0..2 {
        // The second round uses the cached re-embeddings.
        let matches = store.recall(&query, 3, Some(&embedder));
        assert_eq!(matches[0].entry.params, common::params(3.0));
        assert!((matches[0].similarity - 1.0).abs() < 1e-5);
    }
    // An embedder other than the query's does not re-embed.
    assert!(
        store
            .recall(&query, 3, Some(&HashEmbedder::new(16)))
            .is_empty()
    );
}

#[test]
fn captions_of_another_captioner_are_never_compared() {
    let embedder = HashEmbedder::default();
    let dir = tempfile::tempdir().unwrap();
    let store = memory(dir.path(), &embedder);
    let same_text = Caption {
        text: scenes(0.0)[2].1.clone(),
        captioner: "vlm:qwen-vl".into(),
    };
    let query = CaptionEmbedding::of(&same_text, &embedder).unwrap();
    assert!(store.recall(&query, 3, Some(&embedder)).is_empty());
}

#[cfg(feature = "minilm")]
#[test]
fn the_nearest_scene_gives_its_params_with_minilm() {
    let model = serp_embed::MiniLm::load_default()
        .unwrap_or_else(|e| panic!("all-MiniLM-L6-v2 is not available: {e}"));
    nearest_scene_gives_its_params(&model, &RecallConfig::default());
}
