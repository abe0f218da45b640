//! The video–caption dataset `host sim record` writes (format: `host/sim/DATASET.md`).
//!
//! One directory per episode, `<root>/<task>/<camera>/<seed:05>/`, holding `.npy` arrays and
//! `meta.json`. An episode is written into `<root>/.tmp/` and renamed into place only when
//! every file is complete, so a directory with `meta.json` is always a whole episode; a rerun
//! skips those and redoes the rest (resumable). `<root>/dataset.json` indexes what is there.

use std::fs;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use ltm_core::config::MOTION_RANGE;
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::env::{CONTROL_DT, Status};
use crate::episode::Policy;
use crate::episode::{Recording, View, play};
use crate::expert::Expert;
use crate::gtflow::{Motion, pixel_motion};
use crate::npy;
use crate::relabel::{Labels, Relabel};
use crate::render::Renderer;
use crate::tasks::Task;

/// Format tag of `meta.json`.
pub const EPISODE_FORMAT: &str = "ltm-sim-episode/1";
/// Format tag of `dataset.json`.
pub const DATASET_FORMAT: &str = "ltm-sim-dataset/1";
/// Default control steps between frames.
pub const DEFAULT_FRAME_STRIDE: usize = 5;

/// Camera parameters as stored in `meta.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CameraParams {
    /// MuJoCo's vertical field of view (degrees).
    pub fovy_deg: f64,
    /// Focal length x (pixels).
    pub fx: f64,
    /// Focal length y (pixels).
    pub fy: f64,
    /// Principal point x (pixels; pixel centres at `col + 0.5`).
    pub cx: f64,
    /// Principal point y (pixels; pixel centres at `row + 0.5`).
    pub cy: f64,
    /// Camera position, world frame (m).
    pub pos: [f64; 3],
    /// World-from-camera rotation (MuJoCo camera axes: x right, y up, looking along −z), rows.
    pub rot_world_from_cam: [[f64; 3]; 3],
    /// Intrinsic matrix K (OpenCV), rows.
    pub k: [[f64; 3]; 3],
    /// World-to-camera transform in OpenCV axes (x right, y down, z forward), rows.
    pub world_to_cv: [[f64; 4]; 4],
}

impl From<&Camera> for CameraParams {
    fn from(c: &Camera) -> Self {
        let r = c.rot;
        let k = c.k();
        let m = c.world_to_cv();
        CameraParams {
            fovy_deg: c.fovy_deg,
            fx: c.fx,
            fy: c.fy,
            cx: c.cx,
            cy: c.cy,
            pos: c.pos,
            rot_world_from_cam: [[r[0], r[1], r[2]], [r[3], r[4], r[5]], [r[6], r[7], r[8]]],
            k: [[k[0], k[1], k[2]], [k[3], k[4], k[5]], [k[6], k[7], k[8]]],
            world_to_cv: core::array::from_fn(|i| [m[4 * i], m[4 * i + 1], m[4 * i + 2], m[4 * i + 3]]),
        }
    }
}

/// `meta.json` of one episode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpisodeMeta {
    /// [`EPISODE_FORMAT`].
    pub format: String,
    /// Task name.
    pub task: String,
    /// Camera name.
    pub camera: String,
    /// Seed.
    pub seed: u64,
    /// The episode's instruction (the caption).
    pub instruction: String,
    /// Every phrasing of the task's instruction.
    pub instructions: Vec<String>,
    /// Whether the task was solved.
    pub success: bool,
    /// `success`, `timeout` or `failed`.
    pub status: String,
    /// Why it failed, when it did.
    pub reason: Option<String>,
    /// Control steps taken.
    pub steps: usize,
    /// Seconds per control step.
    pub control_dt: f64,
    /// Control steps between frames.
    pub frame_stride: usize,
    /// k of the stored motion, in control steps.
    pub k_steps: usize,
    /// k of the stored motion, in frames (`k_steps / frame_stride`).
    pub k_frames: usize,
    /// Frames T.
    pub num_frames: usize,
    /// Control step of each frame (uniform stride, except a final frame at the last step).
    pub frame_steps: Vec<usize>,
    /// Image width.
    pub width: usize,
    /// Image height.
    pub height: usize,
    /// Camera intrinsics and extrinsics (fixed cameras: the same for every frame).
    pub camera_params: CameraParams,
    /// Body names; segmentation values and `body_pose.npy` index this list.
    pub body_names: Vec<String>,
    /// `ltm_core::config::MOTION_RANGE` the motion was encoded with.
    pub motion_range: f32,
    /// Hash of the final physics state (determinism check), hex.
    pub final_state_hash: String,
    /// `None`: the scripted expert acted and `flow.npy` is the recorded motion. Otherwise the
    /// policy that acted (e.g. `ltm-h student`), and `flow.npy` holds the *expert's* motion
    /// from each frame's state, `expert_actions.npy` its actions ([`crate::relabel`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub relabelled_from: Option<String>,
}

