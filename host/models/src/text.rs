//! A sentence as the core takes it: the all-MiniLM-L6-v2 embedding (`ltm-text`) in f16, and a
//! bounded cache of them.

use std::collections::VecDeque;

use anyhow::Result;
use half::f16;
pub use ltm_core::config::TEXT_LEN;

/// The core's embedding of one sentence.
pub type Embedding = [f16; TEXT_LEN];

/// Embeds `sentence` with `encoder` and narrows it to f16, checking its width.
#[cfg(feature = "text")]
pub fn embed(encoder: &ltm_text::TextEncoder, sentence: &str) -> Result<Embedding> {
    let e = encoder.embed(sentence)?;
    if e.len() != TEXT_LEN {
        anyhow::bail!("sentence embedding has {} values, expected {TEXT_LEN}", e.len());
    }
    let mut out = [f16::ZERO; TEXT_LEN];
    for (o, v) in out.iter_mut().zip(e) {
        *o = f16::from_f32(v);
    }
    Ok(out)
}

/// The embeddings of the last `capacity` distinct sentences; an older one is embedded again.
/// Memory is bounded by `capacity`, whatever the number of sentences seen.
#[derive(Debug)]
pub struct TextCache {
    capacity: usize,
    entries: VecDeque<(String, Embedding)>,
}

impl TextCache {
    /// A cache of at most `capacity` sentences (at least 1).
    pub fn new(capacity: usize) -> Self {
        let capacity = capacity.max(1);
        TextCache { capacity, entries: VecDeque::with_capacity(capacity) }
    }

    /// Sentences held.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Whether nothing is held.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// The embedding of `sentence`, from the cache or from `embed` (then kept, evicting the
    /// oldest when full).
    pub fn get_or_embed(&mut self, sentence: &str, embed: impl FnOnce(&str) -> Result<Embedding>) -> Result<Embedding> {
        if let Some((_, t)) = self.entries.iter().find(|(s, _)| s == sentence) {
            return Ok(*t);
        }
        let t = embed(sentence)?;
        if self.entries.len() >= self.capacity {
            self.entries.pop_front();
        }
        self.entries.push_back((sentence.to_owned(), t));
        Ok(t)
    }
}
