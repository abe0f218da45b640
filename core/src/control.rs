//! The hierarchical controller (paper §3 "Inference"): System 2 forecasts the pixel motion
//! ŷ(i, i+k) every `k` control steps, System 1 maps it to an action at every step in between,
//! â(i+j) = F(ŷ(i, i+k), x_i, x_{i+j}) (paper eq. 3).
//!
//! - The first forecast of an episode is conditioned on zero motion; every later one on the
//!   motion from the current frame back to the frame of the previous forecast, y(i, i−k),
//!   expressed relative to the current frame (appendix "Relative Pixel Motion"). Where it
//!   comes from is a [`PrevMotion`] choice: the core's dense flow, a caller-provided field
//!   (e.g. the simulator's exact motion, for ablations) or always zero.
//! - System 1 can ask for an early forecast ([`Replan`]): LTM-H does when its subgoal is
//!   reached or the hand stalls.
//! - [`Controller::step`] never fails: every action leaves through [`Safety`] (clamped to the
//!   action space and the workspace), and a NaN/Inf in the observation, a model error or a
//!   mapper error gives the *hold* action (no motion, gripper unchanged) with the [`Fault`]
//!   that caused it. After a fault the next step forecasts again.
//!
//! All buffers are handed in once ([`ControllerBuffers`]); a step allocates nothing.

use half::f16;

use crate::config::{self, ACTION_DIM, ImageShape, TEXT_LEN};
use crate::error::{Error, Slot, Stage, check_len};
use crate::flow::DenseFlow;
use crate::model::Denoiser;
use crate::motion;
use crate::storage::Storage;
use crate::system2::System2;

pub use crate::system2::ForecastInput;

/// What the robot senses at one control step. Frames are interleaved `H×W×3` RGB bytes at
/// the controller's shape; `depth` and `seg` (`H×W`, optional) feed mappings that lift pixels
/// to 3D (LTM-H); `ee` is the end-effector position in the world frame (m).
#[derive(Debug, Clone, Copy)]
pub struct Observation<'a> {
    /// Camera frame.
    pub rgb: &'a [u8],
    /// Metric depth along the optical axis (m), when a depth camera is there.
    pub depth: Option<&'a [f32]>,
    /// Segment id per pixel (body id in simulation; −1 = background), when available.
    pub seg: Option<&'a [i32]>,
    /// End-effector position, world frame (m).
    pub ee: [f32; 3],
}

impl Observation<'_> {
    /// Checks every slice against `shape` and every float for NaN/Inf.
    pub fn validate(&self, shape: ImageShape) -> Result<(), Error> {
        check_len(Slot::Frame, config::frame_len(shape), self.rgb.len())?;
        if let Some(d) = self.depth {
            check_len(Slot::Depth, shape.pixels(), d.len())?;
            if !d.iter().all(|v| v.is_finite()) {
                return Err(Error::NonFinite(Stage::Observation));
            }
        }
        if let Some(s) = self.seg {
            check_len(Slot::Segmentation, shape.pixels(), s.len())?;
        }
        if !self.ee.iter().all(|v| v.is_finite()) {
            return Err(Error::NonFinite(Stage::Observation));
        }
        Ok(())
    }
}

/// What a [`Forecaster::forecast`] call wrote into `out`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Freshness {
    /// A forecast made from this frame.
    Fresh,
    /// System 2 is late (it runs elsewhere): the last valid forecast again. System 1 keeps
    /// the plan it made of it.
    Kept,
}

/// System 2 as the controller sees it: anything that writes an encoded forecast ŷ(i, i+k).
///
/// ```
/// use ltm_core::config::{flow_len, frame_len, ImageShape};
/// use ltm_core::control::{ForecastInput, Forecaster, Freshness, ZeroForecast};
/// use ltm_core::f16;
///
/// let shape = ImageShape { height: 8, width: 8 };
/// let mut s2 = ZeroForecast(shape); // the "only System 1" ablation
/// let (frame, text) = (vec![0u8; frame_len(shape)], [f16::ZERO; 384]);
/// let mut out = vec![f16::ZERO; flow_len(shape)];
/// assert_eq!(s2.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 7 }, &mut out), Ok(Freshness::Fresh));
/// assert!(out.iter().all(|v| v.to_f32() == 0.5)); // zero motion, encoded
/// ```
pub trait Forecaster {
    /// The image shape of frames and fields.
    fn shape(&self) -> ImageShape;
    /// Forecasts from `input` (x_i, the encoded previous motion, the sentence embedding, a
    /// noise seed) into `out` (`[2, H, W]`, encoded), and says whether that forecast is new or
    /// the last one kept.
    fn forecast(&mut self, input: &ForecastInput<'_>, out: &mut [f16]) -> Result<Freshness, Error>;
    /// A new forecast is waiting to be picked up (a forecaster that runs elsewhere): the
    /// controller then forecasts early, as when System 1 asks for it. Default: never.
    fn fresh_pending(&self) -> bool {
        false
    }
}

impl<D: Denoiser> Forecaster for System2<'_, D> {
    fn shape(&self) -> ImageShape {
        System2::shape(self)
    }
    fn forecast(&mut self, input: &ForecastInput<'_>, out: &mut [f16]) -> Result<Freshness, Error> {
        System2::forecast(self, input, out).map(|()| Freshness::Fresh)
    }
}

