//! `host run --sim`: plays one simulated episode and writes a GIF of it with the ground-truth
//! pixel motion y(t, t+k) drawn over each frame (arrows) and beside it (colour wheel: hue =
//! direction, saturation = magnitude), as in the paper's figures. `host run --source …` runs
//! the controller on a camera, a clip or a frame folder instead ([`super::live`]).

use std::fs::{self, File};
use std::io::BufWriter;
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, Rgb, RgbImage, RgbaImage};
use ltm_core::config::ImageShape;
use ltm_sim::env::CONTROL_DT;
use ltm_sim::gtflow::{Motion, pixel_motion};
use ltm_sim::render::camera_index;
use ltm_sim::{CAMERAS, Env, Expert, Policy, Renderer, Task, View, play};

use crate::policy::{Factory, LtmArgs, PolicyName};
use crate::viz;

/// Arguments of `host run`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Run in the MuJoCo simulation, with its privileged views (depth, segmentation, exact
    /// motion): one episode of `--task`.
    #[arg(long, conflicts_with = "source")]
    pub sim: bool,
    /// Run on frames from a source: `v4l2:/dev/video0`, `file:clip.gif` (GIF, APNG, WebP),
    /// `dir:frames/` (PNG/JPEG by name), `synthetic:WxH`, `sim:task/camera/seed` (the simulated
    /// arm, seen only through its camera).
    #[arg(long)]
    pub source: Option<String>,
    /// Task name (`host sim tasks` lists them), with `--sim`.
    #[arg(long)]
    pub task: Option<String>,
    /// Camera name.
    #[arg(long, default_value = "corner_left")]
    pub camera: String,
    /// Seed of the scene randomisation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Policy: ltm-s (System 2 + ViT-T), ltm-h (System 2 + hand-crafted mapping), sys1-only
    /// (ViT-T without System 2) or expert (scripted, privileged state).
    #[arg(long, value_enum, default_value_t = PolicyName::LtmS)]
    pub policy: PolicyName,
    /// Instruction; default: the task's first phrasing. Any sentence works (it is embedded by
    /// the sentence encoder); the task's success predicate decides the outcome.
    #[arg(long)]
    pub instruction: Option<String>,
    #[command(flatten)]
    pub ltm: LtmArgs,
    /// Output GIF.
    #[arg(long, default_value = "episode.gif")]
    pub out: PathBuf,
    /// Also write a JSON line per System-2 call (LTM-H and LTM-planar: the plan made of it; with
    /// `--model oracle` also where the expert's hand is at the end of the look-ahead), per early
    /// replan request and per fault (a held step) to this file.
    #[arg(long)]
    pub trace: Option<PathBuf>,
    /// Also write every GIF frame as a PNG into this directory.
    #[arg(long)]
    pub png_dir: Option<PathBuf>,
    /// Rendered image side (64 or 128; the models take 64).
    #[arg(long, default_value_t = 64)]
    pub size: usize,
    /// Control steps per GIF frame.
    #[arg(long, default_value_t = 2)]
    pub every: usize,
    /// Upscaling of the picture.
    #[arg(long, default_value_t = 4)]
    pub scale: u32,
    /// With `--sim`: also write each control step's frame, as the model sees it, as a PNG into
    /// this directory (what `--source dir:` replays).
    #[arg(long)]
    pub frames_dir: Option<PathBuf>,
    /// The table-plane calibration (`host calibrate` writes it), for `--policy ltm-planar`.
    #[arg(long)]
    pub calib: Option<PathBuf>,
    /// The hand's position (world m, `X,Y,Z`) when the source has no arm to report it.
    #[arg(long, value_parser = parse_xyz, default_value = "0,0.4,0.2")]
    pub ee_pos: [f32; 3],
    /// Stop after this many frames (Ctrl-C stops too; the GIF is complete either way).
    #[arg(long)]
    pub frames: Option<u64>,
    /// Write one JSON line per step (action, forecast, timings, fault) to this file (`-`:
    /// standard output).
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Frame size to ask a camera for (`WxH`; v4l2 default 640x480, sim default --size).
    #[arg(long)]
    pub capture: Option<String>,
    /// Frames per second: asked of a camera, the pace of `dir:` and `synthetic:` frames.
    #[arg(long, default_value_t = 30.0)]
    pub fps: f64,
    /// Pixel format asked of a V4L2 camera.
    #[cfg(feature = "v4l2")]
    #[arg(long, value_enum, default_value_t = crate::camera::v4l2::PixelChoice::Auto)]
    pub pixel_format: crate::camera::v4l2::PixelChoice,
    /// A camera that goes away: hold and reopen it, or stop.
    #[arg(long, value_enum, default_value_t = crate::live::OnLoss::Retry)]
    pub on_loss: crate::live::OnLoss,
    /// Reopen attempts in a row before the run gives up.
    #[arg(long, default_value_t = 20)]
    pub retries: u32,
    /// Live frames older than this (ms) are refused (the step holds).
    #[arg(long, default_value_t = 500.0)]
    pub max_age_ms: f64,
}

