//! `host run --source …`: the controller on a camera, a clip, a frame folder or the simulated
//! arm ([`crate::live`]), the forecast drawn on every frame into a GIF, one line per System-2
//! call, and optionally a JSON line per step.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use image::codecs::gif::{GifEncoder, Repeat};
use image::{Delay, RgbaImage};
use ltm_core::config::ImageShape;
use serde::Serialize;

use super::run::{Args, picture};
use crate::calib::Calibration;
use crate::camera::files::{AnimSource, DirSource};
use crate::camera::sim::SimRig;
use crate::camera::synthetic::SyntheticSource;
use crate::camera::{SourceSpec, parse_size};
use crate::live::{self, LiveOpts, LiveStep, Rig};
use crate::policy::Factory;
use crate::viz;

/// One JSON line per step (`--json`).
#[derive(Serialize)]
struct StepLine<'a> {
    step: u64,
    seq: Option<u64>,
    stamp_us: Option<u64>,
    forecast: bool,
    action: [f32; 4],
    ee: [f32; 3],
    system2_ms: Option<f64>,
    system1_ms: Option<f64>,
    fault: Option<&'a str>,
}

/// Opens the `--source`; the simulated rig comes with its exact calibration.
pub fn open_source(a: &Args, spec: &SourceSpec) -> Result<(Box<dyn Rig>, Option<Calibration>)> {
    let capture = a.capture.as_deref().map(parse_size).transpose()?;
    if let SourceSpec::Sim(task, camera, seed) = spec {
        let (w, h) = capture.unwrap_or((a.size, a.size));
        let rig = SimRig::new(task, camera, *seed, w, h)?;
        let cam = ltm_sim::ltm_h::pinhole(&rig.camera()?)?;
        let (p, n) = (ltm_sim::ltm_h::TABLE_POINT, ltm_sim::ltm_h::TABLE_NORMAL);
        return Ok((Box::new(rig), Some(Calibration::from_pinhole(&cam, p, n, "simulator camera"))));
    }
    let rig: Box<dyn Rig> = match spec {
        SourceSpec::Dir(d) => Box::new(DirSource::open(d, a.fps)?),
        SourceSpec::File(f) => Box::new(AnimSource::open(f)?),
        SourceSpec::Synthetic(w, h) => Box::new(SyntheticSource::new(*w, *h, a.fps, None)),
        SourceSpec::Sim(..) => bail!("the simulated rig opens above"),
        #[cfg(feature = "v4l2")]
        SourceSpec::V4l2(path) => {
            use crate::camera::v4l2::{V4l2Opts, V4l2Source};
            use ltm_core::frame::FrameSource as _;
            let (w, h) = capture.unwrap_or((640, 480));
            let opts = V4l2Opts {
                width: w as u32,
                height: h as u32,
                fps: a.fps.round().max(0.0) as u32,
                format: a.pixel_format,
                timeout_ms: 2000,
            };
            let src = V4l2Source::open(path, opts).map_err(|(k, d)| anyhow::anyhow!("{k}: {d}"))?;
            eprintln!("camera     {} {}×{} {}", path.display(), src.size().0, src.size().1, src.fourcc());
            Box::new(src)
        }
        #[cfg(not(feature = "v4l2"))]
        SourceSpec::V4l2(_) => {
            bail!("this host was built without V4L2: `cargo build --release -p ltm-host --features v4l2`")
        }
    };
    Ok((rig, None))
}

