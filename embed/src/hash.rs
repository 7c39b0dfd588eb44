//! The deterministic fallback embedder: signed feature hashing, no language model.

use crate::{EmbedError, TextEmbedder, l2_normalise};

/// Weight of a word (unigram) feature.
const WORD_WEIGHT: f32 = 1.0;
/// Weight of a pair of neighbouring words (bigram) feature: word order matters a little.
const PAIR_WEIGHT: f32 = 0.7;
/// Weight of a character trigram feature: spelling variants and numbers share some.
const TRIGRAM_WEIGHT: f32 = 0.3;

/// Embeds text by hashing its normalised words, word pairs and character trigrams into a
/// fixed number of signed buckets (the "hashing trick"), then L2-normalising.
///
/// Deterministic across runs, machines and Rust versions (FNV-1a, not std's randomly seeded
/// hasher), instant, and dependency-free. It scores shared wording, not meaning:
/// "sports" and "basketball" are unrelated to it. Its [`name`](TextEmbedder::name) says so.
#[derive(Clone, Debug)]
pub struct HashEmbedder {
    dim: usize,
    name: String,
}

impl HashEmbedder {
    /// The usual width, equal to MiniLM's so stored vectors have the same size.
    pub const DEFAULT_DIM: usize = 384;

    /// An embedder with `dim` buckets (clamped to at least 1).
    pub fn new(dim: usize) -> Self {
        let dim = dim.max(1);
        HashEmbedder {
            dim,
            name: format!("hash-{dim} (deterministic fallback, not a language model)"),
        }
    }
}

impl Default for HashEmbedder {
    fn default() -> Self {
        HashEmbedder::new(Self::DEFAULT_DIM)
    }
}

impl TextEmbedder for HashEmbedder {
    fn name(&self) -> &str {
        &self.name
    }

    fn dim(&self) -> usize {
        self.dim
    }

    fn embed(&self, text: &str) -> Result<Vec<f32>, EmbedError> {
        let words = words(text);
        if words.is_empty() {
            return Err(EmbedError::EmptyText);
        }
        let mut v = vec![0.0f32; self.dim];
        let mut add = |kind: u8, feature: &[u8], weight: f32| {
            let h = fnv1a(kind, feature);
            // Low bits pick the bucket, the top bit the sign: collisions cancel on average.
            let bucket = (h % self.dim as u64) as usize;
            let sign = if h >> 63 == 0 { 1.0 } else { -1.0 };
            v[bucket] += sign * weight;
        };
        for (i, word) in words.iter().enumerate() {
            add(b'w', word.as_bytes(), WORD_WEIGHT);
            if let Some(next) = words.get(i + 1) {
                add(b'b', format!("{word} {next}").as_bytes(), PAIR_WEIGHT);
            }
            let padded: Vec<char> = format!(" {word} ").chars().collect();
            for tri in padded.windows(3) {
                add(
                    b'c',
                    tri.iter().collect::<String>().as_bytes(),
                    TRIGRAM_WEIGHT,
                );
            }
        }
        if !l2_normalise(&mut v) {
            // Only possible if every feature cancelled out exactly; vanishingly rare, but
            // the contract is a unit vector.
            return Err(EmbedError::EmptyText);
        }
        Ok(v)
    }
}

/// Lower-cased words of `text`: runs of letters and digits; a '.' between two digits stays
/// inside the word so "2.4" is one token.
fn words(text: &str) -> Vec<String> {
    let chars: Vec<char> = text.chars().collect();
    let mut out = Vec::new();
    let mut word = String::new();
    for (i, &c) in chars.iter().enumerate() {
        let decimal_point = c == '.'
            && i > 0
            && chars[i - 1].is_ascii_digit()
            && chars.get(i + 1).is_some_and(char::is_ascii_digit);
        if c.is_alphanumeric() || decimal_point {
            word.extend(c.to_lowercase());
        } else if !word.is_empty() {
            out.push(std::mem::take(&mut word));
        }
    }
    if !word.is_empty() {
        out.push(word);
    }
    out
}

/// 64-bit FNV-1a of a feature-kind tag followed by the feature's bytes.
fn fnv1a(kind: u8, bytes: &[u8]) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    std::iter::once(kind)
        .chain(bytes.iter().copied())
        .fold(OFFSET, |h, b| (h ^ u64::from(b)).wrapping_mul(PRIME))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cosine;

    #[test]
    fn words_are_lowercased_and_keep_decimal_numbers() {
        assert_eq!(
            words("Corridor 2.4 m wide; gap 1.2m. End."),
            ["corridor", "2.4", "m", "wide", "gap", "1.2m", "end"]
        );
        assert!(words("  ;; -- ").is_empty());
    }

    #[test]
    fn fnv1a_matches_the_reference_value() {
        // FNV-1a 64 of "a" is 0xaf63dc4c8601ec8c; here the tag is the first byte.
        assert_eq!(fnv1a(b'a', b""), 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn embeddings_are_deterministic_and_normalised() {
        let e = HashEmbedder::default();
        let a = e.embed("corridor 2.4 m wide; speed 0.9 m/s").unwrap();
        let b = HashEmbedder::new(384)
            .embed("corridor 2.4 m wide; speed 0.9 m/s")
            .unwrap();
        assert_eq!(a, b);
        assert_eq!(a.len(), 384);
        let norm: f32 = a.iter().map(|x| x * x).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-5, "norm {norm}");
        assert_eq!(e.dim(), 384);
        assert!(e.name().contains("not a language model"));
    }

    #[test]
    fn similar_texts_score_above_unrelated_ones() {
        let e = HashEmbedder::default();
        let base = e
            .embed("corridor 2.4 m wide; narrowest gap ahead 1.2 m")
            .unwrap();
        let near = e
            .embed("corridor 2.2 m wide; narrowest gap ahead 1.0 m")
            .unwrap();
        let far = e.embed("open space, no obstacles within 4 m").unwrap();
        let unrelated = e.embed("the cat sat on the mat").unwrap();
        let (s_near, s_far, s_unrel) = (
            cosine(&base, &near),
            cosine(&base, &far),
            cosine(&base, &unrelated),
        );
        assert!(s_near > 0.6, "near {s_near}");
        assert!(
            s_near > s_far && s_far > s_unrel - 0.05,
            "{s_near} {s_far} {s_unrel}"
        );
        assert!(s_unrel.abs() < 0.3, "unrelated {s_unrel}");
    }

    #[test]
    fn empty_text_is_an_error() {
        let e = HashEmbedder::default();
        assert!(matches!(e.embed(" ,. "), Err(EmbedError::EmptyText)));
        let batch = e.embed_batch(&["a b", "c"]).unwrap();
        assert_eq!(batch.len(), 2);
        assert_eq!(batch[0], e.embed("a b").unwrap());
    }
}
