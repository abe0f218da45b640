//! Deterministic DDIM sampler (Song et al. 2021, eq. 12 with η = 0), matching diffusers'
//! `DDIMScheduler` with its defaults: 1000 training steps, linear betas 1e-4…0.02,
//! `timestep_spacing = "leading"`, `set_alpha_to_one = true`, `steps_offset = 0`,
//! `clip_sample = true` (range 1), ε- or v-prediction.
//!
//! The step table is computed once at construction into fixed storage; [`Ddim::step`] then
//! updates a caller's sample in place, computing in f32 whatever the storage type.
//! `models/ddim_golden.py` exports diffusers' values the tests compare against.

use heapless::Vec;

use crate::config::{BETA_END, BETA_START, MAX_DDIM_STEPS, TEACHER_DDIM_STEPS, TRAIN_TIMESTEPS};
use crate::error::{Error, Slot, check_len};
use crate::scalar::Scalar;

/// What the denoiser predicts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prediction {
    /// The added noise ε (DDPM's objective; the System-2 teacher).
    Epsilon,
    /// v = √ᾱ·ε − √(1−ᾱ)·x₀ (Salimans & Ho; what progressive distillation trains).
    VPrediction,
}

/// Sampler configuration. `Default` is diffusers' `DDIMScheduler()` with 25 steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DdimConfig {
    /// Inference steps (1..=[`MAX_DDIM_STEPS`]); must equal what the model was distilled for.
    pub steps: usize,
    /// Training timesteps of the noise schedule.
    pub train_timesteps: u32,
    /// First beta of the linear schedule.
    pub beta_start: f32,
    /// Last beta of the linear schedule.
    pub beta_end: f32,
    /// Model parameterisation.
    pub prediction: Prediction,
    /// Clamp predicted x₀ to `[-r, r]` (diffusers `clip_sample` / `clip_sample_range`), `r`
    /// in model space: the sampler clamps to `±r · signal_scale`.
    pub clip_sample: Option<f32>,
    /// The denoiser's sample space is model space × `signal_scale` (the training script's
    /// `--signal-scale`): model-space motion has a small spread (most pixels are static), so a
    /// scale > 1 keeps it above the noise for more of the schedule. [`crate::system2::System2`]
    /// scales the previous-motion condition by it and divides the sample by it at the end.
    pub signal_scale: f32,
    /// Use ᾱ = 1 for the step after the last (diffusers `set_alpha_to_one`).
    pub set_alpha_to_one: bool,
    /// Added to every timestep (diffusers `steps_offset`).
    pub steps_offset: u32,
}

impl Default for DdimConfig {
    fn default() -> Self {
        DdimConfig {
            steps: TEACHER_DDIM_STEPS,
            train_timesteps: TRAIN_TIMESTEPS,
            beta_start: BETA_START,
            beta_end: BETA_END,
            prediction: Prediction::Epsilon,
            clip_sample: Some(1.0),
            signal_scale: 1.0,
            set_alpha_to_one: true,
            steps_offset: 0,
        }
    }
}

/// One row of the step table.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DdimStep {
    /// Timestep the model is evaluated at.
    pub timestep: u32,
    /// ᾱ_t.
    pub alpha_prod: f32,
    /// ᾱ of the step this one moves to.
    pub alpha_prod_prev: f32,
}

/// A DDIM sampler with a step count fixed at construction.
#[derive(Debug, Clone)]
pub struct Ddim {
    cfg: DdimConfig,
    table: Vec<DdimStep, MAX_DDIM_STEPS>,
}

/// torch.linspace(start, end, n, dtype=float32)[i], computed the way ATen's vectorised CPU
/// kernel does: f32 step, one fused multiply-add from the nearer end.
fn linspace_f32(start: f32, end: f32, n: u32, i: u32) -> f32 {
    let step = (end - start) / (n - 1) as f32;
    if i < n / 2 { libm::fmaf(step, i as f32, start) } else { libm::fmaf(-step, (n - 1 - i) as f32, end) }
}