/// `X,Y,Z` → three finite numbers.
pub fn parse_xyz(s: &str) -> Result<[f32; 3], String> {
    let v: Vec<f32> =
        s.split(',').map(|x| x.trim().parse::<f32>()).collect::<Result<_, _>>().map_err(|e| format!("`{s}`: {e}"))?;
    match v[..] {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([x, y, z]),
        _ => Err(format!("`{s}`: expected three finite numbers X,Y,Z")),
    }
}

fn visible_motion(m: &Motion) -> Vec<(f32, f32)> {
    m.dx.iter().zip(&m.dy).zip(&m.visible).map(|((&x, &y), &v)| if v == 1 { (x, y) } else { (0.0, 0.0) }).collect()
}

/// One picture: the frame with motion arrows | the colour wheel over a dimmed frame; a red
/// frame marks a System-2 call.
pub(crate) fn picture(shape: ImageShape, rgb: &[u8], d: &[(f32, f32)], scale: u32, mark: bool) -> RgbImage {
    let mut left = viz::frame_image(shape, rgb, scale);
    let stride = (shape.width / 12).max(2);
    viz::draw_arrows(&mut left, shape, d, scale as f32, stride, 0.75);
    let wheel = viz::flow_to_color(shape, d, Some(0.25 * shape.width as f32 * 0.5));
    let (w, h) = (left.width(), left.height());
    let mut out = RgbImage::new(2 * w + scale, h);
    for y in 0..h {
        for x in 0..w {
            out.put_pixel(x, y, *left.get_pixel(x, y));
            let (sx, sy) = ((x / scale) as usize, (y / scale) as usize);
            let i = sy * shape.width + sx;
            let c = wheel.get_pixel(sx as u32, sy as u32).0;
            let f = rgb.get(3 * i..3 * i + 3).unwrap_or(&[0, 0, 0]);
            let moving = d[i].0.hypot(d[i].1) > 0.25;
            let px: [u8; 3] = core::array::from_fn(|k| {
                let grey = (u16::from(f[0]) + u16::from(f[1]) + u16::from(f[2])) / 3;
                if moving { c[k] } else { (grey / 2 + 64) as u8 }
            });
            out.put_pixel(w + scale + x, y, Rgb(px));
        }
    }
    if mark {
        let (ow, oh) = (out.width(), out.height());
        for x in 0..ow {
            for t in 0..scale.min(oh) {
                out.put_pixel(x, t, Rgb([230, 30, 30]));
                out.put_pixel(x, oh - 1 - t, Rgb([230, 30, 30]));
            }
        }
    }
    out
}

