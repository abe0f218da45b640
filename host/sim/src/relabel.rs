//! Expert relabelling (DAgger, Ross et al. 2011): whoever acts, the scripted expert says what
//! it would do from each visited state — its action, and the exact pixel motion of its next k
//! steps. Recording a learned policy this way gives System 2 (and System 1) training pairs from
//! the states the learned policy reaches, which the expert's own episodes never visit.
//!
//! The expert is a phase machine ([`Expert`]), so a *shadow* expert watches the real episode
//! every step (its phase follows the states the acting policy produces); its look-ahead runs
//! on a fork of the physics ([`Env`]'s `clone`), which continues bit-identically. The shadow is
//! [`Expert::teacher`]: the acting expert's phases wait for its own progress, so beside a door
//! the acting policy has not hooked it would say "rise to the travel height" at every step.

use anyhow::{Context, Result};

use crate::camera::Camera;
use crate::env::Env;
use crate::episode::{Policy, PolicyStats};
use crate::expert::Expert;
use crate::gtflow::{Motion, pixel_motion};
use crate::render::{Frame, camera_id, camera_of};

/// The exact motion y(i, i+k) of `expert`'s next `k` steps from the current state of `env`,
/// relative to `frame` (the current view through `cam`): `env` is forked, a copy of `expert`
/// acts on the fork for `k` steps (fewer when the episode ends), and the body poses before and
/// after give every pixel's motion. `frame` also stands in for the view after the look-ahead,
/// so the motion's `visible` flags only say whether a pixel's point is in view, not whether it
/// gets covered (the fork is not rendered).
pub fn expert_motion(env: &Env, expert: &Expert, k: usize, cam: &Camera, frame: &Frame) -> Result<Motion> {
    Ok(expert_lookahead(env, expert, k, cam, frame)?.0)
}

/// [`expert_motion`] and where the expert's end effector is at the end of the look-ahead
/// (world, m): the subgoal a System 1 reading that motion should find.
pub fn expert_lookahead(
    env: &Env,
    expert: &Expert,
    k: usize,
    cam: &Camera,
    frame: &Frame,
) -> Result<(Motion, [f64; 3])> {
    let mut fork = env.clone();
    let mut ex = expert.clone();
    for _ in 0..k {
        if fork.status().is_done() {
            break;
        }
        let a = ex.act(&fork)?;
        fork.step(a);
    }
    let m = pixel_motion(cam, frame, &env.body_poses(), cam, frame, &fork.body_poses())?;
    Ok((m, fork.ee()))
}

/// What a [`Relabel`] collected over an episode.
#[derive(Debug, Clone, Default)]
pub struct Labels {
    /// `(control step, expert motion y(step, step+k))` at every `stride`-th step the acting
    /// policy was asked to act.
    pub targets: Vec<(usize, Motion)>,
    /// The expert's action at every control step (what it would have done instead).
    pub expert_actions: Vec<[f32; 4]>,
    /// What the acting policy's System 1 saw at every `stride`-th step, if it reports it
    /// ([`Policy::seen_motion`]): System 1 can then train on System 2's forecasts.
    pub seen: Vec<Seen>,
}

/// The motion the acting policy's System 1 acted on at one recorded step, and the frame the
/// forecast was made from (the loop's x_i; the recorded frame is x_(i+j)).
#[derive(Debug, Clone, PartialEq)]
pub struct Seen {
    /// Control step.
    pub step: usize,
    /// Control steps since the forecast was made.
    pub j: usize,
    /// The forecast `[2, H, W]` in the dataset's encoding.
    pub flow: Vec<f32>,
    /// RGB `[H, W, 3]` of the frame the forecast was made from.
    pub rgb: Vec<u8>,
}

/// Wraps the acting policy: at every step the shadow expert sees the state and its action is
/// kept; at every `stride`-th step the expert's k-step motion from there is computed.
pub struct Relabel<'p> {
    inner: Box<dyn Policy + 'p>,
    shadow: Expert,
    camera: &'static str,
    stride: usize,
    k: usize,
    cam: Option<Camera>,
    /// RGB of the frame the acting policy's current forecast was made from.
    anchor: Option<Vec<u8>>,
    /// What was collected so far.
    pub labels: Labels,
}

impl core::fmt::Debug for Relabel<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Relabel")
            .field("camera", &self.camera)
            .field("stride", &self.stride)
            .field("k", &self.k)
            .finish()
    }
}

impl<'p> Relabel<'p> {
    /// Relabels the episode `inner` plays on `task` seen through `camera`, with motion targets
    /// every `stride` control steps over a horizon of `k` steps.
    pub fn new(inner: Box<dyn Policy + 'p>, task: crate::Task, camera: &'static str, stride: usize, k: usize) -> Self {
        Relabel {
            inner,
            shadow: Expert::teacher(task),
            camera,
            stride: stride.max(1),
            k,
            cam: None,
            anchor: None,
            labels: Labels::default(),
        }
    }
}

impl Policy for Relabel<'_> {
    fn needs_frames(&self) -> bool {
        true
    }

    fn act(&mut self, env: &Env, frame: Option<&Frame>) -> Result<[f32; 4]> {
        let step = env.steps();
        if step.is_multiple_of(self.stride) {
            let frame = frame.context("relabelling needs the camera frame")?;
            let cam = match self.cam {
                Some(c) => c,
                None => *self.cam.insert(camera_of(
                    env.data(),
                    camera_id(env.model(), self.camera)?,
                    frame.width,
                    frame.height,
                )?),
            };
            // the look-ahead starts from the shadow as it is *before* seeing this state, so
            // its first action is exactly the one recorded below
            let m = expert_motion(env, &self.shadow, self.k, &cam, frame)?;
            self.labels.targets.push((step, m));
        }
        let label = self.shadow.act(env)?;
        self.labels.expert_actions.push(label);
        let action = self.inner.act(env, if self.inner.needs_frames() { frame } else { None })?;
        if let Some(m) = self.inner.seen_motion() {
            let frame = frame.context("keeping what System 1 saw needs the camera frame")?;
            let anchor = match self.anchor.as_mut() {
                Some(a) if m.j > 0 => a,
                _ => self.anchor.insert(frame.rgb.clone()),
            };
            if step.is_multiple_of(self.stride) {
                self.labels.seen.push(Seen { step, j: m.j, flow: m.flow, rgb: anchor.clone() });
            }
        }
        Ok(action)
    }

    fn stats(&self) -> Option<PolicyStats> {
        self.inner.stats()
    }
}