/// Runs `host run --source`.
pub fn run(a: &Args, spec: &SourceSpec) -> Result<()> {
    let variant = a
        .policy
        .variant()
        .context("--source runs a LangToMo policy; the scripted expert needs the simulator's state")?;
    if a.size != 64 && a.size != 128 {
        bail!("--size must be 64 or 128, got {}", a.size);
    }
    let calib = a.calib.as_deref().map(Calibration::load).transpose()?;
    let (mut rig, exact) = open_source(a, spec)?;
    let instruction = match (&a.instruction, spec) {
        (Some(i), _) => i.clone(),
        (None, SourceSpec::Sim(task, ..)) => ltm_sim::Task::from_name(task)?.instructions()[0].to_owned(),
        (None, _) => bail!("--source needs --instruction \"…\" (what the robot should do)"),
    };
    // the simulated rig's calibration is exact; a camera's comes from `host calibrate`
    let calib = calib.or(exact);
    let factory = Factory::new(variant, &a.ltm, a.size)?;
    let shape = ImageShape { height: a.size, width: a.size };
    let stop = crate::interrupt::stop_on_ctrl_c();
    let opts = LiveOpts {
        instruction: instruction.clone(),
        seed: a.seed,
        frames: a.frames,
        max_age_us: (a.max_age_ms * 1000.0) as u64,
        on_loss: a.on_loss,
        retries: a.retries,
        retry_ms: 500,
        ee: a.ee_pos,
        calib,
    };
    let file = File::create(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut gif = GifEncoder::new_with_speed(BufWriter::new(file), 10);
    gif.set_repeat(Repeat::Infinite)?;
    let mut json: Option<Box<dyn Write>> = match &a.json {
        None => None,
        Some(p) if p.as_os_str() == "-" => Some(Box::new(std::io::stdout())),
        Some(p) => {
            Some(Box::new(BufWriter::new(File::create(p).with_context(|| format!("creating {}", p.display()))?)))
        }
    };
    if let Some(dir) = &a.png_dir {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    // with `--json -` standard output carries only JSON lines; the rest goes to stderr
    let json_on_stdout = a.json.as_ref().is_some_and(|p| p.as_os_str() == "-");
    let say = |line: String| {
        if json_on_stdout {
            eprintln!("{line}");
        } else {
            println!("{line}");
        }
    };
    let every = a.every.max(1) as u64;
    let (w, h) = rig.size();
    say(format!("source     {} ({w}×{h} → {s}×{s})", a.source.as_deref().unwrap_or(""), s = a.size));
    say(format!("policy     {} — {}", a.policy, factory.describe()));
    say(format!("instruction \"{instruction}\""));
    let mut last_stamp: Option<u64> = None;
    let mut s2 = vec![];
    let mut gif_frames = 0usize;
    let mut on_step = |s: &LiveStep<'_>| -> Result<()> {
        let fresh = s.decision.is_some_and(|d| d.forecast.is_some());
        if let Some(ms) = s.system2_ms {
            s2.push(ms);
        }
        if fresh || s.fault.is_some() {
            let seq = s.info.map_or("held".to_owned(), |i| format!("frame {}", i.seq));
            let what = match (s.system2_ms, &s.fault) {
                (_, Some(f)) => format!("fault: {f}"),
                (Some(ms), None) => format!("System 2 {ms:.1} ms"),
                (None, None) => "forecast".into(),
            };
            let act = s.action.map(|v| format!("{v:+.2}")).join(" ");
            say(format!("step {:>5} {seq:<12} {what}  action [{act}]", s.step));
        }
        if let Some(out) = json.as_mut() {
            let line = StepLine {
                step: s.step,
                seq: s.info.map(|i| i.seq),
                stamp_us: s.info.map(|i| i.stamp_us),
                forecast: fresh,
                action: s.action,
                ee: s.ee,
                system2_ms: s.system2_ms,
                system1_ms: s.system1_ms,
                fault: s.fault.as_deref(),
            };
            serde_json::to_writer(&mut *out, &line)?;
            out.write_all(b"\n")?;
            out.flush()?;
        }
        if s.step.is_multiple_of(every) && !s.rgb.is_empty() {
            let d = s.forecast.map_or_else(|| vec![(0.0, 0.0); shape.pixels()], |f| viz::decode_flow(shape, f));
            let pic = picture(shape, s.rgb, &d, a.scale.max(1), fresh);
            if let Some(dir) = &a.png_dir {
                let p = dir.join(format!("frame_{gif_frames:04}.png"));
                pic.save(&p).with_context(|| format!("writing {}", p.display()))?;
            }
            // the GIF plays at the source's pace where it has capture times
            let stamp = s.info.map(|i| i.stamp_us);
            let ms = match (stamp, last_stamp) {
                (Some(t), Some(l)) if t > l => ((t - l) / 1000).clamp(10, 2000) as u32,
                _ => 40 * every as u32,
            };
            last_stamp = stamp.or(last_stamp);
            let rgba: RgbaImage = image::DynamicImage::ImageRgb8(pic).to_rgba8();
            gif.encode_frame(image::Frame::from_parts(rgba, 0, 0, Delay::from_numer_denom_ms(ms, 1)))
                .context("encoding the GIF")?;
            gif_frames += 1;
        }
        Ok(())
    };
    let sum = live::run(&factory, rig.as_mut(), &opts, stop, &mut on_step);
    drop(gif); // writes the GIF's trailer: what was drawn so far is a complete file
    let sum = sum?;
    let med = ltm_sim::eval::median(&s2).unwrap_or(f64::NAN);
    let max = s2.iter().copied().fold(f64::NAN, f64::max);
    say(format!(
        "{} steps ({} held, {} dropped frames, {} reopenings), {} System-2 calls (median {med:.1} ms, max {max:.1} ms): {}",
        sum.steps, sum.held, sum.dropped, sum.reopened, sum.forecasts, sum.end
    ));
    say(format!("wrote {} ({gif_frames} frames, red border = System-2 call)", a.out.display()));
    Ok(())
}

/// `host run --sim --frames-dir`: the frames as the model saw them, lossless, one PNG per
/// control step, for `--source dir:` to replay.
pub fn write_frames(dir: &PathBuf, shape: ImageShape, frames: &[ltm_sim::Frame]) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for (i, f) in frames.iter().enumerate() {
        let img =
            image::RgbImage::from_raw(shape.width as u32, shape.height as u32, f.rgb.clone()).context("frame size")?;
        let p = dir.join(format!("{i:05}.png"));
        img.save(&p).with_context(|| format!("writing {}", p.display()))?;
    }
    Ok(())
}
