//! Text embeddings for serp: sentence vectors whose cosine says how alike two texts are.
//!
//! The daemon's parameter memory embeds scene captions to find the parameters that worked
//! in a similar scene; the GCOT service embeds node names and task text. Both take a
//! [`TextEmbedder`] so the model is chosen in config:
//!
//! - [`HashEmbedder`]: always available, deterministic feature hashing of words, word pairs
//!   and character trigrams. It measures shared wording, not meaning; its
//!   [`name`](TextEmbedder::name) says so, so outputs that used it can tell the reader.
//! - `MiniLm` (cargo feature `minilm`): all-MiniLM-L6-v2 on candle, CPU only, loaded from a
//!   directory filled by `scripts/fetch-minilm`.
//!
//! Every vector an embedder returns is L2-normalised, so [`cosine`] of two of them is
//! their dot product.

mod error;
mod hash;
#[cfg(feature = "minilm")]
mod minilm;

pub use error::EmbedError;
pub use hash::HashEmbedder;
#[cfg(feature = "minilm")]
pub use minilm::{MODEL_FILES, MiniLm, default_model_dir};

/// Turns text into a fixed-length, L2-normalised vector.
///
/// `Send + Sync` so one loaded model can be shared by the daemon's tasks behind an `Arc`.
pub trait TextEmbedder: Send + Sync {
    /// Stable identifier of the model and its settings, stored next to every embedding so
    /// vectors from different embedders are never compared. Human-readable: it appears in
    /// logs and reports.
    fn name(&self) -> &str;

    /// Length of the vectors [`embed`](TextEmbedder::embed) returns.
    fn dim(&self) -> usize;

    /// The unit-length embedding of `text`.
    ///
    /// Errors: [`EmbedError::EmptyText`] for text without any word; model failures.
    fn embed(&self, text: &str) -> Result<Vec<f32>, EmbedError>;

    /// Embeddings of several texts, in order. The default calls
    /// [`embed`](TextEmbedder::embed) for each; models that batch faster override it.
    fn embed_batch(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, EmbedError> {
        texts.iter().map(|text| self.embed(text)).collect()
    }

    /// Whether one [`embed`](TextEmbedder::embed) takes long enough (milliseconds or more)
    /// that a real-time thread must not wait for it. The default: no.
    fn blocks(&self) -> bool {
        false
    }
}

/// Cosine similarity of two vectors, in [-1, 1].
///
/// 0.0 when the lengths differ or either vector is all zeros: such vectors have nothing
/// comparable in common, and callers rank by this value.
pub fn cosine(a: &[f32], b: &[f32]) -> f32 {
    if a.len() != b.len() {
        return 0.0;
    }
    let (dot, aa, bb) =
        a.iter()
            .zip(b)
            .fold((0.0f64, 0.0f64, 0.0f64), |(dot, aa, bb), (&x, &y)| {
                let (x, y) = (f64::from(x), f64::from(y));
                (dot + x * y, aa + x * x, bb + y * y)
            });
    if aa == 0.0 || bb == 0.0 {
        return 0.0;
    }
    (dot / (aa.sqrt() * bb.sqrt())) as f32
}

/// Scales `v` to unit L2 length in place; a zero vector is left as it is and `false`
/// returned.
pub fn l2_normalise(v: &mut [f32]) -> bool {
    let norm = v
        .iter()
        .map(|&x| f64::from(x) * f64::from(x))
        .sum::<f64>()
        .sqrt();
    if norm == 0.0 || !norm.is_finite() {
        return false;
    }
    for x in v.iter_mut() {
        *x = (f64::from(*x) / norm) as f32;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cosine_of_parallel_orthogonal_and_mismatched_vectors() {
        assert!((cosine(&[1.0, 2.0], &[2.0, 4.0]) - 1.0).abs() < 1e-6);
        assert!(cosine(&[1.0, 0.0], &[0.0, 3.0]).abs() < 1e-6);
        assert!((cosine(&[1.0, 0.0], &[-1.0, 0.0]) + 1.0).abs() < 1e-6);
        assert_eq!(cosine(&[1.0, 0.0], &[1.0, 0.0, 0.0]), 0.0);
        assert_eq!(cosine(&[0.0, 0.0], &[1.0, 0.0]), 0.0);
    }

    #[test]
    fn l2_normalise_gives_unit_length_and_refuses_zero() {
        let mut v = [3.0, 4.0];
        assert!(l2_normalise(&mut v));
        assert!((v[0] - 0.6).abs() < 1e-6 && (v[1] - 0.8).abs() < 1e-6);
        let mut z = [0.0; 3];
        assert!(!l2_normalise(&mut z));
        assert_eq!(z, [0.0; 3]);
    }
}
