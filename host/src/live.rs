//! The loop on a frame source: each delivered frame is a control step of the core's
//! controller (System 2 every k frames, System 1 every frame), on a camera alone, a recorded
//! clip, or a rig that also takes the actions (the simulated arm).
//!
//! What a robot needs from it: a frame that is missing, repeated or too old never reaches the
//! controller — the step holds (no motion, gripper as it was) and names the fault; an
//! unplugged camera is reopened (or the run stops, by flag); a finite source ends the run
//! cleanly; a stop request (Ctrl-C) ends it after the current step.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use half::f16;
use ltm_core::control::{Decision, Observation};
use ltm_core::frame::{FrameError, FrameGate, FrameInfo, FrameSource};
use ltm_core::ltm_planar::{LtmPlanar, PlanarConfig};

use crate::calib::Calibration;
use crate::camera::files::{AnimSource, DirSource};
use crate::camera::sim::SimRig;
use crate::camera::synthetic::SyntheticSource;
use crate::geometry::Geometry;
use crate::policy::{Factory, System1Choice, Variant};

/// A frame source, and the arm that acts on its frames when there is one.
pub trait Rig: FrameSource {
    /// The hand's position now (world, m), when an arm reports it.
    fn ee(&self) -> Option<[f32; 3]> {
        None
    }
    /// Carries out one action; the episode's end, when it ended.
    fn apply(&mut self, _action: [f32; 4]) -> Option<String> {
        None
    }
}

impl Rig for DirSource {}
impl Rig for AnimSource {}
impl Rig for SyntheticSource {}
#[cfg(feature = "v4l2")]
impl Rig for crate::camera::v4l2::V4l2Source {}

impl Rig for SimRig {
    fn ee(&self) -> Option<[f32; 3]> {
        Some(SimRig::ee(self))
    }
    fn apply(&mut self, action: [f32; 4]) -> Option<String> {
        let s = SimRig::apply(self, action);
        s.is_done().then(|| match s {
            ltm_sim::Status::Failed(r) => format!("failed: {r}"),
            s => format!("{s:?}").to_lowercase(),
        })
    }
}

/// What to do when the camera goes away.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum OnLoss {
    /// Hold and reopen it (every `retry_ms`, up to `retries` times in a row).
    Retry,
    /// Stop the run.
    Stop,
}

/// Settings of a run.
#[derive(Debug, Clone)]
pub struct LiveOpts {
    /// The instruction.
    pub instruction: String,
    /// Episode seed (System 2's noise seeds are `seed · 1000 + call`, as in `host eval`).
    pub seed: u64,
    /// Stop after this many frames (steps, held ones included).
    pub frames: Option<u64>,
    /// Frames older than this are refused (µs), for sources with a clock.
    pub max_age_us: u64,
    /// Camera lost: retry or stop.
    pub on_loss: OnLoss,
    /// Reopen attempts in a row before giving up.
    pub retries: u32,
    /// Wait between reopen attempts (ms).
    pub retry_ms: u64,
    /// The hand's position when the rig reports none (world, m).
    pub ee: [f32; 3],
    /// The table-plane calibration (LTM-planar).
    pub calib: Option<Calibration>,
}

/// One step as the caller sees it.
#[derive(Debug)]
pub struct LiveStep<'a> {
    /// Step number (every frame or held step counts).
    pub step: u64,
    /// The admitted frame, `None` on a held step.
    pub info: Option<FrameInfo>,
    /// The frame as the model saw it (profile size; the last good one on a held step).
    pub rgb: &'a [u8],
    /// The controller's answer, `None` on a held step.
    pub decision: Option<Decision>,
    /// The action sent (the hold action on a held step).
    pub action: [f32; 4],
    /// The current forecast (encoded `[2, H, W]`), once there is one.
    pub forecast: Option<&'a [f16]>,
    /// System-2 time of this step (ms), when it forecast.
    pub system2_ms: Option<f64>,
    /// System-1 time of this step (ms).
    pub system1_ms: Option<f64>,
    /// A fault, named: the frame's or the controller's.
    pub fault: Option<String>,
    /// The hand position used.
    pub ee: [f32; 3],
}

/// How the run ended.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveSummary {
    /// Steps run (held ones included).
    pub steps: u64,
    /// Held steps.
    pub held: u64,
    /// System-2 calls.
    pub forecasts: u64,
    /// Frames the gate found missing between delivered ones.
    pub dropped: u64,
    /// Camera reopenings.
    pub reopened: u64,
    /// Why it ended.
    pub end: String,
}

