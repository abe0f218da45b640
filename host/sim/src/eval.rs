//! Success rates of a policy over tasks × cameras × seeds, episodes in parallel.
//!
//! Every episode is independent and deterministic (its own model, data, policy and, when the
//! policy needs frames, renderer), and results are sorted by (task, camera, seed) before
//! they are aggregated, so the report is the same for any number of threads.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::env::{Env, Status, init_mujoco};
use crate::episode::{Policy, View, play};
use crate::render::{CAMERAS, Renderer};
use crate::tasks::{ALL_TASKS, Task};

/// Format tag of the JSON report.
pub const EVAL_FORMAT: &str = "ltm-sim-eval/1";
/// Format tag of the first line of an episode log ([`EvalConfig::log`]).
pub const LOG_FORMAT: &str = "ltm-sim-eval-log/1";

/// Parses seeds: `A..B` (B excluded), `A..=B`, a single number, or a comma-separated list.
pub fn parse_seeds(s: &str) -> Result<Vec<u64>> {
    let num = |t: &str| t.trim().parse::<u64>().with_context(|| format!("bad seed {t:?} in {s:?}"));
    if let Some((a, b)) = s.split_once("..=") {
        let (a, b) = (num(a)?, num(b)?);
        if b < a {
            bail!("empty seed range {s:?}");
        }
        return Ok((a..=b).collect());
    }
    if let Some((a, b)) = s.split_once("..") {
        let r: Range<u64> = num(a)?..num(b)?;
        if r.is_empty() {
            bail!("empty seed range {s:?}");
        }
        return Ok(r.collect());
    }
    s.split(',').map(num).collect()
}

/// The result of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// Task name.
    pub task: String,
    /// Camera name.
    pub camera: String,
    /// Seed.
    pub seed: u64,
    /// Solved.
    pub success: bool,
    /// `success`, `timeout` or `failed`.
    pub status: String,
    /// Why it failed, when it did.
    pub reason: Option<String>,
    /// Control steps taken.
    pub steps: usize,
    /// System-2 calls.
    #[serde(default)]
    pub system2_calls: usize,
    /// Median System-2 latency (ms), when the policy measures it.
    #[serde(default)]
    pub system2_ms: Option<f64>,
    /// Median System-1 latency (ms), when the policy measures it.
    #[serde(default)]
    pub system1_ms: Option<f64>,
    /// Steps that held because of a fault.
    #[serde(default)]
    pub faults: usize,
    /// The first fault's reason.
    #[serde(default)]
    pub first_fault: Option<String>,
}

/// Median of `v` (`None` when empty).
pub fn median(v: &[f64]) -> Option<f64> {
    let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
    if s.is_empty() {
        return None;
    }
    s.sort_by(f64::total_cmp);
    let m = s.len() / 2;
    Some(if s.len() % 2 == 1 { s[m] } else { 0.5 * (s[m - 1] + s[m]) })
}

/// Aggregate over a group of episodes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    /// Task name (`all` for the overall row).
    pub task: String,
    /// Camera name (`all` when averaged over cameras).
    pub camera: String,
    /// Episodes.
    pub episodes: usize,
    /// Solved episodes.
    pub successes: usize,
    /// `successes / episodes`.
    pub success_rate: f64,
    /// Mean control steps of all episodes (failures count with the steps they took).
    pub mean_steps: f64,
    /// Mean control steps of the solved episodes (`null` if none).
    pub mean_steps_success: Option<f64>,
    /// Episodes that ended as `failed` (simulation or policy error).
    pub failed: usize,
    /// Median over episodes of the median System-2 latency (ms).
    #[serde(default)]
    pub system2_ms: Option<f64>,
    /// Median over episodes of the median System-1 latency (ms).
    #[serde(default)]
    pub system1_ms: Option<f64>,
}

/// The report `host eval` prints and writes.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// [`EVAL_FORMAT`].
    pub format: String,
    /// Policy name.
    pub policy: String,
    /// Tasks evaluated.
    pub tasks: Vec<String>,
    /// Cameras evaluated.
    pub cameras: Vec<String>,
    /// Seeds evaluated.
    pub seeds: Vec<u64>,
    /// Image side used for policies that see frames.
    pub size: usize,
    /// One cell per task × camera.
    pub cells: Vec<Cell>,
    /// One cell per task over all cameras.
    pub per_task: Vec<Cell>,
    /// Everything.
    pub overall: Cell,
    /// Every episode, sorted by task, camera, seed.
    pub episodes: Vec<EpisodeResult>,
}

