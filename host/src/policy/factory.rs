//! Loads the models a policy needs and builds controllers on them.
//!
//! A controller owns its buffers (`Storage::Owned`), so it lives as long as whoever holds it
//! and is freed with it. The [`Factory`] loads each network file once and gives every
//! controller a fork of it (tract plan and weights shared, state its own), keeps finished
//! controllers in a pool (one per episode running at the same time, at most [`POOL_MAX`]),
//! and sentence embeddings in a bounded cache ([`TEXT_CACHE`] sentences), so
//! neither grows with the number of episodes or sentences served.

use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use half::f16;
use ltm_core::Error;
use ltm_core::config::{self, ImageShape};
use ltm_core::control::{
    Act, ActionMapper, Controller, ControllerBuffers, ControllerConfig, ForecastInput, Forecaster, Freshness,
    Observation, ZeroForecast,
};
use ltm_core::error::Slot;
use ltm_core::flow::{self, DenseFlow, FlowConfig};
use ltm_core::ltm_h::LtmH;
use ltm_core::ltm_planar::LtmPlanar;
use ltm_core::storage::Storage;
use ltm_core::system1::LearnedSystem1;
use ltm_core::system2::{System2, System2Buffers};
use ltm_core::tract_rt::{RunnerOptions, TractUnet, TractVit};
use ltm_models::text::{self, Embedding, TextCache};
use ltm_models::{Manifest, ModelEntry, Schedule};
use ltm_sim::Task;

use super::episode::LtmPolicy;
use super::{LtmArgs, PrevMotionSource, Variant};

/// Most finished controllers a factory keeps for reuse.
pub const POOL_MAX: usize = 64;

/// Most sentence embeddings a factory keeps.
pub const TEXT_CACHE: usize = 64;

/// Whose look-ahead the oracle forecasts (`--model oracle` or `oracle-teacher`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OracleShadow {
    /// `oracle`: the scripted expert ([`ltm_sim::Expert::new`]).
    Expert,
    /// `oracle-teacher`: its DAgger teacher ([`ltm_sim::Expert::teacher`]), the expert whose
    /// look-ahead labels the DAgger rounds (on the expert's own states the two agree; off them
    /// the teacher re-approaches a handle the hand slipped off and descends beside an arc
    /// instead of rising first).
    Teacher,
}

impl OracleShadow {
    /// The oracle `--model` names, if `model` is one.
    fn parse(model: &str) -> Option<Self> {
        match model {
            "oracle" => Some(OracleShadow::Expert),
            "oracle-teacher" => Some(OracleShadow::Teacher),
            _ => None,
        }
    }

    /// The name as `--model` spells it.
    pub fn name(self) -> &'static str {
        match self {
            OracleShadow::Expert => "oracle",
            OracleShadow::Teacher => "oracle-teacher",
        }
    }

    /// A fresh shadow expert for `task`.
    pub fn expert(self, task: ltm_sim::Task) -> ltm_sim::Expert {
        match self {
            OracleShadow::Expert => ltm_sim::Expert::new(task),
            OracleShadow::Teacher => ltm_sim::Expert::teacher(task),
        }
    }

    fn describe(self) -> &'static str {
        match self {
            OracleShadow::Expert => "oracle (exact motion of the scripted expert's next k steps)",
            OracleShadow::Teacher => {
                "oracle-teacher (exact motion of the scripted expert's DAgger teacher's next k steps)"
            }
        }
    }
}

/// What runs as System 2.
#[derive(Debug)]
pub enum System2Choice {
    /// The U-Net through tract.
    Unet(Box<System2<'static, TractUnet>>),
    /// Zero motion (`sys1-only`).
    Zero(ZeroForecast),
    /// `--model oracle` / `oracle-teacher`: the simulator's exact motion of what the scripted
    /// expert (or its DAgger teacher) would do over the next k steps, written in by the policy
    /// before each forecast step (an upper bound for System 1, not a deployable System 2).
    Oracle(ImageShape, Vec<f16>),
}

/// System 2 behind the controller; U-Net calls are timed.
#[derive(Debug)]
pub struct AnyForecaster {
    /// The forecaster.
    pub kind: System2Choice,
    /// Duration of the last U-Net forecast (ms), until the policy takes it.
    pub(super) last_ms: Option<f64>,
}

impl AnyForecaster {
    /// Takes the duration of the last U-Net forecast (ms), if one ran since the last take.
    pub fn take_ms(&mut self) -> Option<f64> {
        self.last_ms.take()
    }

