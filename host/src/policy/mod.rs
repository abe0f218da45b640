//! The LangToMo policies in the simulator: the core's hierarchical controller with System 2
//! through tract and System 1 as the ViT-T (LTM-S), the hand-crafted mapping (LTM-H) or the
//! ViT-T without System-2 motion (`sys1-only`).
//!
//! Rooms: this file is the policy choice and its flags; [`factory`] loads the models once and
//! builds controllers (owned buffers, pooled between episodes, freed with the factory);
//! [`episode`] is one episode's policy on a pooled controller; [`trace`] what `host run
//! --trace` logs. A new System-1 mapping is one core file plus one arm of
//! [`factory::System1Choice`].

pub mod episode;
pub mod factory;
pub mod trace;

pub use episode::LtmPolicy;
pub use factory::{AnyForecaster, AnyMapper, Ctl, Factory, OracleShadow, System1Choice, System2Choice};
pub use ltm_models::default_models_dir;

use std::path::PathBuf;

use ltm_core::config;
use ltm_core::control::PrevMotion;

/// Policies `host run`, `host eval` and `host sim record` know (`--policy`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PolicyName {
    /// The scripted expert (privileged simulator state).
    Expert,
    /// System 2 + the ViT-T.
    LtmS,
    /// System 2 + the hand-crafted mapping (depth + segmentation).
    LtmH,
    /// System 2 + the table-plane mapping (camera calibration + end-effector position only).
    LtmPlanar,
    /// The ViT-T fed zero motion (no System 2).
    Sys1Only,
}

impl PolicyName {
    /// The name on the command line and in reports.
    pub fn name(self) -> &'static str {
        match self {
            PolicyName::Expert => "expert",
            PolicyName::LtmS => "ltm-s",
            PolicyName::LtmH => "ltm-h",
            PolicyName::LtmPlanar => "ltm-planar",
            PolicyName::Sys1Only => "sys1-only",
        }
    }

    /// The controller policy, or `None` for the scripted expert.
    pub fn variant(self) -> Option<Variant> {
        match self {
            PolicyName::Expert => None,
            PolicyName::LtmS => Some(Variant::LtmS),
            PolicyName::LtmH => Some(Variant::LtmH),
            PolicyName::LtmPlanar => Some(Variant::LtmPlanar),
            PolicyName::Sys1Only => Some(Variant::Sys1Only),
        }
    }
}

impl std::fmt::Display for PolicyName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A controller policy: which System 1, and whether System 2 runs at all.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Variant {
    /// System 2 + the ViT-T.
    LtmS,
    /// System 2 + the hand-crafted mapping.
    LtmH,
    /// System 2 + the table-plane mapping.
    LtmPlanar,
    /// The ViT-T fed zero motion (no System 2).
    Sys1Only,
}

impl Variant {
    /// Whether System 1 is a hand-crafted mapping (LTM-H, LTM-planar), which asks for early
    /// forecasts and needs the episode's camera.
    pub fn hand_crafted(self) -> bool {
        matches!(self, Variant::LtmH | Variant::LtmPlanar)
    }

    /// The `--policy` name.
    pub fn name(self) -> &'static str {
        match self {
            Variant::LtmS => "ltm-s",
            Variant::LtmH => "ltm-h",
            Variant::LtmPlanar => "ltm-planar",
            Variant::Sys1Only => "sys1-only",
        }
    }
}

/// Where the previous motion of each forecast after the first comes from (`--prev-flow`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PrevMotionSource {
    /// The core's dense optical flow (what a robot runs).
    Core,
    /// The simulator's exact motion (ablation).
    Gt,
    /// Zero motion (ablation).
    Zero,
}

impl PrevMotionSource {
    /// The controller's setting.
    pub fn prev_motion(self) -> PrevMotion {
        match self {
            PrevMotionSource::Core => PrevMotion::Estimated,
            PrevMotionSource::Gt => PrevMotion::Provided,
            PrevMotionSource::Zero => PrevMotion::Zero,
        }
    }
}

/// Which System-2 model and schedule: the flags `host run`, `host eval`, `host sim record`
/// and `host eval-forecast` share.
#[derive(clap::Args, Debug, Clone)]
pub struct ModelArgs {
    /// System-2 model: a `variant` from the manifest (motion: the fast U-Net, one call;
    /// motion-quant, teacher, student, student-quant), `oracle` (the simulator's exact motion
    /// of the expert's next k steps: System 1's ceiling) or `oracle-teacher` (the same of the
    /// DAgger teacher, which recovers from states the expert never visits).
    #[arg(long, default_value = "motion")]
    pub model: String,
    /// System-1 ViT-T (ltm-s, sys1-only): a `variant` from the manifest (vit-small: the
    /// narrower ViT-T, width 128, 4 layers, the default since session 35; vit: the wide one,
    /// width 192, 6 layers; `-quant`: int8 weights, f32 compute; vit-no-motion: trained
    /// without motion).
    #[arg(long, default_value = "vit-small")]
    pub system1: String,
    /// DDIM steps; default: the step count the manifest gives the model.
    #[arg(long)]
    pub steps: Option<usize>,
    /// Added to every DDIM timestep (diffusers' `steps_offset`); default: the manifest's with
    /// the manifest's step count, 0 with `--steps`.
    #[arg(long)]
    pub steps_offset: Option<u32>,
    /// Folder with `manifest.json` and the exported models.
    #[arg(long, default_value_os_t = default_models_dir())]
    pub models: PathBuf,
}

impl ModelArgs {
    /// `--model model` with every other flag at its default, as a command line without them
    /// gives it (the defaults live only in the attributes above).
    pub fn new(model: &str) -> Self {
        #[derive(clap::Parser)]
        struct Only {
            #[command(flatten)]
            args: ModelArgs,
        }
        let mut a = <Only as clap::Parser>::parse_from(["ltm"]).args;
        a.model = model.into();
        a
    }
}

/// Controller options shared by `host run` and `host eval`.
#[derive(clap::Args, Debug, Clone)]
pub struct LtmArgs {
    /// The System-2 model and schedule.
    #[command(flatten)]
    pub model: ModelArgs,
    /// Source of the previous motion.
    #[arg(long, value_enum, default_value_t = PrevMotionSource::Core)]
    pub prev_flow: PrevMotionSource,
    /// Control steps between System-2 calls (k). Every forecast (and the oracle's exact motion)
    /// spans `config::FORECAST_STEPS` steps; a smaller k replans before its end.
    #[arg(long, default_value_t = config::DEFAULT_REPLAN_EVERY)]
    pub k: usize,
    /// Threads per tract model.
    #[arg(long, default_value_t = 1)]
    pub model_threads: usize,
}
