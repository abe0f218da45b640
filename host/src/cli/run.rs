//! `host run --sim`: plays one simulated episode and writes a GIF of it with the ground-truth
//! pixel motion y(t, t+k) drawn over each frame (arrows) and beside it (colour wheel: hue =
//! direction, saturation = magnitude), as in the paper's figures.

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
use ltm_sim::{Env, Expert, Renderer, Task, View, play};

use crate::viz;

/// Policies `host run` and `host eval` know.
pub const POLICIES: [&str; 1] = ["expert"];

/// Checks a policy name; an unknown one's error lists the valid ones.
pub fn check_policy(name: &str) -> Result<()> {
    if POLICIES.contains(&name) {
        Ok(())
    } else {
        bail!("unknown policy {name:?}; valid policies: {}", POLICIES.join(", "))
    }
}

/// Arguments of `host run`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Run in the MuJoCo simulation (the only mode so far).
    #[arg(long)]
    pub sim: bool,
    /// Task name (`host sim tasks` lists them).
    #[arg(long)]
    pub task: String,
    /// Camera name.
    #[arg(long, default_value = "corner_left")]
    pub camera: String,
    /// Seed of the scene randomisation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Policy.
    #[arg(long, default_value = "expert")]
    pub policy: String,
    /// Output GIF.
    #[arg(long, default_value = "episode.gif")]
    pub out: PathBuf,
    /// Also write every GIF frame as a PNG into this directory.
    #[arg(long)]
    pub png_dir: Option<PathBuf>,
    /// Rendered image side (64 or 128).
    #[arg(long, default_value_t = 128)]
    pub size: usize,
    /// Horizon k of the drawn motion, control steps.
    #[arg(long, default_value_t = ltm_core::config::DEFAULT_REPLAN_EVERY)]
    pub k: usize,
    /// Control steps per GIF frame.
    #[arg(long, default_value_t = 2)]
    pub every: usize,
    /// Upscaling of the picture.
    #[arg(long, default_value_t = 3)]
    pub scale: u32,
}

/// One picture: the frame with motion arrows | the colour wheel over a dimmed frame.
fn picture(shape: ImageShape, rgb: &[u8], m: &Motion, scale: u32) -> RgbImage {
    let d: Vec<(f32, f32)> =
        m.dx.iter().zip(&m.dy).zip(&m.visible).map(|((&x, &y), &v)| if v == 1 { (x, y) } else { (0.0, 0.0) }).collect();
    let mut left = viz::frame_image(shape, rgb, scale);
    let stride = (shape.width / 12).max(2);
    viz::draw_arrows(&mut left, shape, &d, scale as f32, stride, 0.75);
    let wheel = viz::flow_to_color(shape, &d, Some(0.25 * shape.width as f32 * 0.5));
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
    out
}

/// Runs `host run`.
pub fn run(a: Args) -> Result<()> {
    if !a.sim {
        bail!("only simulated runs exist so far: pass --sim");
    }
    check_policy(&a.policy)?;
    let task = Task::from_name(&a.task)?;
    camera_index(&a.camera)?;
    if a.size != 64 && a.size != 128 {
        bail!("--size must be 64 or 128, got {}", a.size);
    }
    let env = Env::new(task, a.seed)?;
    let mut renderer = Renderer::new(env.model(), a.size, a.size)?;
    drop(env);
    let view = View { renderer: &mut renderer, camera: &a.camera, record_every: Some(1) };
    let rec = play(task, a.seed, &mut Expert::new(task), Some(view))?;
    let cam = rec.camera.as_ref().context("no camera recorded")?;
    let shape = ImageShape { height: a.size, width: a.size };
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
        let j = (i + a.k).min(last);
        let m = pixel_motion(cam, &rec.frames[i], &rec.poses[i], cam, &rec.frames[j], &rec.poses[j])?;
        let pic = picture(shape, &rec.frames[i].rgb, &m, a.scale.max(1));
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
    println!(
        "{} seed {} camera {}: \"{}\" → {status} after {} steps; wrote {} ({n} frames)",
        task.name(),
        a.seed,
        a.camera,
        rec.instruction,
        rec.steps,
        a.out.display()
    );
    Ok(())
}
