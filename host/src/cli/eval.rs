//! `host eval`: success rate per task × camera over seeds, printed as a Markdown table and
//! optionally written as JSON (schema: `host/sim/DATASET.md`, "Evaluation report").
//! Episodes run in parallel; the numbers do not depend on the thread count.

use std::path::PathBuf;

use anyhow::{Context, Result};
use ltm_sim::Expert;
use ltm_sim::eval::{EvalConfig, Report, evaluate};

use super::sim::Selection;
use crate::policy::{Factory, LtmArgs, PolicyName, Variant};

/// Arguments of `host eval`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Policy.
    #[arg(long, value_enum, default_value_t = PolicyName::LtmS)]
    pub policy: PolicyName,
    #[command(flatten)]
    pub ltm: LtmArgs,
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
    /// Write a bar chart of the success rate per task here (PNG).
    #[arg(long)]
    pub chart: Option<PathBuf>,
    /// Also write the Markdown table here.
    #[arg(long)]
    pub markdown: Option<PathBuf>,
    /// Episode log (JSON lines): each finished episode is appended at once, and the episodes
    /// already in the file are not played again, so a stopped evaluation resumes where it
    /// was. A log of another policy label or image size is refused.
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Play the episodes through a policy server (`host serve`) at this address
    /// (`ws://HOST:PORT`) instead of in process; the server's policy and models are used (its
    /// report label and identity too), the local `--policy` / model flags are ignored.
    #[arg(long)]
    pub remote: Option<String>,
}

/// Runs `host eval`.
pub fn run(a: Args) -> Result<()> {
    let (tasks, cameras, seeds) = a.select.parse()?;
    let mut cfg = EvalConfig {
        policy: a.policy.name().to_owned(),
        tasks,
        cameras,
        seeds,
        size: a.size,
        threads: a.threads,
        progress: true,
        log: None,
        identity: "expert".into(),
    };
    let start = std::time::Instant::now();
    let played = std::sync::atomic::AtomicUsize::new(0);
    let count = || played.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let report = match (a.policy.variant(), &a.remote) {
        (_, Some(url)) => {
            let probe = crate::serve::client::Client::connect(url)?;
            let meta = probe.metadata()?;
            let text = |k: &str| meta.get(k).and_then(crate::serve::msgpack::Value::as_text).map(str::to_owned);
            cfg.policy = text("label").context("server metadata without `label`")?;
            cfg.identity = text("identity").context("server metadata without `identity`")?;
            println!("remote {url}: {}", cfg.policy);
            probe.close();
            cfg.log = a.log.clone();
            evaluate(&cfg, |_, c, s| {
                count();
                crate::serve::client::RemotePolicy::connect(url, c, s)
            })?
        }
        (None, None) => {
            cfg.log = a.log.clone();
            evaluate(&cfg, |t, _, _| {
                count();
                Ok(Expert::new(t))
            })?
        }
        (Some(variant), None) => {
            let factory = Factory::new(variant, &a.ltm, a.size)?;
            println!("{}", factory.describe());
            cfg.policy = label(a.policy, &a.ltm, &factory);
            cfg.log = a.log.clone();
            cfg.identity = factory.identity();
            evaluate(&cfg, |t, c, s| {
                count();
                factory.policy(t, c, s)
            })?
        }
    };
    let md = report.markdown();
    print!("{md}");
    println!(
        "\n{} episodes ({} played now, the rest from the log) in {:.1} s; {} failed by the simulation or policy",
        report.overall.episodes,
        played.load(std::sync::atomic::Ordering::Relaxed),
        start.elapsed().as_secs_f64(),
        report.overall.failed
    );
    if let Some(p) = &a.json {
        std::fs::write(p, report.to_json()?).with_context(|| format!("writing {}", p.display()))?;
        println!("report: {}", p.display());
    }
    if let Some(p) = &a.markdown {
        std::fs::write(p, &md).with_context(|| format!("writing {}", p.display()))?;
    }
    if let Some(p) = &a.chart {
        chart(&report).save(p).with_context(|| format!("writing {}", p.display()))?;
        println!("chart: {}", p.display());
    }
    Ok(())
}

/// The policy with its ablation settings, as the report names it (also `host serve`'s
/// metadata, so a remote evaluation is labelled as the in-process one).
pub fn label(policy: PolicyName, ltm: &LtmArgs, f: &Factory) -> String {
    match policy.variant() {
        Some(Variant::Sys1Only) => policy.name().to_owned(),
        _ => {
            // without a U-Net (oracle) the label still names the step count, 0
            let schedule = f.schedule().unwrap_or_else(|| format!("steps={}", f.steps()));
            let (model, prev, k) = (&ltm.model.model, ltm.prev_flow, ltm.k);
            format!("{policy} model={model} {schedule} prev-flow={prev:?} k={k}").to_lowercase()
        }
    }
}

/// Success rate per task (bars, in task order) with the overall rate as the last, darker bar;
/// a grid line every 25 %.
fn chart(r: &Report) -> image::RgbImage {
    use image::Rgb;
    let (bw, gap, h) = (24u32, 8u32, 200u32);
    let n = r.per_task.len() as u32 + 1;
    let w = n * (bw + gap) + gap;
    let mut img = image::RgbImage::from_pixel(w, h + 10, Rgb([255, 255, 255]));
    for q in 0..=4 {
        let y = h - q * h / 4;
        for x in 0..w {
            img.put_pixel(x, y.min(h - 1), Rgb([210, 210, 210]));
        }
    }
    let rates = r.per_task.iter().map(|c| c.success_rate).chain([r.overall.success_rate]);
    for (i, rate) in rates.enumerate() {
        let x0 = gap + i as u32 * (bw + gap);
        let top = h - (rate.clamp(0.0, 1.0) * f64::from(h)).round() as u32;
        let col = if i as u32 + 1 == n { Rgb([30, 60, 140]) } else { Rgb([70, 130, 200]) };
        for x in x0..x0 + bw {
            for y in top..h {
                img.put_pixel(x, y, col);
            }
        }
    }
    img
}
