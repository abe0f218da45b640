//! `host label-video`: one video and its caption → one episode of the simulator's dataset
//! format (`host/sim/DATASET.md`), with the pixel motion measured by the core's estimator
//! ([`ltm_core::flow`]) instead of the simulator's ground truth.
//!
//! ```text
//! host label-video frames/ --caption "open the drawer" --out models/data/video64
//! host label-video clip.gif --caption "push the cup left" --caption "shove the cup" --out OUT --size 128
//! ```
//!
//! Input: a folder of still frames (`.png`, `.jpg`/`.jpeg`, `.gif`; taken in natural name
//! order, so `f2.png` precedes `f10.png`; hidden files and other extensions are skipped), or
//! one animated GIF / APNG file. Every frame is centre-cropped to a square (`--stretch`
//! resizes the whole frame instead) and resized to `--size` (64 or 128).
//!
//! Output: `OUT/<task>/<camera>/<seed:05>/` (defaults `video/video/<first free seed>`), so
//! `OUT` is a dataset root that `models/ltm_data.py` reads like a recorded one. The episode is
//! written into `OUT/.label-video-<pid>/` and renamed into place when complete.
//!
//! | file | as in the sim dataset | here |
//! |---|---|---|
//! | `rgb.npy` | `[T, H, W, 3]` u8 | the resized frames |
//! | `flow.npy` | encoded y(t, min(t+k, T−1)) | estimated, `[T, 2, H, W]` f32 |
//! | `flow_prev.npy` | encoded y(t, max(t−k, 0)) | estimated (y(0, 0) is zero motion) |
//! | `flow_visible.npy` | visibility of the `flow.npy` point at t+k | estimated: forward–backward consistency |
//! | `actions.npy` | `[N, 4]` | `[0, 4]`: a video has no actions |
//! | `meta.json` | | the sim fields `models/ltm_data.py` and the readers use, plus `source` and `labels` |
//! | `depth.npy`, `seg.npy`, `body_pose.npy`, `qpos.npy`, `ee.npy` | | absent |
//!
//! In `meta.json` the time base is one step per frame (`frame_stride` 1, `k_steps` =
//! `k_frames` = `--k`, `frame_steps` 0..T, `steps` T−1, `control_dt` 1/`--fps` or null);
//! `success` (true) and `status` ("success") are synthetic: a labelled video is taken to be a
//! demonstration; `camera_params`, `body_names` and `final_state_hash` are absent; `format`
//! is `ltm-video-episode/1` and `absent`/`synthetic` list all of the above.

use std::fs;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use image::{AnimationDecoder, RgbImage, imageops};
use ltm_core::config::{self, ImageShape, MOTION_RANGE};
use ltm_core::flow::{DenseFlow, FlowConfig, scratch_len};
use ltm_core::motion;
use serde_json::json;

use super::flow::CfgArgs;
use crate::npy;

/// Format tag of a labelled video's `meta.json`.
pub const EPISODE_FORMAT: &str = "ltm-video-episode/1";

/// Arguments of `host label-video`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// A folder of frames (PNG/JPEG/GIF stills, natural name order) or one animated GIF/PNG.
    pub input: PathBuf,
    /// The caption (the episode's `instruction`); repeat for more phrasings (`instructions`).
    #[arg(long, required = true)]
    pub caption: Vec<String>,
    /// Dataset root; the episode goes to OUT/<task>/<camera>/<seed:05>/.
    #[arg(long)]
    pub out: PathBuf,
    /// Frame side after cropping and resizing: 64 or 128.
    #[arg(long, default_value_t = 64)]
    pub size: usize,
    /// Motion horizon k in frames (after `--every`).
    #[arg(long, default_value_t = 2)]
    pub k: usize,
    /// Keep every N-th input frame.
    #[arg(long, default_value_t = 1)]
    pub every: usize,
    /// Task name (directory and `meta.json`).
    #[arg(long, default_value = "video")]
    pub task: String,
    /// Camera name (directory and `meta.json`).
    #[arg(long, default_value = "video")]
    pub camera: String,
    /// Episode seed (directory name); default: the first one free under OUT/<task>/<camera>.
    /// `models/ltm_data.py` holds seeds below 5 out for validation.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Frames per second of the kept frames, stored as `control_dt` = 1/fps.
    #[arg(long)]
    pub fps: Option<f64>,
    /// Resize the whole frame to a square instead of cropping its centre.
    #[arg(long)]
    pub stretch: bool,
    #[command(flatten)]
    pub cfg: CfgArgs,
}

