//! Small `Copy` error types. Details that need a heap (a backend's message) stay with the
//! runner that produced them; the core only carries what a control loop can act on.

use core::fmt;

/// Which caller-provided buffer or input a size error is about.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Slot {
    /// U-Net input arena, `[1, 7, H, W]`.
    UnetInput,
    /// U-Net output arena, `[1, 2, H, W]`.
    UnetOutput,
    /// ViT-T input arena, `[1, 8, H, W]`.
    VitInput,
    /// A camera frame, `H × W × 3` bytes.
    Frame,
    /// A pixel-motion field, `[2, H, W]`.
    Flow,
    /// The previous motion y(i, i−k) handed to System 2.
    PrevMotion,
    /// The buffer System 2 writes its forecast into.
    Forecast,
    /// The frame x_i a forecast was made from (System 1).
    StartFrame,
    /// The current frame x_{i+j} (System 1).
    CurrentFrame,
    /// The sentence embedding.
    Text,
    /// A diffusion sample.
    Sample,
    /// The optical-flow scratch buffer ([`crate::flow::scratch_len`] elements).
    FlowScratch,
    /// A depth image.
    Depth,
    /// A segmentation image.
    Segmentation,
}

/// Which stage produced a non-finite value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stage {
    /// A value handed in by the caller (previous motion, text embedding).
    Input,
    /// The denoiser's output.
    Denoiser,
    /// The diffusion sample after a DDIM step (overflow of the f16 buffer).
    Sampler,
    /// The action head's output.
    ActionHead,
    /// A sensor reading (depth, end-effector position).
    Observation,
}

/// A model runner failed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ModelError {
    /// The backend (e.g. tract) returned an error; the runner keeps its message.
    Backend,
    /// The runner was handed a buffer whose length does not match its fixed shape.
    Shape {
        /// Elements the runner was built for.
        expected: usize,
        /// Elements it got.
        got: usize,
    },
    /// The backend produced NaN or ±Inf.
    NonFinite,
}

/// Everything the core can refuse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Error {
    /// A buffer or input has the wrong number of elements.
    Length {
        /// Which one.
        slot: Slot,
        /// Elements required by the shape fixed at construction.
        expected: usize,
        /// Elements handed in.
        got: usize,
    },
    /// A configuration value is out of range; the message names the field.
    Config(&'static str),
    /// A DDIM step index past the sampler's table.
    StepIndex {
        /// The index asked for.
        index: usize,
        /// Steps the sampler has.
        steps: usize,
    },
    /// A NaN or ±Inf appeared.
    NonFinite(Stage),
    /// A model runner failed.
    Model(ModelError),
    /// An input this step needs was not handed in (e.g. depth for LTM-H, the previous
    /// motion with `PrevMotion::Provided`).
    Missing(Slot),
    /// Asked too early: nothing to work from yet (System 1 before its first plan, a remote
    /// System 2 before its first answer).
    NotReady,
    /// What there is to work from is too old to use (a remote System 2's last forecast).
    Expired,
    /// A 3D motion fit was refused.
    Fit(crate::rigid::FitError),
}

impl From<ModelError> for Error {
    fn from(e: ModelError) -> Self {
        Error::Model(e)
    }
}

impl fmt::Display for Slot {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Slot::UnetInput => "U-Net input buffer",
            Slot::UnetOutput => "U-Net output buffer",
            Slot::VitInput => "ViT-T input buffer",
            Slot::Frame => "camera frame",
            Slot::Flow => "pixel-motion field",
            Slot::PrevMotion => "previous pixel motion",
            Slot::Forecast => "forecast output buffer",
            Slot::StartFrame => "start frame x_i",
            Slot::CurrentFrame => "current frame x_(i+j)",
            Slot::Text => "text embedding",
            Slot::Sample => "diffusion sample",
            Slot::FlowScratch => "optical-flow scratch buffer",
            Slot::Depth => "depth image",
            Slot::Segmentation => "segmentation image",
        })
    }
}

impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Stage::Input => "input",
            Stage::Denoiser => "denoiser output",
            Stage::Sampler => "diffusion sample",
            Stage::ActionHead => "action head output",
            Stage::Observation => "observation",
        })
    }
}

impl fmt::Display for ModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ModelError::Backend => f.write_str("model backend failed"),
            ModelError::Shape { expected, got } => {
                write!(f, "model got {got} elements, built for {expected}")
            }
            ModelError::NonFinite => f.write_str("model produced NaN or Inf"),
        }
    }
}

impl fmt::Display for Error {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Error::Length { slot, expected, got } => {
                write!(f, "{slot}: expected {expected} elements, got {got}")
            }
            Error::Config(what) => write!(f, "invalid configuration: {what}"),
            Error::StepIndex { index, steps } => write!(f, "DDIM step {index} asked of a {steps}-step sampler"),
            Error::NonFinite(stage) => write!(f, "NaN or Inf in {stage}"),
            Error::Model(e) => write!(f, "{e}"),
            Error::Missing(slot) => write!(f, "{slot} was not provided"),
            Error::NotReady => f.write_str("not ready: nothing to work from yet"),
            Error::Expired => f.write_str("expired: the last result is too old to use"),
            Error::Fit(e) => write!(f, "{e}"),
        }
    }
}

impl core::error::Error for ModelError {}
impl core::error::Error for Error {}

/// Returns `Ok` when `got == expected`, else the matching [`Error::Length`].
pub fn check_len(slot: Slot, expected: usize, got: usize) -> Result<(), Error> {
    if got == expected { Ok(()) } else { Err(Error::Length { slot, expected, got }) }
}