/// The "no System 2" ablation (the paper's "only learned Sys-1"): every forecast is zero
/// motion, at no cost.
#[derive(Debug, Clone, Copy)]
pub struct ZeroForecast(pub ImageShape);

impl Forecaster for ZeroForecast {
    fn shape(&self) -> ImageShape {
        self.0
    }
    fn forecast(&mut self, input: &ForecastInput<'_>, out: &mut [f16]) -> Result<Freshness, Error> {
        check_len(Slot::Frame, config::frame_len(self.0), input.frame.len())?;
        check_len(Slot::Forecast, config::flow_len(self.0), out.len())?;
        motion::fill_zero_motion(out);
        Ok(Freshness::Fresh)
    }
}

/// Why System 1 asks for a forecast before `k` steps are up.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Replan {
    /// The motion of the current forecast has been carried out (subgoal reached).
    Converged,
    /// The hand stopped moving although the forecast says it should.
    Stalled,
}

/// One System-1 answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Act {
    /// `[dx, dy, dz, grip]`; the controller clamps it.
    pub action: [f32; ACTION_DIM],
    /// Ask for a forecast at the next step.
    pub replan: Option<Replan>,
}

/// System 1: maps the current forecast to an action at every control step.
///
/// ```
/// use ltm_core::control::{Act, ActionMapper, Observation};
/// use ltm_core::{Error, f16};
///
/// /// Moves the hand by the forecast's mean motion (a toy; LTM-H lifts it to 3D).
/// #[derive(Default)]
/// struct MeanMotion(Option<[f32; 2]>);
///
/// impl ActionMapper for MeanMotion {
///     fn plan(&mut self, forecast: &[f16], _start: &Observation<'_>) -> Result<(), Error> {
///         let (u, v) = forecast.split_at(forecast.len() / 2);
///         let mean = |c: &[f16]| c.iter().map(|x| x.to_f32() - 0.5).sum::<f32>() / c.len() as f32;
///         self.0 = Some([mean(u), mean(v)]);
///         Ok(())
///     }
///     fn act(&mut self, _: &[f16], _: &[u8], _: &Observation<'_>, _j: usize) -> Result<Act, Error> {
///         let [dx, dy] = self.0.ok_or(Error::NotReady)?; // act before plan is an error, not a panic
///         Ok(Act { action: [dx, dy, 0.0, -1.0], replan: None })
///     }
/// }
///
/// let frame = [0u8; 12];
/// let obs = Observation { rgb: &frame, depth: None, seg: None, ee: [0.0; 3] };
/// let mut m = MeanMotion::default();
/// assert_eq!(m.act(&[], &frame, &obs, 0), Err(Error::NotReady));
/// m.plan(&[f16::from_f32(0.75); 8], &obs).unwrap();
/// assert_eq!(m.act(&[], &frame, &obs, 0).unwrap().action, [0.25, 0.25, 0.0, -1.0]);
/// ```
///
/// [`Controller`] shows one in the loop.
pub trait ActionMapper {
    /// Called once per new forecast, with the observation it was made from (x_i). A mapping
    /// that lifts the forecast to 3D does its work here.
    fn plan(&mut self, forecast: &[f16], start: &Observation<'_>) -> Result<(), Error>;
    /// The action at the current observation `current` (x_{i+j}, `j` steps after the
    /// forecast; `j = 0` right after [`ActionMapper::plan`]). `start_rgb` is x_i.
    fn act(&mut self, forecast: &[f16], start_rgb: &[u8], current: &Observation<'_>, j: usize) -> Result<Act, Error>;
    /// Forgets the episode (called by [`Controller::reset`]).
    fn reset(&mut self) {}
}

/// Where the previous motion y(i, i−k) of every forecast after the first comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PrevMotion {
    /// The core's dense optical flow from the current frame to the previous forecast's frame.
    Estimated,
    /// Handed in by the caller at each forecast step (e.g. the simulator's exact motion).
    Provided,
    /// Always zero motion (ablation).
    Zero,
}

/// The workspace box and action scale every action is clamped to.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Safety {
    /// Reachable end-effector box `[min, max]` per world axis (m).
    pub workspace: [[f32; 2]; 3],
    /// Metres the position target moves per unit of action per control step.
    pub action_scale: f32,
}

