//! `host forecast`: one System-2 forecast on one frame, with per-step latencies.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use half::f16;
use ltm_core::config::{self, ImageShape, TEXT_LEN};
use ltm_core::ddim::{DdimConfig, Prediction};
use ltm_core::system2::{ForecastInput, System2, System2Buffers};
use ltm_core::tract_rt::{RunnerOptions, TractUnet};

use crate::{npy, viz};

/// Arguments of `host forecast`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// U-Net ONNX file following the model I/O contract.
    #[arg(long, default_value = "models/trained/system2_teacher64.onnx")]
    pub unet: PathBuf,
    /// Image side the U-Net was exported for (64 or 128).
    #[arg(long, default_value_t = 64)]
    pub size: usize,
    /// Input frame (PNG, resized to the model size). Default: a built-in synthetic scene.
    #[arg(long)]
    pub frame: Option<PathBuf>,
    /// The instruction, embedded with the sentence encoder (all-MiniLM-L6-v2 through tract).
    #[arg(long, conflicts_with = "text_embedding")]
    pub instruction: Option<String>,
    /// Sentence embedding as a `.npy` of 384 f32 instead of `--instruction`. Default: zeros.
    #[arg(long)]
    pub text_embedding: Option<PathBuf>,
    /// DDIM steps (must match what the model was trained or distilled for).
    #[arg(long, default_value_t = config::TEACHER_DDIM_STEPS)]
    pub steps: usize,
    /// Added to every DDIM timestep (diffusers' `steps_offset`; the shipped student: `--steps 2
    /// --steps-offset 250`).
    #[arg(long, default_value_t = 0)]
    pub steps_offset: u32,
    /// The model predicts v instead of ε.
    #[arg(long)]
    pub v_prediction: bool,
    /// The diffusion's sample space is model space × this (the manifest's `signal_scale`).
    #[arg(long, default_value_t = 1.0)]
    pub signal_scale: f32,
    /// Threads for tract's matrix products.
    #[arg(long, default_value_t = 1)]
    pub threads: usize,
    /// Noise seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Output picture: the frame with motion arrows beside the colour wheel.
    #[arg(long, default_value = "forecast.png")]
    pub out: PathBuf,
}

fn load_frame(path: Option<&PathBuf>, shape: ImageShape) -> Result<Vec<u8>> {
    let Some(p) = path else {
        return Ok(synthetic_scene(shape));
    };
    let img = image::open(p).with_context(|| format!("reading frame {}", p.display()))?.to_rgb8();
    let img =
        image::imageops::resize(&img, shape.width as u32, shape.height as u32, image::imageops::FilterType::Triangle);
    Ok(img.into_raw())
}

/// A table with a red block and a blue block, for runs without a camera.
fn synthetic_scene(shape: ImageShape) -> Vec<u8> {
    let (h, w) = (shape.height, shape.width);
    let mut f = Vec::with_capacity(h * w * 3);
    for y in 0..h {
        for x in 0..w {
            let (u, v) = (x as f32 / w as f32, y as f32 / h as f32);
            let px = if (0.2..0.35).contains(&u) && (0.55..0.7).contains(&v) {
                [200, 40, 40]
            } else if (0.6..0.75).contains(&u) && (0.5..0.65).contains(&v) {
                [40, 60, 200]
            } else if v > 0.35 {
                [150, 120, 90]
            } else {
                [200, 200, 205]
            };
            f.extend_from_slice(&px);
        }
    }
    f
}

/// Runs the forecast and writes the picture.
pub fn run(a: Args) -> Result<()> {
    if a.size != 64 && a.size != 128 {
        bail!("--size must be 64 or 128, got {}", a.size);
    }
    let shape = ImageShape { height: a.size, width: a.size };
    let frame = load_frame(a.frame.as_ref(), shape)?;
    let text: Vec<f16> = match (&a.instruction, &a.text_embedding) {
        (Some(sentence), _) => {
            let t0 = Instant::now();
            let enc = ltm_text::TextEncoder::load(ltm_text::default_model_dir())?;
            let e = ltm_models::text::embed(&enc, sentence)?;
            println!("text       {:?} embedded in {:.0} ms", sentence, t0.elapsed().as_secs_f64() * 1e3);
            e.to_vec()
        }
        (None, Some(p)) => {
            let arr = npy::read::<f32>(p)?;
            if arr.data.len() != TEXT_LEN {
                bail!("{}: text embedding has {} values, expected {TEXT_LEN}", p.display(), arr.data.len());
            }
            arr.data.iter().map(|&v| f16::from_f32(v)).collect()
        }
        (None, None) => vec![f16::ZERO; TEXT_LEN],
    };

    let t0 = Instant::now();
    let unet = TractUnet::load_with(&a.unet, shape, &RunnerOptions { threads: a.threads })?;
    let load_ms = t0.elapsed().as_secs_f64() * 1e3;
    let (n_in, n_out) = System2Buffers::lens(shape);
    let (mut unet_in, mut unet_out) = (vec![f16::ZERO; n_in], vec![f16::ZERO; n_out]);
    let prediction = if a.v_prediction { Prediction::VPrediction } else { Prediction::Epsilon };
    let cfg = DdimConfig {
        steps: a.steps,
        steps_offset: a.steps_offset,
        prediction,
        signal_scale: a.signal_scale,
        ..Default::default()
    };
    let mut s2 = System2::new(unet, cfg, System2Buffers::new(&mut unet_in[..], &mut unet_out[..]))?;

    let mut flow = vec![f16::ZERO; n_out];
    let t1 = Instant::now();
    s2.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: a.seed }, &mut flow).map_err(|e| {
        let detail = s2.denoiser().last_error().unwrap_or("");
        anyhow::anyhow!("forecast failed: {e} {detail}")
    })?;
    let fc_ms = t1.elapsed().as_secs_f64() * 1e3;

    let d = viz::decode_flow(shape, &flow);
    let mean_mag = d.iter().map(|(x, y)| x.hypot(*y)).sum::<f32>() / d.len() as f32;
    let canvas = viz::frame_and_wheel(shape, &frame, &d, 4, 8, None);
    canvas.save(&a.out).with_context(|| format!("writing {}", a.out.display()))?;

    println!("model      {} ({}x{})", a.unet.display(), shape.width, shape.height);
    println!("load       {load_ms:.0} ms (parse + optimise + plan)");
    println!("forecast   {fc_ms:.1} ms for {} DDIM steps ({:.1} ms/step)", a.steps, fc_ms / a.steps as f64);
    println!("motion     mean |flow| {mean_mag:.2} px");
    println!("wrote      {}", a.out.display());
    Ok(())
}