/// What [`label`] does, without the command line.
#[derive(Debug, Clone)]
pub struct Options {
    /// Captions; the first is the instruction.
    pub captions: Vec<String>,
    /// Dataset root.
    pub out: PathBuf,
    /// Frame side (64 or 128).
    pub size: usize,
    /// Motion horizon in frames.
    pub k: usize,
    /// Keep every N-th frame.
    pub every: usize,
    /// Task name.
    pub task: String,
    /// Camera name.
    pub camera: String,
    /// Seed, or the first free one.
    pub seed: Option<u64>,
    /// Frames per second.
    pub fps: Option<f64>,
    /// Resize instead of centre-crop.
    pub stretch: bool,
    /// Estimator settings.
    pub flow: FlowConfig,
    /// Name of the estimator preset, for `meta.json`.
    pub preset: String,
}

/// Runs `host label-video`.
pub fn run(a: Args) -> Result<()> {
    let opts = Options {
        captions: a.caption,
        out: a.out,
        size: a.size,
        k: a.k,
        every: a.every,
        task: a.task,
        camera: a.camera,
        seed: a.seed,
        fps: a.fps,
        stretch: a.stretch,
        flow: a.cfg.config()?,
        preset: a.cfg.preset.clone(),
    };
    let dir = label(&a.input, &opts)?;
    println!("wrote {}", dir.display());
    Ok(())
}

/// Labels the video at `input` and writes it as an episode under `opts.out`; returns the
/// episode directory.
pub fn label(input: &Path, opts: &Options) -> Result<PathBuf> {
    if opts.size != 64 && opts.size != 128 {
        bail!("--size must be 64 or 128, not {}", opts.size);
    }
    if opts.k == 0 || opts.every == 0 {
        bail!("--k and --every must be at least 1");
    }
    if opts.captions.is_empty() || opts.captions.iter().any(|c| c.trim().is_empty()) {
        bail!("every --caption must be a non-empty sentence");
    }
    if let Some(fps) = opts.fps
        && !(fps.is_finite() && fps > 0.0)
    {
        bail!("--fps must be a positive number, not {fps}");
    }
    for (what, name) in [("--task", &opts.task), ("--camera", &opts.camera)] {
        if name.is_empty() || name.starts_with('.') || name.contains(['/', '\\']) {
            bail!("{what} {name:?} must be a plain directory name");
        }
    }
    let (frames, names) = load_frames(input)?;
    let (src_w, src_h) = frames[0].dimensions();
    let frames: Vec<RgbImage> = frames.into_iter().step_by(opts.every).collect();
    let names: Vec<String> = names.into_iter().step_by(opts.every).collect();
    if frames.len() < 2 {
        bail!(
            "{}: {} frame(s) after --every {}; a motion label needs at least 2",
            input.display(),
            frames.len(),
            opts.every
        );
    }
    let side = opts.size;
    let rgb: Vec<Vec<u8>> = frames.iter().map(|f| fit(f, side, opts.stretch).into_raw()).collect();
    let shape = ImageShape { height: side, width: side };
    let labels = motion_labels(shape, &rgb, opts.k, opts.flow)?;

    let episode_parent = opts.out.join(&opts.task).join(&opts.camera);
    let seed = match opts.seed {
        Some(s) => s,
        None => (0..).find(|s| !episode_parent.join(format!("{s:05}")).exists()).unwrap_or(0),
    };
    let dest = episode_parent.join(format!("{seed:05}"));
    if dest.exists() {
        bail!("{} already exists (pick another --seed or remove it)", dest.display());
    }
    let t = rgb.len();
    let meta = json!({
        "format": EPISODE_FORMAT,
        "task": opts.task,
        "camera": opts.camera,
        "seed": seed,
        "instruction": opts.captions[0],
        "instructions": opts.captions,
        "success": true,
        "status": "success",
        "reason": null,
        "steps": t - 1,
        "control_dt": opts.fps.map(|f| 1.0 / f),
        "frame_stride": 1,
        "k_steps": opts.k,
        "k_frames": opts.k,
        "num_frames": t,
        "frame_steps": (0..t).collect::<Vec<_>>(),
        "width": side,
        "height": side,
        "motion_range": MOTION_RANGE,
        "source": {
            "path": input.display().to_string(),
            "frames": names,
            "every": opts.every,
            "width": src_w,
            "height": src_h,
            "fit": if opts.stretch { "stretch" } else { "centre crop" },
        },
        "labels": {
            "estimator": "ltm_core::flow (Dense Inverse Search)",
            "preset": opts.preset,
            "config": format!("{:?}", opts.flow),
            "flow_visible": "forward-backward consistency: |f + b|² ≤ 0.01 (|f|² + |b|²) + 0.5 px²",
        },
        "absent": ["depth.npy", "seg.npy", "body_pose.npy", "qpos.npy", "ee.npy", "camera_params", "body_names", "final_state_hash"],
        "synthetic": ["success", "status", "steps", "frame_steps", "actions.npy (empty [0, 4])", "flow_visible.npy (estimated)"],
    });

    fs::create_dir_all(&opts.out).with_context(|| format!("creating {}", opts.out.display()))?;
    let tmp = opts.out.join(format!(".label-video-{}", std::process::id()));
    if tmp.exists() {
        fs::remove_dir_all(&tmp).with_context(|| format!("removing stale {}", tmp.display()))?;
    }
    let written = write_episode(&tmp, shape, &rgb, &labels, &meta).and_then(|()| {
        fs::create_dir_all(&episode_parent).with_context(|| format!("creating {}", episode_parent.display()))?;
        fs::rename(&tmp, &dest).with_context(|| format!("moving {} to {}", tmp.display(), dest.display()))
    });
    if written.is_err() {
        // Best effort: the error being returned is the one that matters.
        let _ = fs::remove_dir_all(&tmp);
    }
    written.map(|()| dest)
}

