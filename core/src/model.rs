//! The boundary between the core and whatever runs the networks (tract in the host, a
//! co-processor link in firmware, a closed-form mock in tests). Runners are built for one
//! [`ImageShape`] and check every buffer against it.

use half::f16;

use crate::config::{ACTION_DIM, ImageShape};
use crate::error::ModelError;

/// One U-Net evaluation: `input` is `[1, UNET_IN_CHANNELS, H, W]` in model space,
/// `text` is `[1, TEXT_TOKENS, TEXT_EMBED_DIM]`, `out` receives `[1, UNET_OUT_CHANNELS, H, W]`.
pub trait Denoiser {
    /// The image shape this runner was built for.
    fn shape(&self) -> ImageShape;
    /// Evaluates the network at diffusion timestep `timestep`.
    fn denoise(&mut self, input: &[f16], timestep: u32, text: &[f16], out: &mut [f16]) -> Result<(), ModelError>;
}

/// One ViT-T evaluation: `input` is `[1, VIT_IN_CHANNELS, H, W]` in model space; `out`
/// receives `[dx, dy, dz, grip]`.
pub trait ActionHead {
    /// The image shape this runner was built for.
    fn shape(&self) -> ImageShape;
    /// Evaluates the network.
    fn act(&mut self, input: &[f16], out: &mut [f32; ACTION_DIM]) -> Result<(), ModelError>;
}

impl<D: Denoiser + ?Sized> Denoiser for &mut D {
    fn shape(&self) -> ImageShape {
        (**self).shape()
    }
    fn denoise(&mut self, input: &[f16], timestep: u32, text: &[f16], out: &mut [f16]) -> Result<(), ModelError> {
        (**self).denoise(input, timestep, text, out)
    }
}

impl<A: ActionHead + ?Sized> ActionHead for &mut A {
    fn shape(&self) -> ImageShape {
        (**self).shape()
    }
    fn act(&mut self, input: &[f16], out: &mut [f32; ACTION_DIM]) -> Result<(), ModelError> {
        (**self).act(input, out)
    }
}
