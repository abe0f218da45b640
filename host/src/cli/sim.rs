//! `host sim`: the MuJoCo task suite — `host sim tasks` lists it, `host sim record` writes the
//! video–caption dataset of the scripted experts (format: `host/sim/DATASET.md`).

use std::io::Write;
use std::path::PathBuf;

use anyhow::{Context, Result};
use ltm_sim::Policy;
use ltm_sim::dataset::{self, Actor, DEFAULT_FRAME_STRIDE, RecordConfig};
use ltm_sim::eval::parse_seeds;
use ltm_sim::render::parse_cameras;
use ltm_sim::{ALL_TASKS, CAMERAS, Task};

use crate::policy::{Factory, LtmArgs, ModelArgs, PolicyName, PrevMotionSource};

/// Which episodes a command runs: `--tasks`, `--cameras`, `--seeds` (shared by
/// `host sim record` and `host eval`).
#[derive(clap::Args, Debug)]
pub struct Selection {
    /// Comma-separated task names, or `all`.
    #[arg(long, default_value = "all")]
    pub tasks: String,
    /// Comma-separated camera names, or `all`.
    #[arg(long, default_value = "all")]
    pub cameras: String,
    /// Seeds: `A..B` (B excluded), `A..=B`, `N` or a comma-separated list.
    #[arg(long, default_value = "0..25")]
    pub seeds: String,
}

impl Selection {
    /// Parses the three lists: (tasks, cameras, seeds).
    pub fn parse(&self) -> Result<(Vec<Task>, Vec<&'static str>, Vec<u64>)> {
        Ok((Task::parse_list(&self.tasks)?, parse_cameras(&self.cameras)?, parse_seeds(&self.seeds)?))
    }
}

/// Arguments of `host sim`.
#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub cmd: Cmd,
}

/// `host sim` subcommands.
#[derive(clap::Subcommand, Debug)]
pub enum Cmd {
    /// List the tasks, their instructions and the cameras.
    Tasks,
    /// Record expert episodes as a dataset (RGB, depth, segmentation, actions, instruction,
    /// camera matrices, ground-truth pixel motion). Resumable: rerun to finish.
    Record(Box<RecordArgs>),
}

/// Arguments of `host sim record`.
#[derive(clap::Args, Debug)]
pub struct RecordArgs {
    /// Dataset root directory.
    #[arg(long)]
    pub out: PathBuf,
    #[command(flatten)]
    pub select: Selection,
    /// Image side (64 or 128).
    #[arg(long, default_value_t = 64)]
    pub size: usize,
    /// Control steps (20 ms each) between recorded frames.
    #[arg(long, default_value_t = DEFAULT_FRAME_STRIDE)]
    pub frame_stride: usize,
    /// Horizon k of the stored pixel motion, in control steps (a multiple of the stride).
    #[arg(long, default_value_t = ltm_core::config::DEFAULT_REPLAN_EVERY)]
    pub k: usize,
    /// Also write episodes the expert did not solve (flagged in meta.json).
    #[arg(long)]
    pub keep_failures: bool,
    /// Who acts: `expert` (the default dataset), or a learned policy (`ltm-h`, `ltm-s`,
    /// `sys1-only`) whose episodes the expert relabels (DAgger): `flow.npy` then holds the
    /// expert's motion from every visited state, `expert_actions.npy` its actions, and every
    /// episode is written, solved or not.
    #[arg(long, value_enum, default_value_t = PolicyName::Expert)]
    pub policy: PolicyName,
    /// System-2 model and schedule of a learned policy.
    #[command(flatten)]
    pub model: ModelArgs,
}

/// Runs `host sim`.
pub fn run(a: Args) -> Result<()> {
    match a.cmd {
        Cmd::Tasks => {
            list();
            Ok(())
        }
        Cmd::Record(r) => record(*r),
    }
}

fn list() {
    println!("| task | instructions |\n|---|---|");
    for t in ALL_TASKS {
        println!("| {} | {} |", t.name(), t.instructions().join(" / "));
    }
    println!("\ncameras: {}", CAMERAS.join(", "));
}

fn record(a: RecordArgs) -> Result<()> {
    if a.size != 64 && a.size != 128 {
        anyhow::bail!("--size must be 64 or 128 (the model profiles), got {}", a.size);
    }
    let (tasks, cameras, seeds) = a.select.parse()?;
    let cfg = RecordConfig {
        root: a.out.clone(),
        tasks,
        cameras,
        seeds,
        size: a.size,
        frame_stride: a.frame_stride,
        k_steps: a.k,
        keep_failures: a.keep_failures,
    };
    let mut err = std::io::stderr();
    let variant = a.policy.variant();
    let factory = match variant {
        None => None,
        Some(variant) => {
            let args = LtmArgs { model: a.model.clone(), prev_flow: PrevMotionSource::Core, k: a.k, model_threads: 1 };
            let f = Factory::new(variant, &args, a.size)?;
            println!("{}", f.describe());
            Some(f)
        }
    };
    // the acting policy as meta.json names it, with its System-2 schedule
    let name = match factory.as_ref().and_then(Factory::schedule) {
        Some(sched) => format!("{} {} {sched}", a.policy, a.model.model),
        None => format!("{} {}", a.policy, a.model.model),
    };
    let mut make = |t: Task, c: &'static str, s: u64| -> Result<Box<dyn Policy + '_>> {
        let f = factory.as_ref().context("no policy factory")?;
        Ok(Box::new(f.policy(t, c, s)?))
    };
    let actor = match variant {
        None => Actor::Expert,
        Some(_) => Actor::Relabelled { name: &name, make: &mut make },
    };
    let index = dataset::record_with(&cfg, actor, |p| {
        let eta = if p.done > 0 { p.elapsed_s / p.done as f64 * (p.total - p.done) as f64 } else { 0.0 };
        let width = 30;
        let filled = width * p.done / p.total.max(1);
        let _ = writeln!(
            err,
            "[{}{}] {:>5}/{} {:<34} {}  ({:.0} s, ETA {:.0} s)",
            "#".repeat(filled),
            ".".repeat(width - filled),
            p.done,
            p.total,
            p.episode,
            p.outcome,
            p.elapsed_s,
            eta
        );
    })?;
    println!(
        "{}: {} episodes ({} not solved, not written); index in {}",
        a.out.display(),
        index.episodes.len(),
        index.skipped.len(),
        a.out.join("dataset.json").display()
    );
    Ok(())
}