/// Decoded frames and a name for each (file name, or `frame N` of an animation).
fn load_frames(input: &Path) -> Result<(Vec<RgbImage>, Vec<String>)> {
    let meta = fs::metadata(input).with_context(|| format!("reading {}", input.display()))?;
    let (frames, names) = if meta.is_dir() {
        let mut files = Vec::new();
        for entry in fs::read_dir(input).with_context(|| format!("listing {}", input.display()))? {
            let path = entry.with_context(|| format!("listing {}", input.display()))?.path();
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            if !name.starts_with('.') && path.is_file() && is_image(&path) {
                files.push((name, path));
            }
        }
        if files.is_empty() {
            bail!("{}: no PNG/JPEG/GIF frames in the folder", input.display());
        }
        files.sort_by(|a, b| natural_cmp(&a.0, &b.0));
        let mut frames = Vec::with_capacity(files.len());
        for (_, path) in &files {
            frames
                .push(image::open(path).with_context(|| format!("frame {}: cannot decode", path.display()))?.to_rgb8());
        }
        (frames, files.into_iter().map(|(n, _)| n).collect())
    } else {
        let frames = animation(input)?;
        let names: Vec<String> = (0..frames.len()).map(|i| format!("frame {i}")).collect();
        (frames, names)
    };
    let Some(first) = frames.first() else {
        bail!("{}: the file holds no frames", input.display());
    };
    let (w, h) = first.dimensions();
    if w == 0 || h == 0 {
        bail!("{}: {} is empty ({w}x{h})", input.display(), names[0]);
    }
    for (f, name) in frames.iter().zip(&names).skip(1) {
        if f.dimensions() != (w, h) {
            let (fw, fh) = f.dimensions();
            bail!(
                "{}: {name} is {fw}x{fh} but {} is {w}x{h}; all frames must have one size",
                input.display(),
                names[0]
            );
        }
    }
    Ok((frames, names))
}

