//! `host eval-forecast`: how good a System-2 model's forecasts are *for LTM-H*, offline, so
//! checkpoints can be compared without closed-loop episodes.
//!
//! Over a dataset of recorded episodes (`host sim record`, `host/sim/DATASET.md`), at every
//! frame of the controller's cadence (t = 0, k, 2k, … frames, while frame t + k lies k control
//! steps later), System 2 forecasts from frame t, the recorded previous motion y(t, t−k)
//! (zero motion at t = 0, as for the controller's first forecast; later ones exact, as with
//! `--prev-flow gt`) and the episode's instruction, through the same forecaster, sampler and
//! noise numbering as the controller. LTM-H then plans twice from the same start (depth,
//! segmentation and end effector of frame t): once with the forecast, once with the recorded
//! exact motion y(t, t+k) (the oracle). Per state: the angle and length ratio between the two
//! subgoal displacements (subgoal − ee), whether the grip commands and the subgoal sources
//! agree, and the end-point error over the pixels whose true motion exceeds 0.5 px. States
//! whose oracle subgoal is under 1 mm from the hand count for grip, source and EPE only; a
//! forecast plan that holds the hand (zero displacement) counts as 90°.
//!
//! LTM-H keeps one thing between plans, its last grip command: both plans of a state start
//! from the grip the oracle's plans of the episode's earlier states left (a fresh mapper
//! replays them). The scene (camera, body ids) is rebuilt with `ltm_sim::Env` for the
//! episode's task and seed and configured by `ltm_sim::ltm_h::for_env`, as the sim policy
//! does; it is checked against `meta.json`. Motion fields stay encoded f16, as the controller
//! stores them, so `--model oracle` gives angle 0, full agreement and EPE 0 exactly.
//!
//! Output: a Markdown table (overall and per task) on stdout, `--json` the same with every
//! state (`format` `ltm-eval-forecast/1`). Episodes run in parallel; the numbers do not
//! depend on `--threads`.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use half::f16;
use ltm_core::control::{ActionMapper, ForecastInput, Forecaster, Observation};
use ltm_core::ltm_h::{LtmH, Plan};
use ltm_core::motion;
use ltm_models::text::TEXT_LEN;
use ltm_sim::dataset::{DATASET_FORMAT, DatasetIndex, EpisodeMeta};
use ltm_sim::ltm_h::{GRIPPER_BODIES, STATIC_BODIES, for_env};
use ltm_sim::render::{camera_id, camera_of};
use ltm_sim::{ALL_TASKS, Camera, Env, Task, npy};
use serde::Serialize;

use crate::policy::{
    AnyForecaster, Factory, LtmArgs, ModelArgs, OracleShadow, PrevMotionSource, System2Choice, Variant,
};

/// Format tag of the JSON report.
pub const REPORT_FORMAT: &str = "ltm-eval-forecast/1";
/// A state whose oracle subgoal is nearer the hand than this (m) has no direction: it counts
/// for grip, source and EPE, not for the angle and length ratio.
pub const MIN_ORACLE_MOVE_M: f64 = 1e-3;
/// A pixel moves when its true motion is longer than this (pixels).
pub const MOVING_PX: f32 = 0.5;
/// The angle (degrees) of a forecast plan that holds the hand while the oracle's moves it.
pub const HOLD_ANGLE_DEG: f64 = 90.0;

