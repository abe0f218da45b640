//! System 2: the pixel-motion forecast ŷ(i, i+k) = D(x_i, y(i, i−k), c) (paper eq. 1),
//! sampled with a fixed-step deterministic DDIM from seeded noise.
//!
//! All tensors live in [`System2Buffers`], handed in once; a forecast writes into them and
//! into the caller's output field and allocates nothing.

use half::f16;

use crate::config::{self, ImageShape, TEXT_LEN, UNET_PREV_FLOW_AT, UNET_RGB_AT};
use crate::ddim::{Ddim, DdimConfig};
use crate::error::{Error, Slot, Stage, check_len};
use crate::model::Denoiser;
use crate::motion;
use crate::rng::NoiseRng;
use crate::scalar::all_finite;
use crate::storage::Storage;

/// Storage for one System-2 instance: borrowed (firmware statics) or owned (host `Vec`s).
#[derive(Debug)]
pub struct System2Buffers<'a> {
    /// `[1, 7, H, W]`: the noisy flow (sampled in place), x_i and previous motion.
    pub unet_in: Storage<'a, f16>,
    /// `[1, 2, H, W]`: the denoiser's output.
    pub unet_out: Storage<'a, f16>,
}

impl<'a> System2Buffers<'a> {
    /// Elements needed for `shape`: `(unet_in, unet_out)`.
    pub const fn lens(shape: ImageShape) -> (usize, usize) {
        (config::unet_input_len(shape), config::flow_len(shape))
    }

    /// The buffers from two slices or `Vec`s of [`System2Buffers::lens`] elements.
    pub fn new(unet_in: impl Into<Storage<'a, f16>>, unet_out: impl Into<Storage<'a, f16>>) -> Self {
        System2Buffers { unet_in: unet_in.into(), unet_out: unet_out.into() }
    }
}

#[cfg(feature = "alloc")]
impl System2Buffers<'static> {
    /// Zeroed heap buffers for `shape`, freed with the forecaster.
    pub fn owned(shape: ImageShape) -> Self {
        let (ni, no) = Self::lens(shape);
        System2Buffers::new(Storage::filled(f16::ZERO, ni), Storage::filled(f16::ZERO, no))
    }
}

/// The inputs of one forecast ŷ(i, i+k) = D(x_i, y(i, i−k), c) (paper eq. 1).
#[derive(Debug, Clone, Copy)]
pub struct ForecastInput<'a> {
    /// x_i, `H×W×3` bytes.
    pub frame: &'a [u8],
    /// The encoded previous motion y(i, i−k) (`[2, H, W]`): the *measured* motion from the
    /// current frame x_i back to the past frame x_{i−k} (e.g. the core's dense flow on that
    /// pair), not the previous forecast; `None` at the first call (zero motion).
    pub prev: Option<&'a [f16]>,
    /// The sentence embedding c (`[1, 384]`).
    pub text: &'a [f16],
    /// Noise seed: the same inputs and seed give a bit-identical forecast.
    pub seed: u64,
}

/// A System-2 forecaster bound to one denoiser, one shape and one step count.
///
/// ```
/// use ltm_core::config::{ImageShape, flow_len, frame_len};
/// use ltm_core::ddim::{DdimConfig, Prediction};
/// use ltm_core::model::Denoiser;
/// use ltm_core::system2::{ForecastInput, System2, System2Buffers};
/// use ltm_core::{ModelError, f16};
///
/// /// v-prediction of "no motion" at t = 999: x₀ = √ᾱ·x_t − √(1−ᾱ)·v = 0 needs v = x_t·√ᾱ/√(1−ᾱ).
/// struct NoMotion(ImageShape, f32);
///
/// impl Denoiser for NoMotion {
///     fn shape(&self) -> ImageShape {
///         self.0
///     }
///     fn denoise(&mut self, input: &[f16], _t: u32, _text: &[f16], out: &mut [f16]) -> Result<(), ModelError> {
///         let r = self.1;
///         for (o, x) in out.iter_mut().zip(input) {
///             *o = f16::from_f32(x.to_f32() * r);
///         }
///         Ok(())
///     }
/// }
///
/// let s = ImageShape { height: 8, width: 8 };
/// // one call at t = 999, as the shipped fast System 2 runs (manifest: steps 1, offset 999)
/// let cfg = DdimConfig { steps: 1, steps_offset: 999, prediction: Prediction::VPrediction, ..Default::default() };
/// let a = ltm_core::ddim::Ddim::new(cfg).unwrap().steps()[0].alpha_prod;
/// let den = NoMotion(s, (a / (1.0 - a)).sqrt());
/// // owned buffers (a host); firmware hands in two `&'static mut` slices instead
/// let mut s2 = System2::new(den, cfg, System2Buffers::owned(s)).unwrap();
/// let (frame, text) = (vec![128u8; frame_len(s)], [f16::ZERO; 384]);
/// let mut out = vec![f16::ZERO; flow_len(s)];
/// s2.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 42 }, &mut out).unwrap();
/// assert!(out.iter().all(|v| (v.to_f32() - 0.5).abs() < 1e-2)); // zero motion, encoded
/// ```
#[derive(Debug)]
pub struct System2<'a, D: Denoiser> {
    shape: ImageShape,
    ddim: Ddim,
    denoiser: D,
    bufs: System2Buffers<'a>,
}

