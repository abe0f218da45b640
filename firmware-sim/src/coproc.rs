//! System 2 outside the control task: in-process through tract on the `edge` profile (a
//! lower-priority inference task whose answer arrives when virtual time has advanced by
//! its measured, CPU-scaled duration), a simulated co-processor on `mcu` (answers after a
//! fixed virtual latency). Runs under the `Inference` allocation tag.

use std::time::Instant;

use anyhow::{Result, bail};
use half::f16;
use ltm_core::config::{ImageShape, TEXT_EMBED_DIM};
use ltm_core::ddim::DdimConfig;
use ltm_core::model::Denoiser;
use ltm_core::motion;
use ltm_core::system2::{ForecastInput, System2, System2Buffers};
use ltm_core::tract_rt::TractUnet;
use ltm_firmware_sim::bus::crc_f16;
use ltm_firmware_sim::clock::VirtualClock;
use ltm_firmware_sim::fault::{FaultKind, Injector};
use ltm_firmware_sim::firmware::Firmware;
use ltm_firmware_sim::memory::{FLOW, SHAPE};
use ltm_firmware_sim::monitor::Task;

use crate::world::{HAND_RGB, PUCK_RGB};

/// Ticks a silent co-processor stays silent.
pub const SILENT_BURST: u64 = 150;

/// Stand-in for the U-Net: ε = 0.3·x + 0.05·cos(0.01·t + 0.1·j) on the flow channels.
#[derive(Debug)]
pub struct ClosedForm;

impl Denoiser for ClosedForm {
    fn shape(&self) -> ImageShape {
        SHAPE
    }
    fn denoise(&mut self, input: &[f16], t: u32, _text: &[f16], out: &mut [f16]) -> Result<(), ltm_core::ModelError> {
        for (j, (o, x)) in out.iter_mut().zip(input).enumerate() {
            *o = f16::from_f32(0.3 * x.to_f32() + 0.05 * (0.01 * t as f32 + 0.1 * j as f32).cos());
        }
        Ok(())
    }
}

/// A forecaster for the synthetic scene only: the hand's pixels move up to 8 px towards the
/// puck's centroid, everything else stands still. Deterministic, cheap.
#[derive(Debug)]
pub struct Scripted;

impl Scripted {
    fn forecast(frame: &[u8], out: &mut [f16]) {
        let (w, h) = (SHAPE.width, SHAPE.height);
        let n = w * h;
        let centroid = |rgb: [u8; 3]| {
            let (mut su, mut sv, mut k) = (0.0f32, 0.0f32, 0u32);
            for p in 0..n {
                if frame[3 * p..3 * p + 3] == rgb {
                    su += (p % w) as f32;
                    sv += (p / w) as f32;
                    k += 1;
                }
            }
            (k > 0).then(|| (su / k as f32, sv / k as f32))
        };
        motion::fill_zero_motion(out);
        let (Some(g), Some(o)) = (centroid(HAND_RGB), centroid(PUCK_RGB)) else { return };
        let (dx, dy) = (o.0 - g.0, o.1 - g.1);
        let len = dx.hypot(dy);
        if len < 0.5 {
            return;
        }
        let s = len.min(8.0) / len;
        let (du, dv) = (motion::encode(dx * s, w), motion::encode(dy * s, h));
        for p in 0..n {
            if frame[3 * p..3 * p + 3] == HAND_RGB {
                out[p] = f16::from_f32(du);
                out[n + p] = f16::from_f32(dv);
            }
        }
    }
}

/// Which System 2 answers.
pub enum Model {
    /// The trained U-Net through tract.
    Tract(Box<System2<'static, TractUnet>>),
    /// The closed-form stand-in through the core's sampler.
    ClosedForm(Box<System2<'static, ClosedForm>>),
    /// The synthetic scene's scripted forecaster.
    Scripted,
}

impl Model {
    pub fn name(&self) -> &'static str {
        match self {
            Model::Tract(_) => "tract U-Net",
            Model::ClosedForm(_) => "closed-form denoiser",
            Model::Scripted => "scripted",
        }
    }
}

/// System 2 from the model manifest in `dir`, read by `ltm-models` (format, sha256 of
/// the file and the core's contract checked): the 64-px student with its own schedule (steps
/// and timestep offset), or, when the manifest lists no student, the teacher at `steps`.
pub fn pick_model(dir: &std::path::Path, steps: usize) -> Result<(std::path::PathBuf, DdimConfig, String)> {
    let m = ltm_models::Manifest::read(dir)?;
    let has_student = m.models.iter().any(|e| e.role == "system2" && e.variant == "student" && e.size == SHAPE.width);
    // the student with the manifest's own schedule, the teacher at `steps` (no offset)
    let (variant, steps) = if has_student { ("student", None) } else { ("teacher", Some(steps)) };
    let e = m.system2(variant, SHAPE.width)?;
    let ltm_models::Schedule { steps, steps_offset } = e.schedule(steps, None)?;
    let cfg = e.ddim(steps, steps_offset)?;
    let at = if steps_offset > 0 { format!(" at offset {steps_offset}") } else { String::new() };
    let desc = format!("{} ({steps} DDIM steps{at}, signal scale {})", e.file, cfg.signal_scale);
    Ok((e.path, cfg, desc))
}

pub fn tract_system2(path: &std::path::Path, cfg: DdimConfig, bufs: System2Buffers<'static>) -> Result<Model> {
    let net = TractUnet::load(path, SHAPE)?;
    Ok(Model::Tract(Box::new(System2::new(net, cfg, bufs)?)))
}

pub fn closed_form(steps: usize, bufs: System2Buffers<'static>) -> Result<Model> {
    let cfg = DdimConfig { steps, ..Default::default() };
    Ok(Model::ClosedForm(Box::new(System2::new(ClosedForm, cfg, bufs)?)))
}

/// When System 2's answer arrives.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Latency {
    /// Measured host time × CPU factor (edge: in-process inference task).
    Measured,
    /// Fixed virtual ticks (mcu: co-processor behind a link).
    Fixed(u64),
}

