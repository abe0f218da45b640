//! The LangToMo policies in the simulator: the core's hierarchical controller with System 2
//! through tract and System 1 as the ViT-T (LTM-S), the hand-crafted mapping (LTM-H) or the
//! ViT-T without System-2 motion (`sys1-only`).
//!
//! The controller borrows its buffers (it is the same code firmware links), so a host policy
//! needs storage that outlives it: a [`Factory`] leaks one runtime (models, buffers,
//! controller) per episode running at the same time and hands it back to a pool when the
//! episode's [`LtmPolicy`] drops, so `host eval` loads each model once per worker thread.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use half::f16;
use ltm_core::Error;
use ltm_core::config::{self, ImageShape, TEXT_EMBED_DIM};
use ltm_core::control::{
    Act, ActionMapper, Controller, ControllerBuffers, ControllerConfig, Forecaster, Observation, PrevMotion, Safety,
    ZeroForecast,
};
use ltm_core::flow::{self, DenseFlow, FlowConfig};
use ltm_core::system1::LearnedSystem1;
use ltm_core::system2::{System2, System2Buffers};
use ltm_core::tract_rt::{RunnerOptions, TractUnet, TractVit};
use ltm_sim::gtflow::{Pose, pixel_motion};
use ltm_sim::relabel::expert_motion;
use ltm_sim::render::{camera_id, camera_of};
use ltm_sim::{Camera, Env, Frame, Policy, PolicyStats, Task, arm};

use crate::manifest::{Manifest, ModelEntry};

/// Policies `host run` and `host eval` know.
pub const POLICIES: [&str; 4] = ["expert", "ltm-s", "ltm-h", "sys1-only"];

/// Which System 1 (and whether System 2 runs at all).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// System 2 + the ViT-T.
    LtmS,
    /// System 2 + the hand-crafted mapping.
    LtmH,
    /// The ViT-T fed zero motion (no System 2).
    Sys1Only,
}

impl Kind {
    /// Parses a policy name (`expert` is not a controller policy: `None`).
    pub fn from_policy(name: &str) -> Result<Option<Kind>> {
        Ok(match name {
            "expert" => None,
            "ltm-s" => Some(Kind::LtmS),
            "ltm-h" => Some(Kind::LtmH),
            "sys1-only" => Some(Kind::Sys1Only),
            _ => bail!("unknown policy {name:?}; valid policies: {}", POLICIES.join(", ")),
        })
    }
}

/// Where the previous motion of each forecast after the first comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PrevFlow {
    /// The core's dense optical flow (what a robot runs).
    Core,
    /// The simulator's exact motion (ablation).
    Gt,
    /// Zero motion (ablation).
    Zero,
}

/// Controller options shared by `host run` and `host eval`.
#[derive(clap::Args, Debug, Clone)]
pub struct LtmArgs {
    /// System-2 model: a `variant` from the manifest (teacher, student, student-quant), or
    /// `oracle` (the simulator's exact motion of the expert's next k steps: System 1's ceiling).
    #[arg(long, default_value = "student")]
    pub model: String,
    /// DDIM steps; default: the step count the manifest gives the model.
    #[arg(long)]
    pub steps: Option<usize>,
    /// Added to every DDIM timestep (diffusers' `steps_offset`); default: the manifest's with
    /// the manifest's step count, 0 with `--steps`.
    #[arg(long)]
    pub steps_offset: Option<u32>,
    /// Source of the previous motion.
    #[arg(long, value_enum, default_value_t = PrevFlow::Core)]
    pub prev_flow: PrevFlow,
    /// Control steps between System-2 calls (k).
    #[arg(long, default_value_t = config::DEFAULT_REPLAN_EVERY)]
    pub k: usize,
    /// Folder with `manifest.json` and the exported models.
    #[arg(long, default_value_os_t = default_models_dir())]
    pub models: PathBuf,
    /// Threads per tract model.
    #[arg(long, default_value_t = 1)]
    pub model_threads: usize,
}

/// `models/trained` of this checkout.
pub fn default_models_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/trained")
}

type Sys2 = System2<'static, TractUnet>;