impl Safety {
    /// The action inside [-1, 1] and such that `ee + action_scale · a` stays in the box (a
    /// component that would push further out of the box is zeroed). `None` on NaN/Inf.
    pub fn clamp(&self, ee: [f32; 3], a: [f32; ACTION_DIM]) -> Option<[f32; ACTION_DIM]> {
        if !a.iter().chain(ee.iter()).all(|v| v.is_finite()) {
            return None;
        }
        let mut out = a.map(|v| v.clamp(-1.0, 1.0));
        for i in 0..3 {
            let [lo, hi] = self.workspace[i];
            let lo_a = ((lo - ee[i]) / self.action_scale).min(0.0);
            let hi_a = ((hi - ee[i]) / self.action_scale).max(0.0);
            out[i] = out[i].clamp(lo_a, hi_a);
        }
        Some(out)
    }

    fn validate(&self) -> Result<(), Error> {
        let box_ok = self.workspace.iter().all(|[lo, hi]| lo.is_finite() && hi.is_finite() && lo < hi);
        if !(box_ok && self.action_scale.is_finite() && self.action_scale > 0.0) {
            return Err(Error::Config("safety: workspace needs min < max and action_scale > 0"));
        }
        Ok(())
    }
}

/// Controller settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    /// Control steps between System-2 calls (k ≥ 1).
    pub replan_every: usize,
    /// Source of the previous motion.
    pub prev_motion: PrevMotion,
    /// Whether System 1's [`Replan`] requests trigger an early forecast.
    pub early_replan: bool,
    /// Fewest steps between two forecasts, even when System 1 asks earlier (≥ 1).
    pub min_replan_gap: usize,
    /// Seed of the first forecast's noise; forecast `n` uses `seed + n`.
    pub seed: u64,
    /// Action limits.
    pub safety: Safety,
}

/// Storage for one controller: borrowed (firmware statics) or owned (host `Vec`s).
#[derive(Debug)]
pub struct ControllerBuffers<'a> {
    /// `[2, H, W]`: the current forecast ŷ(i, i+k), encoded.
    pub forecast: Storage<'a, f16>,
    /// `[2, H, W]`: the previous motion of the next forecast, encoded.
    pub prev: Storage<'a, f16>,
    /// `H×W×3`: the frame x_i of the current forecast.
    pub start_rgb: Storage<'a, u8>,
}

impl<'a> ControllerBuffers<'a> {
    /// Elements needed for `shape`: `(forecast, prev, start_rgb)`.
    pub const fn lens(shape: ImageShape) -> (usize, usize, usize) {
        (config::flow_len(shape), config::flow_len(shape), config::frame_len(shape))
    }

    /// The buffers from slices or `Vec`s of [`ControllerBuffers::lens`] elements.
    pub fn new(
        forecast: impl Into<Storage<'a, f16>>,
        prev: impl Into<Storage<'a, f16>>,
        start_rgb: impl Into<Storage<'a, u8>>,
    ) -> Self {
        ControllerBuffers { forecast: forecast.into(), prev: prev.into(), start_rgb: start_rgb.into() }
    }
}

#[cfg(feature = "alloc")]
impl ControllerBuffers<'static> {
    /// Zeroed heap buffers for `shape`, freed with the controller.
    pub fn owned(shape: ImageShape) -> Self {
        let (nf, np, ns) = Self::lens(shape);
        ControllerBuffers::new(Storage::filled(f16::ZERO, nf), Storage::filled(f16::ZERO, np), Storage::filled(0, ns))
    }
}

/// Why a step held instead of acting.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fault {
    /// The observation was malformed or held NaN/Inf.
    Observation(Error),
    /// The previous motion could not be computed (or was not provided).
    PrevMotion(Error),
    /// System 2 failed; the step holds and the next forecasts again.
    Forecast(Error),
    /// System 1 failed.
    Mapper(Error),
    /// System 1 gave a NaN/Inf action.
    NonFiniteAction,
}

