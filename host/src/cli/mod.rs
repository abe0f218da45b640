//! One module per `host` subcommand: a clap `Args` struct and a `run` function.

pub mod flow;
pub mod forecast;