fn extension(path: &Path) -> String {
    path.extension().map(|e| e.to_string_lossy().to_ascii_lowercase()).unwrap_or_default()
}

fn is_image(path: &Path) -> bool {
    matches!(extension(path).as_str(), "png" | "jpg" | "jpeg" | "gif")
}

/// Every frame of an animated GIF or PNG (a still image is one frame).
fn animation(path: &Path) -> Result<Vec<RgbImage>> {
    let open = || fs::File::open(path).map(BufReader::new).with_context(|| format!("opening {}", path.display()));
    let bad = |e: image::ImageError| anyhow::Error::new(e).context(format!("{}: cannot decode", path.display()));
    let frames = match extension(path).as_str() {
        "gif" => image::codecs::gif::GifDecoder::new(open()?).map_err(bad)?.into_frames().collect_frames(),
        "png" => {
            let dec = image::codecs::png::PngDecoder::new(open()?).map_err(bad)?;
            if dec.is_apng().map_err(bad)? {
                dec.apng().map_err(bad)?.into_frames().collect_frames()
            } else {
                return Ok(vec![image::open(path).map_err(bad)?.to_rgb8()]);
            }
        }
        "jpg" | "jpeg" => return Ok(vec![image::open(path).map_err(bad)?.to_rgb8()]),
        _ => bail!("{}: not a folder of frames nor a GIF/PNG/JPEG file", path.display()),
    };
    Ok(frames.map_err(bad)?.into_iter().map(|f| image::DynamicImage::ImageRgba8(f.into_buffer()).to_rgb8()).collect())
}

/// File-name order with digit runs compared as numbers.
fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    let (a, b) = (a.as_bytes(), b.as_bytes());
    let digits = |s: &[u8], mut i: usize| {
        while i < s.len() && s[i].is_ascii_digit() {
            i += 1;
        }
        i
    };
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if a[i].is_ascii_digit() && b[j].is_ascii_digit() {
            let (ei, ej) = (digits(a, i), digits(b, j));
            let trim = |s: &[u8]| -> Vec<u8> { s.iter().copied().skip_while(|&c| c == b'0').collect() };
            let (na, nb) = (trim(&a[i..ei]), trim(&b[j..ej]));
            let ord = na.len().cmp(&nb.len()).then_with(|| na.cmp(&nb));
            if ord.is_ne() {
                return ord;
            }
            (i, j) = (ei, ej);
        } else {
            if a[i] != b[j] {
                return a[i].cmp(&b[j]);
            }
            (i, j) = (i + 1, j + 1);
        }
    }
    (a.len() - i).cmp(&(b.len() - j)).then_with(|| a.cmp(b))
}

/// The frame as a `side × side` image: centre square (or the whole frame), resized.
fn fit(img: &RgbImage, side: usize, stretch: bool) -> RgbImage {
    let (w, h) = img.dimensions();
    let s = side as u32;
    let square = if stretch || w == h {
        img.clone()
    } else {
        let m = w.min(h);
        imageops::crop_imm(img, (w - m) / 2, (h - m) / 2, m, m).to_image()
    };
    if square.dimensions() == (s, s) { square } else { imageops::resize(&square, s, s, imageops::FilterType::Triangle) }
}

/// Encoded forward and backward motion of every frame, and the forward field's visibility.
struct Labels {
    flow: Vec<f32>,
    flow_prev: Vec<f32>,
    visible: Vec<u8>,
}