impl core::fmt::Display for Fault {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            Fault::Observation(e) => write!(f, "bad observation: {e}"),
            Fault::PrevMotion(e) => write!(f, "previous motion: {e}"),
            Fault::Forecast(e) => write!(f, "System 2: {e}"),
            Fault::Mapper(e) => write!(f, "System 1: {e}"),
            Fault::NonFiniteAction => f.write_str("System 1 gave NaN/Inf"),
        }
    }
}

/// What one control step decided.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    /// The action to send (always finite, clamped).
    pub action: [f32; ACTION_DIM],
    /// System 2 ran at this step (successfully) and handed over a new or a kept forecast.
    pub forecast: Option<Freshness>,
    /// Steps since the forecast in use (`j`).
    pub j: usize,
    /// System 1 asked for an early forecast at the next step.
    pub replan: Option<Replan>,
    /// Set when the step held: the action is the hold action and this says why.
    pub fault: Option<Fault>,
}

/// The hierarchical controller: one System 2, one System 1, one episode at a time.
///
/// ```
/// use ltm_core::config::{ImageShape, frame_len};
/// use ltm_core::control::*;
/// use ltm_core::{Error, f16};
///
/// /// System 1 that always pushes +x and asks for a new forecast once it has acted twice.
/// struct PushX;
///
/// impl ActionMapper for PushX {
///     fn plan(&mut self, _forecast: &[f16], _start: &Observation<'_>) -> Result<(), Error> {
///         Ok(())
///     }
///     fn act(&mut self, _: &[f16], _: &[u8], _: &Observation<'_>, j: usize) -> Result<Act, Error> {
///         Ok(Act { action: [3.0, 0.0, 0.0, -1.0], replan: (j == 2).then_some(Replan::Converged) })
///     }
/// }
///
/// let s = ImageShape { height: 8, width: 8 };
/// let safety = Safety { workspace: [[-0.3, 0.3], [0.2, 0.7], [0.0, 0.4]], action_scale: 0.01 };
/// let cfg = ControllerConfig {
///     replan_every: 10,
///     prev_motion: PrevMotion::Zero,
///     early_replan: true,
///     min_replan_gap: 2,
///     seed: 0,
///     safety,
/// };
/// let text = [f16::ZERO; 384];
/// let mut ctl = Controller::new(cfg, ZeroForecast(s), PushX, None, &text, ControllerBuffers::owned(s)).unwrap();
/// let frame = vec![0u8; frame_len(s)];
/// let obs = Observation { rgb: &frame, depth: None, seg: None, ee: [0.0, 0.4, 0.2] };
/// let steps: Vec<Decision> = (0..5).map(|_| ctl.step(&obs, None)).collect();
/// // System 2 at step 0, then early at step 3 (System 1 asked at j = 2); actions clamped
/// let forecast_at: Vec<usize> = (0..5).filter(|&i| steps[i].forecast.is_some()).collect();
/// assert_eq!(forecast_at, [0, 3]);
/// assert_eq!(steps[1].action, [1.0, 0.0, 0.0, -1.0]);
/// // bad data never fails the step: it holds, and says why
/// let bad = Observation { rgb: &frame[1..], ..obs };
/// assert!(matches!(ctl.step(&bad, None).fault, Some(Fault::Observation(Error::Length { .. }))));
/// ```
#[derive(Debug)]
pub struct Controller<'a, F: Forecaster, M: ActionMapper> {
    shape: ImageShape,
    cfg: ControllerConfig,
    system2: F,
    system1: M,
    flow: Option<DenseFlow<'a>>,
    /// The instruction's sentence embedding (a copy: the caller's may go away).
    text: [f16; TEXT_LEN],
    bufs: ControllerBuffers<'a>,
    /// Forecasts made this episode (also the next forecast's seed offset).
    forecasts: u64,
    /// Steps since the current forecast; `None` before the first.
    since: Option<usize>,
    replan_now: bool,
    /// The last step faulted: forecast again at the next one, whatever the cadence.
    retry: bool,
    last_grip: f32,
}

