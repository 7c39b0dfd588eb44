//! Retrieve_Element on the home fixture: top-k ordering, kind filters, index updates after
//! feedback, and (with the `minilm` feature) semantic matches.

mod common;

use std::sync::atomic::{AtomicUsize, Ordering};

use serp_embed::{EmbedError, HashEmbedder, TextEmbedder};
use serp_gcot::{
    DEFAULT_TOUCH_TOLERANCE, NodeKind, ROOMS_AND_OBJECTS, RetrievalIndex, RetrieveError,
    SceneGraph, feature_text, load_hovsg, load_json,
};

fn home() -> SceneGraph {
    load_json(&common::fixture("home.json")).unwrap()
}

/// The hashing embedder, counting the texts it embeds and the batch calls it serves.
#[derive(Default)]
struct Counting {
    inner: HashEmbedder,
    texts: AtomicUsize,
    batches: AtomicUsize,
}

impl Counting {
    fn take(&self) -> (usize, usize) {
        (
            self.texts.swap(0, Ordering::SeqCst),
            self.batches.swap(0, Ordering::SeqCst),
        )
    }
}

impl TextEmbedder for Counting {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn dim(&self) -> usize {
        self.inner.dim()
    }
    fn embed(&self, text: &str) -> Result<Vec<f32>, EmbedError> {
        self.texts.fetch_add(1, Ordering::SeqCst);
        self.inner.embed(text)
    }
    fn embed_batch(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, EmbedError> {
        self.batches.fetch_add(1, Ordering::SeqCst);
        self.texts.fetch_add(texts.len(), Ordering::SeqCst);
        self.inner.embed_batch(texts)
    }
}

/// Feature texts of every room and object.
fn texts(g: &SceneGraph) -> Vec<(String, String)> {
    g.rooms()
        .chain(g.objects())
        .map(|n| (n.id.clone(), feature_text(g, &n.id).unwrap()))
        .collect()
}

/// How many nodes of `after` are new or have another text than in `before`.
fn changed(before: &[(String, String)], after: &[(String, String)]) -> usize {
    after.iter().filter(|t| !before.contains(t)).count()
}

#[test]
fn shared_wording_finds_the_kitchen_sink_with_the_hashing_fallback() {
    let g = home();
    let e = HashEmbedder::default();
    let index = RetrievalIndex::build(&g, &e).unwrap();
    assert!(index.embedder().contains("deterministic fallback"));
    let hits = index
        .retrieve(
            &e,
            "wash the dishes in the kitchen sink",
            3,
            &ROOMS_AND_OBJECTS,
        )
        .unwrap();
    assert_eq!(hits[0].id, "kitchen_sink");
    assert_eq!(hits[0].kind, NodeKind::Object);
    assert_eq!(
        hits[0].text,
        feature_text(&g, "kitchen_sink").unwrap(),
        "a hit carries the text that was embedded"
    );
    let rooms = index
        .retrieve(&e, "go to the bedroom", 2, &[NodeKind::Room])
        .unwrap();
    let mut ids: Vec<&str> = rooms.iter().map(|h| h.id.as_str()).collect();
    ids.sort_unstable();
    assert_eq!(ids, ["bedroom_1", "bedroom_2"]);
}

#[test]
fn top_k_is_ordered_filtered_and_bounded_by_the_node_count() {
    let g = home();
    let e = HashEmbedder::default();
    let index = RetrievalIndex::build(&g, &e).unwrap();
    let nodes = g.rooms().count() + g.objects().count();
    assert_eq!(index.len(), nodes);
    assert!(!index.is_empty());

    let query = "sit on the sofa in the living room";
    let all = index
        .retrieve(&e, query, nodes + 10, &ROOMS_AND_OBJECTS)
        .unwrap();
    assert_eq!(
        all.len(),
        nodes,
        "k larger than the graph returns every node"
    );
    assert!(all.windows(2).all(|w| w[0].similarity >= w[1].similarity));
    assert!(all.iter().all(|h| (-1.0..=1.0).contains(&h.similarity)));
    let top3 = index.retrieve(&e, query, 3, &ROOMS_AND_OBJECTS).unwrap();
    assert_eq!(top3, all[..3]);
    assert!(
        index
            .retrieve(&e, query, 0, &ROOMS_AND_OBJECTS)
            .unwrap()
            .is_empty()
    );

    let objects = index.retrieve(&e, query, 100, &[NodeKind::Object]).unwrap();
    assert_eq!(objects.len(), g.objects().count());
    assert!(objects.iter().all(|h| h.kind == NodeKind::Object));
    let rooms = index.retrieve(&e, query, 100, &[NodeKind::Room]).unwrap();
    assert_eq!(rooms.len(), g.rooms().count());
    assert!(rooms.iter().all(|h| h.kind == NodeKind::Room));
    assert!(
        index
            .retrieve(&e, query, 5, &[NodeKind::Floor])
            .unwrap()
            .is_empty()
    );
    assert_eq!(
        index.text("sofa"),
        Some(feature_text(&g, "sofa").unwrap().as_str())
    );
    assert_eq!(index.text("ground_floor"), None);
}

/// An embedder that gives every text the same vector, so every similarity ties.
struct Constant;

impl TextEmbedder for Constant {
    fn name(&self) -> &str {
        "constant"
    }
    fn dim(&self) -> usize {
        2
    }
    fn embed(&self, _text: &str) -> Result<Vec<f32>, EmbedError> {
        Ok(vec![1.0, 0.0])
    }
}

#[test]
fn equal_similarities_keep_the_graph_order() {
    let g = home();
    let index = RetrievalIndex::build(&g, &Constant).unwrap();
    let ids: Vec<String> = index
        .retrieve(&Constant, "anything", 100, &ROOMS_AND_OBJECTS)
        .unwrap()
        .into_iter()
        .map(|h| h.id)
        .collect();
    let graph_order: Vec<String> = g.rooms().chain(g.objects()).map(|n| n.id.clone()).collect();
    assert_eq!(
        ids, graph_order,
        "rooms first, then objects, each in insertion order"
    );
    let objects = index
        .retrieve(&Constant, "anything", 2, &[NodeKind::Object])
        .unwrap();
    assert_eq!(objects[0].id, "kitchen_sink");
    assert_eq!(objects[1].id, "fridge");
}

#[test]
fn the_index_is_built_in_one_batch_and_refreshed_with_only_what_changed() {
    let mut g = home();
    let e = Counting::default();
    let mut index = RetrievalIndex::build(&g, &e).unwrap();
    assert_eq!(e.take(), (index.len(), 1), "one batch of every node");
    assert_eq!(index.refresh(&g, &e).unwrap(), 0);
    assert_eq!(e.take(), (0, 0), "an unchanged graph embeds nothing");

    // The basketball is gone: it leaves the index; its room and former neighbours change.
    let before = texts(&g);
    g.remove_object("basketball").unwrap();
    let expected = changed(&before, &texts(&g));
    assert!(expected > 0 && expected < 6, "{expected}");
    assert_eq!(index.refresh(&g, &e).unwrap(), expected);
    assert_eq!(e.take(), (expected, 1));
    assert_eq!(index.len(), g.rooms().count() + g.objects().count());
    assert_eq!(index.text("basketball"), None);
    assert!(!index.text("bedroom_2").unwrap().contains("basketball"));
    let hits = index
        .retrieve(&e, "orange basketball", 100, &ROOMS_AND_OBJECTS)
        .unwrap();
    assert!(hits.iter().all(|h| h.id != "basketball"));
    e.take();

    // The remote turns up in the kitchen: its text and both rooms' texts change.
    let before = texts(&g);
    g.move_object("remote", "kitchen", [2.6, 2.2, 0.8]).unwrap();
    let expected = changed(&before, &texts(&g));
    assert_eq!(index.refresh(&g, &e).unwrap(), expected);
    assert_eq!(e.take(), (expected, 1));
    let remote = index.text("remote").unwrap();
    assert!(
        remote.contains("in kitchen") && remote.contains("on table"),
        "{remote}"
    );
    assert!(index.text("kitchen").unwrap().contains("remote control"));
    assert!(
        !index
            .text("living_room")
            .unwrap()
            .contains("remote control")
    );
    let hits = index
        .retrieve(&e, "remote control in the kitchen", 1, &[NodeKind::Object])
        .unwrap();
    assert_eq!(hits[0].id, "remote");

    // The refreshed index ranks exactly as one built afresh from the changed graph.
    let fresh = RetrievalIndex::build(&g, &e).unwrap();
    for query in [
        "remote control",
        "wash the dishes",
        "toy box in the bedroom",
    ] {
        assert_eq!(
            index.retrieve(&e, query, 100, &ROOMS_AND_OBJECTS).unwrap(),
            fresh.retrieve(&e, query, 100, &ROOMS_AND_OBJECTS).unwrap()
        );
    }
}

#[test]
fn another_embedder_or_an_empty_query_is_refused() {
    let g = home();
    let e = HashEmbedder::default();
    let mut index = RetrievalIndex::build(&g, &e).unwrap();
    let other = HashEmbedder::new(64);
    assert!(matches!(
        index.retrieve(&other, "sink", 3, &ROOMS_AND_OBJECTS),
        Err(RetrieveError::EmbedderMismatch { .. })
    ));
    let err = index.refresh(&g, &other).unwrap_err();
    assert!(err.to_string().contains("hash-64"), "{err}");
    assert_eq!(index.len(), g.rooms().count() + g.objects().count());
    assert!(matches!(
        index.retrieve(&e, " ,. ", 3, &ROOMS_AND_OBJECTS),
        Err(RetrieveError::Embed(EmbedError::EmptyText))
    ));
}

#[test]
fn every_fixture_is_indexed_and_stored_node_embeddings_are_not_used() {
    let e = HashEmbedder::default();
    let office = load_json(&common::fixture("office.json")).unwrap();
    let hovsg = load_hovsg(&common::fixture("hovsg-mini"), DEFAULT_TOUCH_TOLERANCE).unwrap();
    // The export's nodes carry their own (4-d) vectors; the index embeds the texts instead.
    assert_eq!(hovsg.embedding_dim(), Some(4));
    for g in [office, hovsg] {
        let index = RetrievalIndex::build(&g, &e).unwrap();
        assert_eq!(index.len(), g.rooms().count() + g.objects().count());
        for node in g.rooms().chain(g.objects()) {
            let hit = index
                .retrieve(
                    &e,
                    &feature_text(&g, &node.id).unwrap(),
                    1,
                    &ROOMS_AND_OBJECTS,
                )
                .unwrap();
            assert!(hit[0].similarity > 0.999, "{}: {hit:?}", node.id);
        }
    }
}

/// Meaning, not wording: only a language model relates "sleep" to a bed. Needs the model
/// in `scripts/fetch-minilm`'s directory.
#[cfg(feature = "minilm")]
#[test]
fn minilm_retrieves_by_meaning() {
    let e = serp_embed::MiniLm::load_default().unwrap();
    let g = home();
    let index = RetrievalIndex::build(&g, &e).unwrap();
    assert!(!index.embedder().contains("deterministic fallback"));
    let top = |query: &str, k: usize| -> Vec<String> {
        index
            .retrieve(&e, query, k, &ROOMS_AND_OBJECTS)
            .unwrap()
            .into_iter()
            .map(|h| h.id)
            .collect()
    };
    let sleep = top("I want to sleep", 3);
    assert!(
        sleep
            .iter()
            .any(|id| ["bed_1", "bed_2", "bedroom_1", "bedroom_2"].contains(&id.as_str())),
        "{sleep:?}"
    );
    let sports = top("play some sports", 3);
    assert!(sports.iter().any(|id| id == "basketball"), "{sports:?}");
    let hands = top("wash hands", 3);
    assert!(
        hands
            .iter()
            .any(|id| ["bathroom_sink", "kitchen_sink", "bathroom"].contains(&id.as_str())),
        "{hands:?}"
    );
}
