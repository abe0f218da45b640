//! The control task: one tick of the fixed-rate loop. Reads and checks the camera frame on
//! the bus, steps the core's [`Controller`] (System 1 = LTM-H, System 2 over the link),
//! supervises the forecast's age and the actuator's tracking, applies the defined safe
//! response and records execution times. Allocates nothing; never panics.

use half::f16;
use ltm_core::control::{
    Controller, ControllerBuffers, ControllerConfig, Fault, Freshness, Observation, PrevMotion, Safety,
};
use ltm_core::error::Error;
use ltm_core::flow::{DenseFlow, FlowConfig};
use ltm_core::ltm_h::LtmH;

use crate::bus::{FrameBus, FrameSlot};
use crate::clock::Timer;
use crate::fault::{FaultCounters, FaultKind, Response};
use crate::link::{LinkBuffers, LinkConfig, LinkForecaster};
use crate::memory::SHAPE;
use crate::monitor::{DeadlineMonitor, Task};

/// Firmware settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirmwareConfig {
    /// Loop period (µs).
    pub period_us: u32,
    /// System-2 cadence k (control steps between forecasts).
    pub k: usize,
    /// Ticks between camera frames.
    pub camera_every: u64,
    /// A frame older than this (ticks) is stale.
    pub stale_ticks: u64,
    /// Link timing.
    pub link: LinkConfig,
    /// Motion scale while slowed down (0..1).
    pub slow_factor: f32,
    /// Ticks of poor tracking before saturation is declared (and of good tracking to clear it).
    pub sat_ticks: u32,
    /// Commands shorter than this (m per tick) are not checked for tracking.
    pub sat_min_m: f32,
    /// Source of the previous motion.
    pub prev_motion: PrevMotion,
    /// Action limits (also gives the action scale).
    pub safety: Safety,
    /// Noise seed of the episode's first forecast.
    pub seed: u64,
    /// Host execution time × this = target execution time (deadline table).
    pub cpu_factor: f32,
}

/// The controller as the firmware links it.
///
/// System 1 is LTM-H. The link tells the controller when a forecast is a kept one (LTM-H's
/// plan then stays) and when a new one is waiting (the controller forecasts early).
pub type Ctl<'a> = Controller<'a, LinkForecaster<'a>, LtmH>;

/// Every buffer the control task borrows.
#[derive(Debug)]
pub struct FirmwareBuffers<'a> {
    /// Controller storage.
    pub ctl: ControllerBuffers<'a>,
    /// Sentence embedding (copied into the controller at init).
    pub text: &'a [f16],
    /// Dense-flow scratch ([`PrevMotion::Estimated`] only).
    pub flow_scratch: Option<&'a mut [f32]>,
    /// The last accepted frame.
    pub work: &'a mut FrameSlot,
    /// Link storage.
    pub link: LinkBuffers<'a>,
}

/// What the control task sends to the actuator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// `[dx, dy, dz, grip]`, finite, in [-1, 1].
    pub action: [f32; 4],
    /// The safe response in force at this tick, if any.
    pub response: Option<Response>,
}

/// Loop counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoopStats {
    /// Ticks run.
    pub ticks: u64,
    /// Ticks that sent the controller's own action.
    pub acted: u64,
    /// Ticks that held (any reason, startup included).
    pub held: u64,
    /// Ticks waiting for the episode's first forecast.
    pub waiting: u64,
    /// Forecast steps that planned on a new forecast.
    pub fresh_forecasts: u64,
    /// Controller faults of other kinds (observation, mapper).
    pub other_faults: u64,
}

#[derive(Debug, Clone, Copy, Default)]
struct Tracking {
    prev_ee: Option<[f32; 3]>,
    prev_cmd: [f32; 3],
    bad: u32,
    good: u32,
    active: bool,
}

enum FrameUse {
    Fresh,
    Reused,
    Hold,
}