/// An episode read back from disk.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeFiles {
    /// `meta.json`.
    pub meta: EpisodeMeta,
    /// `[T, H, W, 3]`.
    pub rgb: npy::Array<u8>,
    /// `[T, H, W]`.
    pub depth: npy::Array<f32>,
    /// `[T, H, W]`.
    pub seg: npy::Array<i32>,
    /// `[T, 2, H, W]`, encoded y(t, t+k).
    pub flow: npy::Array<f32>,
    /// `[T, H, W]`.
    pub flow_visible: npy::Array<u8>,
    /// `[T, 2, H, W]`, encoded y(t, t−k).
    pub flow_prev: npy::Array<f32>,
    /// `[N, 4]`.
    pub actions: npy::Array<f32>,
    /// `[T, B, 7]`.
    pub body_pose: npy::Array<f32>,
    /// `[T, nq]`.
    pub qpos: npy::Array<f32>,
    /// `[T, 3]`.
    pub ee: npy::Array<f32>,
}

/// The motions y(t, t+k) and y(t, t−k) of every frame of a recording (targets clamped to
/// the episode).
pub fn motions(rec: &Recording, k_frames: usize) -> Result<(Vec<Motion>, Vec<Motion>)> {
    Ok((next_motions(rec, k_frames)?, prev_motions(rec, k_frames)?))
}

/// y(i, j) between two recorded frames.
fn frame_motion(rec: &Recording, i: usize, j: usize) -> Result<Motion> {
    let cam = rec.camera.as_ref().context("the recording has no camera")?;
    pixel_motion(cam, &rec.frames[i], &rec.poses[i], cam, &rec.frames[j], &rec.poses[j])
}

/// y(t, t+k) of every frame, clamped to the last frame.
fn next_motions(rec: &Recording, k_frames: usize) -> Result<Vec<Motion>> {
    let last = rec.frames.len().saturating_sub(1);
    (0..rec.frames.len()).map(|i| frame_motion(rec, i, (i + k_frames).min(last))).collect()
}

/// y(t, t−k) of every frame, clamped to the first frame.
fn prev_motions(rec: &Recording, k_frames: usize) -> Result<Vec<Motion>> {
    (0..rec.frames.len()).map(|i| frame_motion(rec, i, i.saturating_sub(k_frames))).collect()
}

fn status_parts(s: &Status) -> (&'static str, Option<String>) {
    match s {
        Status::Success => ("success", None),
        Status::Timeout => ("timeout", None),
        Status::Failed(r) => ("failed", Some(r.clone())),
        Status::Running => ("running", None),
    }
}

/// Writes a recording as an episode directory `dir` (which must not exist yet).
pub fn write_episode(dir: &Path, rec: &Recording, frame_stride: usize, k_steps: usize) -> Result<EpisodeMeta> {
    write_episode_labelled(dir, rec, frame_stride, k_steps, None)
}

/// The expert motion of every frame of a relabelled recording: the label taken at the frame's
/// step, or zero motion for a final frame the policy was not asked to act on.
fn labelled_targets(rec: &Recording, labels: &Labels) -> Result<Vec<Motion>> {
    let last = rec.frames.len().saturating_sub(1);
    (0..rec.frames.len())
        .map(|i| {
            let step = rec.frame_steps[i];
            match labels.targets.iter().find(|(s, _)| *s == step) {
                Some((_, m)) => Ok(m.clone()),
                None if i == last => frame_motion(rec, i, i),
                None => bail!("no expert label for the frame at step {step}"),
            }
        })
        .collect()
}

