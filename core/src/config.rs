//! The model I/O contract. Every model, exporter (`models/*.py`), runner and test takes its
//! shapes, channel orders and value encodings from here and nowhere else.
//!
//! Tensors are NCHW with batch 1, stored row-major, so channel `c` of an image of
//! `h × w` occupies `[c*h*w, (c+1)*h*w)`.
//!
//! Value spaces:
//! - **camera frames** arrive as 8-bit RGB, interleaved `HWC` (what cameras and PNGs give);
//! - **model space**: every network input/output channel is in [-1, 1]
//!   (`rgb / 127.5 − 1`, flow `2·enc − 1`);
//! - **encoded pixel motion** (the paper's "(0, 1) range", see [`crate::motion`]) is what
//!   System 2 hands out and what previous motion is handed in as.

/// Height and width of the square image a model profile works at.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageShape {
    /// Rows.
    pub height: usize,
    /// Columns.
    pub width: usize,
}

impl ImageShape {
    /// Pixels per channel.
    pub const fn pixels(&self) -> usize {
        self.height * self.width
    }
}

/// Default profile: 64×64 (what trains on two CPU cores).
pub const PROFILE_64: ImageShape = ImageShape { height: 64, width: 64 };
/// Second profile: 128×128 (the paper's resolution).
pub const PROFILE_128: ImageShape = ImageShape { height: 128, width: 128 };
/// Largest image side the core accepts (shapes are validated against it at construction).
pub const MAX_SIDE: usize = 128;

/// Checks that `shape` is usable: both sides in `1..=MAX_SIDE`.
pub const fn validate_shape(shape: ImageShape) -> Result<(), crate::Error> {
    if shape.height == 0 || shape.width == 0 || shape.height > MAX_SIDE || shape.width > MAX_SIDE {
        Err(crate::Error::Config("image side must be in 1..=MAX_SIDE"))
    } else {
        Ok(())
    }
}

/// Channels of a pixel-motion field: `[dx, dy]` (dx to the right, dy downwards, in pixels).
pub const FLOW_CHANNELS: usize = 2;
/// Channels of a camera frame.
pub const RGB_CHANNELS: usize = 3;

/// U-Net input channels, in this order: `[noisy_flow(2), rgb(3), prev_flow(2)]`.
pub const UNET_IN_CHANNELS: usize = 7;
/// First channel of the noisy flow (the diffusion sample) in the U-Net input.
pub const UNET_NOISY_FLOW_AT: usize = 0;
/// First channel of the current RGB frame x_i in the U-Net input.
pub const UNET_RGB_AT: usize = 2;
/// First channel of the previous motion y(i, i−k) in the U-Net input.
pub const UNET_PREV_FLOW_AT: usize = 5;
/// U-Net output channels: ε (or v) for the two flow channels.
pub const UNET_OUT_CHANNELS: usize = 2;

/// Width of the sentence embedding (all-MiniLM-L6-v2).
pub const TEXT_EMBED_DIM: usize = 384;
/// Tokens of text conditioning the U-Net cross-attends to (one sentence embedding).
pub const TEXT_TOKENS: usize = 1;
/// Elements of one sentence embedding, `[TEXT_TOKENS, TEXT_EMBED_DIM]`.
pub const TEXT_LEN: usize = TEXT_TOKENS * TEXT_EMBED_DIM;

/// ViT-T input channels, in this order: `[flow(2), x_i(3), x_{i+j}(3)]`.
pub const VIT_IN_CHANNELS: usize = 8;
/// First channel of the forecast motion in the ViT-T input.
pub const VIT_FLOW_AT: usize = 0;
/// First channel of the frame x_i the forecast was made from.
pub const VIT_START_RGB_AT: usize = 2;
/// First channel of the current frame x_{i+j}.
pub const VIT_CURRENT_RGB_AT: usize = 5;
/// Action vector `[dx, dy, dz, grip]`, each in [-1, 1] (MetaWorld's convention).
pub const ACTION_DIM: usize = 4;

