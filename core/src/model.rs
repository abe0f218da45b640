//! The boundary between the core and whatever runs the networks (tract in the host, a
//! co-processor link in firmware, a closed-form mock in tests). Runners are built for one
//! [`ImageShape`] and check every buffer against it.

use half::f16;

use crate::config::{ACTION_DIM, ImageShape};
use crate::error::ModelError;

/// One U-Net evaluation: `input` is `[1, UNET_IN_CHANNELS, H, W]` in model space,
/// `text` is `[1, TEXT_TOKENS, TEXT_EMBED_DIM]`, `out` receives `[1, UNET_OUT_CHANNELS, H, W]`.
///
/// A runner checks the buffers against the shape it was built for and reports, never panics:
///
/// ```
/// use ltm_core::config::{ImageShape, flow_len, unet_input_len};
/// use ltm_core::model::Denoiser;
/// use ltm_core::{ModelError, f16};
///
/// /// Predicts ε = 0 everywhere (the sample is its own x₀).
/// struct Still(ImageShape);
///
/// impl Denoiser for Still {
///     fn shape(&self) -> ImageShape {
///         self.0
///     }
///     fn denoise(&mut self, input: &[f16], _t: u32, _text: &[f16], out: &mut [f16]) -> Result<(), ModelError> {
///         if input.len() != unet_input_len(self.0) || out.len() != flow_len(self.0) {
///             return Err(ModelError::Shape { expected: flow_len(self.0), got: out.len() });
///         }
///         out.fill(f16::ZERO);
///         Ok(())
///     }
/// }
///
/// let s = ImageShape { height: 8, width: 8 };
/// let (input, text) = (vec![f16::ZERO; unet_input_len(s)], [f16::ZERO; 384]);
/// let mut out = vec![f16::ONE; flow_len(s)];
/// assert_eq!(Still(s).denoise(&input, 999, &text, &mut out), Ok(()));
/// assert!(Still(s).denoise(&input, 999, &text, &mut out[1..]).is_err());
/// ```
pub trait Denoiser {
    /// The image shape this runner was built for.
    fn shape(&self) -> ImageShape;
    /// Evaluates the network at diffusion timestep `timestep`.
    fn denoise(&mut self, input: &[f16], timestep: u32, text: &[f16], out: &mut [f16]) -> Result<(), ModelError>;
}

/// One ViT-T evaluation: `input` is `[1, VIT_IN_CHANNELS, H, W]` in model space; `out`
/// receives `[dx, dy, dz, grip]`. [`crate::system1::LearnedSystem1`] assembles the input:
///
/// ```
/// use ltm_core::config::{ImageShape, flow_len, frame_len, vit_input_len};
/// use ltm_core::model::ActionHead;
/// use ltm_core::system1::LearnedSystem1;
/// use ltm_core::{ModelError, f16};
///
/// /// Always "forward, gripper closed" (a learned head would read the motion).
/// struct Forward(ImageShape);
///
/// impl ActionHead for Forward {
///     fn shape(&self) -> ImageShape {
///         self.0
///     }
///     fn act(&mut self, _input: &[f16], out: &mut [f32; 4]) -> Result<(), ModelError> {
///         *out = [2.0, 0.0, 0.0, 1.0];
///         Ok(())
///     }
/// }
///
/// let s = ImageShape { height: 8, width: 8 };
/// let mut s1 = LearnedSystem1::new(Forward(s), vec![f16::ZERO; vit_input_len(s)]).unwrap();
/// let (motion, frame) = (vec![f16::from_f32(0.5); flow_len(s)], vec![0u8; frame_len(s)]);
/// // x_i and x_(i+j) are the same frame here; the action is clamped to [-1, 1]
/// assert_eq!(s1.act(&motion, &frame, &frame).unwrap(), [1.0, 0.0, 0.0, 1.0]);
/// ```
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