/// What the acting policy's System 1 saw at every recorded frame (`seen_flow.npy`,
/// `seen_rgb.npy`, `seen_j.npy`). The frame after the episode's last step was never acted on:
/// it gets the last seen motion, as many steps older as it is later.
fn write_seen(dir: &Path, rec: &Recording, l: &Labels, (w, h): (usize, usize)) -> Result<()> {
    let t = rec.frames.len();
    let (mut flow, mut rgb, mut js) = (Vec::with_capacity(t * 2 * h * w), Vec::with_capacity(t * h * w * 3), vec![]);
    let mut last: Option<(&crate::relabel::Seen, usize, usize)> = None;
    for (i, &step) in rec.frame_steps.iter().enumerate() {
        let (seen, j) = match l.seen.iter().find(|s| s.step == step) {
            Some(s) => (s, s.j),
            None => match last {
                Some((s, j, at)) if i + 1 == t => (s, j + step.saturating_sub(at)),
                _ => bail!("no seen motion for the frame at step {step}"),
            },
        };
        if seen.flow.len() != 2 * h * w || seen.rgb.len() != h * w * 3 {
            bail!(
                "seen motion at step {step} is {} values and {} bytes, not for {w}x{h}",
                seen.flow.len(),
                seen.rgb.len()
            );
        }
        flow.extend_from_slice(&seen.flow);
        rgb.extend_from_slice(&seen.rgb);
        js.push(i32::try_from(j).context("j does not fit an i32")?);
        last = Some((seen, j, step));
    }
    npy::write(dir.join("seen_flow.npy"), &[t, 2, h, w], &flow)?;
    npy::write(dir.join("seen_rgb.npy"), &[t, h, w, 3], &rgb)?;
    npy::write(dir.join("seen_j.npy"), &[t], &js)?;
    Ok(())
}

/// [`write_episode`] for a recording of another policy relabelled by the expert
/// ([`crate::relabel`]; `labels` with `acted` naming the policy), or of the expert itself (`None`).
pub fn write_episode_labelled(
    dir: &Path,
    rec: &Recording,
    frame_stride: usize,
    k_steps: usize,
    labels: Option<(&str, &Labels)>,
) -> Result<EpisodeMeta> {
    let cam = rec.camera.as_ref().context("the recording has no camera")?;
    let t = rec.frames.len();
    if t == 0 {
        bail!("the recording has no frames");
    }
    if frame_stride == 0 || !k_steps.is_multiple_of(frame_stride) {
        bail!("k ({k_steps} steps) must be a positive multiple of the frame stride ({frame_stride})");
    }
    let k_frames = k_steps / frame_stride;
    let (w, h) = (cam.width, cam.height);
    fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let cat = |f: &dyn Fn(&crate::render::Frame) -> &[u8]| {
        rec.frames.iter().flat_map(|x| f(x).iter().copied()).collect::<Vec<_>>()
    };
    npy::write(dir.join("rgb.npy"), &[t, h, w, 3], &cat(&|f| &f.rgb))?;
    let depth: Vec<f32> = rec.frames.iter().flat_map(|f| f.depth.iter().copied()).collect();
    npy::write(dir.join("depth.npy"), &[t, h, w], &depth)?;
    let seg: Vec<i32> = rec.frames.iter().flat_map(|f| f.seg.iter().copied()).collect();
    npy::write(dir.join("seg.npy"), &[t, h, w], &seg)?;
    // a relabelled recording's targets are the expert's, not the recorded motion
    let next = match labels {
        Some((_, l)) => labelled_targets(rec, l)?,
        None => next_motions(rec, k_frames)?,
    };
    let prev = prev_motions(rec, k_frames)?;
    if let Some((_, l)) = labels {
        let n = rec.actions.len();
        if l.expert_actions.len() < n {
            bail!("{} expert actions for {n} control steps", l.expert_actions.len());
        }
        let ea: Vec<f32> = l.expert_actions[..n].iter().flatten().copied().collect();
        npy::write(dir.join("expert_actions.npy"), &[n, 4], &ea)?;
    }
    if let Some((_, l)) = labels.filter(|(_, l)| !l.seen.is_empty()) {
        write_seen(dir, rec, l, (w, h))?;
    }
    let enc = |ms: &[Motion]| ms.iter().flat_map(|m| m.encoded()).collect::<Vec<f32>>();
    npy::write(dir.join("flow.npy"), &[t, 2, h, w], &enc(&next))?;
    let vis: Vec<u8> = next.iter().flat_map(|m| m.visible.iter().copied()).collect();
    npy::write(dir.join("flow_visible.npy"), &[t, h, w], &vis)?;
    npy::write(dir.join("flow_prev.npy"), &[t, 2, h, w], &enc(&prev))?;
    let acts: Vec<f32> = rec.actions.iter().flatten().copied().collect();
    npy::write(dir.join("actions.npy"), &[rec.actions.len(), 4], &acts)?;
    let nb = rec.body_names.len();
    let poses: Vec<f32> = rec.poses.iter().flat_map(|p| p.iter().flat_map(|q| q.iter().map(|&v| v as f32))).collect();
    npy::write(dir.join("body_pose.npy"), &[t, nb, 7], &poses)?;
    let nq = rec.qpos.first().map_or(0, Vec::len);
    let qpos: Vec<f32> = rec.qpos.iter().flat_map(|q| q.iter().map(|&v| v as f32)).collect();
    npy::write(dir.join("qpos.npy"), &[t, nq], &qpos)?;
    let ee: Vec<f32> = rec.ee.iter().flat_map(|p| p.iter().map(|&v| v as f32)).collect();
    npy::write(dir.join("ee.npy"), &[t, 3], &ee)?;
    let (status, reason) = status_parts(&rec.status);
    let meta = EpisodeMeta {
        format: EPISODE_FORMAT.into(),
        task: rec.task.name().into(),
        camera: rec.camera_name.clone(),
        seed: rec.seed,
        instruction: rec.instruction.clone(),
        instructions: rec.task.instructions().iter().map(|s| (*s).to_owned()).collect(),
        success: rec.status == Status::Success,
        status: status.into(),
        reason,
        steps: rec.steps,
        control_dt: CONTROL_DT,
        frame_stride,
        k_steps,
        k_frames,
        num_frames: t,
        frame_steps: rec.frame_steps.clone(),
        width: w,
        height: h,
        camera_params: cam.into(),
        body_names: rec.body_names.clone(),
        motion_range: MOTION_RANGE,
        final_state_hash: format!("{:016x}", rec.final_state_hash),
        relabelled_from: labels.map(|(who, _)| who.to_owned()),
    };
    let json = serde_json::to_string_pretty(&meta)?;
    fs::write(dir.join("meta.json"), json).with_context(|| format!("writing {}/meta.json", dir.display()))?;
    Ok(meta)
}