/// Arguments of `host eval-forecast`.
#[derive(clap::Args, Debug, Clone)]
pub struct Args {
    /// Dataset root written by `host sim record` (holds `dataset.json`).
    #[arg(long)]
    pub data: PathBuf,
    /// System-2 model and schedule (`oracle`: the recorded motion itself, angle 0, a check
    /// of the pipeline).
    #[command(flatten)]
    pub model: ModelArgs,
    /// Added to every noise seed: forecast n of an episode of seed s uses s·1000 + n + this
    /// (at 0, the closed loop's numbering).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Write the report, with every state, as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// One state: a forecast and the two LTM-H plans of it.
#[derive(Debug, Clone, Serialize)]
pub struct StateRow {
    /// Task.
    pub task: String,
    /// Camera.
    pub camera: String,
    /// Episode seed.
    pub seed: u64,
    /// Frame index t.
    pub frame: usize,
    /// Control step of frame t.
    pub step: usize,
    /// Why there is no forecast plan (System 2 or LTM-H failed on the forecast); the state
    /// then counts for nothing but `faults`.
    pub fault: Option<String>,
    /// Subgoal source of the oracle's plan (`Gripper`, `Object`, `Hold`).
    pub oracle_source: String,
    /// Subgoal source of the forecast's plan.
    pub forecast_source: Option<String>,
    /// Grip of the oracle's plan (+1 close, −1 open).
    pub oracle_grip: f32,
    /// Grip of the forecast's plan.
    pub forecast_grip: Option<f32>,
    /// The finger gap of the oracle's plan, now and at the end of the motion (m), when both
    /// fingers were seen and fitted ([`ltm_core::ltm_h::FingerGap`]).
    pub oracle_gap_m: Option<[f32; 2]>,
    /// The same for the forecast's plan.
    pub forecast_gap_m: Option<[f32; 2]>,
    /// The graspable object nearest the hand in the oracle's plan: its distance from the end
    /// effector and how far the hand moves from it over the motion (hand translation − the
    /// object's centroid displacement, world x, y, z; m), when both were fitted
    /// ([`ltm_core::ltm_h::Held`]).
    pub oracle_held_m: Option<[f32; 4]>,
    /// The same for the forecast's plan.
    pub forecast_held_m: Option<[f32; 4]>,
    /// |oracle subgoal − ee| (m).
    pub oracle_move_m: f64,
    /// |forecast subgoal − ee| (m).
    pub forecast_move_m: Option<f64>,
    /// Angle between the two subgoal displacements (degrees); `None` when the oracle's is
    /// under [`MIN_ORACLE_MOVE_M`].
    pub angle_deg: Option<f64>,
    /// |forecast displacement| / |oracle displacement|, same condition.
    pub length_ratio: Option<f64>,
    /// The grips are the same.
    pub grip_agree: Option<bool>,
    /// The subgoal sources are the same.
    pub source_agree: Option<bool>,
    /// Pixels whose true motion exceeds [`MOVING_PX`].
    pub moving_px: usize,
    /// Mean end-point error over those pixels (pixels); `None` when none moves.
    pub epe_moving_px: Option<f64>,
    /// Time of the U-Net forecast (ms), when one ran.
    pub system2_ms: Option<f64>,
}

/// The numbers of a set of states (one task, or all).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Task, or `all`.
    pub task: String,
    /// Episodes.
    pub episodes: usize,
    /// States (forecasts).
    pub states: usize,
    /// States without a forecast plan.
    pub faults: usize,
    /// States with an oracle displacement of at least [`MIN_ORACLE_MOVE_M`] (the angle and
    /// ratio are over these).
    pub angle_states: usize,
    /// Median angle (degrees).
    pub median_angle_deg: Option<f64>,
    /// Mean angle (degrees).
    pub mean_angle_deg: Option<f64>,
    /// Median length ratio.
    pub median_length_ratio: Option<f64>,
    /// Fraction of states (with a forecast plan) whose grips agree.
    pub grip_agreement: Option<f64>,
    /// Fraction of states (with a forecast plan) whose subgoal sources agree.
    pub source_agreement: Option<f64>,
    /// Moving pixels over all states with a forecast.
    pub moving_px: usize,
    /// Mean end-point error over all those pixels (pixels).
    pub epe_moving_px: Option<f64>,
    /// Mean U-Net forecast time (ms).
    pub mean_system2_ms: Option<f64>,
}

/// The report `--json` writes.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    /// [`REPORT_FORMAT`].
    pub format: String,
    /// The dataset root.
    pub data: String,
    /// `--model`.
    pub model: String,
    /// The models and settings in use (as `host eval` prints them).
    pub system2: String,
    /// `--seed`.
    pub seed: u64,
    /// Image side.
    pub size: usize,
    /// k of the dataset's motion (control steps).
    pub k_steps: usize,
    /// Every state.
    pub overall: Summary,
    /// One per task, in the suite's order.
    pub per_task: Vec<Summary>,
    /// Every state, in the dataset index's episode order.
    pub states: Vec<StateRow>,
}

