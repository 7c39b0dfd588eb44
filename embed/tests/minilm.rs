//! all-MiniLM-L6-v2 against cosines measured beforehand with the reference
//! implementation (0.547, 0.455, 0.111). Needs the model: run
//! `scripts/fetch-minilm` first; without it these tests fail and say so.
#![cfg(feature = "minilm")]

use std::sync::OnceLock;

use serp_embed::{MiniLm, TextEmbedder, cosine};

/// The model, loaded once for all tests of this file.
fn model() -> &'static MiniLm {
    static MODEL: OnceLock<MiniLm> = OnceLock::new();
    MODEL.get_or_init(|| match MiniLm::load_default() {
        Ok(m) => m,
        Err(e) => panic!("all-MiniLM-L6-v2 is not available: {e}"),
    })
}

fn cos(a: &str, b: &str) -> f32 {
    let m = model();
    cosine(&m.embed(a).unwrap(), &m.embed(b).unwrap())
}

#[test]
fn sports_query_matches_the_measured_cosines_and_their_order() {
    let query = "I want to play some sports";
    let measured = [
        ("basketball", 0.547),
        ("soccer ball", 0.455),
        ("toilet", 0.111),
    ];
    let got: Vec<f32> = measured.iter().map(|(t, _)| cos(query, t)).collect();
    for ((text, want), got) in measured.iter().zip(&got) {
        println!("cos({query:?}, {text:?}) = {got:.3} (reference: {want})");
        assert!((got - want).abs() <= 0.03, "{text}: {got} vs {want}");
    }
    assert!(got[0] > got[1] && got[1] > got[2], "{got:?}");
}

#[test]
fn masked_pooling_keeps_unrelated_pairs_well_apart() {
    // An unmasked mean over padding puts every pair near 0.9.
    let pairs = [
        (
            "corridor 2.4 m wide; speed 0.9 m/s",
            "chocolate cake recipe",
        ),
        ("toilet", "basketball"),
        (
            "the robot is stuck at a narrow door",
            "stock prices rose on Tuesday",
        ),
    ];
    for (a, b) in pairs {
        let c = cos(a, b);
        println!("cos({a:?}, {b:?}) = {c:.3}");
        assert!(c < 0.5, "{a:?} vs {b:?}: {c}");
    }
}

#[test]
fn padding_in_a_batch_does_not_change_a_vector() {
    let m = model();
    let short = "soccer ball";
    let long = "a long sentence that forces the short one to be padded with many pad tokens";
    let alone = m.embed(short).unwrap();
    let batch = m.embed_batch(&[short, long]).unwrap();
    assert_eq!(batch.len(), 2);
    assert_eq!(alone.len(), m.dim());
    let c = cosine(&alone, &batch[0]);
    assert!(c > 0.9999, "padded vs unpadded: {c}");
    let norm: f32 = batch[1].iter().map(|x| x * x).sum::<f32>().sqrt();
    assert!((norm - 1.0).abs() < 1e-5);
}