fn cell(task: &str, camera: &str, eps: &[&EpisodeResult]) -> Cell {
    let n = eps.len();
    let ok: Vec<_> = eps.iter().filter(|e| e.success).collect();
    let mean =
        |v: &mut dyn Iterator<Item = usize>, n: usize| if n == 0 { 0.0 } else { v.sum::<usize>() as f64 / n as f64 };
    Cell {
        task: task.into(),
        camera: camera.into(),
        episodes: n,
        successes: ok.len(),
        success_rate: if n == 0 { 0.0 } else { ok.len() as f64 / n as f64 },
        mean_steps: mean(&mut eps.iter().map(|e| e.steps), n),
        mean_steps_success: (!ok.is_empty()).then(|| mean(&mut ok.iter().map(|e| e.steps), ok.len())),
        failed: eps.iter().filter(|e| e.status == "failed").count(),
        system2_ms: median(&eps.iter().filter_map(|e| e.system2_ms).collect::<Vec<_>>()),
        system1_ms: median(&eps.iter().filter_map(|e| e.system1_ms).collect::<Vec<_>>()),
    }
}

/// What to evaluate.
#[derive(Debug, Clone)]
pub struct EvalConfig {
    /// Policy name for the report.
    pub policy: String,
    /// Tasks.
    pub tasks: Vec<Task>,
    /// Cameras.
    pub cameras: Vec<&'static str>,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Image side for policies that need frames.
    pub size: usize,
    /// Worker threads (`None`: one per core).
    pub threads: Option<usize>,
    /// Draw a progress bar on stderr.
    pub progress: bool,
    /// Episode log (JSON lines): every finished episode is appended and flushed at once, and
    /// the episodes already in it are not played again, so a long evaluation that is stopped
    /// resumes where it was. Episodes that `failed` (a simulation or policy error) are not
    /// logged, so they are played again. Its first line names the policy, image size and
    /// `identity`; a log that differs in any is refused.
    pub log: Option<PathBuf>,
    /// What else must match for a log to be resumed: the models (files and sha256) and every
    /// setting the policy label leaves out.
    pub identity: String,
}

/// The first line of an episode log.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct LogHeader {
    format: String,
    policy: String,
    size: usize,
    /// [`EvalConfig::identity`].
    #[serde(default)]
    identity: String,
}

/// An open episode log: appends under a lock that one evaluation holds at a time.
struct EpisodeLog {
    writer: Mutex<BufWriter<File>>,
    /// Held (advisory lock) while the log is open; the OS releases it when the process ends.
    _lock: File,
}

fn episode_key(e: &EpisodeResult) -> (&str, &str, u64) {
    (&e.task, &e.camera, e.seed)
}

