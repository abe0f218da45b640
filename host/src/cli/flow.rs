//! `host flow`: dense optical flow with the core's estimator ([`ltm_core::flow`]).
//!
//! Picture mode: `host flow A.png B.png --out flow.png` writes A with motion arrows beside the
//! colour wheel of y(A, B) (for each pixel of A, where it is in B).
//! Batch mode (used by `models/flow_compare.py`): `host flow --pairs P.npy --save F.npy` reads
//! `[N, 2, H, W, 3]` u8 frame pairs (reference first) and writes `[N, 2, H, W]` f32 flows in
//! pixels, printing the median single-thread time per pair.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use half::f16;
use ltm_core::config::{self, ImageShape, MAX_SIDE};
use ltm_core::flow::{DenseFlow, FlowConfig, scratch_len};

use crate::{npy, viz};

/// Arguments of `host flow`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Reference frame (the field is indexed by its pixels), e.g. the current frame x_i.
    pub reference: Option<PathBuf>,
    /// Target frame, e.g. the past frame x_{i−k}.
    pub target: Option<PathBuf>,
    /// Resize both frames to SIZE×SIZE first (default: keep their size, at most MAX_SIDE).
    #[arg(long)]
    pub size: Option<usize>,
    /// Output picture: the reference with motion arrows beside the colour wheel.
    #[arg(long, default_value = "flow.png")]
    pub out: PathBuf,
    /// Colour-wheel saturation, pixels of motion (default: the field's maximum).
    #[arg(long)]
    pub max_motion: Option<f32>,
    /// Batch mode: `[N, 2, H, W, 3]` u8 frame pairs, reference first.
    #[arg(long, conflicts_with_all = ["reference", "target"])]
    pub pairs: Option<PathBuf>,
    /// Batch mode: where to write the `[N, 2, H, W]` f32 flows (pixels).
    #[arg(long, requires = "pairs")]
    pub save: Option<PathBuf>,
    /// Batch mode: runs per pair for the timing (the median is printed).
    #[arg(long, default_value_t = 1)]
    pub repeat: usize,
    #[command(flatten)]
    pub cfg: CfgArgs,
}

/// Estimator settings: a preset, then per-field overrides.
#[derive(clap::Args, Debug)]
pub struct CfgArgs {
    /// Preset: `default` (accurate, no still-scene assumption), `fast` (the controller's:
    /// fixed camera) or `ultrafast`.
    #[arg(long, default_value = "default")]
    pub preset: String,
    /// Patch side, pixels.
    #[arg(long)]
    pub patch: Option<usize>,
    /// Patch grid stride, pixels.
    #[arg(long)]
    pub stride: Option<usize>,
    /// Gauss–Newton iterations per patch.
    #[arg(long)]
    pub iterations: Option<usize>,
    /// Finest pyramid level searched (0 = full resolution).
    #[arg(long)]
    pub finest_level: Option<usize>,
    /// Smallest side of the coarsest pyramid level.
    #[arg(long)]
    pub coarsest_side: Option<usize>,
    /// Variational refinement re-linearisations per level (0 = off).
    #[arg(long)]
    pub refine_outer: Option<usize>,
    /// Red-black SOR sweeps per re-linearisation.
    #[arg(long)]
    pub refine_sweeps: Option<usize>,
    /// Refinement smoothness weight α.
    #[arg(long)]
    pub smoothness: Option<f32>,
    /// Refine the levels below the finest searched one too (true/false).
    #[arg(long)]
    pub refine_below: Option<bool>,
    /// Coarsest refined level.
    #[arg(long)]
    pub refine_max_level: Option<usize>,
    /// Offer every patch a zero-motion start (true/false).
    #[arg(long)]
    pub zero_start: Option<bool>,
    /// Window side of the still-pixel test (odd; 0 = off).
    #[arg(long)]
    pub still_window: Option<usize>,
    /// Still-patch SSD per pixel (negative = off).
    #[arg(long, allow_hyphen_values = true)]
    pub still_ssd: Option<f32>,
}

impl CfgArgs {
    pub(crate) fn config(&self) -> Result<FlowConfig> {
        let d = match self.preset.as_str() {
            "default" => FlowConfig::DEFAULT,
            "fast" => FlowConfig::FAST,
            "ultrafast" => FlowConfig::ULTRAFAST,
            p => bail!("unknown --preset {p:?} (default, fast, ultrafast)"),
        };
        Ok(FlowConfig {
            patch: self.patch.unwrap_or(d.patch),
            stride: self.stride.unwrap_or(d.stride),
            iterations: self.iterations.unwrap_or(d.iterations),
            finest_level: self.finest_level.unwrap_or(d.finest_level),
            coarsest_side: self.coarsest_side.unwrap_or(d.coarsest_side),
            refine_outer: self.refine_outer.unwrap_or(d.refine_outer),
            refine_sweeps: self.refine_sweeps.unwrap_or(d.refine_sweeps),
            smoothness: self.smoothness.unwrap_or(d.smoothness),
            refine_below: self.refine_below.unwrap_or(d.refine_below),
            refine_max_level: self.refine_max_level.unwrap_or(d.refine_max_level),
            zero_start: self.zero_start.unwrap_or(d.zero_start),
            still_window: self.still_window.unwrap_or(d.still_window),
            still_ssd: self.still_ssd.unwrap_or(d.still_ssd),
        })
    }
}

