//! The std host around `ltm-core`: file formats, visualisation, command-line workflows.
//! Everything here may allocate and do I/O; nothing here is linked into firmware.

pub mod calib;
pub mod camera;
pub mod cli;
pub mod geometry;
pub mod interrupt;
pub mod live;
pub use ltm_models::manifest;
pub mod policy;
pub mod serve;
pub use ltm_sim::npy;
pub mod viz;
