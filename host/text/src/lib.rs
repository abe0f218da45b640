//! The sentence encoder for System 2's text condition: BERT WordPiece tokenisation in Rust and
//! all-MiniLM-L6-v2 (mean pooling, L2 norm, 384-d) through tract, without a cache of its own (callers keep what they need, bounded: `ltm_models::text::TextCache`).
//!
//! Matches `models/text_encoder.py` (sentence-transformers) — checked on 53 sentences,
//! empty, very long, non-ASCII and emoji ones included, by `tests/golden.rs`.

pub mod wordpiece;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use ltm_core::config::TEXT_EMBED_DIM;
use tract_onnx::prelude::*;

pub use wordpiece::WordPiece;

/// Tokens per sentence, `[CLS]` and `[SEP]` included; longer sentences are cut.
pub const MAX_TOKENS: usize = 64;

/// Where the build script put the model (graph, provisioned weights, vocabulary).
pub fn default_model_dir() -> PathBuf {
    PathBuf::from(env!("LTM_TEXT_MODEL_DIR"))
}

/// Tokeniser + network.
pub struct TextEncoder {
    tokenizer: WordPiece,
    plan: Arc<TypedRunnableModel>,
}

impl std::fmt::Debug for TextEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TextEncoder").finish_non_exhaustive()
    }
}

impl TextEncoder {
    /// Loads `minilm.onnx` (+ its external `minilm.weights`) and `vocab.txt` from `dir`.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        let tokenizer = WordPiece::from_vocab_file(dir.join("vocab.txt"))?;
        let onnx = dir.join("minilm.onnx");
        let ids = InferenceFact::dt_shape(i64::datum_type(), [1, MAX_TOKENS]);
        let plan = tract_onnx::onnx()
            .with_ignore_value_info(true)
            .model_for_path(&onnx)
            .and_then(|m| m.with_input_fact(0, ids.clone()))
            .and_then(|m| m.with_input_fact(1, ids))
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(|e| anyhow::anyhow!("{e:#}"))
            .with_context(|| format!("loading sentence encoder {}", onnx.display()))?;
        Ok(TextEncoder { tokenizer, plan })
    }

    /// The tokeniser.
    pub fn tokenizer(&self) -> &WordPiece {
        &self.tokenizer
    }

    /// Runs the network on already tokenised, padded ids.
    pub fn embed_ids(&self, ids: &[i64; MAX_TOKENS], mask: &[i64; MAX_TOKENS]) -> Result<Vec<f32>> {
        let t_ids = Tensor::from_shape(&[1, MAX_TOKENS], ids).map_err(|e| anyhow::anyhow!("{e:#}"))?;
        let t_mask = Tensor::from_shape(&[1, MAX_TOKENS], mask).map_err(|e| anyhow::anyhow!("{e:#}"))?;
        let out = self.plan.run(tvec![t_ids.into(), t_mask.into()]).map_err(|e| anyhow::anyhow!("{e:#}"))?;
        let first = out.first().context("sentence encoder returned nothing")?;
        let v = first.try_as_plain_ram().and_then(|v| v.as_slice::<f32>().map(<[f32]>::to_vec));
        let v = v.map_err(|e| anyhow::anyhow!("{e:#}"))?;
        if v.len() != TEXT_EMBED_DIM || !v.iter().all(|x| x.is_finite()) {
            bail!("sentence encoder returned {} values (finite: {})", v.len(), v.iter().all(|x| x.is_finite()));
        }
        Ok(v)
    }

    /// The unit-norm 384-d embedding of `sentence`.
    pub fn embed(&self, sentence: &str) -> Result<Vec<f32>> {
        let (ids, mask) = self.tokenizer.encode_padded::<MAX_TOKENS>(sentence);
        self.embed_ids(&ids, &mask)
    }
}