/// Reads an episode directory back.
pub fn read_episode(dir: &Path) -> Result<EpisodeFiles> {
    let meta_path = dir.join("meta.json");
    let meta: EpisodeMeta =
        serde_json::from_slice(&fs::read(&meta_path).with_context(|| format!("reading {}", meta_path.display()))?)
            .with_context(|| format!("parsing {}", meta_path.display()))?;
    if meta.format != EPISODE_FORMAT {
        bail!("{} is format {:?}, expected {EPISODE_FORMAT:?}", meta_path.display(), meta.format);
    }
    Ok(EpisodeFiles {
        rgb: npy::read(dir.join("rgb.npy"))?,
        depth: npy::read(dir.join("depth.npy"))?,
        seg: npy::read(dir.join("seg.npy"))?,
        flow: npy::read(dir.join("flow.npy"))?,
        flow_visible: npy::read(dir.join("flow_visible.npy"))?,
        flow_prev: npy::read(dir.join("flow_prev.npy"))?,
        actions: npy::read(dir.join("actions.npy"))?,
        body_pose: npy::read(dir.join("body_pose.npy"))?,
        qpos: npy::read(dir.join("qpos.npy"))?,
        ee: npy::read(dir.join("ee.npy"))?,
        meta,
    })
}

/// What `host sim record` records.
#[derive(Debug, Clone)]
pub struct RecordConfig {
    /// Dataset root.
    pub root: PathBuf,
    /// Tasks.
    pub tasks: Vec<Task>,
    /// Camera names.
    pub cameras: Vec<&'static str>,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Image side (64 or 128).
    pub size: usize,
    /// Control steps between frames.
    pub frame_stride: usize,
    /// k of the stored motion, in control steps.
    pub k_steps: usize,
    /// Also write episodes the expert did not solve.
    pub keep_failures: bool,
}

/// One line of `dataset.json`'s episode list.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IndexEntry {
    /// Directory relative to the root.
    pub path: String,
    /// Task.
    pub task: String,
    /// Camera.
    pub camera: String,
    /// Seed.
    pub seed: u64,
    /// Instruction.
    pub instruction: String,
    /// Solved.
    pub success: bool,
    /// Frames.
    pub num_frames: usize,
}