impl<'a, F: Forecaster, M: ActionMapper> Controller<'a, F, M> {
    /// Checks the configuration and every buffer against System 2's shape. `flow` is needed
    /// for [`PrevMotion::Estimated`] and must match the shape; `text` is the instruction's
    /// sentence embedding (`[1, 384]`, copied).
    pub fn new(
        cfg: ControllerConfig,
        system2: F,
        system1: M,
        flow: Option<DenseFlow<'a>>,
        text: &[f16],
        bufs: ControllerBuffers<'a>,
    ) -> Result<Self, Error> {
        let shape = system2.shape();
        config::validate_shape(shape)?;
        if cfg.replan_every == 0 || cfg.min_replan_gap == 0 {
            return Err(Error::Config("controller: replan_every and min_replan_gap must be ≥ 1"));
        }
        cfg.safety.validate()?;
        let (nf, np, ns) = ControllerBuffers::lens(shape);
        check_len(Slot::Forecast, nf, bufs.forecast.len())?;
        check_len(Slot::PrevMotion, np, bufs.prev.len())?;
        check_len(Slot::StartFrame, ns, bufs.start_rgb.len())?;
        let text = text_array(text)?;
        match (&flow, cfg.prev_motion) {
            (None, PrevMotion::Estimated) => {
                return Err(Error::Config("controller: PrevMotion::Estimated needs a dense-flow estimator"));
            }
            (Some(f), _) if f.shape() != shape => {
                return Err(Error::Config("controller: the flow estimator's shape differs from System 2's"));
            }
            _ => {}
        }
        Ok(Controller {
            shape,
            cfg,
            system2,
            system1,
            flow,
            text,
            bufs,
            forecasts: 0,
            since: None,
            replan_now: false,
            retry: false,
            last_grip: -1.0,
        })
    }

    /// Starts a new episode with `seed` (the next forecast is the episode's first: zero
    /// previous motion) and the instruction embedding `text` (copied).
    pub fn reset(&mut self, seed: u64, text: &[f16]) -> Result<(), Error> {
        self.text = text_array(text)?;
        self.cfg.seed = seed;
        self.system1.reset();
        self.forecasts = 0;
        self.since = None;
        self.replan_now = false;
        self.retry = false;
        self.last_grip = -1.0;
        Ok(())
    }

    /// The image shape of observations.
    pub fn shape(&self) -> ImageShape {
        self.shape
    }

    /// The configuration.
    pub fn config(&self) -> &ControllerConfig {
        &self.cfg
    }

    /// Forecasts made this episode.
    pub fn forecasts(&self) -> u64 {
        self.forecasts
    }

    /// The current forecast ŷ(i, i+k) (encoded; meaningless before the first).
    pub fn forecast(&self) -> &[f16] {
        &self.bufs.forecast
    }

    /// The previous motion the current forecast was conditioned on (encoded).
    pub fn prev_motion(&self) -> &[f16] {
        &self.bufs.prev
    }

    /// System 2, e.g. to read a backend's last error message.
    pub fn system2(&self) -> &F {
        &self.system2
    }

    /// System 2, mutably (e.g. to read and clear a runner's timings).
    pub fn system2_mut(&mut self) -> &mut F {
        &mut self.system2
    }

    /// System 1.
    pub fn system1(&self) -> &M {
        &self.system1
    }

    /// System 1, e.g. to give a mapping the next episode's camera before [`Controller::reset`].
    pub fn system1_mut(&mut self) -> &mut M {
        &mut self.system1
    }

    /// The hold action: no motion, gripper as last commanded.
    pub fn hold(&self) -> [f32; ACTION_DIM] {
        [0.0, 0.0, 0.0, self.last_grip]
    }

    /// Whether the next [`Controller::step`] runs System 2.
    pub fn forecast_due(&self) -> bool {
        match self.since {
            None => true,
            Some(_) if self.retry => true,
            Some(j) => j + 1 >= self.cfg.replan_every || (self.replan_now && j + 1 >= self.cfg.min_replan_gap),
        }
    }

    /// One control step. `provided_prev` is read only with [`PrevMotion::Provided`] at a
    /// forecast step after the first (encoded y(i, i−k) relative to `obs`).
    pub fn step(&mut self, obs: &Observation<'_>, provided_prev: Option<&[f16]>) -> Decision {
        match self.try_step(obs, provided_prev) {
            Ok(d) => {
                self.retry = false;
                d
            }
            Err(fault) => {
                // forecast again at the next step; keep the gripper as it is
                self.retry = true;
                Decision {
                    action: self.hold(),
                    forecast: None,
                    j: self.since.unwrap_or(0),
                    replan: None,
                    fault: Some(fault),
                }
            }
        }
    }

