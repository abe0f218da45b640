//! `host run --source`: the controller on frame sources. A replayed sim episode forecasts what
//! the in-process episode forecast, bit for bit; the simulated rig behind the frame seam plays
//! the in-process episode; camera faults hold the step and are named; a clip ends cleanly;
//! Ctrl-C leaves a complete GIF.

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::atomic::AtomicBool;

use half::f16;
use ltm_core::frame::FrameSource;
use ltm_host::camera::files::{AnimSource, DirSource};
use ltm_host::camera::sim::SimRig;
use ltm_host::camera::synthetic::{SynthFault, SyntheticSource};
use ltm_host::live::{self, LiveOpts, LiveSummary, OnLoss, Rig};
use ltm_host::policy::{Factory, LtmArgs, ModelArgs, PrevMotionSource};
use ltm_sim::{CAMERAS, Renderer, Task, View, play};

fn ltm() -> LtmArgs {
    LtmArgs { model: ModelArgs::new("motion"), prev_flow: PrevMotionSource::Core, k: 10, model_threads: 1 }
}

fn opts(instruction: &str, seed: u64, frames: Option<u64>) -> LiveOpts {
    LiveOpts {
        instruction: instruction.into(),
        seed,
        frames,
        max_age_us: 500_000,
        on_loss: OnLoss::Retry,
        retries: 3,
        retry_ms: 0,
        ee: [0.0, 0.4, 0.2],
        calib: None,
    }
}

/// What a run did: its summary, every new forecast by step, every step's action and fault.
type Collected = (LiveSummary, Vec<(u64, Vec<f16>)>, Vec<[f32; 4]>, Vec<Option<String>>);

/// Runs `rig` and keeps what it did.
fn run_collect(factory: &Factory, rig: &mut dyn Rig, o: &LiveOpts) -> Collected {
    let (mut fc, mut acts, mut faults) = (vec![], vec![], vec![]);
    let stop = AtomicBool::new(false);
    let sum = live::run(factory, rig, o, &stop, &mut |s| {
        if s.decision.is_some_and(|d| d.forecast.is_some()) {
            fc.push((s.step, s.forecast.unwrap().to_vec()));
        }
        acts.push(s.action);
        faults.push(s.fault.clone());
        Ok(())
    })
    .unwrap();
    (sum, fc, acts, faults)
}

fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("ltm-live-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

/// One in-process LTM-S episode (`host run --sim`'s path): the recording (every step's frame
/// when `record_every` is 1), the task's instruction and every forecast by step.
fn sim_episode(
    factory: &Factory,
    task: &str,
    camera: &'static str,
    seed: u64,
    record_every: Option<usize>,
) -> (ltm_sim::Recording, String, Vec<(usize, Vec<f16>)>) {
    let task = Task::from_name(task).unwrap();
    let mut p = factory.policy(task, camera, seed).unwrap();
    p.record_forecasts();
    let env = ltm_sim::Env::new(task, seed).unwrap();
    let mut renderer = Renderer::new(env.model(), 64, 64).unwrap();
    let instruction = env.instruction().to_owned();
    drop(env);
    let rec = play(task, seed, &mut p, Some(View { renderer: &mut renderer, camera, record_every })).unwrap();
    (rec, instruction, std::mem::take(&mut p.forecasts))
}

#[test]
fn replayed_frames_forecast_what_the_sim_episode_forecast() {
    let seed = 3;
    let factory = Factory::new(ltm_host::policy::Variant::LtmS, &ltm(), 64).unwrap();
    let (rec, instruction, sim_forecasts) = sim_episode(&factory, "door-open", CAMERAS[0], seed, Some(1));
    let dir = tmp("replay");
    let shape = ltm_core::config::ImageShape { height: 64, width: 64 };
    ltm_host::cli::live::write_frames(&dir, shape, &rec.frames).unwrap();

    // the frames of the steps the episode acted on (the last frame is its end state)
    let mut src = DirSource::open(&dir, 50.0).unwrap();
    assert_eq!(src.len(), rec.steps + 1);
    let (sum, fc, acts, _) = run_collect(&factory, &mut src, &opts(&instruction, seed, Some(rec.steps as u64)));
    assert_eq!(sum.steps, rec.steps as u64);
    assert_eq!(sum.held, 0);
    assert_eq!(fc.len(), sim_forecasts.len(), "System-2 calls");
    for ((s_live, f_live), (s_sim, f_sim)) in fc.iter().zip(&sim_forecasts) {
        assert_eq!(*s_live as usize, *s_sim);
        assert!(f_live == f_sim, "forecast at step {s_sim} differs");
    }
    assert_eq!(acts.len(), rec.steps);

    // the same frames as a lossless animated PNG, through `--source file:`
    let apng = dir.join("episode.png");
    {
        let mut enc = png::Encoder::new(std::fs::File::create(&apng).unwrap(), 64, 64);
        enc.set_color(png::ColorType::Rgb);
        enc.set_animated(rec.frames.len() as u32, 0).unwrap();
        enc.set_frame_delay(1, 50).unwrap();
        let mut w = enc.write_header().unwrap();
        for f in &rec.frames {
            w.write_image_data(&f.rgb).unwrap();
        }
        w.finish().unwrap();
    }
    let mut clip = AnimSource::open(&apng).unwrap();
    let (sum, fc_file, ..) = run_collect(&factory, &mut clip, &opts(&instruction, seed, Some(rec.steps as u64)));
    assert_eq!(sum.steps, rec.steps as u64);
    assert!(fc_file == fc, "file: forecasts differ from dir: (and so from the sim episode)");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_simulated_rig_behind_the_frame_seam_plays_the_in_process_episode() {
    let (camera, seed) = (CAMERAS[1], 5);
    let factory = Factory::new(ltm_host::policy::Variant::LtmS, &ltm(), 64).unwrap();
    let (rec, instruction, _) = sim_episode(&factory, "drawer-close", camera, seed, None);
    let n = rec.steps.min(80);
    let mut rig = SimRig::new("drawer-close", camera, seed, 64, 64).unwrap();
    let (sum, _, acts, faults) = run_collect(&factory, &mut rig, &opts(&instruction, seed, Some(n as u64)));
    assert_eq!(sum.steps as usize, n);
    assert!(faults.iter().all(Option::is_none));
    assert_eq!(&acts[..], &rec.actions[..n], "the rig's episode is the in-process one");
}

#[test]
fn camera_faults_hold_the_step_and_are_named() {
    let factory = Factory::new(ltm_host::policy::Variant::LtmS, &ltm(), 64).unwrap();
    let mut cam = SyntheticSource::new(160, 120, 30.0, None)
        .with_fault(4, SynthFault::Unplug(2))
        .with_fault(12, SynthFault::Repeat)
        .with_fault(15, SynthFault::Old(10))
        .with_fault(20, SynthFault::Corrupt);
    let (sum, fc, acts, faults) = run_collect(&factory, &mut cam, &opts("push the block to the left", 1, Some(30)));
    assert_eq!(sum.steps, 30);
    assert_eq!(sum.reopened, 1, "{sum:?}");
    let named: Vec<&str> = faults.iter().flatten().map(String::as_str).collect();
    for want in ["camera disconnected", "repeated frame", "stale frame", "undecodable frame"] {
        assert!(named.iter().any(|f| f.starts_with(want)), "no `{want}` among {named:?}");
    }
    assert_eq!(sum.held as usize, named.len());
    // a held step sends the hold action: no motion
    for (a, f) in acts.iter().zip(&faults) {
        if f.is_some() {
            assert_eq!(&a[..3], &[0.0, 0.0, 0.0]);
        }
    }
    assert!(!fc.is_empty());
    // --on-loss stop: the run ends at the first loss
    let mut cam = SyntheticSource::new(64, 64, 30.0, None).with_fault(3, SynthFault::Unplug(1));
    let mut o = opts("open the drawer", 1, Some(30));
    o.on_loss = OnLoss::Stop;
    let (sum, ..) = run_collect(&factory, &mut cam, &o);
    assert_eq!(sum.steps, 3);
    assert!(sum.end.starts_with("stopped on fault: camera disconnected"), "{}", sum.end);
    // a camera that never comes back: the run gives up after the retries
    let mut cam = SyntheticSource::new(64, 64, 30.0, None).with_fault(2, SynthFault::Unplug(1000));
    let (sum, ..) = run_collect(&factory, &mut cam, &opts("open the drawer", 1, Some(100)));
    assert!(sum.end.starts_with("gave up after 3 reopen attempts"), "{}", sum.end);
}

fn write_gif(path: &std::path::Path, frames: u64) {
    use image::codecs::gif::GifEncoder;
    let src = SyntheticSource::new(96, 72, 10.0, None);
    let mut enc = GifEncoder::new(std::fs::File::create(path).unwrap());
    for i in 0..frames {
        let mut rgb = vec![0u8; 96 * 72 * 3];
        src.draw(i, &mut rgb);
        let img = image::DynamicImage::ImageRgb8(image::RgbImage::from_raw(96, 72, rgb).unwrap()).to_rgba8();
        enc.encode_frame(image::Frame::from_parts(img, 0, 0, image::Delay::from_numer_denom_ms(100, 1))).unwrap();
    }
}

#[test]
fn a_clip_plays_to_its_end_and_a_broken_one_is_named() {
    let factory = Factory::new(ltm_host::policy::Variant::LtmS, &ltm(), 64).unwrap();
    let dir = tmp("clip");
    std::fs::create_dir_all(&dir).unwrap();
    let gif = dir.join("clip.gif");
    write_gif(&gif, 14);
    let mut clip = AnimSource::open(&gif).unwrap();
    assert_eq!(clip.size(), (96, 72));
    let (sum, fc, ..) = run_collect(&factory, &mut clip, &opts("open the drawer", 0, None));
    assert_eq!((sum.steps, sum.end.as_str()), (14, "end of source"));
    assert_eq!(fc.len(), 2, "System 2 at steps 0 and 10");
    assert_eq!(fc[1].0, 10);
    // a truncated file: the frames before the damage play, the damage is a named fault, the
    // run ends
    let bytes = std::fs::read(&gif).unwrap();
    std::fs::write(&gif, &bytes[..bytes.len() * 2 / 3]).unwrap();
    let mut clip = AnimSource::open(&gif).unwrap();
    let (sum, _, _, faults) = run_collect(&factory, &mut clip, &opts("open the drawer", 0, None));
    assert!(sum.steps < 14 && sum.steps > 2, "{sum:?}");
    assert!(faults.iter().flatten().any(|f| f.starts_with("undecodable frame")), "{faults:?}");
    assert_eq!(sum.end, "end of source");
    // a (still, lossless) WebP is a one-frame clip
    let webp = dir.join("still.webp");
    let mut rgb = vec![0u8; 96 * 72 * 3];
    SyntheticSource::new(96, 72, 10.0, None).draw(0, &mut rgb);
    image::RgbImage::from_raw(96, 72, rgb.clone()).unwrap().save(&webp).unwrap();
    let mut still = AnimSource::open(&webp).unwrap();
    let mut got = vec![0u8; 96 * 72 * 3];
    assert_eq!(still.next_frame(&mut got).unwrap().seq, 0);
    assert_eq!(got, rgb, "lossless");
    assert_eq!(still.next_frame(&mut got), Err(ltm_core::frame::FrameError::End));
    // unknown and unsupported files are refused with their name
    let e = AnimSource::open(&dir.join("clip.mp4")).unwrap_err().to_string();
    assert!(e.contains("clip.mp4") && e.contains("dir:"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn ctrl_c_stops_the_run_and_the_gif_is_complete() {
    let dir = tmp("sigint");
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("live.gif");
    let mut child = Command::new(env!("CARGO_BIN_EXE_host"))
        .args(["run", "--source", "synthetic:320x240", "--instruction", "open the drawer", "--model", "motion"])
        .args(["--policy", "ltm-s", "--every", "1", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    // interrupt at the second System-2 call, then read on to the end
    let stdout = BufReader::new(child.stdout.take().unwrap());
    let (mut lines, mut calls) = (vec![], 0);
    for line in stdout.lines() {
        let line = line.unwrap();
        if line.contains("System 2 ") && line.starts_with("step") {
            calls += 1;
            if calls == 2 {
                // SAFETY: signals our own child.
                unsafe { libc::kill(child.id() as i32, libc::SIGINT) };
            }
        }
        lines.push(line);
    }
    let status = child.wait().unwrap();
    assert!(status.success(), "{status:?} after {lines:?}");
    let last = &lines[lines.len() - 2];
    assert!(last.ends_with(": stopped"), "{last}");
    let n = image::AnimationDecoder::into_frames(
        image::codecs::gif::GifDecoder::new(BufReader::new(std::fs::File::open(&out).unwrap())).unwrap(),
    )
    .collect_frames()
    .expect("the GIF decodes to its end")
    .len();
    assert!(n >= 11, "{n} frames");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn json_to_stdout_leaves_only_json_there() {
    let dir = tmp("json");
    std::fs::create_dir_all(&dir).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_host"))
        .args(["run", "--source", "synthetic:96x72", "--instruction", "open the drawer", "--model", "motion"])
        .args(["--policy", "ltm-s", "--frames", "12", "--json", "-", "--out"])
        .arg(dir.join("x.gif"))
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 12);
    assert_eq!(lines.iter().filter(|l| l["forecast"] == true).count(), 2);
    assert!(String::from_utf8_lossy(&out.stderr).contains("12 frames done"));
    std::fs::remove_dir_all(&dir).ok();
}
