//! System 2: the pixel-motion forecast ŷ(i, i+k) = D(x_i, y(i, i−k), c) (paper eq. 1),
//! sampled with a fixed-step deterministic DDIM from seeded noise.
//!
//! All tensors live in [`System2Buffers`], handed in once; a forecast writes into them and
//! into the caller's output field and allocates nothing.

use half::f16;

use crate::config::{self, ImageShape, TEXT_EMBED_DIM, TEXT_TOKENS, UNET_PREV_FLOW_AT, UNET_RGB_AT};
use crate::ddim::{Ddim, DdimConfig};
use crate::error::{Error, Slot, Stage, check_len};
use crate::model::Denoiser;
use crate::motion;
use crate::rng::NoiseRng;
use crate::scalar::all_finite;

/// Caller-provided storage for one System-2 instance.
#[derive(Debug)]
pub struct System2Buffers<'a> {
    /// `[1, 7, H, W]`: the noisy flow (sampled in place), x_i and previous motion.
    pub unet_in: &'a mut [f16],
    /// `[1, 2, H, W]`: the denoiser's output.
    pub unet_out: &'a mut [f16],
}

impl System2Buffers<'_> {
    /// Elements needed for `shape`: `(unet_in, unet_out)`.
    pub const fn lens(shape: ImageShape) -> (usize, usize) {
        (config::unet_input_len(shape), config::flow_len(shape))
    }
}

/// A System-2 forecaster bound to one denoiser, one shape and one step count.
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

    /// Forecasts the motion from `frame` (x_i, `H×W×3` bytes) to k steps ahead.
    ///
    /// `prev_flow` is the encoded motion y(i, i−k) (`[2, H, W]`): the *measured* motion from
    /// the current frame x_i back to the past frame x_{i−k} (e.g. the core's dense flow on
    /// that pair), not the previous forecast; `None` at the first call (zero motion). `text`
    /// is the sentence embedding. `out_flow` receives the encoded forecast ŷ(i, i+k). The
    /// same inputs and `seed` give a bit-identical forecast.
    pub fn forecast(
        &mut self,
        frame: &[u8],
        prev_flow: Option<&[f16]>,
        text: &[f16],
        seed: u64,
        out_flow: &mut [f16],
    ) -> Result<(), Error> {
        let n = self.shape.pixels();
        let flow_n = config::flow_len(self.shape);
        check_len(Slot::Forecast, flow_n, out_flow.len())?;
        check_len(Slot::Text, TEXT_TOKENS * TEXT_EMBED_DIM, text.len())?;
        if !all_finite(text) {
            return Err(Error::NonFinite(Stage::Input));
        }
        let input = &mut *self.bufs.unet_in;
        let (sample, cond) = input.split_at_mut(flow_n);
        let (rgb, prev) = cond.split_at_mut((UNET_PREV_FLOW_AT - UNET_RGB_AT) * n);
        motion::frame_to_planes(self.shape, frame, rgb)?;
        match prev_flow {
            Some(p) => {
                check_len(Slot::PrevFlow, flow_n, p.len())?;
                if !all_finite(p) {
                    return Err(Error::NonFinite(Stage::Input));
                }
                motion::flow_enc_to_model(p, prev)?;
            }
            None => prev.iter_mut().for_each(|v| *v = f16::ZERO),
        }
        let mut rng = NoiseRng::new(seed);
        sample.iter_mut().for_each(|v| *v = f16::from_f32(rng.next_normal()));

        for (i, st) in self.ddim.steps().iter().enumerate() {
            self.denoiser.denoise(self.bufs.unet_in, st.timestep, text, self.bufs.unet_out)?;
            if !all_finite(self.bufs.unet_out) {
                return Err(Error::NonFinite(Stage::Denoiser));
            }
            let sample = &mut self.bufs.unet_in[..flow_n];
            self.ddim.step(i, self.bufs.unet_out, sample)?;
            // f16 storage can overflow (|x0| ≈ 100·|x_t| early on without clipping)
            if !all_finite(sample) {
                return Err(Error::NonFinite(Stage::Sampler));
            }
        }
        motion::flow_model_to_enc(&self.bufs.unet_in[..flow_n], out_flow)
    }
}