/// What runs as System 2.
#[derive(Debug)]
pub enum Sys2Kind {
    /// The U-Net through tract.
    Unet(Box<Sys2>),
    /// Zero motion (`sys1-only`).
    Zero(ZeroForecast),
    /// `--model oracle`: the simulator's exact motion of what the scripted expert would do
    /// over the next k steps, written in by the policy before each forecast step (an upper
    /// bound for System 1, not a deployable System 2).
    Oracle(ImageShape, Vec<f16>),
}

/// System 2 behind the controller; U-Net calls are timed.
#[derive(Debug)]
pub struct AnyForecaster {
    /// The forecaster.
    pub kind: Sys2Kind,
    /// Duration of the last U-Net forecast (ms), until the policy takes it.
    last_ms: Option<f64>,
}

impl AnyForecaster {
    /// Takes the duration of the last U-Net forecast (ms), if one ran since the last take.
    pub fn take_ms(&mut self) -> Option<f64> {
        self.last_ms.take()
    }
}

impl Forecaster for AnyForecaster {
    fn shape(&self) -> ImageShape {
        match &self.kind {
            Sys2Kind::Unet(s) => s.shape(),
            Sys2Kind::Zero(z) => z.0,
            Sys2Kind::Oracle(s, _) => *s,
        }
    }
    fn forecast(
        &mut self,
        frame: &[u8],
        prev: Option<&[f16]>,
        text: &[f16],
        seed: u64,
        out: &mut [f16],
    ) -> Result<(), Error> {
        match &mut self.kind {
            Sys2Kind::Unet(s) => {
                let t0 = Instant::now();
                let r = s.forecast(frame, prev, text, seed, out);
                self.last_ms = Some(t0.elapsed().as_secs_f64() * 1e3);
                r
            }
            Sys2Kind::Zero(z) => z.forecast(frame, prev, text, seed, out),
            Sys2Kind::Oracle(_, f) => {
                if f.len() == out.len() {
                    out.copy_from_slice(f);
                    Ok(())
                } else {
                    Err(Error::Config("oracle forecast was not provided"))
                }
            }
        }
    }
}

/// System 1 behind the controller, timed.
#[derive(Debug)]
pub struct AnyMapper {
    /// The learned mapping (LTM-S, sys1-only).
    pub vit: Option<LearnedSystem1<'static, TractVit>>,
    /// The hand-crafted mapping (LTM-H), set per episode.
    pub hand: Option<ltm_core::ltm_h::LtmH>,
    /// Duration of the last `act` (ms), until the policy takes it.
    last_ms: Option<f64>,
}

impl ActionMapper for AnyMapper {
    fn plan(&mut self, forecast: &[f16], start: &Observation<'_>) -> Result<(), Error> {
        match (&mut self.vit, &mut self.hand) {
            (_, Some(h)) => h.plan(forecast, start),
            (Some(v), None) => ActionMapper::plan(v, forecast, start),
            (None, None) => Err(Error::Config("no System 1 configured")),
        }
    }
    fn reset(&mut self) {
        if let Some(h) = &mut self.hand {
            ActionMapper::reset(h);
        }
    }
    fn act(&mut self, forecast: &[f16], start_rgb: &[u8], current: &Observation<'_>, j: usize) -> Result<Act, Error> {
        let t0 = Instant::now();
        let r = match (&mut self.vit, &mut self.hand) {
            (_, Some(h)) => h.act(forecast, start_rgb, current, j),
            (Some(v), None) => ActionMapper::act(v, forecast, start_rgb, current, j),
            (None, None) => Err(Error::Config("no System 1 configured")),
        };
        self.last_ms = Some(t0.elapsed().as_secs_f64() * 1e3);
        r
    }
}

/// The controller type of the host policies.
pub type Ctl = Controller<'static, AnyForecaster, AnyMapper>;

fn leak<T: Clone>(v: T, n: usize) -> &'static mut [T] {
    Box::leak(vec![v; n].into_boxed_slice())
}

/// Builds controllers and hands them to episodes.
#[derive(Debug)]
pub struct Factory {
    kind: Kind,
    oracle: bool,
    args: LtmArgs,
    shape: ImageShape,
    unet: Option<ModelEntry>,
    vit: Option<ModelEntry>,
    steps: usize,
    steps_offset: u32,
    pool: Mutex<Vec<&'static mut Ctl>>,
    texts: Mutex<HashMap<String, &'static [f16]>>,
    encoder: Mutex<Option<ltm_text::TextEncoder>>,
}