    fn try_step(&mut self, obs: &Observation<'_>, provided_prev: Option<&[f16]>) -> Result<Decision, Fault> {
        obs.validate(self.shape).map_err(Fault::Observation)?;
        let mut forecast = None;
        if self.forecast_due() {
            forecast = Some(self.run_system2(obs, provided_prev)?);
        } else if let Some(j) = self.since.as_mut() {
            *j += 1;
        }
        let j = self.since.unwrap_or(0);
        let act = self.system1.act(&self.bufs.forecast, &self.bufs.start_rgb, obs, j).map_err(Fault::Mapper)?;
        let action = self.cfg.safety.clamp(obs.ee, act.action).ok_or(Fault::NonFiniteAction)?;
        self.last_grip = action[3];
        // a request (System 1's, or a forecast waiting to be picked up) waits for the
        // minimum gap; a forecast clears it
        self.replan_now |= self.cfg.early_replan && (act.replan.is_some() || self.system2.fresh_pending());
        Ok(Decision { action, forecast, j, replan: act.replan, fault: None })
    }

    fn run_system2(&mut self, obs: &Observation<'_>, provided_prev: Option<&[f16]>) -> Result<Freshness, Fault> {
        let first = self.forecasts == 0;
        let have_prev = match self.cfg.prev_motion {
            _ if first => false,
            PrevMotion::Zero => false,
            PrevMotion::Provided => {
                let p = provided_prev.ok_or(Fault::PrevMotion(Error::Missing(Slot::PrevMotion)))?;
                check_len(Slot::PrevMotion, self.bufs.prev.len(), p.len()).map_err(Fault::PrevMotion)?;
                self.bufs.prev.copy_from_slice(p);
                true
            }
            PrevMotion::Estimated => {
                // `new` refuses Estimated without an estimator
                let f = self.flow.as_mut().ok_or(Fault::PrevMotion(Error::Missing(Slot::FlowScratch)))?;
                f.previous_motion(obs.rgb, &self.bufs.start_rgb, &mut self.bufs.prev).map_err(Fault::PrevMotion)?;
                true
            }
        };
        if !have_prev {
            motion::fill_zero_motion(&mut self.bufs.prev);
        }
        let prev = if have_prev { Some(&*self.bufs.prev) } else { None };
        let seed = self.cfg.seed.wrapping_add(self.forecasts);
        let fresh = self
            .system2
            .forecast(&ForecastInput { frame: obs.rgb, prev, text: &self.text, seed }, &mut self.bufs.forecast)
            .map_err(Fault::Forecast)?;
        self.bufs.start_rgb.copy_from_slice(obs.rgb);
        self.forecasts += 1;
        self.since = Some(0);
        self.replan_now = false;
        if fresh == Freshness::Fresh {
            self.system1.plan(&self.bufs.forecast, obs).map_err(Fault::Mapper)?;
        }
        Ok(fresh)
    }
}

/// The sentence embedding as the controller keeps it.
fn text_array(text: &[f16]) -> Result<[f16; TEXT_LEN], Error> {
    check_len(Slot::Text, TEXT_LEN, text.len())?;
    let mut t = [f16::ZERO; TEXT_LEN];
    t.copy_from_slice(text);
    Ok(t)
}