impl<'a, D: Denoiser> System2<'a, D> {
    /// Checks the buffers against the denoiser's shape and builds the sampler.
    pub fn new(denoiser: D, ddim: DdimConfig, bufs: System2Buffers<'a>) -> Result<Self, Error> {
        let shape = denoiser.shape();
        config::validate_shape(shape)?;
        let (n_in, n_out) = System2Buffers::lens(shape);
        check_len(Slot::UnetInput, n_in, bufs.unet_in.len())?;
        check_len(Slot::UnetOutput, n_out, bufs.unet_out.len())?;
        Ok(System2 { shape, ddim: Ddim::new(ddim)?, denoiser, bufs })
    }

    /// The image shape of every frame and field this forecaster takes.
    pub fn shape(&self) -> ImageShape {
        self.shape
    }

    /// The sampler (its step count is the number of denoiser calls per forecast).
    pub fn ddim(&self) -> &Ddim {
        &self.ddim
    }

    /// The denoiser, e.g. to read a backend's last error message.
    pub fn denoiser(&self) -> &D {
        &self.denoiser
    }

    /// Forecasts the motion k steps ahead of `input.frame` into `out_flow` (encoded ŷ(i, i+k),
    /// `[2, H, W]`).
    pub fn forecast(&mut self, input: &ForecastInput<'_>, out_flow: &mut [f16]) -> Result<(), Error> {
        let ForecastInput { frame, prev: prev_flow, text, seed } = *input;
        let n = self.shape.pixels();
        let flow_n = config::flow_len(self.shape);
        check_len(Slot::Forecast, flow_n, out_flow.len())?;
        check_len(Slot::Text, TEXT_LEN, text.len())?;
        if !all_finite(text) {
            return Err(Error::NonFinite(Stage::Input));
        }
        let input = &mut *self.bufs.unet_in;
        let (sample, cond) = input.split_at_mut(flow_n);
        let (rgb, prev) = cond.split_at_mut((UNET_PREV_FLOW_AT - UNET_RGB_AT) * n);
        motion::frame_to_planes(self.shape, frame, rgb)?;
        match prev_flow {
            Some(p) => {
                check_len(Slot::PrevMotion, flow_n, p.len())?;
                if !all_finite(p) {
                    return Err(Error::NonFinite(Stage::Input));
                }
                motion::flow_enc_to_model(p, prev)?;
                let scale = self.ddim.config().signal_scale;
                if scale != 1.0 {
                    prev.iter_mut().for_each(|v| *v = f16::from_f32(v.to_f32() * scale));
                }
            }
            None => prev.iter_mut().for_each(|v| *v = f16::ZERO),
        }
        let mut rng = NoiseRng::new(seed);
        sample.iter_mut().for_each(|v| *v = f16::from_f32(rng.next_normal()));

        for (i, st) in self.ddim.steps().iter().enumerate() {
            self.denoiser.denoise(&self.bufs.unet_in, st.timestep, text, &mut self.bufs.unet_out)?;
            if !all_finite(&self.bufs.unet_out) {
                return Err(Error::NonFinite(Stage::Denoiser));
            }
            let sample = &mut self.bufs.unet_in[..flow_n];
            self.ddim.step(i, &self.bufs.unet_out, sample)?;
            // f16 storage can overflow (|x0| ≈ 100·|x_t| early on without clipping)
            if !all_finite(sample) {
                return Err(Error::NonFinite(Stage::Sampler));
            }
        }
        let sample = &mut self.bufs.unet_in[..flow_n];
        let inv = 1.0 / self.ddim.config().signal_scale;
        if inv != 1.0 {
            sample.iter_mut().for_each(|v| *v = f16::from_f32(v.to_f32() * inv));
        }
        motion::flow_model_to_enc(sample, out_flow)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ddim::Prediction;
    use crate::error::ModelError;

    /// A v-prediction denoiser whose x₀ is `x0` everywhere (in sample space); it records the
    /// previous-motion condition it was given.
    struct ConstX0 {
        shape: ImageShape,
        ddim: Ddim,
        x0: f32,
        seen_prev: f32,
    }

    impl Denoiser for ConstX0 {
        fn shape(&self) -> ImageShape {
            self.shape
        }
        fn denoise(&mut self, input: &[f16], timestep: u32, _text: &[f16], out: &mut [f16]) -> Result<(), ModelError> {
            let n = self.shape.pixels();
            self.seen_prev = input[UNET_PREV_FLOW_AT * n].to_f32();
            let a = self.ddim.steps().iter().find(|s| s.timestep == timestep).map_or(1.0, |s| s.alpha_prod);
            let (sa, sb) = (libm::sqrtf(a), libm::sqrtf(1.0 - a));
            for (o, x) in out.iter_mut().zip(&input[..2 * n]) {
                *o = f16::from_f32((sa * x.to_f32() - self.x0) / sb);
            }
            Ok(())
        }
    }

    fn forecast(scale: f32, x0: f32, prev_enc: f32) -> (f32, f32) {
        let shape = ImageShape { height: 64, width: 64 };
        let cfg =
            DdimConfig { steps: 4, prediction: Prediction::VPrediction, signal_scale: scale, ..Default::default() };
        let den = ConstX0 { shape, ddim: Ddim::new(cfg).unwrap(), x0, seen_prev: f32::NAN };
        let (ni, no) = System2Buffers::lens(shape);
        let (mut a, mut b) = (std::vec![f16::ZERO; ni], std::vec![f16::ZERO; no]);
        let mut s2 = System2::new(den, cfg, System2Buffers::new(&mut a[..], &mut b[..])).unwrap();
        let frame = std::vec![128u8; shape.pixels() * 3];
        let prev = std::vec![f16::from_f32(prev_enc); no];
        let text = std::vec![f16::ZERO; TEXT_LEN];
        let mut out = std::vec![f16::ZERO; no];
        s2.forecast(&ForecastInput { frame: &frame, prev: Some(&prev), text: &text, seed: 3 }, &mut out).unwrap();
        assert!(out.iter().all(|v| *v == out[0]));
        (out[0].to_f32(), s2.denoiser().seen_prev)
    }

    #[test]
    fn signal_scale_scales_condition_and_unscales_sample() {
        // scale 1: x₀ = 0.5 in model space is encoded 0.75; prev enc 0.75 is model 0.5
        let (out, prev) = forecast(1.0, 0.5, 0.75);
        assert!((out - 0.75).abs() < 1e-3 && (prev - 0.5).abs() < 1e-3, "{out} {prev}");
        // scale 8: sample space 4.0 is model 0.5; the condition arrives as 4.0
        let (out, prev) = forecast(8.0, 4.0, 0.75);
        assert!((out - 0.75).abs() < 1e-3 && (prev - 4.0).abs() < 1e-2, "{out} {prev}");
        // the clip range scales too: sample 20 clamps to 8 = model 1 = enc 1
        let (out, _) = forecast(8.0, 20.0, 0.5);
        assert!((out - 1.0).abs() < 1e-3, "{out}");
        let (out, _) = forecast(1.0, 2.0, 0.5);
        assert!((out - 1.0).abs() < 1e-3, "{out}");
    }
}
