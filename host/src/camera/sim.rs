//! The simulator as a robot: its camera behind [`FrameSource`] and its arm taking the loop's
//! actions, so `host run --source sim:…` runs the code a real camera and arm run.

use anyhow::Result;
use ltm_core::frame::{FrameError, FrameInfo, FrameSource, check_rgb_len};
use ltm_sim::env::CONTROL_DT;
use ltm_sim::render::{camera_id, camera_index};
use ltm_sim::{CAMERAS, Camera, Env, Frame, Renderer, Status, Task};

/// A simulated episode seen through one camera.
pub struct SimRig {
    env: Env,
    renderer: Renderer,
    cam: usize,
    camera: &'static str,
    frame: Frame,
    seq: u64,
    rendered_at: Option<usize>,
}

impl std::fmt::Debug for SimRig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimRig").field("camera", &self.camera).field("seq", &self.seq).finish()
    }
}

impl SimRig {
    /// `task` with `seed`, rendered by `camera` at `width × height`.
    pub fn new(task: &str, camera: &str, seed: u64, width: usize, height: usize) -> Result<Self> {
        let task = Task::from_name(task)?;
        let camera: &'static str = CAMERAS[camera_index(camera)?];
        let env = Env::new(task, seed)?;
        let renderer = Renderer::new(env.model(), width, height)?;
        let cam = camera_id(env.model(), camera)?;
        Ok(SimRig {
            env,
            renderer,
            cam,
            camera,
            frame: Frame { width: 0, height: 0, rgb: vec![], depth: vec![], seg: vec![] },
            seq: 0,
            rendered_at: None,
        })
    }

    /// The camera's geometry at the rendered size: the exact calibration.
    pub fn camera(&self) -> Result<Camera> {
        self.renderer.camera(self.env.data(), self.cam)
    }

    /// The fingertip position (world, m), what a real arm reports.
    pub fn ee(&self) -> [f32; 3] {
        self.env.ee().map(|v| v as f32)
    }

    /// Applies one action (20 ms of control).
    pub fn apply(&mut self, action: [f32; 4]) -> &Status {
        self.env.step(action)
    }

    /// The episode's status (the task's success predicate).
    pub fn status(&self) -> &Status {
        self.env.status()
    }

    /// The task's own instruction.
    pub fn instruction(&self) -> &'static str {
        self.env.instruction()
    }

    /// Control steps taken.
    pub fn steps(&self) -> usize {
        self.env.steps()
    }
}

impl FrameSource for SimRig {
    fn size(&self) -> (usize, usize) {
        (self.renderer.width(), self.renderer.height())
    }

    /// Renders the current state; a state already rendered (no action since) is the same
    /// frame again, with the same sequence number. An episode that has ended has no frames.
    fn next_frame(&mut self, rgb: &mut [u8]) -> Result<FrameInfo, FrameError> {
        let (w, h) = self.size();
        check_rgb_len((w, h), rgb)?;
        if self.env.status().is_done() {
            return Err(FrameError::End);
        }
        let step = self.env.steps();
        if self.rendered_at != Some(step) {
            self.renderer.render_into(self.env.data_mut(), self.cam, &mut self.frame).map_err(|_| FrameError::Io)?;
            self.rendered_at = Some(step);
            self.seq = step as u64;
        }
        rgb.copy_from_slice(&self.frame.rgb);
        Ok(FrameInfo { seq: self.seq, stamp_us: (step as f64 * CONTROL_DT * 1e6) as u64, width: w, height: h })
    }
}