    /// The backend's message of the last failed U-Net call ("" when there is none).
    pub fn last_error(&self) -> &str {
        match &self.kind {
            System2Choice::Unet(s) => s.denoiser().last_error().unwrap_or(""),
            _ => "",
        }
    }
}

impl Forecaster for AnyForecaster {
    fn shape(&self) -> ImageShape {
        match &self.kind {
            System2Choice::Unet(s) => s.shape(),
            System2Choice::Zero(z) => z.0,
            System2Choice::Oracle(s, _) => *s,
        }
    }
    fn forecast(&mut self, input: &ForecastInput<'_>, out: &mut [f16]) -> Result<Freshness, Error> {
        match &mut self.kind {
            System2Choice::Unet(s) => {
                let t0 = Instant::now();
                let r = s.forecast(input, out);
                self.last_ms = Some(t0.elapsed().as_secs_f64() * 1e3);
                r.map(|()| Freshness::Fresh)
            }
            System2Choice::Zero(z) => z.forecast(input, out),
            System2Choice::Oracle(_, f) if f.len() == out.len() => {
                out.copy_from_slice(f);
                Ok(Freshness::Fresh)
            }
            System2Choice::Oracle(..) => Err(Error::Missing(Slot::Forecast)),
        }
    }
}

/// Which System 1 maps the forecast to actions.
#[derive(Debug)]
#[allow(clippy::large_enum_variant, reason = "one per controller, which lives as long as the factory")]
pub enum System1Choice {
    /// The ViT-T (LTM-S, sys1-only).
    Vit(LearnedSystem1<'static, TractVit>),
    /// The hand-crafted mapping (LTM-H); it needs the episode's camera, so it is set when the
    /// episode starts (`None` before).
    Hand(Option<LtmH>),
    /// The table-plane mapping (LTM-planar), set when the episode starts like LTM-H.
    Planar(Option<LtmPlanar>),
}

/// System 1 behind the controller, timed.
#[derive(Debug)]
pub struct AnyMapper {
    /// The mapping.
    pub kind: System1Choice,
    /// Duration of the last `act` (ms), until the policy takes it.
    pub(super) last_ms: Option<f64>,
}

impl AnyMapper {
    /// Takes the duration of the last `act` (ms), if one ran since the last take.
    pub fn take_ms(&mut self) -> Option<f64> {
        self.last_ms.take()
    }

    /// LTM-H, when it is the mapping and the episode has started.
    pub fn hand(&self) -> Option<&LtmH> {
        match &self.kind {
            System1Choice::Hand(h) => h.as_ref(),
            _ => None,
        }
    }

