//! Playing one episode with a policy, optionally recording frames from one camera.

use anyhow::{Context, Result};

use crate::camera::Camera;
use crate::env::{Env, Status};
use crate::expert::Expert;
use crate::gtflow::Pose;
use crate::render::{Frame, Renderer, camera_id};
use crate::tasks::Task;

/// What a policy measured over one episode (`host eval` aggregates it).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PolicyStats {
    /// Latency of every System-2 call (ms).
    pub system2_ms: Vec<f64>,
    /// Latency of every System-1 call (ms).
    pub system1_ms: Vec<f64>,
    /// Control steps that held because of a fault, with the reason.
    pub faults: Vec<(usize, String)>,
}

/// The motion a policy's System 1 acts on at the current step ([`Policy::seen_motion`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SeenMotion {
    /// Control steps since the forecast was made (the loop's `j`; 0 at the step it was made).
    pub j: usize,
    /// The forecast `[2, H, W]` in the dataset's encoding (`flow.npy`'s, [`crate::gtflow::Motion::encoded`]).
    pub flow: Vec<f32>,
}

/// Something that picks actions.
pub trait Policy {
    /// Whether [`Policy::act`] wants the camera frame of every control step (then the runner
    /// renders each step).
    fn needs_frames(&self) -> bool {
        false
    }
    /// The action `[dx, dy, dz, grip]` for the current state; `frame` is the current camera
    /// view when [`Policy::needs_frames`] (and a renderer was given). An error ends the
    /// episode as failed.
    fn act(&mut self, env: &Env, frame: Option<&Frame>) -> Result<[f32; 4]>;
    /// Latencies and faults of the episode so far (`None`: the policy measures nothing).
    fn stats(&self) -> Option<PolicyStats> {
        None
    }
    /// The motion System 1 acted on at the last [`Policy::act`] (`None`: the policy has no
    /// System 2). A DAgger recording keeps it, so System 1 can train on what System 2 gives it.
    fn seen_motion(&self) -> Option<SeenMotion> {
        None
    }
}

impl Policy for Expert {
    fn act(&mut self, env: &Env, _frame: Option<&Frame>) -> Result<[f32; 4]> {
        Expert::act(self, env)
    }
}

/// A camera view of an episode: what renders it, which camera, and how often to record.
#[derive(Debug)]
pub struct View<'a> {
    /// The renderer; made for this task's model layout (any seed of the same task).
    pub renderer: &'a mut Renderer,
    /// Camera name (one of [`crate::CAMERAS`]).
    pub camera: &'a str,
    /// Record a frame every this many control steps (`None`: record nothing; the view then only
    /// feeds policies that need frames).
    pub record_every: Option<usize>,
}

/// A played episode and, if recorded, its frames.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Task.
    pub task: Task,
    /// Seed.
    pub seed: u64,
    /// Instruction of the episode.
    pub instruction: String,
    /// How it ended.
    pub status: Status,
    /// Control steps taken.
    pub steps: usize,
    /// Hash of the final physics state.
    pub final_state_hash: u64,
    /// Camera name (empty when nothing was recorded).
    pub camera_name: String,
    /// Camera geometry at the recorded size.
    pub camera: Option<Camera>,
    /// Recorded frames: after reset and every `frame_stride` control steps, plus the final
    /// state when the episode ends between two strides.
    pub frames: Vec<Frame>,
    /// Control step of each frame.
    pub frame_steps: Vec<usize>,
    /// Body poses at each frame.
    pub poses: Vec<Vec<Pose>>,
    /// Joint positions at each frame.
    pub qpos: Vec<Vec<f64>>,
    /// Fingertip position at each frame.
    pub ee: Vec<[f64; 3]>,
    /// Action of every control step (`steps` of them).
    pub actions: Vec<[f32; 4]>,
    /// Body names, indexed like the poses and the segmentation.
    pub body_names: Vec<String>,
}

/// Plays `task` with `seed` under `policy`, optionally rendering and recording one camera.
pub fn play(task: Task, seed: u64, policy: &mut dyn Policy, view: Option<View<'_>>) -> Result<Recording> {
    let mut env = Env::new(task, seed)?;
    let camera_name = view.as_ref().map_or("", |v| v.camera);
    let record = view.as_ref().and_then(|v| v.record_every);
    let stride = record.map_or(usize::MAX, |r| r.max(1));
    let (mut renderer, cam) = match view {
        Some(v) => (Some(v.renderer), Some(camera_id(env.model(), v.camera)?)),
        None => (None, None),
    };
    let body_names = (0..env.model().ffi().nbody as usize)
        .map(|i| env.model().id_to_name(mujoco_rs::prelude::MjtObjBase::mjOBJ_BODY, i).unwrap_or("").to_owned())
        .collect();
    let mut rec = Recording {
        task,
        seed,
        instruction: env.instruction().to_owned(),
        status: Status::Running,
        steps: 0,
        final_state_hash: 0,
        camera_name: camera_name.to_owned(),
        camera: None,
        frames: vec![],
        frame_steps: vec![],
        poses: vec![],
        qpos: vec![],
        ee: vec![],
        actions: vec![],
        body_names,
    };
    let mut policy_frame: Option<Frame> = None;
    loop {
        let step = env.steps();
        let done = env.status().is_done();
        let capture = record.is_some() && (step % stride == 0 || (done && rec.frame_steps.last() != Some(&step)));
        let mut fresh: Option<Frame> = None;
        if let (Some(r), Some(c)) = (renderer.as_deref_mut(), cam)
            && (capture || (policy.needs_frames() && !done))
        {
            if rec.camera.is_none() {
                rec.camera = Some(r.camera(env.data(), c)?);
            }
            let mut f =
                policy_frame.take().unwrap_or(Frame { width: 0, height: 0, rgb: vec![], depth: vec![], seg: vec![] });
            r.render_into(env.data_mut(), c, &mut f).with_context(|| format!("rendering step {step}"))?;
            fresh = Some(f);
        }
        if capture && let Some(f) = &fresh {
            rec.frames.push(f.clone());
            rec.frame_steps.push(step);
            rec.poses.push(env.body_poses());
            rec.qpos.push(env.data().qpos().to_vec());
            rec.ee.push(env.ee());
        }
        if done {
            break;
        }
        let frame = if policy.needs_frames() { fresh.as_ref() } else { None };
        match policy.act(&env, frame) {
            Ok(a) => {
                env.step(a);
                rec.actions.push(a);
            }
            Err(e) => env.fail(format!("policy: {e:#}")),
        }
        policy_frame = fresh;
    }
    rec.status = env.status().clone();
    rec.steps = env.steps();
    rec.final_state_hash = env.state_hash();
    Ok(rec)
}