/// One recorded episode: what System 2 and LTM-H read.
struct Episode {
    meta: EpisodeMeta,
    rgb: Vec<u8>,
    depth: Vec<f32>,
    seg: Vec<i32>,
    flow: Vec<f32>,
    flow_prev: Vec<f32>,
    ee: Vec<f32>,
}

fn read_npy<T: npy::Dtype>(dir: &Path, name: &str, want: &[usize]) -> Result<Vec<T>> {
    let a = npy::read::<T>(dir.join(name))?;
    if a.shape != want {
        bail!("{}: shape {:?}, expected {want:?} (from meta.json)", dir.join(name).display(), a.shape);
    }
    Ok(a.data)
}

impl Episode {
    fn read(dir: &Path, size: usize) -> Result<Episode> {
        let p = dir.join("meta.json");
        let bytes = std::fs::read(&p).with_context(|| format!("reading {}", p.display()))?;
        let meta: EpisodeMeta = serde_json::from_slice(&bytes).with_context(|| format!("parsing {}", p.display()))?;
        let (t, h, w) = (meta.num_frames, meta.height, meta.width);
        if w != size || h != size {
            bail!("{}: {w}x{h} frames in a {size} px dataset", p.display());
        }
        if meta.frame_steps.len() != t || meta.k_frames == 0 || meta.k_frames * meta.frame_stride != meta.k_steps {
            bail!(
                "{}: inconsistent timing ({} frame steps for {t} frames, k {} frames × stride {} ≠ {} steps)",
                p.display(),
                meta.frame_steps.len(),
                meta.k_frames,
                meta.frame_stride,
                meta.k_steps
            );
        }
        if (meta.motion_range - ltm_core::config::MOTION_RANGE).abs() > 1e-6 {
            bail!(
                "{}: motion range {}, the core's is {}",
                p.display(),
                meta.motion_range,
                ltm_core::config::MOTION_RANGE
            );
        }
        Ok(Episode {
            rgb: read_npy(dir, "rgb.npy", &[t, h, w, 3])?,
            depth: read_npy(dir, "depth.npy", &[t, h, w])?,
            seg: read_npy(dir, "seg.npy", &[t, h, w])?,
            flow: read_npy(dir, "flow.npy", &[t, 2, h, w])?,
            flow_prev: read_npy(dir, "flow_prev.npy", &[t, 2, h, w])?,
            ee: read_npy(dir, "ee.npy", &[t, 3])?,
            meta,
        })
    }

    fn pixels(&self) -> usize {
        self.meta.width * self.meta.height
    }

    /// Frames of the controller's cadence whose target lies a whole k ahead.
    fn states(&self) -> Vec<usize> {
        let (m, k) = (&self.meta, self.meta.k_frames);
        (0..m.num_frames)
            .step_by(k)
            .take_while(|&t| {
                t + k < m.num_frames && m.frame_steps[t + k].checked_sub(m.frame_steps[t]) == Some(m.k_steps)
            })
            .collect()
    }

    fn observation(&self, t: usize) -> Observation<'_> {
        let n = self.pixels();
        Observation {
            rgb: &self.rgb[3 * n * t..3 * n * (t + 1)],
            depth: Some(&self.depth[n * t..n * (t + 1)]),
            seg: Some(&self.seg[n * t..n * (t + 1)]),
            ee: [self.ee[3 * t], self.ee[3 * t + 1], self.ee[3 * t + 2]],
        }
    }

    /// Frame t's field of `all` (`flow` or `flow_prev`) as the controller stores motion.
    fn field(&self, all: &[f32], t: usize) -> Vec<f16> {
        let n = 2 * self.pixels();
        all[n * t..n * (t + 1)].iter().map(|&v| f16::from_f32(v)).collect()
    }
}