impl Factory {
    /// Reads the manifest and checks the models the policy needs (loaded lazily, per
    /// episode slot).
    pub fn new(kind: Kind, args: &LtmArgs, size: usize) -> Result<Self> {
        let shape = ImageShape { height: size, width: size };
        let manifest = Manifest::read(&args.models)?;
        let oracle = args.model == "oracle" && kind != Kind::Sys1Only;
        let unet = match kind {
            Kind::Sys1Only => None,
            _ if oracle => None,
            _ => Some(manifest.system2(&args.model, size)?),
        };
        let vit = match kind {
            Kind::LtmH => None,
            _ => Some(manifest.system1(size)?),
        };
        let steps = match (args.steps, &unet) {
            (Some(s), _) => s,
            (None, Some(u)) => u.steps.context("the manifest gives the System-2 model no step count")?,
            (None, None) => 0,
        };
        // no U-Net (oracle, sys1-only): no sampler, so no offset either
        let steps_offset = match (args.steps_offset, args.steps, &unet) {
            (_, _, None) => 0,
            (Some(o), _, _) => o,
            (None, None, Some(u)) => u.steps_offset.unwrap_or(0),
            (None, Some(_), Some(_)) => 0,
        };
        if let Some(u) = &unet {
            u.ddim(steps, steps_offset)?;
        }
        if args.k == 0 {
            bail!("--k must be at least 1");
        }
        Ok(Factory {
            kind,
            oracle,
            args: args.clone(),
            shape,
            unet,
            vit,
            steps,
            steps_offset,
            pool: Mutex::new(vec![]),
            texts: Mutex::new(HashMap::new()),
            encoder: Mutex::new(None),
        })
    }

    /// DDIM steps per forecast.
    pub fn steps(&self) -> usize {
        self.steps
    }

    /// What is added to every DDIM timestep.
    pub fn steps_offset(&self) -> u32 {
        self.steps_offset
    }

    /// The System-2 sampler schedule (`steps=2 steps-offset=250`), when a U-Net runs.
    pub fn schedule(&self) -> Option<String> {
        self.unet.as_ref().map(|_| match self.steps_offset {
            0 => format!("steps={}", self.steps),
            o => format!("steps={} steps-offset={o}", self.steps),
        })
    }

    /// What an episode's outcome depends on besides the policy label: each model's file and
    /// sha256, the schedule, previous-motion source and k (the key of an evaluation log).
    pub fn identity(&self) -> String {
        let m = |e: &Option<ModelEntry>| e.as_ref().map_or("none".to_owned(), |e| format!("{} {}", e.file, e.sha256));
        format!(
            "system2 {}; system1 {}; steps {} offset {}; prev {:?}; k {}",
            if self.oracle { "oracle".to_owned() } else { m(&self.unet) },
            m(&self.vit),
            self.steps,
            self.steps_offset,
            self.args.prev_flow,
            self.args.k
        )
    }

    /// One line describing the models in use.
    pub fn describe(&self) -> String {
        let u = match (&self.unet, self.oracle) {
            (Some(u), _) if self.steps_offset == 0 => format!("{} ({} DDIM steps)", u.file, self.steps),
            (Some(u), _) => format!("{} ({} DDIM steps, offset {})", u.file, self.steps, self.steps_offset),
            (None, true) => "oracle (exact motion of the scripted expert's next k steps)".into(),
            (None, false) => "none".into(),
        };
        let v = match self.kind {
            Kind::LtmH => "LTM-H (depth + segmentation)".into(),
            _ => self.vit.as_ref().map_or("none".into(), |v| v.file.clone()),
        };
        format!("System 2: {u}; System 1: {v}; prev motion: {:?}; k = {}", self.args.prev_flow, self.args.k)
    }