    /// The table-plane mapping, when it is System 1.
    pub fn planar(&self) -> Option<&LtmPlanar> {
        match &self.kind {
            System1Choice::Planar(p) => p.as_ref(),
            _ => None,
        }
    }
}

impl ActionMapper for AnyMapper {
    fn plan(&mut self, forecast: &[f16], start: &Observation<'_>) -> Result<(), Error> {
        match &mut self.kind {
            System1Choice::Vit(v) => ActionMapper::plan(v, forecast, start),
            System1Choice::Hand(Some(h)) => h.plan(forecast, start),
            System1Choice::Planar(Some(p)) => p.plan(forecast, start),
            System1Choice::Hand(None) | System1Choice::Planar(None) => Err(Error::NotReady),
        }
    }
    fn reset(&mut self) {
        match &mut self.kind {
            System1Choice::Hand(Some(h)) => ActionMapper::reset(h),
            System1Choice::Planar(Some(p)) => ActionMapper::reset(p),
            _ => {}
        }
    }
    fn act(&mut self, forecast: &[f16], start_rgb: &[u8], current: &Observation<'_>, j: usize) -> Result<Act, Error> {
        let t0 = Instant::now();
        let r = match &mut self.kind {
            System1Choice::Vit(v) => ActionMapper::act(v, forecast, start_rgb, current, j),
            System1Choice::Hand(Some(h)) => h.act(forecast, start_rgb, current, j),
            System1Choice::Planar(Some(p)) => p.act(forecast, start_rgb, current, j),
            System1Choice::Hand(None) | System1Choice::Planar(None) => Err(Error::NotReady),
        };
        self.last_ms = Some(t0.elapsed().as_secs_f64() * 1e3);
        r
    }
}

/// The controller type of the host policies (it owns its buffers).
pub type Ctl = Controller<'static, AnyForecaster, AnyMapper>;

/// Loads models once, builds controllers and hands them to episodes.
#[derive(Debug)]
pub struct Factory {
    pub(super) variant: Variant,
    /// System 2 is the simulator's oracle, following this expert.
    pub(super) oracle: Option<OracleShadow>,
    pub(super) args: LtmArgs,
    pub(super) shape: ImageShape,
    unet: Option<ModelEntry>,
    vit: Option<ModelEntry>,
    /// Steps 0 without a U-Net (oracle, sys1-only).
    schedule: Schedule,
    pool: Mutex<Vec<Ctl>>,
    texts: Mutex<TextCache>,
    encoder: Mutex<Option<ltm_text::TextEncoder>>,
    /// The networks as loaded from their files, once; every controller runs a fork of them
    /// (plan and weights shared, state its own).
    loaded: Mutex<Loaded>,
}

/// The loaded networks of a factory (each `None` until first needed).
#[derive(Debug, Default)]
struct Loaded {
    unet: Option<TractUnet>,
    vit: Option<TractVit>,
}

impl Factory {
    /// Reads the manifest and checks the models the policy needs (loaded lazily, per
    /// episode slot).
    pub fn new(variant: Variant, args: &LtmArgs, size: usize) -> Result<Self> {
        let shape = ImageShape { height: size, width: size };
        let m = &args.model;
        let manifest = Manifest::read(&m.models)?;
        let oracle = OracleShadow::parse(&m.model).filter(|_| variant != Variant::Sys1Only);
        let unet = match variant {
            Variant::Sys1Only => None,
            _ if oracle.is_some() => None,
            _ => Some(manifest.system2(&m.model, size)?),
        };
        let vit = match variant {
            Variant::LtmH | Variant::LtmPlanar => None,
            _ => Some(manifest.system1(&m.system1, size)?),
        };
        let schedule = match &unet {
            Some(u) => u.schedule(m.steps, m.steps_offset)?,
            // no U-Net: no sampler, so no offset either
            None => Schedule { steps: m.steps.unwrap_or(0), steps_offset: 0 },
        };
        if args.k == 0 {
            bail!("--k must be at least 1");
        }
        Ok(Factory {
            variant,
            oracle,
            args: args.clone(),
            shape,
            unet,
            vit,
            schedule,
            pool: Mutex::new(vec![]),
            texts: Mutex::new(TextCache::new(TEXT_CACHE)),
            encoder: Mutex::new(None),
            loaded: Mutex::new(Loaded::default()),
        })
    }

    /// The controller policy.
    pub fn variant(&self) -> Variant {
        self.variant
    }

    /// The image shape the models take.
    pub fn shape(&self) -> ImageShape {
        self.shape
    }

    /// The controller options.
    pub fn args(&self) -> &LtmArgs {
        &self.args
    }

    /// Whether System 2 is the simulator's oracle (needs the simulator).
    pub fn is_oracle(&self) -> bool {
        self.oracle.is_some()
    }