/// The simulator's scene of the episode and LTM-H configured for it as the sim policy does,
/// after checking that the recording's camera and body ids are this scene's.
fn scene(ep: &Episode) -> Result<(Env, Camera)> {
    let m = &ep.meta;
    let task = Task::from_name(&m.task)?;
    let env = Env::new(task, m.seed)?;
    let cam = camera_of(env.data(), camera_id(env.model(), &m.camera)?, m.width, m.height)?;
    let c = &m.camera_params;
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * (1.0 + a.abs());
    let same = close(c.fx, cam.fx)
        && close(c.fy, cam.fy)
        && close(c.cx, cam.cx)
        && close(c.cy, cam.cy)
        && c.pos.iter().zip(cam.pos).all(|(&a, b)| close(a, b))
        && c.rot_world_from_cam.iter().flatten().zip(cam.rot).all(|(&a, b)| close(a, b));
    if !same {
        bail!(
            "meta.json's camera {} is not the one ltm_sim builds for {} seed {} (recorded by another simulator version?)",
            m.camera,
            m.task,
            m.seed
        );
    }
    for name in GRIPPER_BODIES.iter().chain(&STATIC_BODIES) {
        let id = env.body_id(name)?;
        if m.body_names.get(id).map(String::as_str) != Some(*name) {
            bail!(
                "meta.json's body {id} is {:?}, ltm_sim's scene of {} seed {} has {name:?} there",
                m.body_names.get(id),
                m.task,
                m.seed
            );
        }
    }
    Ok((env, cam))
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f64; 3] {
    core::array::from_fn(|i| f64::from(a[i]) - f64::from(b[i]))
}

fn norm(a: [f64; 3]) -> f64 {
    a.iter().map(|v| v * v).sum::<f64>().sqrt()
}

/// Angle between `a` and `b` (degrees), exactly 0 for identical vectors.
fn angle_deg(a: [f64; 3], b: [f64; 3]) -> f64 {
    let cross = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let dot: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    norm(cross).atan2(dot).to_degrees()
}

/// Moving pixels of `truth` and the summed end-point error of `forecast` over them (pixels).
fn moving_epe(truth: &[f16], forecast: &[f16], w: usize, h: usize) -> (usize, f64) {
    let n = w * h;
    let (mut count, mut sum) = (0, 0.0f64);
    for p in 0..n {
        let (tx, ty) = (motion::decode(truth[p].to_f32(), w), motion::decode(truth[n + p].to_f32(), h));
        if tx.hypot(ty) > MOVING_PX {
            let (fx, fy) = (motion::decode(forecast[p].to_f32(), w), motion::decode(forecast[n + p].to_f32(), h));
            count += 1;
            sum += f64::from((fx - tx).hypot(fy - ty));
        }
    }
    (count, sum)
}