    /// The sentence embedding of `sentence` as System 2 takes it, encoded once per sentence
    /// and kept for the factory's life.
    pub fn text(&self, sentence: &str) -> Result<&'static [f16]> {
        let mut texts = self.texts.lock().map_err(|_| anyhow::anyhow!("text cache poisoned"))?;
        if let Some(t) = texts.get(sentence) {
            return Ok(t);
        }
        let mut enc = self.encoder.lock().map_err(|_| anyhow::anyhow!("text encoder poisoned"))?;
        if enc.is_none() {
            *enc = Some(ltm_text::TextEncoder::load(ltm_text::default_model_dir())?);
        }
        let e = enc.as_mut().context("text encoder")?.embed(sentence)?;
        if e.len() != TEXT_EMBED_DIM {
            bail!("sentence embedding has {} values, expected {TEXT_EMBED_DIM}", e.len());
        }
        let t: &'static [f16] = Box::leak(e.iter().map(|&v| f16::from_f32(v)).collect::<Vec<_>>().into_boxed_slice());
        texts.insert(sentence.to_owned(), t);
        Ok(t)
    }

    /// A System 2 of its own, as every controller of this factory runs it (the U-Net loaded,
    /// its buffers leaked like a controller's; `oracle`: fed by the caller before each call).
    /// `host eval-forecast` calls it without a controller.
    pub fn forecaster(&self) -> Result<AnyForecaster> {
        let shape = self.shape;
        let opts = RunnerOptions { threads: self.args.model_threads };
        let kind = match &self.unet {
            Some(u) => {
                let net = TractUnet::load_with(&u.path, shape, &opts)
                    .with_context(|| format!("loading System 2 {}", u.path.display()))?;
                let (ni, no) = System2Buffers::lens(shape);
                let bufs = System2Buffers { unet_in: leak(f16::ZERO, ni), unet_out: leak(f16::ZERO, no) };
                let ddim = u.ddim(self.steps, self.steps_offset)?;
                Sys2Kind::Unet(Box::new(System2::new(net, ddim, bufs)?))
            }
            None if self.oracle => Sys2Kind::Oracle(shape, vec![]),
            None => Sys2Kind::Zero(ZeroForecast(shape)),
        };
        Ok(AnyForecaster { kind, last_ms: None })
    }

    fn build(&self) -> Result<&'static mut Ctl> {
        let shape = self.shape;
        let opts = RunnerOptions { threads: self.args.model_threads };
        let zero_text: &'static [f16] = leak(f16::ZERO, TEXT_EMBED_DIM);
        let sys2 = self.forecaster()?;
        let vit = match &self.vit {
            Some(v) => {
                let net = TractVit::load_with(&v.path, shape, &opts)
                    .with_context(|| format!("loading System 1 {}", v.path.display()))?;
                Some(LearnedSystem1::new(net, leak(f16::ZERO, config::vit_input_len(shape)))?)
            }
            None => None,
        };
        let flow = match self.args.prev_flow {
            PrevFlow::Core => Some(DenseFlow::new(shape, FlowConfig::FAST, leak(0.0f32, flow::scratch_len(shape)))?),
            _ => None,
        };
        let (nf, np, ns) = ControllerBuffers::lens(shape);
        let bufs =
            ControllerBuffers { forecast: leak(f16::ZERO, nf), prev: leak(f16::ZERO, np), start_rgb: leak(0u8, ns) };
        let cfg = ControllerConfig {
            replan_every: self.args.k,
            prev_motion: match self.args.prev_flow {
                PrevFlow::Core => PrevMotion::Estimated,
                PrevFlow::Gt => PrevMotion::Provided,
                PrevFlow::Zero => PrevMotion::Zero,
            },
            early_replan: self.kind == Kind::LtmH,
            min_replan_gap: 2,
            seed: 0,
            safety: safety(),
        };
        let mapper = AnyMapper { vit, hand: None, last_ms: None };
        Ok(Box::leak(Box::new(Controller::new(cfg, sys2, mapper, flow, zero_text, bufs)?)))
    }

    /// A policy for one episode (`camera` is the view it sees).
    pub fn policy(&self, task: Task, camera: &'static str, seed: u64) -> Result<LtmPolicy<'_>> {
        let popped = self.pool.lock().map_err(|_| anyhow::anyhow!("controller pool poisoned"))?.pop();
        let ctl = match popped {
            Some(c) => c,
            None => self.build()?,
        };
        Ok(LtmPolicy {
            factory: self,
            ctl: Some(ctl),
            camera,
            seed,
            started: false,
            cam: None,
            past: None,
            record: false,
            instruction: None,
            shadow: self.oracle.then(|| ltm_sim::Expert::new(task)),
            forecasts: vec![],
            trace: vec![],
            stats: PolicyStats::default(),
        })
    }
}