/// Largest displacement the motion encoding represents, as a fraction of the image side:
/// a motion of `±MOTION_RANGE · side` pixels maps to encoded 0 or 1.
pub const MOTION_RANGE: f32 = 0.25;

/// Diffusion training timesteps.
pub const TRAIN_TIMESTEPS: u32 = 1000;
/// First beta of the linear schedule (diffusers' `DDIMScheduler` default).
pub const BETA_START: f32 = 0.0001;
/// Last beta of the linear schedule (diffusers' `DDIMScheduler` default).
pub const BETA_END: f32 = 0.02;
/// Most DDIM steps a sampler can be built for (sizes its fixed step table).
pub const MAX_DDIM_STEPS: usize = 64;
/// DDIM steps of the System-2 teacher (paper §3 "Inference").
pub const TEACHER_DDIM_STEPS: usize = 25;
/// Control steps one forecast spans: the k of the training data y(i, i+k), the hand-crafted
/// mappings' horizon and the span of the simulator's exact (oracle) motion.
pub const FORECAST_STEPS: usize = 10;
/// Control steps between System-2 calls (k); fewer than [`FORECAST_STEPS`] replans before the
/// forecast's end (a receding horizon).
pub const DEFAULT_REPLAN_EVERY: usize = FORECAST_STEPS;

// The loops slice these buffers as contiguous channel blocks in exactly this order.
const _: () = assert!(
    UNET_NOISY_FLOW_AT == 0
        && UNET_RGB_AT == UNET_NOISY_FLOW_AT + FLOW_CHANNELS
        && UNET_PREV_FLOW_AT == UNET_RGB_AT + RGB_CHANNELS
        && UNET_IN_CHANNELS == UNET_PREV_FLOW_AT + FLOW_CHANNELS
        && UNET_OUT_CHANNELS == FLOW_CHANNELS
);
const _: () = assert!(
    VIT_FLOW_AT == 0
        && VIT_START_RGB_AT == VIT_FLOW_AT + FLOW_CHANNELS
        && VIT_CURRENT_RGB_AT == VIT_START_RGB_AT + RGB_CHANNELS
        && VIT_IN_CHANNELS == VIT_CURRENT_RGB_AT + RGB_CHANNELS
);

/// Tensor names of the U-Net ONNX graph.
pub mod unet_io {
    /// `[1, UNET_IN_CHANNELS, H, W]` f32, model space.
    pub const SAMPLE: &str = "sample";
    /// `[1]` f32, the diffusion timestep in `[0, TRAIN_TIMESTEPS)`.
    pub const TIMESTEP: &str = "timestep";
    /// `[1, TEXT_TOKENS, TEXT_EMBED_DIM]` f32.
    pub const TEXT: &str = "text";
    /// `[1, UNET_OUT_CHANNELS, H, W]` f32.
    pub const OUT: &str = "out";
}

/// Tensor names of the ViT-T ONNX graph.
pub mod vit_io {
    /// `[1, VIT_IN_CHANNELS, H, W]` f32, model space.
    pub const INPUT: &str = "obs";
    /// `[1, ACTION_DIM]` f32 in [-1, 1].
    pub const OUT: &str = "action";
}

/// Elements of the U-Net input buffer for `shape`.
pub const fn unet_input_len(shape: ImageShape) -> usize {
    UNET_IN_CHANNELS * shape.pixels()
}
/// Elements of a flow buffer for `shape`.
pub const fn flow_len(shape: ImageShape) -> usize {
    FLOW_CHANNELS * shape.pixels()
}
/// Bytes of an interleaved 8-bit RGB frame for `shape`.
pub const fn frame_len(shape: ImageShape) -> usize {
    RGB_CHANNELS * shape.pixels()
}
/// Elements of the ViT-T input buffer for `shape`.
pub const fn vit_input_len(shape: ImageShape) -> usize {
    VIT_IN_CHANNELS * shape.pixels()
}