/// The inference task / co-processor.
pub struct Coproc {
    pub model: Model,
    pub latency: Latency,
    text: Vec<f16>,
    out: &'static mut [f16],
    pending: Option<(u32, u64)>,
    silent_until: u64,
    /// Answers sent, answers swallowed while silent, forecast errors.
    pub answered: u32,
    pub swallowed: u32,
    pub errors: u32,
    /// Keep what it does in `events` (`--record-canned`).
    pub record: bool,
    /// Requests taken and answers delivered since the caller last cleared it.
    pub events: Vec<crate::record::Event>,
}

impl Coproc {
    pub fn new(model: Model, latency: Latency, text: &[f16], out: &'static mut [f16]) -> Result<Self> {
        if text.len() != TEXT_EMBED_DIM || out.len() != FLOW {
            bail!("co-processor buffers have the wrong size");
        }
        Ok(Coproc {
            model,
            latency,
            text: text.to_vec(),
            out,
            pending: None,
            silent_until: 0,
            answered: 0,
            swallowed: 0,
            errors: 0,
            record: false,
            events: Vec::new(),
        })
    }

    /// One tick: deliver a due answer, take a new request.
    pub fn service(&mut self, clock: &VirtualClock, fw: &mut Firmware<'_>, inj: &mut Injector) {
        let now = clock.tick();
        if inj.fires(FaultKind::CoprocSilent) {
            self.silent_until = now + SILENT_BURST;
        }
        let silent = now < self.silent_until;
        if let Some((seq, ready)) = self.pending
            && now >= ready
        {
            self.pending = None;
            if silent {
                self.swallowed += 1;
            } else {
                if inj.fires(FaultKind::NanModel) {
                    self.out[FLOW / 3] = f16::NAN;
                }
                let crc = crc_f16(self.out);
                fw.link_mut().respond(seq, self.out, crc);
                if self.record {
                    self.events.push(crate::record::Event::Answer { seq, crc, payload: self.out.to_vec() });
                }
                self.answered += 1;
            }
        }
        if self.pending.is_some() {
            return;
        }
        let Some(req) = fw.link_mut().take_request() else { return };
        if self.record {
            self.events.push(crate::record::Event::Take);
        }
        if silent {
            self.swallowed += 1;
            return;
        }
        let seq = req.seq;
        let t0 = Instant::now();
        let input = ForecastInput { frame: req.frame, prev: req.prev, text: &self.text, seed: req.seed };
        let r = match &mut self.model {
            Model::Tract(s) => s.forecast(&input, self.out),
            Model::ClosedForm(s) => s.forecast(&input, self.out),
            Model::Scripted => {
                Scripted::forecast(req.frame, self.out);
                Ok(())
            }
        };
        let ns = t0.elapsed().as_nanos() as u64;
        if r.is_err() {
            // the answer says so: a non-finite field the firmware rejects
            self.errors += 1;
            self.out.iter_mut().for_each(|v| *v = f16::NAN);
        }
        let ticks = match self.latency {
            Latency::Measured => clock.ticks_for_ns(fw.monitor.record(Task::System2, ns)),
            Latency::Fixed(t) => {
                fw.monitor.record(Task::System2, t * u64::from(clock.period_us()) * 1000);
                t
            }
        };
        self.pending = Some((seq, now + ticks.max(1)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ltm_core::ddim::Prediction;

    /// A copy of `models/trained` whose 64-px student entry is edited by `edit`.
    fn edited_models(tag: &str, edit: impl Fn(&mut serde_json::Value)) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("ltm-fw-manifest-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let src = ltm_models::default_models_dir();
        let mut m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(src.join("manifest.json")).unwrap()).unwrap();
        for e in m["models"].as_array_mut().unwrap() {
            let f = e["file"].as_str().unwrap().to_owned();
            std::fs::copy(src.join(&f), dir.join(&f)).unwrap();
            if e["role"] == "system2" && e["variant"] == "student" {
                edit(e);
            }
        }
        std::fs::write(dir.join("manifest.json"), m.to_string()).unwrap();
        dir
    }

    #[test]
    fn the_manifest_schedule_is_read_and_checked() {
        let dir = edited_models("ok", |e| (e["steps"], e["steps_offset"]) = (2.into(), 250.into()));
        let (_, cfg, desc) = pick_model(&dir, 4).unwrap();
        assert_eq!((cfg.steps, cfg.steps_offset, cfg.prediction), (2, 250, Prediction::VPrediction));
        assert!(desc.contains("2 DDIM steps at offset 250"), "{desc}");
        let _ = std::fs::remove_dir_all(&dir);
        for (tag, steps, offset, want) in [
            ("past", 4, serde_json::json!(750), "steps offset 750"),
            ("negative", 2, serde_json::json!(-250), "parsing"),
        ] {
            let dir = edited_models(tag, |e| (e["steps"], e["steps_offset"]) = (steps.into(), offset.clone()));
            let e = pick_model(&dir, 4).unwrap_err();
            assert!(format!("{e:#}").contains(want), "{tag}: {e:#}");
            let _ = std::fs::remove_dir_all(&dir);
        }
    }

    #[test]
    fn a_tampered_student_is_refused_not_replaced_by_the_teacher() {
        let dir = edited_models("sha", |e| e["sha256"] = serde_json::json!("0".repeat(64)));
        let e = format!("{:#}", pick_model(&dir, 4).unwrap_err());
        assert!(e.contains("does not match the manifest"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