/// The states of one episode.
fn episode(ep: &Episode, factory: &Factory, sys2: &mut AnyForecaster, seed: u64) -> Result<Vec<StateRow>> {
    let m = &ep.meta;
    let (env, cam) = scene(ep)?;
    let mapper = || -> Result<LtmH> { for_env(&env, &cam) };
    let text = match &sys2.kind {
        System2Choice::Unet(_) => factory.text(&m.instruction)?,
        _ => [f16::ZERO; TEXT_LEN],
    };
    let states = ep.states();
    let mut oracle_h = mapper()?;
    let mut oracles: Vec<Vec<f16>> = Vec::with_capacity(states.len());
    let mut rows = Vec::with_capacity(states.len());
    for (n, &t) in states.iter().enumerate() {
        let obs = ep.observation(t);
        let oracle = ep.field(&ep.flow, t);
        oracle_h.plan(&oracle, &obs).with_context(|| format!("LTM-H on the recorded motion of frame {t}"))?;
        let po = *oracle_h.last_plan().context("LTM-H made no plan")?;

        if let System2Choice::Oracle(_, f) = &mut sys2.kind {
            f.clone_from(&oracle);
        }
        let prev = (t > 0).then(|| ep.field(&ep.flow_prev, t));
        let noise = seed.wrapping_add(m.seed.wrapping_mul(1000)).wrapping_add(n as u64);
        let mut forecast = vec![f16::ZERO; oracle.len()];
        let made = sys2.forecast(
            &ForecastInput { frame: obs.rgb, prev: prev.as_deref(), text: &text, seed: noise },
            &mut forecast,
        );
        let system2_ms = sys2.take_ms();
        let planned: std::result::Result<Plan, String> = match made {
            Err(e) => Err(format!("System 2: {e} {}", sys2.last_error()).trim().to_owned()),
            Ok(_) => {
                // the same grip state as the oracle's mapper before this state
                let mut h = mapper()?;
                for (o, &t0) in oracles.iter().zip(&states) {
                    h.plan(o, &ep.observation(t0)).with_context(|| format!("replaying LTM-H at frame {t0}"))?;
                }
                match h.plan(&forecast, &obs) {
                    Ok(()) => h.last_plan().copied().ok_or_else(|| "LTM-H made no plan".to_owned()),
                    Err(e) => Err(format!("LTM-H: {e}")),
                }
            }
        };
        oracles.push(oracle);
        let oracle = oracles.last().context("oracle field")?;
        let d_o = sub(po.subgoal.to_array(), obs.ee);
        let mut row = StateRow {
            task: m.task.clone(),
            camera: m.camera.clone(),
            seed: m.seed,
            frame: t,
            step: m.frame_steps[t],
            fault: None,
            oracle_source: format!("{:?}", po.source),
            forecast_source: None,
            oracle_grip: po.grip,
            forecast_grip: None,
            oracle_gap_m: po.finger_gap.map(|g| [g.now, g.then]),
            forecast_gap_m: None,
            oracle_held_m: held_m(&po),
            forecast_held_m: None,
            oracle_move_m: norm(d_o),
            forecast_move_m: None,
            angle_deg: None,
            length_ratio: None,
            grip_agree: None,
            source_agree: None,
            moving_px: 0,
            epe_moving_px: None,
            system2_ms,
        };
        match planned {
            Err(e) => row.fault = Some(e),
            Ok(pf) => {
                let d_f = sub(pf.subgoal.to_array(), obs.ee);
                let (len_o, len_f) = (norm(d_o), norm(d_f));
                if len_o >= MIN_ORACLE_MOVE_M {
                    row.angle_deg = Some(if len_f > 0.0 { angle_deg(d_f, d_o) } else { HOLD_ANGLE_DEG });
                    row.length_ratio = Some(len_f / len_o);
                }
                let (count, sum) = moving_epe(oracle, &forecast, m.width, m.height);
                row.forecast_source = Some(format!("{:?}", pf.source));
                row.forecast_grip = Some(pf.grip);
                row.forecast_gap_m = pf.finger_gap.map(|g| [g.now, g.then]);
                row.forecast_held_m = held_m(&pf);
                row.forecast_move_m = Some(len_f);
                row.grip_agree = Some(pf.grip == po.grip);
                row.source_agree = Some(pf.source == po.source);
                row.moving_px = count;
                row.epe_moving_px = (count > 0).then(|| sum / count as f64);
            }
        }
        rows.push(row);
    }
    Ok(rows)
}