fn motion_labels(shape: ImageShape, rgb: &[Vec<u8>], k: usize, cfg: FlowConfig) -> Result<Labels> {
    let (t, n, fl) = (rgb.len(), shape.pixels(), config::flow_len(shape));
    let mut scratch = vec![0.0f32; scratch_len(shape)];
    let mut est = DenseFlow::new(shape, cfg, &mut scratch)?;
    // Pixel fields y(i, j), computed once each.
    let mut px = |i: usize, j: usize| -> Result<Vec<f32>> {
        let mut out = vec![0.0f32; fl];
        if i != j {
            est.estimate_px(&rgb[i], &rgb[j], &mut out)?;
        }
        Ok(out)
    };
    let fwd_target = |i: usize| (i + k).min(t - 1);
    let bwd_target = |i: usize| i.saturating_sub(k);
    let prev: Vec<Vec<f32>> = (0..t).map(|i| px(i, bwd_target(i))).collect::<Result<_>>()?;
    let mut flow = Vec::with_capacity(t * fl);
    let mut flow_prev = Vec::with_capacity(t * fl);
    let mut visible = Vec::with_capacity(t * n);
    for i in 0..t {
        let j = fwd_target(i);
        let f = px(i, j)?;
        // y(j, i) for the consistency check: the stored backward field of j when it points at i.
        let back = if bwd_target(j) == i { prev[j].clone() } else { px(j, i)? };
        visible.extend(consistent(shape, &f, &back));
        flow.extend(encode(shape, &f));
        flow_prev.extend(encode(shape, &prev[i]));
    }
    Ok(Labels { flow, flow_prev, visible })
}

fn encode(shape: ImageShape, px: &[f32]) -> Vec<f32> {
    let n = shape.pixels();
    let (dx, dy) = px.split_at(n);
    dx.iter()
        .map(|&d| motion::encode(d, shape.width))
        .chain(dy.iter().map(|&d| motion::encode(d, shape.height)))
        .collect()
}

/// 1 where the forward field `f` (y(i, j)) and the backward field `b` (y(j, i)) sampled at
/// `p + f(p)` cancel (Sundaram, Brox, Keutzer, ECCV 2010): the point is seen in both frames.
fn consistent(shape: ImageShape, f: &[f32], b: &[f32]) -> Vec<u8> {
    let (w, h, n) = (shape.width, shape.height, shape.pixels());
    let bilinear = |plane: &[f32], x: f32, y: f32| {
        let (x0, y0) = (x.floor().max(0.0) as usize, y.floor().max(0.0) as usize);
        let (x0, y0) = (x0.min(w - 1), y0.min(h - 1));
        let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
        let (fx, fy) = ((x - x0 as f32).clamp(0.0, 1.0), (y - y0 as f32).clamp(0.0, 1.0));
        let a = plane[y0 * w + x0] * (1.0 - fx) + plane[y0 * w + x1] * fx;
        let c = plane[y1 * w + x0] * (1.0 - fx) + plane[y1 * w + x1] * fx;
        a * (1.0 - fy) + c * fy
    };
    (0..n)
        .map(|p| {
            let (u, v) = (f[p], f[n + p]);
            let (x, y) = ((p % w) as f32 + u, (p / w) as f32 + v);
            if !(x >= 0.0 && y >= 0.0 && x <= (w - 1) as f32 && y <= (h - 1) as f32) {
                return 0;
            }
            let (bu, bv) = (bilinear(&b[..n], x, y), bilinear(&b[n..], x, y));
            let (su, sv) = (u + bu, v + bv);
            u8::from(su * su + sv * sv <= 0.01 * (u * u + v * v + bu * bu + bv * bv) + 0.5)
        })
        .collect()
}

fn write_episode(dir: &Path, shape: ImageShape, rgb: &[Vec<u8>], l: &Labels, meta: &serde_json::Value) -> Result<()> {
    let (t, h, w) = (rgb.len(), shape.height, shape.width);
    fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    npy::write(dir.join("rgb.npy"), &[t, h, w, 3], &rgb.concat())?;
    npy::write(dir.join("flow.npy"), &[t, 2, h, w], &l.flow)?;
    npy::write(dir.join("flow_prev.npy"), &[t, 2, h, w], &l.flow_prev)?;
    npy::write(dir.join("flow_visible.npy"), &[t, h, w], &l.visible)?;
    npy::write::<f32>(dir.join("actions.npy"), &[0, 4], &[])?;
    let text = serde_json::to_string_pretty(meta)?;
    fs::write(dir.join("meta.json"), text).with_context(|| format!("writing {}/meta.json", dir.display()))
}

#[cfg(test)]
mod tests {
    use std::path::{Path, PathBuf};

    use super::{Options, label, natural_cmp};
    use crate::npy;