impl Ddim {
    /// Validates `cfg` and builds the step table.
    pub fn new(cfg: DdimConfig) -> Result<Self, Error> {
        if cfg.steps == 0 || cfg.steps > MAX_DDIM_STEPS {
            return Err(Error::Config("ddim steps must be in 1..=MAX_DDIM_STEPS"));
        }
        if cfg.train_timesteps < 2 || cfg.train_timesteps > 100_000 {
            return Err(Error::Config("train_timesteps must be in 2..=100000"));
        }
        if cfg.steps as u32 > cfg.train_timesteps {
            return Err(Error::Config("ddim steps exceed train_timesteps"));
        }
        let betas_ok = |b: f32| b > 0.0 && b < 1.0;
        if !betas_ok(cfg.beta_start) || !betas_ok(cfg.beta_end) || cfg.beta_start > cfg.beta_end {
            return Err(Error::Config("betas must satisfy 0 < beta_start <= beta_end < 1"));
        }
        if let Some(r) = cfg.clip_sample
            && !(r.is_finite() && r > 0.0)
        {
            return Err(Error::Config("clip_sample range must be finite and positive"));
        }
        if !(cfg.signal_scale.is_finite() && cfg.signal_scale > 0.0 && cfg.signal_scale <= 1000.0) {
            return Err(Error::Config("signal_scale must be in (0, 1000]"));
        }
        let ratio = cfg.train_timesteps / cfg.steps as u32;
        let last = (cfg.steps as u32 - 1).checked_mul(ratio).and_then(|v| v.checked_add(cfg.steps_offset));
        if last.is_none_or(|l| l >= cfg.train_timesteps) {
            return Err(Error::Config("steps_offset pushes a timestep past train_timesteps"));
        }

        // Leading spacing: t_n = (steps−1−n)·ratio + offset; the step moves to t_n − ratio.
        let mut table: Vec<DdimStep, MAX_DDIM_STEPS> = Vec::new();
        for n in 0..cfg.steps as u32 {
            let step = DdimStep {
                timestep: (cfg.steps as u32 - 1 - n) * ratio + cfg.steps_offset,
                alpha_prod: 0.0,
                alpha_prod_prev: 0.0,
            };
            if table.push(step).is_err() {
                return Err(Error::Config("ddim steps must be in 1..=MAX_DDIM_STEPS"));
            }
        }
        let first_alpha = 1.0 - linspace_f32(cfg.beta_start, cfg.beta_end, cfg.train_timesteps, 0);
        let final_alpha = if cfg.set_alpha_to_one { 1.0 } else { first_alpha };
        for s in table.iter_mut() {
            s.alpha_prod_prev = final_alpha;
        }
        // torch.cumprod on CPU keeps the running product in f64 and rounds each output to f32.
        let mut prod = 1.0f64;
        for i in 0..cfg.train_timesteps {
            prod *= f64::from(1.0 - linspace_f32(cfg.beta_start, cfg.beta_end, cfg.train_timesteps, i));
            for s in table.iter_mut() {
                if s.timestep == i {
                    s.alpha_prod = prod as f32;
                }
                if s.timestep >= ratio && s.timestep - ratio == i {
                    s.alpha_prod_prev = prod as f32;
                }
            }
        }
        Ok(Ddim { cfg, table })
    }

    /// The configuration this sampler was built with.
    pub fn config(&self) -> &DdimConfig {
        &self.cfg
    }

    /// The step table, in sampling order (descending timesteps).
    pub fn steps(&self) -> &[DdimStep] {
        &self.table
    }

    /// One DDIM update (η = 0) of `sample` in place, given the model output at step `index`.
    pub fn step<S: Scalar, M: Scalar>(&self, index: usize, model_out: &[M], sample: &mut [S]) -> Result<(), Error> {
        let Some(st) = self.table.get(index) else {
            return Err(Error::StepIndex { index, steps: self.table.len() });
        };
        check_len(Slot::UnetOutput, sample.len(), model_out.len())?;
        let sa = libm::sqrtf(st.alpha_prod);
        let sb = libm::sqrtf(1.0 - st.alpha_prod);
        let sa_prev = libm::sqrtf(st.alpha_prod_prev);
        let dir = libm::sqrtf(1.0 - st.alpha_prod_prev);
        let clip = self.cfg.clip_sample.map(|r| r * self.cfg.signal_scale);
        for (x, m) in sample.iter_mut().zip(model_out) {
            let (xt, out) = (x.to_f32(), m.to_f32());
            let (mut x0, eps) = match self.cfg.prediction {
                Prediction::Epsilon => ((xt - sb * out) / sa, out),
                Prediction::VPrediction => (sa * xt - sb * out, sa * out + sb * xt),
            };
            if let Some(r) = clip {
                x0 = x0.clamp(-r, r);
            }
            *x = S::from_f32(sa_prev * x0 + dir * eps);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn leading_spacing_timesteps() {
        let d = Ddim::new(DdimConfig::default()).unwrap();
        let ts: std::vec::Vec<u32> = d.steps().iter().map(|s| s.timestep).collect();
        assert_eq!(ts.len(), 25);
        assert_eq!(ts[0], 960);
        assert_eq!(ts[24], 0);
        assert!(ts.windows(2).all(|w| w[0] - w[1] == 40));
        assert_eq!(d.steps()[24].alpha_prod_prev, 1.0);
        assert_eq!(d.steps()[0].alpha_prod_prev, d.steps()[1].alpha_prod);
    }

    #[test]
    fn bad_configs_are_named() {
        for cfg in [
            DdimConfig { steps: 0, ..Default::default() },
            DdimConfig { steps: MAX_DDIM_STEPS + 1, ..Default::default() },
            DdimConfig { beta_start: 0.5, beta_end: 0.1, ..Default::default() },
            DdimConfig { clip_sample: Some(f32::NAN), ..Default::default() },
            DdimConfig { signal_scale: 0.0, ..Default::default() },
            DdimConfig { signal_scale: f32::INFINITY, ..Default::default() },
            DdimConfig { steps: 4, steps_offset: 300, ..Default::default() },
            DdimConfig { steps: 25, steps_offset: u32::MAX - 100, ..Default::default() },
            DdimConfig { steps: 2, train_timesteps: u32::MAX, ..Default::default() },
        ] {
            assert!(matches!(Ddim::new(cfg), Err(Error::Config(_))), "{cfg:?}");
        }
        let d = Ddim::new(DdimConfig::default()).unwrap();
        let mut s = [0.0f32; 4];
        assert_eq!(d.step(25, &[0.0f32; 4], &mut s), Err(Error::StepIndex { index: 25, steps: 25 }));
        assert!(matches!(d.step(0, &[0.0f32; 3], &mut s), Err(Error::Length { .. })));
    }
}
