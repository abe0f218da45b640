//! System 2 outside the control task: in-process through tract on the `edge` profile (a
//! lower-priority inference task whose answer arrives when virtual time has advanced by
//! its measured, CPU-scaled duration), a simulated co-processor on `mcu` (answers after a
//! fixed virtual latency). Runs under the `Inference` allocation tag.

use std::time::Instant;

use anyhow::{Context, Result, bail};
use half::f16;
use ltm_core::config::{ImageShape, TEXT_EMBED_DIM};
use ltm_core::ddim::{Ddim, DdimConfig, Prediction};
use ltm_core::model::Denoiser;
use ltm_core::motion;
use ltm_core::system2::{System2, System2Buffers};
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

/// Reads `manifest.json`: the 64-px System-2 student if listed, else the teacher with
/// `steps` DDIM steps. Returns (file path, sampler, description).
pub fn pick_model(dir: &std::path::Path, steps: usize) -> Result<(std::path::PathBuf, DdimConfig, String)> {
    let path = dir.join("manifest.json");
    let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let models = v["models"].as_array().context("manifest has no `models` list")?;
    let find = |variant: &str| {
        models.iter().find(|m| {
            m["role"] == "system2" && m["variant"] == variant && m["size"].as_u64() == Some(SHAPE.width as u64)
        })
    };
    // an absent field is the default; a present one must be a non-negative integer
    let uint = |m: &serde_json::Value, key: &str| -> Result<Option<u64>> {
        match &m[key] {
            serde_json::Value::Null => Ok(None),
            x => x.as_u64().map(Some).with_context(|| format!("{}: `{key}` is {x}, not a count", path.display())),
        }
    };
    let (m, steps, steps_offset) = match (find("student"), find("teacher")) {
        (Some(m), _) => (
            m,
            uint(m, "steps")?.map_or(Ok(steps), usize::try_from)?,
            uint(m, "steps_offset")?.map_or(Ok(0), u32::try_from).context("manifest `steps_offset` too large")?,
        ),
        (None, Some(m)) => (m, steps, 0),
        (None, None) => bail!("{} lists no 64-px system2 student or teacher", path.display()),
    };
    let file = m["file"].as_str().context("model entry without `file`")?;
    let pred = match m["prediction"].as_str() {
        Some("v_prediction") => Prediction::VPrediction,
        _ => Prediction::Epsilon,
    };
    let signal_scale = m["signal_scale"].as_f64().map_or(1.0, |v| v as f32);
    let at = if steps_offset > 0 { format!(" at offset {steps_offset}") } else { String::new() };
    let desc = format!("{file} ({steps} DDIM steps{at}, signal scale {signal_scale})");
    let cfg = DdimConfig { steps, steps_offset, prediction: pred, signal_scale, ..Default::default() };
    Ddim::new(cfg).with_context(|| format!("{}: {file} at {steps} DDIM steps{at}", path.display()))?;
    Ok((dir.join(file), cfg, desc))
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
                self.answered += 1;
            }
        }
        if self.pending.is_some() {
            return;
        }
        let Some(req) = fw.link_mut().take_request() else { return };
        if silent {
            self.swallowed += 1;
            return;
        }
        let seq = req.seq;
        let t0 = Instant::now();
        let r = match &mut self.model {
            Model::Tract(s) => s.forecast(req.frame, req.prev, &self.text, req.seed, self.out),
            Model::ClosedForm(s) => s.forecast(req.frame, req.prev, &self.text, req.seed, self.out),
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

    fn manifest_with(tag: &str, student: serde_json::Value) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("ltm-fw-manifest-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let m = serde_json::json!({ "models": [student] });
        std::fs::write(dir.join("manifest.json"), m.to_string()).unwrap();
        dir
    }

    fn student(steps: serde_json::Value, offset: serde_json::Value) -> serde_json::Value {
        serde_json::json!({ "role": "system2", "variant": "student", "size": SHAPE.width, "file": "s.onnx",
            "steps": steps, "steps_offset": offset, "prediction": "v_prediction", "signal_scale": 8.0 })
    }

    #[test]
    fn the_manifest_schedule_is_read_and_checked() {
        let dir = manifest_with("ok", student(2.into(), 250.into()));
        let (_, cfg, desc) = pick_model(&dir, 4).unwrap();
        assert_eq!((cfg.steps, cfg.steps_offset, cfg.prediction), (2, 250, Prediction::VPrediction));
        assert!(desc.contains("2 DDIM steps at offset 250"), "{desc}");
        for (tag, steps, offset, want) in [
            ("past", 4, serde_json::json!(750), "steps_offset pushes a timestep"),
            ("negative", 2, serde_json::json!(-250), "not a count"),
        ] {
            let dir = manifest_with(tag, student(steps.into(), offset));
            let e = pick_model(&dir, 4).unwrap_err();
            assert!(format!("{e:#}").contains(want), "{tag}: {e:#}");
        }
    }
}