/// `dataset.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DatasetIndex {
    /// [`DATASET_FORMAT`].
    pub format: String,
    /// Image side.
    pub size: usize,
    /// Control steps between frames.
    pub frame_stride: usize,
    /// k in control steps.
    pub k_steps: usize,
    /// Complete episodes.
    pub episodes: Vec<IndexEntry>,
    /// Episodes not written because the expert failed: `task/camera/seed: status`.
    pub skipped: Vec<String>,
}

/// Progress of [`record`], reported after every episode.
#[derive(Debug, Clone)]
pub struct Progress<'a> {
    /// Episodes handled so far (written, skipped as present, or not solved).
    pub done: usize,
    /// Episodes in total.
    pub total: usize,
    /// The episode's directory, relative to the root.
    pub episode: &'a str,
    /// `written`, `present`, or the status of an unsolved episode.
    pub outcome: String,
    /// Seconds since the start.
    pub elapsed_s: f64,
}

/// Episode directory relative to the root.
pub fn episode_rel(task: Task, camera: &str, seed: u64) -> String {
    format!("{}/{camera}/{seed:05}", task.name())
}

/// Builds the acting policy of one episode: `(task, camera, seed)`.
pub type MakePolicy<'a, 'p> = &'a mut dyn FnMut(Task, &'static str, u64) -> Result<Box<dyn Policy + 'p>>;

/// Who acts in a [`record_with`] run.
pub enum Actor<'a, 'p> {
    /// The scripted expert (the default dataset).
    Expert,
    /// Another policy, relabelled by the expert ([`crate::relabel`]): `name` goes to
    /// `meta.json`'s `relabelled_from`. Every episode is written, solved or not (the labels
    /// are the expert's either way).
    Relabelled {
        /// What acts, e.g. `ltm-h student`.
        name: &'a str,
        /// Builds the policy of one episode.
        make: MakePolicy<'a, 'p>,
    },
}

/// Records the dataset of `cfg` with the scripted experts, resuming what is already there.
pub fn record(cfg: &RecordConfig, progress: impl FnMut(&Progress<'_>)) -> Result<DatasetIndex> {
    record_with(cfg, Actor::Expert, progress)
}

impl core::fmt::Debug for Actor<'_, '_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Actor::Expert => f.write_str("Expert"),
            Actor::Relabelled { name, .. } => f.debug_struct("Relabelled").field("name", name).finish(),
        }
    }
}

/// Takes the advisory lock at `lock_path` (created if missing) for whoever writes `what`, or
/// fails with "`what`: another `busy` (lock …)". The lock lasts as long as the returned file;
/// the OS releases it when the process ends, however it ends.
pub(crate) fn hold_lock(lock_path: &Path, what: &Path, busy: &str) -> Result<fs::File> {
    let lock = fs::File::create(lock_path).with_context(|| format!("creating {}", lock_path.display()))?;
    if lock.try_lock().is_err() {
        bail!("{}: another {busy} (lock {})", what.display(), lock_path.display());
    }
    Ok(lock)
}

