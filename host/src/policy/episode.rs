//! One episode of a controller policy: a pooled controller, the episode's camera and
//! LTM-H, the oracle's shadow expert, and what `host run` records.

use anyhow::{Context, Result, bail};
use half::f16;
use ltm_core::control::Observation;
use ltm_sim::gtflow::{Pose, pixel_motion};
use ltm_sim::relabel::expert_lookahead;
use ltm_sim::render::{camera_id, camera_of};
use ltm_sim::{Camera, Env, Frame, Policy, PolicyStats, SeenMotion, Task};

use super::factory::{Ctl, Factory, System1Choice, System2Choice};
use super::trace::{TraceEvent, TraceLifts, TracePlan};
use super::{PrevMotionSource, Variant};

/// One episode of a controller policy.
#[derive(Debug)]
pub struct LtmPolicy<'f> {
    factory: &'f Factory,
    ctl: Option<Ctl>,
    camera: &'static str,
    seed: u64,
    started: bool,
    cam: Option<Camera>,
    /// Frame and body poses of the last forecast (for `--prev-flow gt`).
    past: Option<(Frame, Vec<Pose>)>,
    record: bool,
    instruction: Option<String>,
    /// `--model oracle` (`oracle-teacher`): the expert (its DAgger teacher) run alongside on the
    /// real episode (its actions unused; its look-ahead runs on a fork of the physics).
    shadow: Option<ltm_sim::Expert>,
    /// Where the shadow expert's end effector is at the end of the last look-ahead.
    expert_to: Option<[f32; 3]>,
    /// `(control step, encoded forecast)` of every System-2 call, when recording.
    pub forecasts: Vec<(usize, Vec<f16>)>,
    /// One line per System-2 call and per early-replan request, when recording.
    pub trace: Vec<TraceEvent>,
    stats: PolicyStats,
    /// Steps since the forecast System 1 acted on at the last step (`None` before the first).
    last_j: Option<usize>,
}

impl Drop for LtmPolicy<'_> {
    fn drop(&mut self) {
        if let Some(c) = self.ctl.take() {
            self.factory.give_back(c);
        }
    }
}

impl<'f> LtmPolicy<'f> {
    pub(super) fn new(factory: &'f Factory, ctl: Ctl, task: Task, camera: &'static str, seed: u64) -> Self {
        LtmPolicy {
            factory,
            ctl: Some(ctl),
            camera,
            seed,
            started: false,
            cam: None,
            past: None,
            record: false,
            instruction: None,
            shadow: factory.oracle.map(|o| o.expert(task)),
            expert_to: None,
            forecasts: vec![],
            trace: vec![],
            stats: PolicyStats::default(),
            last_j: None,
        }
    }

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
        match self.factory.variant {
            Variant::LtmH => ctl.system1_mut().kind = System1Choice::Hand(Some(ltm_sim::ltm_h::for_env(env, &cam)?)),
            Variant::LtmPlanar => {
                ctl.system1_mut().kind = System1Choice::Planar(Some(ltm_sim::ltm_h::planar_for(&cam)?))
            }
            _ => {}
        }
        ctl.reset(self.seed.wrapping_mul(1000), &text)?;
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
        // LTM-planar sees the frame and the hand's position only
        let scene = self.factory.variant != Variant::LtmPlanar;
        let obs = Observation {
            rgb: &frame.rgb,
            depth: scene.then_some(frame.depth.as_slice()),
            seg: scene.then_some(frame.seg.as_slice()),
            ee: [ee[0] as f32, ee[1] as f32, ee[2] as f32],
        };
        let cam = self.cam.context("no camera")?;
        let ctl = self.ctl.as_mut().context("policy already finished")?;
        // the simulator's exact y(i, i−k), only when it is asked for
        let gt_prev: Option<Vec<f16>> = match (&self.past, self.factory.args.prev_flow) {
            (Some((pf, pp)), PrevMotionSource::Gt) if ctl.forecast_due() => {
                Some(encoded_f16(&pixel_motion(&cam, frame, &env.body_poses(), &cam, pf, pp)?))
            }
            _ => None,
        };
        if let Some(sh) = &mut self.shadow {
            if ctl.forecast_due() {
                // the look-ahead starts from the shadow before it sees this state (its first
                // action is the one it takes below)
                // the exact motion spans what a forecast spans, however often System 2 is called
                let (m, to) = expert_lookahead(env, sh, ltm_core::config::FORECAST_STEPS, &cam, frame)?;
                self.expert_to = Some([to[0] as f32, to[1] as f32, to[2] as f32]);
                let flow = encoded_f16(&m);
                if let System2Choice::Oracle(_, f) = &mut ctl.system2_mut().kind {
                    *f = flow;
                }
            }
            sh.act(env)?; // advances the expert's phase with the real episode
        }
        let step = env.steps();
        let d = ctl.step(&obs, gt_prev.as_deref());
        self.last_j = Some(d.j);
        self.stats.system2_ms.extend(ctl.system2_mut().last_ms.take());
        self.stats.system1_ms.extend(ctl.system1_mut().last_ms.take());
        if d.forecast.is_some() {
            if self.factory.args.prev_flow == PrevMotionSource::Gt {
                self.past = Some((frame.clone(), env.body_poses()));
            }
            if self.record {
                self.forecasts.push((step, ctl.forecast().to_vec()));
                let s1 = ctl.system1();
                let mut plan = (s1.hand().and_then(|h| h.last_plan()).map(TracePlan::of))
                    .or_else(|| s1.planar().and_then(|p| p.last_plan()).map(TracePlan::of_planar));
                if let (Some(pl), Some(p)) = (plan.as_mut().and_then(|p| p.planar.as_mut()), s1.planar()) {
                    pl.lifts = TraceLifts::of(p.config(), ctl.forecast(), &obs);
                }
                self.trace.push(TraceEvent {
                    step,
                    event: "forecast",
                    ee: obs.ee,
                    j: d.j,
                    reason: None,
                    plan,
                    expert_to: self.expert_to,
                });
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
                expert_to: None,
            });
        }
        if let Some(f) = d.fault {
            let reason = format!("{f} {}", ctl.system2().last_error()).trim().to_owned();
            if self.record {
                self.trace.push(TraceEvent {
                    step,
                    event: "fault",
                    ee: obs.ee,
                    j: d.j,
                    reason: Some(reason.clone()),
                    plan: None,
                    expert_to: None,
                });
            }
            self.stats.faults.push((step, reason));
        }
        Ok(d.action)
    }

    fn stats(&self) -> Option<PolicyStats> {
        Some(self.stats.clone())
    }

    fn seen_motion(&self) -> Option<SeenMotion> {
        let (j, ctl) = (self.last_j?, self.ctl.as_ref()?);
        Some(SeenMotion { j, flow: ctl.forecast().iter().map(|v| v.to_f32()).collect() })
    }
}

/// A simulator motion field in the core's encoding, as the controller stores it.
fn encoded_f16(m: &ltm_sim::gtflow::Motion) -> Vec<f16> {
    m.encoded().into_iter().map(f16::from_f32).collect()
}