/// Reads the episode log at `path` (if it exists), keeps its complete lines (the first of any
/// episode logged twice), checks its header against `cfg` and rewrites it with only those
/// lines (a line cut off by a stop is dropped); returns the episodes it holds and the log,
/// locked and open for appending.
fn open_log(path: &Path, cfg: &EvalConfig) -> Result<(Vec<EpisodeResult>, EpisodeLog)> {
    let header = LogHeader {
        format: LOG_FORMAT.into(),
        policy: cfg.policy.clone(),
        size: cfg.size,
        identity: cfg.identity.clone(),
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let lock =
        crate::dataset::hold_lock(&path.with_extension("jsonl.lock"), path, "evaluation is writing this episode log")?;
    let mut done: Vec<EpisodeResult> = vec![];
    if path.exists() {
        let bytes = fs::read(path).with_context(|| format!("reading the episode log {}", path.display()))?;
        // only newline-terminated lines were written whole; the header is never cut (the
        // log is created by a rename), so a file without a newline is not an episode log
        let Some(end) = bytes.iter().rposition(|&b| b == b'\n') else {
            if bytes.is_empty() {
                return open_fresh(path, header, vec![], lock);
            }
            bail!("{}: not an episode log (no complete line); use another --log file", path.display());
        };
        let text = std::str::from_utf8(&bytes[..end])
            .with_context(|| format!("{}: not UTF-8 text, so not an episode log", path.display()))?;
        let mut lines = text.lines();
        if let Some(first) = lines.next() {
            let h: LogHeader = serde_json::from_str(first)
                .with_context(|| format!("{}: the first line is not an episode-log header", path.display()))?;
            if h != header {
                bail!(
                    "{}: the log is of policy {:?} at size {} with {:?}, this evaluation is {:?} at size {} with {:?}: use another --log file",
                    path.display(),
                    h.policy,
                    h.size,
                    h.identity,
                    header.policy,
                    header.size,
                    header.identity
                );
            }
        }
        for (i, l) in lines.enumerate() {
            let e: EpisodeResult = serde_json::from_str(l)
                .with_context(|| format!("{}: line {} is not an episode result", path.display(), i + 2))?;
            if !done.iter().any(|d| episode_key(d) == episode_key(&e)) {
                done.push(e);
            }
        }
    }
    open_fresh(path, header, done, lock)
}

/// Writes `header` and `done` to `path` through a temporary file (a stop meanwhile loses
/// nothing) and opens it for appending.
fn open_fresh(
    path: &Path,
    header: LogHeader,
    done: Vec<EpisodeResult>,
    lock: File,
) -> Result<(Vec<EpisodeResult>, EpisodeLog)> {
    let tmp = path.with_extension("jsonl.tmp");
    {
        let mut w = BufWriter::new(File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?);
        writeln!(w, "{}", serde_json::to_string(&header)?)?;
        for e in &done {
            writeln!(w, "{}", serde_json::to_string(e)?)?;
        }
        w.flush().with_context(|| format!("writing {}", tmp.display()))?;
    }
    fs::rename(&tmp, path).with_context(|| format!("replacing {}", path.display()))?;
    let f = fs::OpenOptions::new().append(true).open(path).with_context(|| format!("opening {}", path.display()))?;
    Ok((done, EpisodeLog { writer: Mutex::new(BufWriter::new(f)), _lock: lock }))
}

fn one<P: Policy>(task: Task, camera: &'static str, seed: u64, size: usize, policy: Result<P>) -> EpisodeResult {
    let mut stats = None;
    let outcome = (|| {
        let mut policy = policy?;
        let rec = if policy.needs_frames() {
            let env = Env::new(task, seed)?;
            let mut r = Renderer::new(env.model(), size, size)?;
            play(task, seed, &mut policy, Some(View { renderer: &mut r, camera, record_every: None }))
        } else {
            play(task, seed, &mut policy, None)
        };
        stats = policy.stats();
        rec
    })();
    let (status, reason, steps) = match outcome {
        Ok(rec) => match rec.status {
            Status::Success => ("success", None, rec.steps),
            Status::Timeout => ("timeout", None, rec.steps),
            Status::Failed(r) => ("failed", Some(r), rec.steps),
            Status::Running => ("failed", Some("episode did not end".into()), rec.steps),
        },
        Err(e) => ("failed", Some(format!("{e:#}")), 0),
    };
    let stats = stats.unwrap_or_default();
    EpisodeResult {
        task: task.name().into(),
        camera: camera.into(),
        seed,
        success: status == "success",
        status: status.into(),
        reason,
        steps,
        system2_calls: stats.system2_ms.len(),
        system2_ms: median(&stats.system2_ms),
        system1_ms: median(&stats.system1_ms),
        faults: stats.faults.len(),
        first_fault: stats.faults.first().map(|(step, r)| format!("step {step}: {r}")),
    }
}

/// Runs every episode of `cfg` with a fresh policy from `make_policy(task, camera, seed)` and
/// aggregates. A policy that cannot be made fails its episode with the reason.
pub fn evaluate<P, F>(cfg: &EvalConfig, make_policy: F) -> Result<Report>
where
    P: Policy,
    F: Fn(Task, &'static str, u64) -> Result<P> + Sync,
{
    init_mujoco();
    let (mut done, log) = match &cfg.log {
        Some(p) => {
            let (d, l) = open_log(p, cfg)?;
            (d, Some(l))
        }
        None => (vec![], None),
    };
    // a logged episode outside this selection stays in the log but not in this report
    done.retain(|e| {
        cfg.tasks.iter().any(|t| t.name() == e.task)
            && cfg.cameras.contains(&e.camera.as_str())
            && cfg.seeds.contains(&e.seed)
    });
    // seed by seed, handed out in this order (par_bridge), so a stopped run's log holds whole
    // seeds of every task and camera, not the first tasks alone
    let mut jobs = vec![];
    for &s in &cfg.seeds {
        for &t in &cfg.tasks {
            for &c in &cfg.cameras {
                if !done.iter().any(|e| episode_key(e) == (t.name(), c, s)) {
                    jobs.push((t, c, s));
                }
            }
        }
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(cfg.threads.unwrap_or(0))
        .build()
        .context("starting worker threads")?;
    let counter = std::sync::atomic::AtomicUsize::new(done.len());
    let total = jobs.len() + done.len();
    // a bar redrawn in place on a terminal; in a log file a line at every tenth of the run
    let terminal = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let tick = || {
        let n = counter.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        if !cfg.progress {
            return;
        }
        if terminal {
            let bar = "#".repeat(30 * n / total.max(1));
            eprint!("\r[{bar:<30}] {n}/{total} episodes");
            if n == total {
                eprintln!();
            }
        } else if n == total || (n * 10 / total.max(1)) != ((n - 1) * 10 / total.max(1)) {
            eprintln!("{n}/{total} episodes");
        }
    };
    // set when the log cannot be written: the episodes not started yet are not played
    let log_broken = std::sync::atomic::AtomicBool::new(false);
    let new: Vec<Result<EpisodeResult>> = pool.install(|| {
        jobs.iter()
            .par_bridge()
            .map(|&(t, c, s)| {
                if log_broken.load(std::sync::atomic::Ordering::Relaxed) {
                    bail!("not played: the episode log could not be written");
                }
                let r = one(t, c, s, cfg.size, make_policy(t, c, s));
                if let (Some(l), false) = (&log, r.status == "failed") {
                    let written = (|| -> Result<()> {
                        let mut w = l.writer.lock().map_err(|_| anyhow::anyhow!("episode log poisoned"))?;
                        writeln!(w, "{}", serde_json::to_string(&r)?)?;
                        w.flush()?;
                        Ok(())
                    })();
                    if let Err(e) = written {
                        log_broken.store(true, std::sync::atomic::Ordering::Relaxed);
                        return Err(e.context("writing the episode log"));
                    }
                }
                tick();
                Ok(r)
            })
            .collect()
    });
    let mut episodes = done;
    let mut errors = vec![];
    for r in new {
        match r {
            Ok(e) => episodes.push(e),
            Err(e) => errors.push(e),
        }
    }
    // the log's own write error, not the "not played" of the episodes after it
    if let Some(i) = errors.iter().position(|e| format!("{e:#}").contains("writing the episode log")) {
        return Err(errors.swap_remove(i));
    }
    if let Some(e) = errors.pop() {
        return Err(e);
    }
    let order = |e: &EpisodeResult| {
        let t = ALL_TASKS.iter().position(|t| t.name() == e.task).unwrap_or(usize::MAX);
        let c = CAMERAS.iter().position(|c| *c == e.camera).unwrap_or(usize::MAX);
        (t, c, e.seed)
    };
    episodes.sort_by_key(order);
    let mut cells = vec![];
    let mut per_task = vec![];
    for &t in &cfg.tasks {
        for &c in &cfg.cameras {
            let eps: Vec<_> = episodes.iter().filter(|e| e.task == t.name() && e.camera == c).collect();
            cells.push(cell(t.name(), c, &eps));
        }
        let eps: Vec<_> = episodes.iter().filter(|e| e.task == t.name()).collect();
        per_task.push(cell(t.name(), "all", &eps));
    }
    let all: Vec<_> = episodes.iter().collect();
    Ok(Report {
        format: EVAL_FORMAT.into(),
        policy: cfg.policy.clone(),
        tasks: cfg.tasks.iter().map(|t| t.name().to_owned()).collect(),
        cameras: cfg.cameras.iter().map(|c| (*c).to_owned()).collect(),
        seeds: cfg.seeds.clone(),
        size: cfg.size,
        cells,
        per_task,
        overall: cell("all", "all", &all),
        episodes,
    })
}

impl Report {
    /// The report as pretty JSON.
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(self)?)
    }

    /// A Markdown table: one row per task, success rate per camera, then the task's mean
    /// steps, and an overall row.
    pub fn markdown(&self) -> String {
        let lat = self.overall.system1_ms.is_some();
        let mut s = format!("| task | {} | all | mean steps |", self.cameras.join(" | "));
        s += if lat { " System 2 ms | System 1 ms |\n" } else { "\n" };
        s += &format!("|---|{}---|---|{}\n", "---|".repeat(self.cameras.len()), if lat { "---|---|" } else { "" });
        let pct = |c: &Cell| format!("{:.0}% ({}/{})", 100.0 * c.success_rate, c.successes, c.episodes);
        let ms =
            |v: Option<f64>| v.map_or("–".to_owned(), |m| if m < 1.0 { format!("{m:.3}") } else { format!("{m:.1}") });
        let tail =
            |c: &Cell| if lat { format!(" {} | {} |", ms(c.system2_ms), ms(c.system1_ms)) } else { String::new() };
        for t in &self.per_task {
            let row: Vec<String> = self.cells.iter().filter(|c| c.task == t.task).map(pct).collect();
            s += &format!("| {} | {} | {} | {:.1} |{}\n", t.task, row.join(" | "), pct(t), t.mean_steps, tail(t));
        }
        let cams: Vec<String> = self
            .cameras
            .iter()
            .map(|cam| pct(&cell("all", cam, &self.episodes.iter().filter(|e| &e.camera == cam).collect::<Vec<_>>())))
            .collect();
        s += &format!(
            "| **all** | {} | {} | {:.1} |{}\n",
            cams.join(" | "),
            pct(&self.overall),
            self.overall.mean_steps,
            tail(&self.overall)
        );
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seed_lists_parse() {
        assert_eq!(parse_seeds("0..3").unwrap(), vec![0, 1, 2]);
        assert_eq!(parse_seeds("2..=3").unwrap(), vec![2, 3]);
        assert_eq!(parse_seeds("7").unwrap(), vec![7]);
        assert_eq!(parse_seeds("1, 5,9").unwrap(), vec![1, 5, 9]);
        assert!(parse_seeds("3..1").is_err());
        assert!(parse_seeds("x").is_err());
    }
}
