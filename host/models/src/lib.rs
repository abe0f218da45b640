//! `ltm-models`: what the host, the firmware simulator and the integration tests share about
//! exported models, and nothing else.
//!
//! - [`manifest`]: `models/trained/manifest.json` read and checked (format, sha256, the core's
//!   contract) and each System-2 model's DDIM schedule resolved from it and the flags;
//! - [`npy`]: the `.npy` files golden inputs and outputs (and the simulator's datasets) are
//!   written in;
//! - [`text`]: a sentence as the core takes it, an f16 embedding (`text::embed`, feature
//!   `text`), and a bounded cache of them;
//! - [`default_models_dir`]: `models/trained` of this checkout.
//!
//! It sits beside the core the way `embassy-net-driver` sits beside the network stack: small,
//! `std`, no simulator, no model runner.

use std::path::{Path, PathBuf};

pub mod manifest;
pub mod npy;
pub mod text;

pub use manifest::{Manifest, ModelEntry, Schedule};

/// `models/trained` of this checkout.
pub fn default_models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models/trained")
}