/// The control task's state.
#[derive(Debug)]
pub struct Firmware<'a> {
    cfg: FirmwareConfig,
    ctl: Ctl<'a>,
    work: &'a mut FrameSlot,
    have_frame: bool,
    last_seq: u32,
    last_seen: u64,
    track: Tracking,
    /// Execution times per task.
    pub monitor: DeadlineMonitor,
    /// Fault detections and responses.
    pub faults: FaultCounters,
    /// Loop counters.
    pub stats: LoopStats,
}

/// The firmware in static storage.
pub type State = Firmware<'static>;

impl<'a> Firmware<'a> {
    /// Builds the link, System 1 wrapper, dense flow and controller over `bufs`.
    pub fn new(cfg: FirmwareConfig, ltm_h: LtmH, bufs: FirmwareBuffers<'a>) -> Result<Self, Error> {
        if !(cfg.slow_factor > 0.0 && cfg.slow_factor < 1.0) || cfg.camera_every == 0 || cfg.period_us == 0 {
            return Err(Error::Config("firmware: slow_factor in (0, 1), camera_every and period ≥ 1"));
        }
        let link = LinkForecaster::new(SHAPE, cfg.link, bufs.link)?;
        let flow = match bufs.flow_scratch {
            Some(s) => Some(DenseFlow::new(SHAPE, FlowConfig::FAST, s)?),
            None => None,
        };
        let ccfg = ControllerConfig {
            replan_every: cfg.k,
            prev_motion: cfg.prev_motion,
            early_replan: true,
            min_replan_gap: 2,
            seed: cfg.seed,
            safety: cfg.safety,
        };
        let ctl = Controller::new(ccfg, link, ltm_h, flow, bufs.text, bufs.ctl)?;
        Ok(Firmware {
            cfg,
            ctl,
            work: bufs.work,
            have_frame: false,
            last_seq: 0,
            last_seen: 0,
            track: Tracking::default(),
            monitor: DeadlineMonitor::new(cfg.period_us, cfg.k as u32, cfg.cpu_factor),
            faults: FaultCounters::default(),
            stats: LoopStats::default(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &FirmwareConfig {
        &self.cfg
    }

    /// The link (the co-processor side takes requests and answers through it).
    pub fn link(&self) -> &LinkForecaster<'a> {
        self.ctl.system2()
    }

    /// The link, mutably.
    pub fn link_mut(&mut self) -> &mut LinkForecaster<'a> {
        self.ctl.system2_mut()
    }

    /// The controller.
    pub fn controller(&self) -> &Ctl<'a> {
        &self.ctl
    }

    fn read_frame(&mut self, now: u64, bus: &FrameBus<'_>) -> FrameUse {
        let f = bus.front();
        if f.seq != 0 && f.seq != self.last_seq {
            self.last_seq = f.seq;
            self.last_seen = now;
            if f.checksum() != f.crc {
                self.faults.fault(FaultKind::CorruptFrame);
                return FrameUse::Hold;
            }
            if now.saturating_sub(f.stamp) > self.cfg.stale_ticks {
                self.faults.fault(FaultKind::StaleFrame);
                return FrameUse::Hold;
            }
            self.work.copy_from(f);
            self.have_frame = true;
            return FrameUse::Fresh;
        }
        if !self.have_frame {
            return FrameUse::Hold;
        }
        let gap = now.saturating_sub(self.last_seen);
        let missed = gap >= self.cfg.camera_every;
        if missed && gap.is_multiple_of(self.cfg.camera_every) {
            self.faults.fault(FaultKind::DroppedFrame);
        }
        if now.saturating_sub(self.work.stamp) > self.cfg.stale_ticks {
            FrameUse::Hold
        } else if missed {
            FrameUse::Reused
        } else {
            FrameUse::Fresh
        }
    }

    /// Whether the end effector followed last tick's command; updates the saturation state.
    fn track(&mut self, ee: [f32; 3]) {
        let t = &mut self.track;
        if let Some(p) = t.prev_ee {
            let want = norm(t.prev_cmd) * self.cfg.safety.action_scale;
            let got = norm([ee[0] - p[0], ee[1] - p[1], ee[2] - p[2]]);
            if want > self.cfg.sat_min_m {
                if got < 0.25 * want {
                    t.bad += 1;
                    t.good = 0;
                } else {
                    t.good += 1;
                    t.bad = 0;
                }
            }
            if !t.active && t.bad >= self.cfg.sat_ticks {
                t.active = true;
                self.faults.fault(FaultKind::Saturation);
            } else if t.active && t.good >= self.cfg.sat_ticks {
                t.active = false;
            }
        }
        t.prev_ee = Some(ee);
    }

    /// One tick at virtual time `now`: the frame on `bus`, the end-effector reading `ee`.
    pub fn tick(&mut self, now: u64, bus: &FrameBus<'_>, ee: [f32; 3], timer: &mut dyn Timer) -> Command {
        let t0 = timer.now_ns();
        self.stats.ticks += 1;
        let frame = self.read_frame(now, bus);
        let t1 = timer.now_ns();

        if self.ctl.system2_mut().service(now) {
            self.faults.fault(FaultKind::CoprocSilent);
        }
        let mut response = None;
        let mut action = self.ctl.hold();
        match frame {
            FrameUse::Hold => response = Some(Response::Hold),
            FrameUse::Fresh | FrameUse::Reused => {
                if matches!(frame, FrameUse::Reused) {
                    response = Some(Response::ReuseFrame);
                }
                let obs =
                    Observation { rgb: &self.work.rgb, depth: Some(&self.work.depth), seg: Some(&self.work.seg), ee };
                let d = self.ctl.step(&obs, None);
                action = d.action;
                match d.forecast {
                    Some(Freshness::Fresh) => self.stats.fresh_forecasts += 1,
                    Some(Freshness::Kept) => response = Some(Response::KeepForecast),
                    None => {}
                }
                match d.fault {
                    None => {}
                    Some(Fault::Forecast(e)) => match e {
                        Error::NonFinite(_) => {
                            self.faults.fault(FaultKind::NanModel);
                            response = Some(Response::Hold);
                        }
                        Error::Expired => response = Some(Response::Stop),
                        Error::NotReady => {
                            self.stats.waiting += 1;
                            response = Some(Response::Hold);
                        }
                        _ => {
                            self.stats.other_faults += 1;
                            response = Some(Response::Hold);
                        }
                    },
                    Some(_) => {
                        self.stats.other_faults += 1;
                        response = Some(Response::Hold);
                    }
                }
            }
        }
        let t2 = timer.now_ns();

        // supervisor: forecast age, actuator tracking
        self.track(ee);
        let age = self.ctl.system2().forecast_age();
        let stale_forecast = age.is_some_and(|a| a > self.cfg.link.max_age_ticks);
        if response == Some(Response::Stop) || age.is_some_and(|a| a > self.cfg.link.stop_age_ticks) {
            action = self.ctl.hold();
            response = Some(Response::Stop);
        } else if stale_forecast || self.track.active {
            for a in &mut action[..3] {
                *a *= self.cfg.slow_factor;
            }
            if response.is_none() || response == Some(Response::KeepForecast) {
                response = Some(Response::SlowDown);
            }
        }
        for a in &mut action {
            *a = if a.is_finite() { a.clamp(-1.0, 1.0) } else { 0.0 };
        }
        self.track.prev_cmd = [action[0], action[1], action[2]];
        if action == self.ctl.hold() {
            self.stats.held += 1;
        } else {
            self.stats.acted += 1;
        }
        if let Some(r) = response {
            self.faults.respond(r);
        }
        let t3 = timer.now_ns();
        self.monitor.record(Task::Sensor, t1.saturating_sub(t0));
        self.monitor.record(Task::Control, t2.saturating_sub(t1));
        self.monitor.record(Task::Actuator, t3.saturating_sub(t2));
        self.monitor.record(Task::Tick, t3.saturating_sub(t0));
        Command { action, response }
    }
}

fn norm(v: [f32; 3]) -> f32 {
    libm::sqrtf(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
}
