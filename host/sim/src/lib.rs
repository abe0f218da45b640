//! `ltm-sim`: a MuJoCo table-top arm for LangToMo.
//!
//! Layers, bottom up: [`scene`] (committed MJCF + per-episode object fragments) → [`arm`]
//! (closed-form IK, MetaWorld-style action mapping) → [`env`] (one episode: physics, status)
//! → [`tasks`] (suite, randomisation, success) → [`expert`] (scripted policies) →
//! [`episode`] (playing a policy, recording a camera). Beside them: [`egl`] + [`render`]
//! (headless MuJoCo rendering: RGB, depth, segmentation), [`camera`] (intrinsics,
//! extrinsics), [`gtflow`] (exact ground-truth pixel motion), [`dataset`] + [`npy`] (the
//! on-disk dataset, see `DATASET.md`; [`relabel`]: the expert's labels for another policy's
//! episodes), [`ltm_h`] (the core's hand-crafted System 1 configured
//! for this scene).
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

pub mod arm;
pub mod camera;
pub mod dataset;
pub mod egl;
pub mod env;
pub mod episode;
pub mod eval;
pub mod expert;
pub mod gtflow;
pub mod ltm_h;
pub use ltm_models::npy;
pub mod relabel;
pub mod render;
pub mod scene;
pub mod tasks;

pub use camera::Camera;
pub use env::{Env, Status};
pub use episode::{Policy, PolicyStats, Recording, SeenMotion, View, play};
pub use expert::Expert;
pub use render::{CAMERAS, Frame, Renderer};
pub use tasks::{ALL_TASKS, Task};
