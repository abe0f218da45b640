//! `ltm-firmware-sim`'s firmware logic, `no_std` and allocation-free: what a robot's
//! firmware image links around `ltm-core`.
//!
//! - [`memory`]: the static memory plan (every buffer sized from `ltm_core::config`) and the
//!   memory map; [`cell`]: `static` storage handed out once.
//! - [`clock`]: virtual time and the [`clock::Timer`] execution times are read from;
//!   [`monitor`]: the deadline monitor (fixed-size histograms, overruns).
//! - [`bus`]: the camera double buffer with sequence numbers, stamps and CRC-32.
//! - [`link`]: the co-processor protocol and the controller's [`link::LinkForecaster`].
//! - [`fault`]: fault kinds, the response table, counters and seeded injection schedules.
//! - [`firmware`]: the control task (one tick of the fixed-rate loop).
//! - [`canned`]: a recorded episode the control task replays on any target, checking its
//!   commands against the recording (the Cortex-M7 image runs it).
//!
//! The std binary (`src/main.rs`) is the world around it: the MuJoCo sim or a synthetic
//! scene on the bus, System 2 through tract or a simulated co-processor, the CLI.
#![no_std]
#![deny(missing_docs)]
#![cfg_attr(not(test), deny(clippy::unwrap_used, clippy::expect_used, clippy::panic))]

pub mod bus;
pub mod canned;
pub mod cell;
pub mod clock;
pub mod fault;
pub mod firmware;
pub mod link;
pub mod memory;
pub mod monitor;