/// [`record`] with another actor: the expert, or a policy the expert relabels.
pub fn record_with(
    cfg: &RecordConfig,
    mut actor: Actor<'_, '_>,
    mut progress: impl FnMut(&Progress<'_>),
) -> Result<DatasetIndex> {
    if cfg.frame_stride == 0 || cfg.k_steps == 0 || !cfg.k_steps.is_multiple_of(cfg.frame_stride) {
        bail!("--k ({}) must be a positive multiple of --frame-stride ({})", cfg.k_steps, cfg.frame_stride);
    }
    fs::create_dir_all(&cfg.root).with_context(|| format!("creating {}", cfg.root.display()))?;
    // one recorder per root: a second would take the first one's `.tmp` for stale and both
    // would write the same episodes; the lock goes with the process, however it ends
    let _lock = hold_lock(&cfg.root.join(".record.lock"), &cfg.root, "recording is writing this dataset root")?;
    index_dataset(cfg, vec![])?; // refuses to mix settings with what is already there
    let tmp = cfg.root.join(".tmp");
    if tmp.exists() {
        fs::remove_dir_all(&tmp).with_context(|| format!("removing stale {}", tmp.display()))?;
    }
    fs::create_dir_all(&tmp)?;
    let total = cfg.tasks.len() * cfg.cameras.len() * cfg.seeds.len();
    let start = Instant::now();
    let mut done = 0;
    let mut skipped = vec![];
    for &task in &cfg.tasks {
        let mut renderer: Option<Renderer> = None;
        for &camera in &cfg.cameras {
            for &seed in &cfg.seeds {
                let rel = episode_rel(task, camera, seed);
                let dir = cfg.root.join(&rel);
                let outcome = if dir.join("meta.json").is_file() {
                    "present".to_owned()
                } else {
                    if renderer.is_none() {
                        let env = crate::env::Env::new(task, seed)?;
                        renderer = Some(Renderer::new(env.model(), cfg.size, cfg.size)?);
                    }
                    let r = renderer.as_mut().context("renderer")?;
                    let view = View { renderer: r, camera, record_every: Some(cfg.frame_stride) };
                    let (rec, labels) = match &mut actor {
                        Actor::Expert => (play(task, seed, &mut Expert::new(task), Some(view)), None),
                        Actor::Relabelled { name, make } => {
                            let inner =
                                make(task, camera, seed).with_context(|| format!("building the policy of {rel}"))?;
                            let mut r = Relabel::new(inner, task, camera, cfg.frame_stride, cfg.k_steps);
                            let rec = play(task, seed, &mut r, Some(view));
                            (rec, Some((*name, r.labels)))
                        }
                    };
                    let rec = rec.with_context(|| format!("playing {rel}"))?;
                    if rec.status == Status::Success || cfg.keep_failures || labels.is_some() {
                        let part = tmp.join(rel.replace('/', "__"));
                        let labels = labels.as_ref().map(|(n, l)| (*n, l));
                        write_episode_labelled(&part, &rec, cfg.frame_stride, cfg.k_steps, labels)
                            .with_context(|| format!("writing {rel}"))?;
                        if let Some(parent) = dir.parent() {
                            fs::create_dir_all(parent)?;
                        }
                        fs::rename(&part, &dir).with_context(|| format!("moving {} into place", dir.display()))?;
                        format!("written ({}, {} steps)", status_parts(&rec.status).0, rec.steps)
                    } else {
                        let s = status_parts(&rec.status).0;
                        skipped.push(format!("{rel}: {s}"));
                        format!("not solved ({s}), not written")
                    }
                };
                done += 1;
                progress(&Progress { done, total, episode: &rel, outcome, elapsed_s: start.elapsed().as_secs_f64() });
            }
        }
    }
    let _ = fs::remove_dir_all(&tmp);
    let index = index_dataset(cfg, skipped)?;
    let json = serde_json::to_string_pretty(&index)?;
    let path = cfg.root.join("dataset.json");
    let part = cfg.root.join("dataset.json.partial");
    fs::write(&part, json).with_context(|| format!("writing {}", part.display()))?;
    fs::rename(&part, &path)?;
    Ok(index)
}

/// Indexes every complete episode under the root (not only this run's).
fn index_dataset(cfg: &RecordConfig, skipped: Vec<String>) -> Result<DatasetIndex> {
    let mut episodes = vec![];
    for task in crate::tasks::ALL_TASKS {
        for camera in crate::render::CAMERAS {
            let d = cfg.root.join(task.name()).join(camera);
            let Ok(rd) = fs::read_dir(&d) else { continue };
            let mut seeds: Vec<PathBuf> =
                rd.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.join("meta.json").is_file()).collect();
            seeds.sort();
            for p in seeds {
                let meta: EpisodeMeta = serde_json::from_slice(&fs::read(p.join("meta.json"))?)
                    .with_context(|| format!("parsing {}/meta.json", p.display()))?;
                if meta.width != cfg.size || meta.frame_stride != cfg.frame_stride || meta.k_steps != cfg.k_steps {
                    bail!(
                        "{} was recorded with size {}, stride {}, k {}; this run uses {}, {}, {} (use another --out)",
                        p.display(),
                        meta.width,
                        meta.frame_stride,
                        meta.k_steps,
                        cfg.size,
                        cfg.frame_stride,
                        cfg.k_steps
                    );
                }
                episodes.push(IndexEntry {
                    path: episode_rel(task, camera, meta.seed),
                    task: meta.task,
                    camera: meta.camera,
                    seed: meta.seed,
                    instruction: meta.instruction,
                    success: meta.success,
                    num_frames: meta.num_frames,
                });
            }
        }
    }
    Ok(DatasetIndex {
        format: DATASET_FORMAT.into(),
        size: cfg.size,
        frame_stride: cfg.frame_stride,
        k_steps: cfg.k_steps,
        episodes,
        skipped,
    })
}