    /// Whose look-ahead the oracle forecasts, when System 2 is the oracle.
    pub fn oracle(&self) -> Option<OracleShadow> {
        self.oracle
    }

    /// The manifest entries of the networks in use (System 2, System 1).
    pub fn models(&self) -> (Option<&ModelEntry>, Option<&ModelEntry>) {
        (self.unet.as_ref(), self.vit.as_ref())
    }

    /// DDIM steps per forecast.
    pub fn steps(&self) -> usize {
        self.schedule.steps
    }

    /// What is added to every DDIM timestep.
    pub fn steps_offset(&self) -> u32 {
        self.schedule.steps_offset
    }

    /// The System-2 sampler schedule (`steps=2 steps-offset=250`), when a U-Net runs.
    pub fn schedule(&self) -> Option<String> {
        self.unet.as_ref().map(|_| self.schedule.to_string())
    }

    /// What an episode's outcome depends on besides the policy label: each model's file and
    /// sha256, the schedule, previous-motion source and k (the key of an evaluation log).
    pub fn identity(&self) -> String {
        let m = |e: &Option<ModelEntry>| e.as_ref().map_or("none".to_owned(), |e| format!("{} {}", e.file, e.sha256));
        format!(
            "system2 {}; system1 {}; steps {} offset {}; prev {:?}; k {}",
            self.oracle.map_or_else(|| m(&self.unet), |o| o.name().to_owned()),
            m(&self.vit),
            self.schedule.steps,
            self.schedule.steps_offset,
            self.args.prev_flow,
            self.args.k
        )
    }

    /// One line describing the models in use.
    pub fn describe(&self) -> String {
        let Schedule { steps, steps_offset } = self.schedule;
        let u = match (&self.unet, self.oracle) {
            (Some(u), _) if steps_offset == 0 => format!("{} ({steps} DDIM steps)", u.file),
            (Some(u), _) => format!("{} ({steps} DDIM steps, offset {steps_offset})", u.file),
            (None, Some(o)) => o.describe().into(),
            (None, None) => "none".into(),
        };
        let v = match self.variant {
            Variant::LtmH => "LTM-H (depth + segmentation)".into(),
            Variant::LtmPlanar => "LTM-planar (camera calibration + table plane)".into(),
            _ => self.vit.as_ref().map_or("none".into(), |v| v.file.clone()),
        };
        format!("System 2: {u}; System 1: {v}; prev motion: {:?}; k = {}", self.args.prev_flow, self.args.k)
    }

    /// The sentence embedding of `sentence` as System 2 takes it. The last [`TEXT_CACHE`]
    /// sentences are kept; an older one is encoded again.
    pub fn text(&self, sentence: &str) -> Result<Embedding> {
        let mut texts = self.texts.lock().map_err(|_| anyhow::anyhow!("text cache poisoned"))?;
        texts.get_or_embed(sentence, |s| {
            let mut enc = self.encoder.lock().map_err(|_| anyhow::anyhow!("text encoder poisoned"))?;
            if enc.is_none() {
                *enc = Some(ltm_text::TextEncoder::load(ltm_text::default_model_dir())?);
            }
            text::embed(enc.as_ref().context("text encoder")?, s)
        })
    }

    fn loaded(&self) -> Result<std::sync::MutexGuard<'_, Loaded>> {
        self.loaded.lock().map_err(|_| anyhow::anyhow!("loaded models poisoned"))
    }

    /// A U-Net runner of its own: a fork of the one loaded from the file (loaded at the first
    /// call).
    fn unet(&self, u: &ModelEntry) -> Result<TractUnet> {
        let mut l = self.loaded()?;
        if l.unet.is_none() {
            let opts = RunnerOptions { threads: self.args.model_threads };
            l.unet = Some(
                TractUnet::load_with(&u.path, self.shape, &opts)
                    .with_context(|| format!("loading System 2 {}", u.path.display()))?,
            );
        }
        let net = l.unet.as_ref().context("System 2 not loaded")?;
        net.fork()
            .map_err(|e| anyhow::anyhow!("System 2 {}: {e}: {}", u.path.display(), net.last_error().unwrap_or("")))
    }