/// The workspace and action scale of the simulated arm.
pub fn safety() -> Safety {
    let w = arm::WORKSPACE;
    Safety {
        workspace: [
            [w[0][0] as f32, w[0][1] as f32],
            [w[1][0] as f32, w[1][1] as f32],
            [w[2][0] as f32, w[2][1] as f32],
        ],
        action_scale: arm::ACTION_SCALE as f32,
    }
}

/// One episode of a controller policy.
#[derive(Debug)]
pub struct LtmPolicy<'f> {
    factory: &'f Factory,
    ctl: Option<&'static mut Ctl>,
    camera: &'static str,
    seed: u64,
    started: bool,
    cam: Option<Camera>,
    /// Frame and body poses of the last forecast (for `--prev-flow gt`).
    past: Option<(Frame, Vec<Pose>)>,
    record: bool,
    instruction: Option<String>,
    /// `--model oracle`: the expert run alongside on the real episode (its actions unused; its
    /// look-ahead runs on a fork of the physics).
    shadow: Option<ltm_sim::Expert>,
    /// `(control step, encoded forecast)` of every System-2 call, when recording.
    pub forecasts: Vec<(usize, Vec<f16>)>,
    /// One line per System-2 call and per early-replan request, when recording.
    pub trace: Vec<TraceEvent>,
    stats: PolicyStats,
}

/// What `host run --trace` logs: a System-2 call with the plan LTM-H made of it, System 1's
/// request for an early forecast, or a fault (the step held).
#[derive(Debug, Clone, serde::Serialize)]
pub struct TraceEvent {
    /// Control step.
    pub step: usize,
    /// `forecast`, `replan` or `fault`.
    pub event: &'static str,
    /// End effector at this step (world, m).
    pub ee: [f32; 3],
    /// Steps since the forecast in use.
    pub j: usize,
    /// Why System 1 asked for a new forecast (`replan`), or why the step held (`fault`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// LTM-H's plan of this forecast (`forecast` events of LTM-H).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<TracePlan>,
}

/// The parts of an LTM-H [`ltm_core::ltm_h::Plan`] worth reading in a log.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TracePlan {
    /// Gripper, Object or Hold.
    pub source: String,
    /// End-effector subgoal (world, m).
    pub subgoal: [f32; 3],
    /// +1 close, −1 open.
    pub grip: f32,
    /// Inliers of the gripper's fit, when the gripper was fitted.
    pub gripper_inliers: Option<usize>,
    /// Finger gap now and at the end of the forecast (m).
    pub finger_gap: Option<[f32; 2]>,
    /// The most-moving object: id, how far it moves (m), distance to the hand (m).
    pub object: Option<(i32, f32, f32)>,
}

impl TracePlan {
    fn of(p: &ltm_core::ltm_h::Plan) -> Self {
        TracePlan {
            source: format!("{:?}", p.source),
            subgoal: p.subgoal.to_array(),
            grip: p.grip,
            gripper_inliers: p.gripper.map(|g| g.inliers),
            finger_gap: p.finger_gap.map(|g| [g.now, g.then]),
            object: p.object.map(|o| (o.id, o.moved_m, o.ee_distance_m)),
        }
    }
}

impl Drop for LtmPolicy<'_> {
    fn drop(&mut self) {
        if let (Some(c), Ok(mut pool)) = (self.ctl.take(), self.factory.pool.lock()) {
            pool.push(c);
        }
    }
}

impl LtmPolicy<'_> {
    /// Keep a copy of every forecast (for pictures).
    pub fn record_forecasts(&mut self) {
        self.record = true;
    }

    /// Condition System 2 on `sentence` instead of the task's own instruction.
    pub fn set_instruction(&mut self, sentence: &str) {
        self.instruction = Some(sentence.to_owned());
    }

    fn start(&mut self, env: &Env) -> Result<()> {
        let text = self.factory.text(self.instruction.as_deref().unwrap_or(env.instruction()))?;
        let shape = self.factory.shape;
        let cam = camera_of(env.data(), camera_id(env.model(), self.camera)?, shape.width, shape.height)?;
        let ctl = self.ctl.as_mut().context("policy already finished")?;
        ctl.system1_mut().hand = match self.factory.kind {
            Kind::LtmH => Some(ltm_sim::ltm_h::for_env(env, &cam)?),
            _ => None,
        };
        ctl.reset(self.seed.wrapping_mul(1000), text)?;
        ctl.system2_mut().last_ms = None;
        ctl.system1_mut().last_ms = None;
        self.cam = Some(cam);
        self.started = true;
        Ok(())
    }
}