/// [distance, hand − object displacement] of a plan's nearest graspable object.
fn held_m(p: &Plan) -> Option<[f32; 4]> {
    let (h, g) = (p.held?, p.gripper?);
    let leave = g.translation - h.displacement;
    Some([h.ee_distance_m, leave.x, leave.y, leave.z])
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let h = v.len() / 2;
    Some(if v.len().is_multiple_of(2) { 0.5 * (v[h - 1] + v[h]) } else { v[h] })
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

fn share(v: impl Iterator<Item = bool>) -> Option<f64> {
    let (mut yes, mut all) = (0usize, 0usize);
    for b in v {
        yes += usize::from(b);
        all += 1;
    }
    (all > 0).then(|| yes as f64 / all as f64)
}

/// The numbers of `rows` (`episodes` of them).
pub fn summarise(task: &str, episodes: usize, rows: &[&StateRow]) -> Summary {
    let angles: Vec<f64> = rows.iter().filter_map(|r| r.angle_deg).collect();
    let ms: Vec<f64> = rows.iter().filter_map(|r| r.system2_ms).collect();
    let moving_px = rows.iter().map(|r| r.moving_px).sum::<usize>();
    let epe_sum: f64 = rows.iter().filter_map(|r| r.epe_moving_px.map(|e| e * r.moving_px as f64)).sum();
    Summary {
        task: task.to_owned(),
        episodes,
        states: rows.len(),
        faults: rows.iter().filter(|r| r.fault.is_some()).count(),
        angle_states: angles.len(),
        median_angle_deg: median(angles.clone()),
        mean_angle_deg: mean(&angles),
        median_length_ratio: median(rows.iter().filter_map(|r| r.length_ratio).collect()),
        grip_agreement: share(rows.iter().filter_map(|r| r.grip_agree)),
        source_agreement: share(rows.iter().filter_map(|r| r.source_agree)),
        moving_px,
        epe_moving_px: (moving_px > 0).then(|| epe_sum / moving_px as f64),
        mean_system2_ms: mean(&ms),
    }
}

fn read_index(root: &Path) -> Result<DatasetIndex> {
    let p = root.join("dataset.json");
    let bytes = std::fs::read(&p).with_context(|| format!("reading the dataset index {}", p.display()))?;
    let index: DatasetIndex = serde_json::from_slice(&bytes).with_context(|| format!("parsing {}", p.display()))?;
    if index.format != DATASET_FORMAT {
        bail!("{}: format {:?}, this host reads {DATASET_FORMAT:?}", p.display(), index.format);
    }
    if index.episodes.is_empty() {
        bail!("{}: no episodes", p.display());
    }
    Ok(index)
}

/// Runs the evaluation (`progress`: a line on stderr at every tenth of the episodes).
pub fn evaluate(a: &Args, progress: bool) -> Result<Report> {
    let index = read_index(&a.data)?;
    let ltm = LtmArgs { model: a.model.clone(), prev_flow: PrevMotionSource::Gt, k: index.k_steps, model_threads: 1 };
    let factory = Factory::new(Variant::LtmH, &ltm, index.size)?;
    if factory.oracle() == Some(OracleShadow::Teacher) {
        bail!(
            "--model {}: eval-forecast's oracle is the recorded motion of the expert's own episodes; use --model oracle",
            a.model.model
        );
    }
    let system2 = factory.describe();
    if progress {
        eprintln!("eval-forecast: {} episodes of {}; {system2}", index.episodes.len(), a.data.display());
    }
    if index.k_steps != ltm_core::config::FORECAST_STEPS {
        eprintln!(
            "eval-forecast: warning: the dataset's k is {} steps, a forecast spans {}",
            index.k_steps,
            ltm_core::config::FORECAST_STEPS
        );
    }
    let total = index.episodes.len();
    let threads =
        a.threads.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get())).clamp(1, total);
    let (next, done, stop) = (AtomicUsize::new(0), AtomicUsize::new(0), AtomicBool::new(false));
    let start = Instant::now();
    let work = || -> Result<Vec<(usize, Vec<StateRow>)>> {
        let mut sys2 = factory.forecaster()?;
        let mut out = vec![];
        while !stop.load(Ordering::Relaxed) {
            let i = next.fetch_add(1, Ordering::Relaxed);
            let Some(e) = index.episodes.get(i) else { break };
            let rows = Episode::read(&a.data.join(&e.path), index.size)
                .and_then(|ep| episode(&ep, &factory, &mut sys2, a.seed))
                .with_context(|| format!("episode {}", a.data.join(&e.path).display()));
            match rows {
                Ok(r) => out.push((i, r)),
                Err(err) => {
                    stop.store(true, Ordering::Relaxed);
                    return Err(err);
                }
            }
            let d = done.fetch_add(1, Ordering::Relaxed) + 1;
            if progress && (d * 10 / total != (d - 1) * 10 / total) {
                eprintln!("eval-forecast: {d}/{total} episodes ({:.0} s)", start.elapsed().as_secs_f64());
            }
        }
        Ok(out)
    };
    let mut per_episode: Vec<(usize, Vec<StateRow>)> = std::thread::scope(|s| {
        let handles: Vec<_> = (0..threads).map(|_| s.spawn(work)).collect();
        let mut all = vec![];
        for h in handles {
            all.extend(h.join().map_err(|_| anyhow::anyhow!("an eval-forecast worker panicked"))??);
        }
        Ok::<_, anyhow::Error>(all)
    })?;
    per_episode.sort_by_key(|(i, _)| *i);
    let states: Vec<StateRow> = per_episode.into_iter().flat_map(|(_, r)| r).collect();

    let all: Vec<&StateRow> = states.iter().collect();
    let overall = summarise("all", total, &all);
    let per_task = ALL_TASKS
        .iter()
        .filter_map(|t| {
            let rows: Vec<&StateRow> = states.iter().filter(|r| r.task == t.name()).collect();
            let eps = index.episodes.iter().filter(|e| e.task == t.name()).count();
            (eps > 0).then(|| summarise(t.name(), eps, &rows))
        })
        .collect();
    Ok(Report {
        format: REPORT_FORMAT.into(),
        data: a.data.display().to_string(),
        model: a.model.model.clone(),
        system2,
        seed: a.seed,
        size: index.size,
        k_steps: index.k_steps,
        overall,
        per_task,
        states,
    })
}

