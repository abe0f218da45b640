//! `host eval`: success rate per task × camera over seeds, printed as a Markdown table and
//! optionally written as JSON (schema: `host/sim/DATASET.md`, "Evaluation report").
//! Episodes run in parallel; the numbers do not depend on the thread count.

use std::path::PathBuf;

use anyhow::{Context, Result};
use ltm_sim::Expert;
use ltm_sim::eval::{EvalConfig, evaluate};

use super::run::check_policy;
use super::sim::Selection;

/// Arguments of `host eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Policy.
    #[arg(long, default_value = "expert")]
    pub policy: String,
    #[command(flatten)]
    pub select: Selection,
    /// Image side for policies that look at frames (64 or 128).
    #[arg(long, default_value_t = 64)]
    pub size: usize,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write the full report (every episode) as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Runs `host eval`.
pub fn run(a: Args) -> Result<()> {
    check_policy(&a.policy)?;
    let (tasks, cameras, seeds) = a.select.parse()?;
    let cfg = EvalConfig { policy: a.policy.clone(), tasks, cameras, seeds, size: a.size, threads: a.threads };
    let start = std::time::Instant::now();
    let report = evaluate(&cfg, Expert::new)?;
    print!("{}", report.markdown());
    println!(
        "\n{} episodes in {:.1} s; {} failed by the simulation or policy",
        report.overall.episodes,
        start.elapsed().as_secs_f64(),
        report.overall.failed
    );
    if let Some(p) = &a.json {
        std::fs::write(p, report.to_json()?).with_context(|| format!("writing {}", p.display()))?;
        println!("report: {}", p.display());
    }
    Ok(())
}