impl Policy for LtmPolicy<'_> {
    fn needs_frames(&self) -> bool {
        true
    }

    fn act(&mut self, env: &Env, frame: Option<&Frame>) -> Result<[f32; 4]> {
        let frame = frame.context("the LangToMo policies need camera frames")?;
        if !self.started {
            self.start(env)?;
        }
        let shape = self.factory.shape;
        if frame.width != shape.width || frame.height != shape.height {
            bail!("frame is {}x{}, the models take {}x{}", frame.width, frame.height, shape.width, shape.height);
        }
        let ee = env.ee();
        let obs = Observation {
            rgb: &frame.rgb,
            depth: Some(&frame.depth),
            seg: Some(&frame.seg),
            ee: [ee[0] as f32, ee[1] as f32, ee[2] as f32],
        };
        let cam = self.cam.context("no camera")?;
        let ctl = self.ctl.as_mut().context("policy already finished")?;
        // the simulator's exact y(i, i−k), only when it is asked for
        let gt_prev: Option<Vec<f16>> = match (&self.past, self.factory.args.prev_flow) {
            (Some((pf, pp)), PrevFlow::Gt) if ctl.forecast_due() => {
                Some(encoded_f16(&pixel_motion(&cam, frame, &env.body_poses(), &cam, pf, pp)?))
            }
            _ => None,
        };
        if let Some(sh) = &mut self.shadow {
            if ctl.forecast_due() {
                // the look-ahead starts from the shadow before it sees this state (its first
                // action is the one it takes below)
                let flow = encoded_f16(&expert_motion(env, sh, self.factory.args.k, &cam, frame)?);
                if let Sys2Kind::Oracle(_, f) = &mut ctl.system2_mut().kind {
                    *f = flow;
                }
            }
            sh.act(env)?; // advances the expert's phase with the real episode
        }
        let step = env.steps();
        let d = ctl.step(&obs, gt_prev.as_deref());
        self.stats.system2_ms.extend(ctl.system2_mut().last_ms.take());
        self.stats.system1_ms.extend(ctl.system1_mut().last_ms.take());
        if d.forecast {
            if self.factory.args.prev_flow == PrevFlow::Gt {
                self.past = Some((frame.clone(), env.body_poses()));
            }
            if self.record {
                self.forecasts.push((step, ctl.forecast().to_vec()));
                let plan = ctl.system1_mut().hand.as_ref().and_then(|h| h.last_plan()).map(TracePlan::of);
                self.trace.push(TraceEvent { step, event: "forecast", ee: obs.ee, j: d.j, reason: None, plan });
            }
        }
        if let (true, Some(r)) = (self.record, d.replan) {
            self.trace.push(TraceEvent {
                step,
                event: "replan",
                ee: obs.ee,
                j: d.j,
                reason: Some(format!("{r:?}")),
                plan: None,
            });
        }
        if let Some(f) = d.fault {
            let detail = match &ctl.system2().kind {
                Sys2Kind::Unet(s) => s.denoiser().last_error().unwrap_or("").to_owned(),
                _ => String::new(),
            };
            let reason = format!("{f} {detail}").trim().to_owned();
            if self.record {
                self.trace.push(TraceEvent {
                    step,
                    event: "fault",
                    ee: obs.ee,
                    j: d.j,
                    reason: Some(reason.clone()),
                    plan: None,
                });
            }
            self.stats.faults.push((step, reason));
        }
        Ok(d.action)
    }

    fn stats(&self) -> Option<PolicyStats> {
        Some(self.stats.clone())
    }
}

/// A simulator motion field in the core's encoding, as the controller stores it.
fn encoded_f16(m: &ltm_sim::gtflow::Motion) -> Vec<f16> {
    m.encoded().into_iter().map(f16::from_f32).collect()
}
