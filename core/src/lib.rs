//! `ltm-core`: the fixed-memory heart of LangToMo.
//!
//! LangToMo ("Pixel Motion as Universal Representation for Robot Control") splits control
//! into **System 2**, a conditional diffusion U-Net that forecasts pixel motion
//! ŷ(i, i+k) = D(x_i, y(i, i−k), c) (paper eq. 1, with the previous motion expressed relative
//! to the current frame as in the appendix "Relative Pixel Motion"), and **System 1**, which
//! maps that motion to actions â(i+j) = F(ŷ(i, i+k), x_i, x_{i+j}) (paper eq. 3).
//!
//! This crate holds everything that must run on the robot itself and therefore:
//! - is `no_std` unless the `std` feature is on;
//! - never allocates: every buffer is handed in by the caller ([`system2::System2Buffers`]);
//! - never does I/O: models are reached through the [`model::Denoiser`] and
//!   [`model::ActionHead`] traits;
//! - never panics on data: shapes are validated once at construction, values are checked
//!   for NaN/Inf where they enter and leave a model.
//!
//! Layers, bottom up: [`config`] (the model I/O contract) → [`motion`] / [`rng`] / [`scalar`]
//! → [`ddim`] (sampler) → [`system2`] (forecast loop) → [`tract_rt`] (optional ONNX runners).
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(missing_docs)]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

#[cfg(all(feature = "tract", not(feature = "std")))]
compile_error!("feature `tract` needs `std` (it is enabled by `tract` in Cargo.toml; do not strip it)");

#[cfg(feature = "alloc")]
extern crate alloc;

pub mod camera;
pub mod config;
pub mod control;
pub mod ddim;
pub mod error;
pub mod flow;
pub mod frame;
pub mod ltm_h;
pub mod ltm_planar;
pub mod model;
pub mod motion;
pub mod rigid;
pub mod rng;
pub mod scalar;
pub mod storage;
pub mod system1;
pub mod system2;
#[cfg(feature = "tract")]
pub mod tract_rt;

pub use error::{Error, ModelError};
pub use half::f16;