fn load(path: &PathBuf, size: Option<usize>) -> Result<(ImageShape, Vec<u8>)> {
    let img = image::open(path).with_context(|| format!("reading {}", path.display()))?.to_rgb8();
    let img = match size {
        Some(s) => image::imageops::resize(&img, s as u32, s as u32, image::imageops::FilterType::Triangle),
        None => img,
    };
    let shape = ImageShape { height: img.height() as usize, width: img.width() as usize };
    if shape.height > MAX_SIDE || shape.width > MAX_SIDE {
        bail!("{}: {}x{} is larger than MAX_SIDE={MAX_SIDE}; pass --size", path.display(), shape.width, shape.height);
    }
    Ok((shape, img.into_raw()))
}

/// Runs `host flow`.
pub fn run(a: Args) -> Result<()> {
    let cfg = a.cfg.config()?;
    if let Some(pairs) = &a.pairs {
        return batch(pairs, a.save.as_ref(), a.repeat.max(1), cfg);
    }
    let (Some(ra), Some(rb)) = (&a.reference, &a.target) else {
        bail!("give REFERENCE and TARGET images, or --pairs");
    };
    let (shape, fa) = load(ra, a.size)?;
    let (shape_b, fb) = load(rb, a.size)?;
    if shape != shape_b {
        bail!("frames differ in size: {shape:?} vs {shape_b:?} (pass --size)");
    }
    let mut scratch = vec![0.0f32; scratch_len(shape)];
    let mut est = DenseFlow::new(shape, cfg, &mut scratch)?;
    let mut flow = vec![f16::ZERO; config::flow_len(shape)];
    let t = Instant::now();
    est.estimate(&fa, &fb, &mut flow)?;
    let us = t.elapsed().as_secs_f64() * 1e6;

    let d = viz::decode_flow(shape, &flow);
    let mean = d.iter().map(|(x, y)| x.hypot(*y)).sum::<f32>() / d.len() as f32;
    let max = d.iter().map(|(x, y)| x.hypot(*y)).fold(0.0f32, f32::max);
    let scale = (512 / shape.width.max(shape.height)).max(1) as u32;
    let canvas = viz::frame_and_wheel(shape, &fa, &d, scale, (shape.width / 16).max(2), a.max_motion);
    canvas.save(&a.out).with_context(|| format!("writing {}", a.out.display()))?;
    println!("frames     {} -> {} ({}x{})", ra.display(), rb.display(), shape.width, shape.height);
    println!("flow       {us:.0} us (one call, includes first-touch of the scratch)");
    println!("motion     mean |flow| {mean:.2} px, max {max:.2} px");
    println!("wrote      {}", a.out.display());
    Ok(())
}

fn batch(pairs: &PathBuf, save: Option<&PathBuf>, repeat: usize, cfg: FlowConfig) -> Result<()> {
    let arr = npy::read::<u8>(pairs)?;
    let &[n, 2, h, w, 3] = arr.shape.as_slice() else {
        bail!("{}: shape {:?}, expected [N, 2, H, W, 3]", pairs.display(), arr.shape);
    };
    if n == 0 || h == 0 || w == 0 {
        bail!("{}: empty batch {:?}", pairs.display(), arr.shape);
    }
    let shape = ImageShape { height: h, width: w };
    let mut scratch = vec![0.0f32; scratch_len(shape)];
    let mut est = DenseFlow::new(shape, cfg, &mut scratch)?;
    let (fl, fr) = (config::flow_len(shape), config::frame_len(shape));
    let mut flows = vec![0.0f32; n * fl];
    let (mut medians, mut mins) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut times = Vec::with_capacity(repeat);
    for (k, out) in flows.chunks_exact_mut(fl).enumerate() {
        let base = k * 2 * fr;
        let (ra, rb) = (&arr.data[base..base + fr], &arr.data[base + fr..base + 2 * fr]);
        times.clear();
        for _ in 0..repeat {
            let t = Instant::now();
            est.estimate_px(ra, rb, out)?;
            times.push(t.elapsed().as_secs_f64() * 1e6);
        }
        times.sort_by(f64::total_cmp);
        medians.push(times[times.len() / 2]);
        mins.push(times[0]);
    }
    medians.sort_by(f64::total_cmp);
    mins.sort_by(f64::total_cmp);
    let (median, min) = (medians[n / 2], mins[n / 2]);
    // Per pair: median and minimum over the repeats; printed: the median over pairs of each.
    println!("pairs {n} size {w}x{h} median_us {median:.1} min_us {min:.1} config {cfg:?}");
    if let Some(p) = save {
        npy::write(p, &[n, 2, h, w], &flows)?;
    }
    Ok(())
}