/// Runs `host run`.
pub fn run(a: Args) -> Result<()> {
    if let Some(spec) = &a.source {
        return super::live::run(&a, &spec.parse()?);
    }
    if !a.sim {
        bail!("pass --sim (a simulated episode) or --source … (a camera, a clip, a frame folder)");
    }
    let Some(task_name) = &a.task else { bail!("--sim needs --task (`host sim tasks` lists them)") };
    let task = Task::from_name(task_name)?;
    let camera: &'static str = CAMERAS[camera_index(&a.camera)?];
    if a.size != 64 && a.size != 128 {
        bail!("--size must be 64 or 128, got {}", a.size);
    }
    if a.trace.is_some() && a.policy.variant().is_none() {
        bail!("--trace logs System-2 calls and plans; the scripted expert makes none");
    }
    let env = Env::new(task, a.seed)?;
    let mut renderer = Renderer::new(env.model(), a.size, a.size)?;
    drop(env);
    let view = View { renderer: &mut renderer, camera, record_every: Some(1) };
    let shape = ImageShape { height: a.size, width: a.size };
    // forecasts (control step, encoded field) and latencies, for LangToMo policies
    let (rec, forecasts, stats, describe) = match a.policy.variant() {
        None => (play(task, a.seed, &mut Expert::new(task), Some(view))?, None, None, "scripted expert".to_owned()),
        Some(variant) => {
            let factory = Factory::new(variant, &a.ltm, a.size)?;
            let mut p = factory.policy(task, camera, a.seed)?;
            if let Some(i) = &a.instruction {
                p.set_instruction(i);
            }
            p.record_forecasts();
            let rec = play(task, a.seed, &mut p, Some(view));
            // the trace is written whatever the episode's end, an error included
            if let Some(path) = &a.trace {
                let mut lines = String::new();
                for e in &p.trace {
                    lines += &serde_json::to_string(e)?;
                    lines.push('\n');
                }
                fs::write(path, lines).with_context(|| format!("writing {}", path.display()))?;
            }
            let rec = rec?;
            let stats = p.stats();
            (rec, Some(std::mem::take(&mut p.forecasts)), stats, factory.describe())
        }
    };
    let cam = rec.camera.as_ref().context("no camera recorded")?;
    if let Some(dir) = &a.frames_dir {
        super::live::write_frames(dir, shape, &rec.frames)?;
    }
    let last = rec.frames.len().saturating_sub(1);
    if let Some(dir) = &a.png_dir {
        fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let file = File::create(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut gif = GifEncoder::new_with_speed(BufWriter::new(file), 10);
    gif.set_repeat(Repeat::Infinite)?;
    let every = a.every.max(1);
    let delay = Delay::from_numer_denom_ms((1000.0 * CONTROL_DT * every as f64) as u32, 1);
    let mut n = 0;
    for i in (0..rec.frames.len()).step_by(every) {
        // frames are recorded every control step, so frame index = step (the last may repeat)
        let (d, mark) = match &forecasts {
            // the forecast in use at step i, and whether one was made since the last picture
            Some(fc) => {
                let cur = fc.iter().rev().find(|(s, _)| *s <= i);
                let mark = fc.iter().any(|(s, _)| *s <= i && *s + every > i);
                (cur.map_or_else(|| vec![(0.0, 0.0); shape.pixels()], |(_, f)| viz::decode_flow(shape, f)), mark)
            }
            None => {
                let j = (i + a.ltm.k).min(last);
                let m = pixel_motion(cam, &rec.frames[i], &rec.poses[i], cam, &rec.frames[j], &rec.poses[j])?;
                (visible_motion(&m), false)
            }
        };
        let pic = picture(shape, &rec.frames[i].rgb, &d, a.scale.max(1), mark);
        if let Some(dir) = &a.png_dir {
            let p = dir.join(format!("frame_{n:04}.png"));
            pic.save(&p).with_context(|| format!("writing {}", p.display()))?;
        }
        let rgba: RgbaImage = image::DynamicImage::ImageRgb8(pic).to_rgba8();
        gif.encode_frame(image::Frame::from_parts(rgba, 0, 0, delay)).context("encoding the GIF")?;
        n += 1;
    }
    let status = match &rec.status {
        ltm_sim::Status::Failed(r) => format!("failed: {r}"),
        s => format!("{s:?}").to_lowercase(),
    };
    println!("policy     {} — {describe}", a.policy);
    if let Some(st) = &stats {
        let ms = |v: &[f64]| {
            let med = ltm_sim::eval::median(v).unwrap_or(f64::NAN);
            let max = v.iter().copied().fold(f64::NAN, f64::max);
            format!("{} calls, median {med:.1} ms, max {max:.1} ms", v.len())
        };
        println!("System 2   {}", ms(&st.system2_ms));
        println!("System 1   {}", ms(&st.system1_ms));
        println!("faults     {}", st.faults.len());
        for (step, r) in st.faults.iter().take(5) {
            println!("  step {step}: {r}");
        }
    }
    println!(
        "{} seed {} camera {}: \"{}\" → {status} after {} steps; wrote {} ({n} frames{})",
        task.name(),
        a.seed,
        a.camera,
        a.instruction.as_deref().unwrap_or(&rec.instruction),
        rec.steps,
        a.out.display(),
        if forecasts.is_some() { ", red border = System-2 call" } else { "" }
    );
    Ok(())
}
