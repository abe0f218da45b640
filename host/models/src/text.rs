//! A sentence as the core takes it: the all-MiniLM-L6-v2 embedding (`ltm-text`) in f16.

use anyhow::{Result, bail};
use half::f16;
use ltm_core::config::{TEXT_EMBED_DIM, TEXT_TOKENS};

/// Elements of one embedding (`[TEXT_TOKENS, TEXT_EMBED_DIM]`).
pub const TEXT_LEN: usize = TEXT_TOKENS * TEXT_EMBED_DIM;

/// The core's embedding of one sentence.
pub type Embedding = [f16; TEXT_LEN];

/// Embeds `sentence` with `encoder` and narrows it to f16, checking its width.
pub fn embed(encoder: &mut ltm_text::TextEncoder, sentence: &str) -> Result<Embedding> {
    let e = encoder.embed(sentence)?;
    if e.len() != TEXT_LEN {
        bail!("sentence embedding has {} values, expected {TEXT_LEN}", e.len());
    }
    let mut out = [f16::ZERO; TEXT_LEN];
    for (o, v) in out.iter_mut().zip(e) {
        *o = f16::from_f32(v);
    }
    Ok(out)
}
