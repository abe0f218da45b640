//! `host`: the LangToMo command line. Subcommands live in their own modules under
//! `ltm_host::cli`; this file only parses and dispatches.

use anyhow::Result;
use clap::{Parser, Subcommand};
use ltm_host::cli;

#[derive(Parser, Debug)]
#[command(name = "host", version, about = "LangToMo host: System 2 forecasts, simulation, evaluation")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand, Debug)]
enum Cmd {
    /// Forecast pixel motion for one frame with a System-2 U-Net and write a picture of it.
    Forecast(cli::forecast::Args),
    /// Dense optical flow between two frames (core estimator): picture, or batch .npy mode.
    Flow(cli::flow::Args),
    /// MuJoCo task suite: list tasks, record the expert dataset.
    Sim(cli::sim::Args),
    /// Play one episode (`--sim`), or run on a camera / clip / frame folder (`--source`), and
    /// write a GIF with the pixel-motion overlay.
    Run(cli::run::Args),
    /// Calibrate a camera against the table plane (clicked points) for LTM-planar.
    Calibrate(cli::calibrate::Args),
    /// Success rates of a policy per task × camera over seeds.
    Eval(cli::eval::Args),
    /// Offline forecast quality for LTM-H over recorded episodes: forecast plan vs exact-motion plan.
    EvalForecast(cli::eval_forecast::Args),
    /// Label a video (folder of frames or GIF) and a caption as a dataset episode.
    LabelVideo(cli::label_video::Args),
    /// Serve the policy over WebSocket + msgpack (openpi's policy-server protocol).
    Serve(cli::serve::Args),
}

fn main() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Forecast(a) => cli::forecast::run(a),
        Cmd::Flow(a) => cli::flow::run(a),
        Cmd::Sim(a) => cli::sim::run(a),
        Cmd::Run(a) => cli::run::run(a),
        Cmd::Calibrate(a) => cli::calibrate::run(a),
        Cmd::Eval(a) => cli::eval::run(a),
        Cmd::EvalForecast(a) => cli::eval_forecast::run(a),
        Cmd::LabelVideo(a) => cli::label_video::run(a),
        Cmd::Serve(a) => cli::serve::run(a),
    }
}
