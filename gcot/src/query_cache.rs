//! A bounded cache of embeddings in front of an embedder.
//!
//! A replan after feedback asks about the same sub-tasks again; with MiniLM each query
//! costs ≈ 15 ms on two cores, most of a request's time. [`QueryCache`] answers a text it
//! embedded recently from memory. It keeps the inner embedder's name and length, so
//! indexes built with either are interchangeable, and forgets the oldest text first.

use std::collections::{HashMap, VecDeque};
use std::sync::{Arc, Mutex, PoisonError};

use serp_embed::{EmbedError, TextEmbedder};

/// An embedder that remembers its last `capacity` texts.
pub struct QueryCache {
    inner: Arc<dyn TextEmbedder>,
    capacity: usize,
    memory: Mutex<Memory>,
}

#[derive(Default)]
struct Memory {
    vectors: HashMap<String, Vec<f32>>,
    order: VecDeque<String>,
}

impl QueryCache {
    /// `inner`, remembering up to `capacity` texts (at least one).
    pub fn new(inner: Arc<dyn TextEmbedder>, capacity: usize) -> Self {
        Self {
            inner,
            capacity: capacity.max(1),
            memory: Mutex::new(Memory::default()),
        }
    }

    fn remember(&self, text: &str, vector: &[f32]) {
        let mut m = self.memory.lock().unwrap_or_else(PoisonError::into_inner);
        if m.vectors.insert(text.to_owned(), vector.to_vec()).is_none() {
            m.order.push_back(text.to_owned());
        }
        while m.order.len() > self.capacity {
            if let Some(old) = m.order.pop_front() {
                m.vectors.remove(&old);
            }
        }
    }

    fn recall(&self, text: &str) -> Option<Vec<f32>> {
        let m = self.memory.lock().unwrap_or_else(PoisonError::into_inner);
        m.vectors.get(text).cloned()
    }
}

impl TextEmbedder for QueryCache {
    fn name(&self) -> &str {
        self.inner.name()
    }

    fn dim(&self) -> usize {
        self.inner.dim()
    }

    fn embed(&self, text: &str) -> Result<Vec<f32>, EmbedError> {
        if let Some(v) = self.recall(text) {
            return Ok(v);
        }
        let v = self.inner.embed(text)?;
        self.remember(text, &v);
        Ok(v)
    }

    /// Embeds only the texts not remembered, in one batch of the inner embedder.
    fn embed_batch(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, EmbedError> {
        let known: Vec<Option<Vec<f32>>> = texts.iter().map(|t| self.recall(t)).collect();
        let missing: Vec<&str> = texts
            .iter()
            .zip(&known)
            .filter(|(_, k)| k.is_none())
            .map(|(t, _)| *t)
            .collect();
        let mut fresh = if missing.is_empty() {
            Vec::new()
        } else {
            self.inner.embed_batch(&missing)?
        }
        .into_iter();
        let mut out = Vec::with_capacity(texts.len());
        for (text, known) in texts.iter().zip(known) {
            match known {
                Some(v) => out.push(v),
                None => {
                    let v = fresh.next().ok_or_else(|| {
                        EmbedError::Inference(format!("{} returned too few vectors", self.name()))
                    })?;
                    self.remember(text, &v);
                    out.push(v);
                }
            }
        }
        Ok(out)
    }

    fn blocks(&self) -> bool {
        self.inner.blocks()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serp_embed::HashEmbedder;
    use std::sync::atomic::{AtomicUsize, Ordering};

    /// Counts the texts it embeds.
    struct Counting {
        inner: HashEmbedder,
        texts: AtomicUsize,
    }

    impl TextEmbedder for Counting {
        fn name(&self) -> &str {
            self.inner.name()
        }
        fn dim(&self) -> usize {
            self.inner.dim()
        }
        fn embed(&self, text: &str) -> Result<Vec<f32>, EmbedError> {
            self.texts.fetch_add(1, Ordering::Relaxed);
            self.inner.embed(text)
        }
    }

    #[test]
    fn remembered_texts_are_not_embedded_again_and_answers_are_unchanged() {
        let counting = Arc::new(Counting {
            inner: HashEmbedder::default(),
            texts: AtomicUsize::new(0),
        });
        let cache = QueryCache::new(counting.clone(), 2);
        let direct = HashEmbedder::default();
        let first = cache.embed_batch(&["sink", "bed"]).unwrap();
        let again = cache.embed_batch(&["bed", "sink", "sofa"]).unwrap();
        assert_eq!(
            counting.texts.load(Ordering::Relaxed),
            3,
            "only sofa was new"
        );
        assert_eq!(again[1], first[0]);
        assert_eq!(again[2], direct.embed("sofa").unwrap());
        // Capacity 2: "sink" (the oldest) was forgotten when "sofa" came.
        cache.embed("sink").unwrap();
        assert_eq!(counting.texts.load(Ordering::Relaxed), 4);
        assert_eq!(cache.name(), direct.name());
        assert!(matches!(cache.embed("  "), Err(EmbedError::EmptyText)));
    }
}
