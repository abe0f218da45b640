//! `models/trained/manifest.json`: which exported model is which, and the contract it was
//! exported for. The host refuses a model whose file, hash, size, channels or step count do
//! not match what the core expects (written by `models/export_trained.py`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use ltm_core::config::{
    ACTION_DIM, MAX_DDIM_STEPS, TEXT_EMBED_DIM, UNET_IN_CHANNELS, UNET_OUT_CHANNELS, VIT_IN_CHANNELS,
};
use ltm_core::ddim::{Ddim, DdimConfig, Prediction};
use serde::Deserialize;
use sha2::{Digest, Sha256};

/// Format tag of the manifest.
pub const MANIFEST_FORMAT: &str = "ltm-models/1";

/// The I/O contract a model was exported for.
#[derive(Debug, Clone, Deserialize, PartialEq, Eq)]
pub struct Contract {
    /// Input channels.
    pub in_channels: usize,
    /// Output channels (U-Net) or action width (ViT-T).
    pub out_channels: usize,
    /// Sentence embedding width (U-Net only).
    #[serde(default)]
    pub text_dim: Option<usize>,
}

/// One exported model.
#[derive(Debug, Clone, Deserialize)]
pub struct ModelEntry {
    /// Name.
    pub name: String,
    /// `system2` or `system1`.
    pub role: String,
    /// `teacher`, `student`, `student-quant` (System 2) or `vit` (System 1).
    pub variant: String,
    /// File name, relative to the manifest.
    pub file: String,
    /// Image side.
    pub size: usize,
    /// DDIM steps the model was trained or distilled for (System 2).
    #[serde(default)]
    pub steps: Option<usize>,
    /// Added to every DDIM timestep (diffusers' `steps_offset`; System 2, absent = 0). A
    /// student distilled for 4 leading steps (750, 500, 250, 0) run as 1 step at offset 750
    /// makes one call: its first step's x₀ estimate.
    #[serde(default)]
    pub steps_offset: Option<u32>,
    /// `epsilon` or `v_prediction` (System 2).
    #[serde(default)]
    pub prediction: Option<String>,
    /// The diffusion's sample space is model space × this (System 2; absent = 1).
    #[serde(default)]
    pub signal_scale: Option<f32>,
    /// sha256 of the file, hex.
    pub sha256: String,
    /// The contract.
    pub contract: Contract,
    /// Resolved path of the file.
    #[serde(skip)]
    pub path: PathBuf,
}

/// How many DDIM calls a System-2 model runs and where its timesteps start.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Schedule {
    /// DDIM steps (denoiser calls) per forecast.
    pub steps: usize,
    /// Added to every DDIM timestep (diffusers' `steps_offset`).
    pub steps_offset: u32,
}

impl std::fmt::Display for Schedule {
    /// `steps=2 steps-offset=250` (`steps=4` without an offset).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.steps_offset {
            0 => write!(f, "steps={}", self.steps),
            o => write!(f, "steps={} steps-offset={o}", self.steps),
        }
    }
}

impl ModelEntry {
    /// The DDIM parameterisation.
    pub fn prediction(&self) -> Result<Prediction> {
        match self.prediction.as_deref() {
            Some("epsilon") | None => Ok(Prediction::Epsilon),
            Some("v_prediction") => Ok(Prediction::VPrediction),
            Some(p) => bail!("{}: unknown prediction type {p:?}", self.name),
        }
    }

    /// The sampler this System-2 model is run with at `steps` DDIM steps, timesteps shifted by
    /// `steps_offset`.
    pub fn ddim(&self, steps: usize, steps_offset: u32) -> Result<DdimConfig> {
        let signal_scale = self.signal_scale.unwrap_or(1.0);
        let cfg =
            DdimConfig { steps, steps_offset, prediction: self.prediction()?, signal_scale, ..Default::default() };
        Ddim::new(cfg).map_err(|e| {
            anyhow::anyhow!("{}: sampler at {steps} steps, steps offset {steps_offset}: {e}", self.name)
        })?;
        Ok(cfg)
    }