    /// A fresh, empty scratch directory for one test.
    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ltm-label-video-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// A smooth colour texture shifted by `(dx, dy)` (its content moves by that much).
    fn frame(w: u32, h: u32, dx: f32, dy: f32) -> image::RgbImage {
        image::RgbImage::from_fn(w, h, |x, y| {
            let (u, v) = (x as f32 - dx, y as f32 - dy);
            image::Rgb(std::array::from_fn(|c| {
                let c = c as f32;
                let s =
                    (0.21 * u + 0.07 * v + c).sin() + (0.05 * u - 0.17 * v + 2.0 * c).sin() + (0.11 * (u + v)).cos();
                (128.0 + 40.0 * s).clamp(0.0, 255.0) as u8
            }))
        })
    }

    fn options(out: &Path) -> Options {
        Options {
            captions: vec!["slide the pattern".into(), "move the texture".into()],
            out: out.to_path_buf(),
            size: 64,
            k: 2,
            every: 1,
            task: "video".into(),
            camera: "cam".into(),
            seed: None,
            fps: Some(10.0),
            stretch: false,
            flow: ltm_core::flow::FlowConfig::DEFAULT,
            preset: "default".into(),
        }
    }

    /// Mean decoded motion of frame `t` of an encoded `[T, 2, 64, 64]` field, 8 px from the border.
    fn mean_motion(enc: &npy::Array<f32>, t: usize) -> (f32, f32) {
        let n = 64 * 64;
        let mean = |ch: usize| {
            let plane = &enc.data[(2 * t + ch) * n..][..n];
            let inner: Vec<f32> = (0..n)
                .filter(|p| (8..56).contains(&(p % 64)) && (8..56).contains(&(p / 64)))
                .map(|p| plane[p])
                .collect();
            let m = inner.iter().sum::<f32>() / inner.len() as f32;
            ltm_core::motion::decode(m, 64)
        };
        (mean(0), mean(1))
    }