    /// A ViT-T runner of its own, forked like [`Factory::unet`].
    fn vit(&self, v: &ModelEntry) -> Result<TractVit> {
        let mut l = self.loaded()?;
        if l.vit.is_none() {
            let opts = RunnerOptions { threads: self.args.model_threads };
            l.vit = Some(
                TractVit::load_with(&v.path, self.shape, &opts)
                    .with_context(|| format!("loading System 1 {}", v.path.display()))?,
            );
        }
        let net = l.vit.as_ref().context("System 1 not loaded")?;
        net.fork()
            .map_err(|e| anyhow::anyhow!("System 1 {}: {e}: {}", v.path.display(), net.last_error().unwrap_or("")))
    }

    /// A System 2 of its own, as every controller of this factory runs it (the U-Net loaded
    /// once per factory and forked, its buffers owned; `oracle`: fed by the caller before each
    /// call). `host eval-forecast` calls it without a controller.
    pub fn forecaster(&self) -> Result<AnyForecaster> {
        let shape = self.shape;
        let kind = match &self.unet {
            Some(u) => {
                let net = self.unet(u)?;
                let ddim = u.ddim(self.schedule.steps, self.schedule.steps_offset)?;
                System2Choice::Unet(Box::new(System2::new(net, ddim, System2Buffers::owned(shape))?))
            }
            None if self.oracle.is_some() => System2Choice::Oracle(shape, vec![]),
            None => System2Choice::Zero(ZeroForecast(shape)),
        };
        Ok(AnyForecaster { kind, last_ms: None })
    }

    /// A new controller on freshly loaded models (the pool is not consulted).
    pub fn build(&self) -> Result<Ctl> {
        let shape = self.shape;
        let sys2 = self.forecaster()?;
        let system1 = match &self.vit {
            Some(v) => {
                let net = self.vit(v)?;
                System1Choice::Vit(LearnedSystem1::new(net, Storage::filled(f16::ZERO, config::vit_input_len(shape)))?)
            }
            None if self.variant == Variant::LtmPlanar => System1Choice::Planar(None),
            None => System1Choice::Hand(None),
        };
        let flow = match self.args.prev_flow {
            PrevMotionSource::Core => {
                Some(DenseFlow::new(shape, FlowConfig::FAST, Storage::filled(0.0f32, flow::scratch_len(shape)))?)
            }
            _ => None,
        };
        let cfg = ControllerConfig {
            replan_every: self.args.k,
            prev_motion: self.args.prev_flow.prev_motion(),
            early_replan: self.variant.hand_crafted(),
            min_replan_gap: 2,
            seed: 0,
            safety: ltm_sim::arm::safety(),
        };
        let mapper = AnyMapper { kind: system1, last_ms: None };
        let zero_text = [f16::ZERO; text::TEXT_LEN];
        let bufs = ControllerBuffers::owned(shape);
        Ok(Controller::new(cfg, sys2, mapper, flow, &zero_text, bufs)?)
    }

    /// A pooled controller, or a new one; hand it back with [`Factory::give_back`].
    pub fn take(&self) -> Result<Ctl> {
        let popped = self.pool.lock().map_err(|_| anyhow::anyhow!("controller pool poisoned"))?.pop();
        match popped {
            Some(c) => Ok(c),
            None => self.build(),
        }
    }

    /// Hands a controller back for the next episode (dropped when the pool is full).
    pub fn give_back(&self, ctl: Ctl) {
        if let Ok(mut pool) = self.pool.lock()
            && pool.len() < POOL_MAX
        {
            pool.push(ctl);
        }
    }

    /// A policy for one episode (`camera` is the view it sees).
    pub fn policy(&self, task: Task, camera: &'static str, seed: u64) -> Result<LtmPolicy<'_>> {
        Ok(LtmPolicy::new(self, self.take()?, task, camera, seed))
    }
}