impl Report {
    /// The Markdown table: one row per task, then all.
    pub fn markdown(&self) -> String {
        let f = |v: Option<f64>, digits: usize| v.map_or("—".to_owned(), |v| format!("{v:.digits$}"));
        let pct = |v: Option<f64>| v.map_or("—".to_owned(), |v| format!("{:.1} %", 100.0 * v));
        let mut s = String::from(
            "| task | episodes | states | angle states | median angle ° | mean angle ° | median length ratio | grip agree | source agree | moving EPE px |\n\
             |---|---|---|---|---|---|---|---|---|---|\n",
        );
        for r in self.per_task.iter().chain([&self.overall]) {
            let name = if r.task == "all" { "**all**".to_owned() } else { r.task.clone() };
            s += &format!(
                "| {name} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                r.episodes,
                r.states,
                r.angle_states,
                f(r.median_angle_deg, 1),
                f(r.mean_angle_deg, 1),
                f(r.median_length_ratio, 2),
                pct(r.grip_agreement),
                pct(r.source_agreement),
                f(r.epe_moving_px, 3),
            );
        }
        let o = &self.overall;
        s += &format!(
            "\nAngle and length ratio: the forecast's LTM-H subgoal displacement against the oracle's, over the \
             {} of {} states whose oracle subgoal is ≥ {} mm from the hand (the others count for grip, source and \
             EPE only; a forecast plan that holds the hand counts {HOLD_ANGLE_DEG}°). Moving EPE: pixels whose true \
             motion exceeds {MOVING_PX} px.",
            o.angle_states,
            o.states,
            MIN_ORACLE_MOVE_M * 1e3
        );
        if o.faults > 0 {
            s += &format!(" {} states had no forecast plan (System 2 or LTM-H failed; in the JSON).", o.faults);
        }
        s.push('\n');
        s
    }
}

/// Runs `host eval-forecast`.
pub fn run(a: Args) -> Result<()> {
    let start = Instant::now();
    let report = evaluate(&a, true)?;
    println!("{}", report.system2);
    print!("{}", report.markdown());
    let ms = report.overall.mean_system2_ms.map_or(String::new(), |m| format!(", System 2 {m:.0} ms a forecast"));
    println!(
        "\n{} states of {} episodes in {:.1} s{ms}",
        report.overall.states,
        report.overall.episodes,
        start.elapsed().as_secs_f64()
    );
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", p.display()))?;
        println!("report: {}", p.display());
    }
    Ok(())
}