    #[test]
    fn labels_a_translating_folder_as_an_episode() {
        let root = scratch("folder");
        let (frames, out) = (root.join("frames"), root.join("out"));
        std::fs::create_dir_all(&frames).unwrap();
        let (tx, ty) = (1.25, -0.75);
        for t in 0..7 {
            frame(64, 64, tx * t as f32, ty * t as f32).save(frames.join(format!("frame{t}.png"))).unwrap();
        }
        std::fs::write(frames.join("notes.txt"), "not a frame").unwrap();
        let dir = label(&frames, &options(&out)).unwrap();
        assert_eq!(dir, out.join("video/cam/00000"));
        assert_eq!(std::fs::read_dir(&out).unwrap().count(), 1, "temporary directory left behind");

        assert_eq!(npy::read::<u8>(dir.join("rgb.npy")).unwrap().shape, [7, 64, 64, 3]);
        assert_eq!(npy::read::<u8>(dir.join("flow_visible.npy")).unwrap().shape, [7, 64, 64]);
        assert_eq!(npy::read::<f32>(dir.join("actions.npy")).unwrap().shape, [0, 4]);
        let (flow, prev) =
            (npy::read::<f32>(dir.join("flow.npy")).unwrap(), npy::read::<f32>(dir.join("flow_prev.npy")).unwrap());
        assert_eq!(
            (flow.shape.as_slice(), prev.shape.as_slice()),
            ([7, 2, 64, 64].as_slice(), [7, 2, 64, 64].as_slice())
        );
        for t in 0..5 {
            let (u, v) = mean_motion(&flow, t);
            assert!((u - 2.0 * tx).abs() < 0.1 && (v - 2.0 * ty).abs() < 0.1, "y({t}, {}) = ({u}, {v})", t + 2);
        }
        for t in 2..7 {
            let (u, v) = mean_motion(&prev, t);
            assert!((u + 2.0 * tx).abs() < 0.1 && (v + 2.0 * ty).abs() < 0.1, "y({t}, {}) = ({u}, {v})", t - 2);
        }
        // y(0, 0) and y(T−1, T−1) are zero motion, as in the sim dataset.
        assert!(prev.data[..2 * 64 * 64].iter().all(|&e| e == 0.5));
        assert!(flow.data[6 * 2 * 64 * 64..].iter().all(|&e| e == 0.5));

        let meta: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.join("meta.json")).unwrap()).unwrap();
        assert_eq!(meta["instruction"], "slide the pattern");
        assert_eq!(meta["instructions"].as_array().map(Vec::len), Some(2));
        assert_eq!(
            (meta["k_frames"].as_u64(), meta["num_frames"].as_u64(), meta["seed"].as_u64()),
            (Some(2), Some(7), Some(0))
        );
        assert_eq!((meta["success"].as_bool(), meta["motion_range"].as_f64()), (Some(true), Some(0.25)));
        assert_eq!(meta["source"]["frames"][6], "frame6.png");

        // The next video of the same task and camera takes the next free seed.
        assert_eq!(label(&frames, &options(&out)).unwrap(), out.join("video/cam/00001"));
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn labels_an_animated_gif_cropped_to_a_square() {
        let root = scratch("gif");
        let gif = root.join("clip.gif");
        {
            let file = std::fs::File::create(&gif).unwrap();
            let mut enc = image::codecs::gif::GifEncoder::new(file);
            let frames = (0..5).map(|t| {
                let rgba = image::DynamicImage::ImageRgb8(frame(96, 64, 2.0 * t as f32, 0.0)).to_rgba8();
                image::Frame::new(rgba)
            });
            enc.encode_frames(frames).unwrap();
        }
        let dir = label(&gif, &Options { size: 128, ..options(&root.join("out")) }).unwrap();
        let flow = npy::read::<f32>(dir.join("flow.npy")).unwrap();
        assert_eq!(flow.shape, [5, 2, 128, 128]);
        // 2 px per frame on a 64 px square scaled to 128: 8 px over k = 2 frames.
        let n = 128 * 128;
        let u = flow.data[32 * 128 + 32..n].iter().map(|&e| ltm_core::motion::decode(e, 128)).sum::<f32>()
            / (n - 32 * 128 - 32) as f32;
        assert!((u - 8.0).abs() < 1.0, "mean dx {u}");
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn bad_inputs_are_named_errors() {
        let root = scratch("errors");
        let out = root.join("out");
        let err = |input: &Path, o: &Options| format!("{:#}", label(input, o).unwrap_err());
        let empty = root.join("empty");
        std::fs::create_dir_all(&empty).unwrap();
        assert!(err(&empty, &options(&out)).contains("no PNG/JPEG/GIF frames"), "{}", err(&empty, &options(&out)));

        let broken = root.join("broken");
        std::fs::create_dir_all(&broken).unwrap();
        frame(64, 64, 0.0, 0.0).save(broken.join("a.png")).unwrap();
        std::fs::write(broken.join("b.png"), b"not a png").unwrap();
        let e = err(&broken, &options(&out));
        assert!(e.contains("b.png") && e.contains("cannot decode"), "{e}");

        let mixed = root.join("mixed");
        std::fs::create_dir_all(&mixed).unwrap();
        frame(64, 64, 0.0, 0.0).save(mixed.join("a.png")).unwrap();
        frame(64, 48, 0.0, 0.0).save(mixed.join("b.png")).unwrap();
        let e = err(&mixed, &options(&out));
        assert!(e.contains("b.png is 64x48") && e.contains("one size"), "{e}");

        let single = root.join("single");
        std::fs::create_dir_all(&single).unwrap();
        frame(64, 64, 0.0, 0.0).save(single.join("a.png")).unwrap();
        assert!(err(&single, &options(&out)).contains("at least 2"));
        assert!(err(&single, &Options { size: 100, ..options(&out) }).contains("--size must be 64 or 128"));
        assert!(err(&root.join("missing"), &options(&out)).contains("missing"));
        assert!(!out.join("video").exists(), "a failed run wrote an episode");
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn natural_order_compares_numbers_by_value() {
        let mut names = vec!["f10.png", "f2.png", "f1.png", "f02b.png", "g.png", "f.png"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(names, ["f.png", "f1.png", "f2.png", "f02b.png", "f10.png", "g.png"]);
    }
}