    /// The schedule to run this System-2 model with: `steps` (default: the manifest's) and
    /// `steps_offset` (default: the manifest's with the manifest's step count, 0 with an
    /// explicit `steps`), checked by building the sampler.
    pub fn schedule(&self, steps: Option<usize>, steps_offset: Option<u32>) -> Result<Schedule> {
        let s = match (steps, self.steps) {
            (Some(s), _) | (None, Some(s)) => s,
            (None, None) => bail!("{}: the manifest gives the System-2 model no step count", self.name),
        };
        let o = match (steps_offset, steps) {
            (Some(o), _) => o,
            (None, None) => self.steps_offset.unwrap_or(0),
            (None, Some(_)) => 0,
        };
        self.ddim(s, o)?;
        Ok(Schedule { steps: s, steps_offset: o })
    }
}

/// The manifest.
#[derive(Debug, Clone, Deserialize)]
pub struct Manifest {
    /// [`MANIFEST_FORMAT`].
    pub format: String,
    /// Every model.
    pub models: Vec<ModelEntry>,
    #[serde(skip)]
    dir: PathBuf,
}

fn sha256_file(p: &Path) -> Result<String> {
    let bytes = std::fs::read(p).with_context(|| format!("reading {}", p.display()))?;
    Ok(Sha256::digest(&bytes).iter().map(|b| format!("{b:02x}")).collect())
}

impl Manifest {
    /// Reads `dir/manifest.json`.
    pub fn read(dir: &Path) -> Result<Manifest> {
        let p = dir.join("manifest.json");
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("reading the model manifest {}", p.display()))?;
        let mut m: Manifest = serde_json::from_str(&text).with_context(|| format!("parsing {}", p.display()))?;
        if m.format != MANIFEST_FORMAT {
            bail!("{}: format {:?}, this host reads {MANIFEST_FORMAT:?}", p.display(), m.format);
        }
        m.dir = dir.to_owned();
        for e in &mut m.models {
            e.path = dir.join(&e.file);
        }
        Ok(m)
    }

    fn find(&self, role: &str, variant: Option<&str>, size: usize) -> Result<ModelEntry> {
        let hit =
            self.models.iter().find(|e| e.role == role && variant.is_none_or(|v| e.variant == v) && e.size == size);
        let Some(e) = hit else {
            let have: Vec<String> = self
                .models
                .iter()
                .filter(|e| e.role == role)
                .map(|e| format!("{} ({} px)", e.variant, e.size))
                .collect();
            bail!(
                "no {role} model{} at {size} px in {}; it has: {}",
                variant.map(|v| format!(" {v:?}")).unwrap_or_default(),
                self.dir.display(),
                if have.is_empty() { "none".into() } else { have.join(", ") }
            );
        };
        let got = sha256_file(&e.path)?;
        if got != e.sha256 {
            bail!(
                "{}: sha256 {got} does not match the manifest's {} (re-export or fix the manifest)",
                e.path.display(),
                e.sha256
            );
        }
        Ok(e.clone())
    }

    /// The System-2 U-Net of `variant` at `size`, checked against the core's contract.
    pub fn system2(&self, variant: &str, size: usize) -> Result<ModelEntry> {
        let e = self.find("system2", Some(variant), size)?;
        let want =
            Contract { in_channels: UNET_IN_CHANNELS, out_channels: UNET_OUT_CHANNELS, text_dim: Some(TEXT_EMBED_DIM) };
        if e.contract != want {
            bail!("{}: exported for {:?}, the core expects {want:?}", e.name, e.contract);
        }
        let steps = match e.steps {
            Some(s) if (1..=MAX_DDIM_STEPS).contains(&s) => s,
            s => bail!("{}: step count {s:?} is not in 1..={MAX_DDIM_STEPS}", e.name),
        };
        e.ddim(steps, e.steps_offset.unwrap_or(0))?;
        Ok(e)
    }

    /// The System-1 ViT-T of `variant` (`vit-small`, `vit`, `vit-quant`, …) at `size`, checked against the
    /// core's contract.
    pub fn system1(&self, variant: &str, size: usize) -> Result<ModelEntry> {
        let e = self.find("system1", Some(variant), size)?;
        let want = Contract { in_channels: VIT_IN_CHANNELS, out_channels: ACTION_DIM, text_dim: None };
        if e.contract != want {
            bail!("{}: exported for {:?}, the core expects {want:?}", e.name, e.contract);
        }
        Ok(e)
    }
}