impl<A: crate::model::ActionHead> ActionMapper for crate::system1::LearnedSystem1<'_, A> {
    fn plan(&mut self, _: &[f16], _: &Observation<'_>) -> Result<(), Error> {
        Ok(())
    }
    fn act(&mut self, forecast: &[f16], start_rgb: &[u8], current: &Observation<'_>, _: usize) -> Result<Act, Error> {
        let action = crate::system1::LearnedSystem1::act(self, forecast, start_rgb, current.rgb)?;
        Ok(Act { action, replan: None })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::PROFILE_64;

    const SHAPE: ImageShape = ImageShape { height: 8, width: 8 };

    /// Records what it was asked; writes a constant field or fails on demand.
    struct MockSys2 {
        calls: std::vec::Vec<(u64, Option<f32>)>,
        fail: bool,
    }
    impl Forecaster for MockSys2 {
        fn shape(&self) -> ImageShape {
            SHAPE
        }
        fn forecast(&mut self, input: &ForecastInput<'_>, out: &mut [f16]) -> Result<Freshness, Error> {
            self.calls.push((input.seed, input.prev.map(|p| p[0].to_f32())));
            if self.fail {
                return Err(Error::Model(crate::ModelError::Backend));
            }
            out.iter_mut().for_each(|v| *v = f16::from_f32(0.6));
            Ok(Freshness::Fresh)
        }
    }

    struct MockSys1 {
        replan_at: Option<usize>,
        action: [f32; 4],
        plans: usize,
    }
    impl ActionMapper for MockSys1 {
        fn plan(&mut self, _: &[f16], _: &Observation<'_>) -> Result<(), Error> {
            self.plans += 1;
            Ok(())
        }
        fn act(&mut self, _: &[f16], _: &[u8], _: &Observation<'_>, j: usize) -> Result<Act, Error> {
            Ok(Act { action: self.action, replan: (Some(j) == self.replan_at).then_some(Replan::Converged) })
        }
    }

    const SAFETY: Safety = Safety { workspace: [[-0.3, 0.3], [0.2, 0.7], [0.0, 0.4]], action_scale: 0.01 };

    fn cfg(k: usize, prev: PrevMotion) -> ControllerConfig {
        ControllerConfig {
            replan_every: k,
            prev_motion: prev,
            early_replan: true,
            min_replan_gap: 2,
            seed: 100,
            safety: SAFETY,
        }
    }

    struct Store {
        forecast: [f16; 128],
        prev: [f16; 128],
        start: [u8; 192],
        text: [f16; 384],
    }
    impl Store {
        fn new() -> Self {
            Store { forecast: [f16::ZERO; 128], prev: [f16::ZERO; 128], start: [0; 192], text: [f16::ZERO; 384] }
        }
    }

    fn obs(rgb: &[u8]) -> Observation<'_> {
        Observation { rgb, depth: None, seg: None, ee: [0.0, 0.4, 0.2] }
    }

    fn controller<'a>(s: &'a mut Store, c: ControllerConfig, s1: MockSys1) -> Controller<'a, MockSys2, MockSys1> {
        let bufs = ControllerBuffers::new(&mut s.forecast, &mut s.prev, &mut s.start);
        Controller::new(c, MockSys2 { calls: vec![], fail: false }, s1, None, &s.text, bufs).unwrap()
    }

    #[test]
    fn system2_runs_exactly_every_k_steps() {
        for k in [1, 3, 10] {
            let mut s = Store::new();
            let mut c =
                controller(&mut s, cfg(k, PrevMotion::Zero), MockSys1 { replan_at: None, action: [0.1; 4], plans: 0 });
            let rgb = [7u8; 192];
            let mut at = vec![];
            for step in 0..35 {
                let d = c.step(&obs(&rgb), None);
                assert!(d.fault.is_none());
                assert_eq!(d.j, step % k);
                if d.forecast.is_some() {
                    at.push(step);
                }
            }
            let want: Vec<usize> = (0..35).step_by(k).collect();
            assert_eq!(at, want, "k = {k}");
            assert_eq!(c.system1().plans, want.len());
            let seeds: Vec<u64> = c.system2().calls.iter().map(|c| c.0).collect();
            assert_eq!(seeds, (100..100 + want.len() as u64).collect::<Vec<_>>());
        }
    }

    #[test]
    fn early_replan_respects_the_minimum_gap() {
        let mut s = Store::new();
        let mut c =
            controller(&mut s, cfg(10, PrevMotion::Zero), MockSys1 { replan_at: Some(0), action: [0.0; 4], plans: 0 });
        let rgb = [7u8; 192];
        let at: Vec<usize> = (0..9).filter(|_| c.step(&obs(&rgb), None).forecast.is_some()).collect();
        // asks at j = 0 every time; min gap 2 → a forecast every second step
        assert_eq!(at.len(), 5);
        let mut s = Store::new();
        let mut c2 = cfg(10, PrevMotion::Zero);
        c2.early_replan = false;
        let mut c = controller(&mut s, c2, MockSys1 { replan_at: Some(0), action: [0.0; 4], plans: 0 });
        assert_eq!((0..9).filter(|_| c.step(&obs(&rgb), None).forecast.is_some()).count(), 1);
    }

    #[test]
    fn first_forecast_gets_zero_motion_and_later_ones_the_provided_field() {
        let mut s = Store::new();
        let mut c =
            controller(&mut s, cfg(2, PrevMotion::Provided), MockSys1 { replan_at: None, action: [0.0; 4], plans: 0 });
        let rgb = [7u8; 192];
        let given = [f16::from_f32(0.25); 128];
        for _ in 0..4 {
            assert!(c.step(&obs(&rgb), Some(&given)).fault.is_none());
        }
        assert_eq!(c.system2().calls.iter().map(|c| c.1).collect::<Vec<_>>(), vec![None, Some(0.25)]);
        // Provided but missing → a named fault and the hold action
        let _ = c.step(&obs(&rgb), None);
        let d = c.step(&obs(&rgb), None);
        assert_eq!(d.fault, Some(Fault::PrevMotion(Error::Missing(Slot::PrevMotion))), "{d:?}");
        assert_eq!(d.action, c.hold());
    }

    #[test]
    fn faults_hold_and_retry() {
        let mut s = Store::new();
        let mut c = controller(
            &mut s,
            cfg(10, PrevMotion::Zero),
            MockSys1 { replan_at: None, action: [0.5, 0.0, 0.0, 1.0], plans: 0 },
        );
        let rgb = [7u8; 192];
        assert_eq!(c.step(&obs(&rgb), None).action, [0.5, 0.0, 0.0, 1.0]);
        // NaN in the observation
        let mut o = obs(&rgb);
        o.ee[1] = f32::NAN;
        let d = c.step(&o, None);
        assert_eq!(d.fault, Some(Fault::Observation(Error::NonFinite(Stage::Observation))));
        assert_eq!(d.action, [0.0, 0.0, 0.0, 1.0], "hold keeps the gripper closed");
        // wrong frame size
        let d = c.step(&obs(&rgb[..10]), None);
        assert!(matches!(d.fault, Some(Fault::Observation(Error::Length { slot: Slot::Frame, .. }))));
        // the step after a fault forecasts again; a failing System 2 holds
        c.system2.fail = true;
        let d = c.step(&obs(&rgb), None);
        assert_eq!(d.fault, Some(Fault::Forecast(Error::Model(crate::ModelError::Backend))));
        c.system2.fail = false;
        let d = c.step(&obs(&rgb), None);
        assert!(d.forecast == Some(Freshness::Fresh) && d.fault.is_none());
        // NaN action
        c.system1.action = [f32::NAN, 0.0, 0.0, 0.0];
        assert_eq!(c.step(&obs(&rgb), None).fault, Some(Fault::NonFiniteAction));
    }

    #[test]
    fn actions_stay_in_the_action_space_and_workspace() {
        let s = SAFETY;
        assert_eq!(s.clamp([0.0, 0.4, 0.2], [3.0, -3.0, 0.5, 9.0]), Some([1.0, -1.0, 0.5, 1.0]));
        // at the +x wall: +x is cut to what is left, −x is free
        assert_eq!(s.clamp([0.295, 0.4, 0.2], [1.0, 0.0, 0.0, 0.0]).map(|a| (a[0] * 1e3).round()), Some(500.0));
        assert_eq!(s.clamp([0.31, 0.4, 0.2], [1.0, 0.0, 0.0, 0.0]).map(|a| a[0]), Some(0.0));
        assert_eq!(s.clamp([0.31, 0.4, 0.2], [-1.0, 0.0, 0.0, 0.0]).map(|a| a[0]), Some(-1.0));
        assert_eq!(s.clamp([0.0, 0.4, 0.0], [0.0, 0.0, -1.0, 0.0]).map(|a| a[2]), Some(0.0));
        assert_eq!(s.clamp([0.0, 0.4, 0.2], [0.0, f32::INFINITY, 0.0, 0.0]), None);
    }

    #[test]
    fn bad_configurations_are_named() {
        let mut s = Store::new();
        let bufs = ControllerBuffers::new(&mut s.forecast, &mut s.prev, &mut s.start);
        let s1 = MockSys1 { replan_at: None, action: [0.0; 4], plans: 0 };
        let r = Controller::new(
            cfg(10, PrevMotion::Estimated),
            MockSys2 { calls: vec![], fail: false },
            s1,
            None,
            &s.text,
            bufs,
        );
        assert!(matches!(r, Err(Error::Config(_))));
        let mut s = Store::new();
        let bufs = ControllerBuffers::new(&mut s.forecast[..5], &mut s.prev, &mut s.start);
        let s1 = MockSys1 { replan_at: None, action: [0.0; 4], plans: 0 };
        let r = Controller::new(
            cfg(10, PrevMotion::Zero),
            MockSys2 { calls: vec![], fail: false },
            s1,
            None,
            &s.text,
            bufs,
        );
        assert!(matches!(r, Err(Error::Length { slot: Slot::Forecast, .. })));
        let _ = PROFILE_64;
    }
}
