//! One module per `host` subcommand: a clap `Args` struct and a `run` function.

pub mod calibrate;
pub mod eval;
pub mod eval_forecast;
pub mod flow;
pub mod forecast;
pub mod label_video;
pub mod live;
pub mod run;
pub mod serve;
pub mod sim;