/// Runs the controller of `factory` on `rig` until the source ends, `opts.frames` are done,
/// the rig's episode ends or `stop` is set; `on_step` sees every step.
pub fn run(
    factory: &Factory,
    rig: &mut dyn Rig,
    opts: &LiveOpts,
    stop: &AtomicBool,
    on_step: &mut dyn FnMut(&LiveStep<'_>) -> Result<()>,
) -> Result<LiveSummary> {
    let variant = factory.variant();
    let shape = factory.shape();
    let (w, h) = rig.size();
    let g = Geometry::new(w, h, shape.width).with_context(|| format!("the source's frames are {w}×{h}"))?;
    let mut ctl = factory.take()?;
    let text = factory.text(&opts.instruction)?;
    match (variant, &opts.calib) {
        (Variant::LtmH, _) => bail!(
            "LTM-H needs depth and segmentation, which a camera source does not give: use --policy ltm-planar \
             with --calib, ltm-s, or `host run --sim`"
        ),
        (Variant::LtmPlanar, None) => {
            bail!("LTM-planar needs the camera's calibration: --calib calib.json (`host calibrate` writes it)")
        }
        (Variant::LtmPlanar, Some(c)) => {
            let cam = g.camera(&c.pinhole_for(w, h)?);
            let f = |v: [f64; 3]| v.map(|x| x as f32);
            let mut cfg = PlanarConfig::new(cam, f(c.table_point).into(), f(c.table_normal).into());
            cfg.action_scale = ltm_sim::arm::ACTION_SCALE as f32;
            let lp = LtmPlanar::new(cfg).map_err(|e| anyhow::anyhow!("LTM-planar refuses the calibration: {e}"))?;
            ctl.system1_mut().kind = System1Choice::Planar(Some(lp));
        }
        _ => {}
    }
    ctl.reset(opts.seed.wrapping_mul(1000), &text)?;
    ctl.system2_mut().take_ms();
    ctl.system1_mut().take_ms();
    let result = (|| {
        let mut full = vec![0u8; w * h * 3];
        let mut rgb = vec![0u8; shape.pixels() * 3];
        let mut gate = FrameGate::new(opts.max_age_us);
        let mut sum = LiveSummary { steps: 0, held: 0, forecasts: 0, dropped: 0, reopened: 0, end: String::new() };
        let mut have_frame = false;
        let mut lost_tries = 0u32;
        loop {
            if stop.load(Ordering::Relaxed) {
                sum.end = "stopped".into();
                break;
            }
            if opts.frames.is_some_and(|n| sum.steps >= n) {
                sum.end = format!("{} frames done", sum.steps);
                break;
            }
            // a source that reduces frames to the profile itself (a YUYV camera) does it cheaper
            let (got, square) = match rig.next_square(shape.width, &mut rgb) {
                Some(r) => (r, true),
                None => (rig.next_frame(&mut full), false),
            };
            let got = got.and_then(|info| {
                let now = rig.clock_us().unwrap_or(info.stamp_us);
                gate.admit(&info, now).map(|()| info)
            });
            let ee = rig.ee().unwrap_or(opts.ee);
            let step = sum.steps;
            let (info, fault) = match got {
                Ok(info) => {
                    lost_tries = 0;
                    (Some(info), None)
                }
                Err(FrameError::End) => {
                    sum.end = "end of source".into();
                    break;
                }
                Err(k) if k.is_transient() => {
                    let detail = rig.detail();
                    let fault = if detail.is_empty() { k.to_string() } else { format!("{k}: {detail}") };
                    if k == FrameError::Disconnected {
                        if opts.on_loss == OnLoss::Stop {
                            sum.end = format!("stopped on fault: {fault}");
                            break;
                        }
                        lost_tries += 1;
                        if lost_tries > opts.retries {
                            sum.end = format!("gave up after {} reopen attempts: {fault}", opts.retries);
                            break;
                        }
                        std::thread::sleep(Duration::from_millis(opts.retry_ms));
                        if rig.recover().is_ok() {
                            sum.reopened += 1;
                            gate.reset();
                        }
                    }
                    (None, Some(fault))
                }
                Err(k) => {
                    let detail = rig.detail();
                    bail!("frame source: {k}{}{detail}", if detail.is_empty() { "" } else { ": " });
                }
            };
            let (decision, action, fault) = match info {
                Some(_) => {
                    if !square {
                        g.rgb(&full, &mut rgb);
                    }
                    have_frame = true;
                    let obs = Observation { rgb: &rgb, depth: None, seg: None, ee };
                    let d = ctl.step(&obs, None);
                    let fault = d.fault.map(|f| format!("{f} {}", ctl.system2().last_error()).trim().to_owned());
                    (Some(d), d.action, fault)
                }
                None => (None, ctl.hold(), fault),
            };
            if decision.is_some_and(|d| d.forecast.is_some()) {
                sum.forecasts += 1;
            }
            if decision.is_none() {
                sum.held += 1;
            }
            let system2_ms = ctl.system2_mut().take_ms();
            let system1_ms = ctl.system1_mut().take_ms();
            let forecast = (ctl.forecasts() > 0).then(|| ctl.forecast());
            let rgb_seen: &[u8] = if have_frame { &rgb } else { &[] };
            on_step(&LiveStep {
                step,
                info,
                rgb: rgb_seen,
                decision,
                action,
                forecast,
                system2_ms,
                system1_ms,
                fault,
                ee,
            })?;
            sum.steps += 1;
            if let Some(end) = rig.apply(action) {
                sum.end = end;
                break;
            }
        }
        sum.dropped = gate.dropped();
        Ok(sum)
    })();
    factory.give_back(ctl);
    result
}
