//! The world outside the firmware: the MuJoCo sim (or a small synthetic scene that needs no
//! MuJoCo) rendering RGB + depth + segmentation onto the bus and taking the actuator
//! command. Everything here may allocate; it runs under the `World` allocation tag.

use anyhow::{Context, Result, bail};
use ltm_core::camera::Pinhole;
use ltm_core::ltm_h::{LtmH, LtmHConfig};
use ltm_firmware_sim::bus::FrameSlot;
use ltm_firmware_sim::memory::{PIXELS, SHAPE};
use ltm_sim::render::{camera_id, camera_of};
use ltm_sim::{Env, Frame, Renderer, Status, Task};

/// How an episode ended.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Outcome {
    Running,
    Success,
    Timeout,
    Failed(String),
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Outcome::Running => f.write_str("running"),
            Outcome::Success => f.write_str("success"),
            Outcome::Timeout => f.write_str("timeout"),
            Outcome::Failed(r) => write!(f, "failed ({r})"),
        }
    }
}

pub trait World {
    /// Writes the current camera view into `slot` (payload only).
    fn render(&mut self, slot: &mut FrameSlot) -> Result<()>;
    /// End-effector position (m, world frame).
    fn ee(&self) -> [f32; 3];
    /// Applies one control step.
    fn step(&mut self, action: [f32; 4]);
    fn outcome(&self) -> Outcome;
    fn instruction(&self) -> &str;
    /// LTM-H for this scene and camera.
    fn ltm_h(&self, k: usize) -> Result<LtmH>;
    fn name(&self) -> String;
}

/// The MuJoCo table-top arm.
pub struct Sim {
    env: Env,
    renderer: Renderer,
    cam: usize,
    frame: Frame,
}

impl Sim {
    pub fn new(task: &str, seed: u64, camera: &str) -> Result<Self> {
        let env = Env::new(Task::from_name(task)?, seed)?;
        let renderer = Renderer::new(env.model(), SHAPE.width, SHAPE.height)?;
        let cam = camera_id(env.model(), camera)?;
        Ok(Sim { env, renderer, cam, frame: Frame { width: 0, height: 0, rgb: vec![], depth: vec![], seg: vec![] } })
    }
}

impl World for Sim {
    fn render(&mut self, slot: &mut FrameSlot) -> Result<()> {
        self.renderer.render_into(self.env.data_mut(), self.cam, &mut self.frame)?;
        let f = &self.frame;
        if f.rgb.len() != slot.rgb.len() || f.depth.len() != PIXELS || f.seg.len() != PIXELS {
            bail!("rendered frame is {}x{}, the bus carries {}x{}", f.width, f.height, SHAPE.width, SHAPE.height);
        }
        slot.rgb.copy_from_slice(&f.rgb);
        slot.depth.copy_from_slice(&f.depth);
        slot.seg.copy_from_slice(&f.seg);
        Ok(())
    }
    fn ee(&self) -> [f32; 3] {
        self.env.ee().map(|v| v as f32)
    }
    fn step(&mut self, action: [f32; 4]) {
        let _ = self.env.step(action);
    }
    fn outcome(&self) -> Outcome {
        match self.env.status() {
            Status::Running => Outcome::Running,
            Status::Success => Outcome::Success,
            Status::Timeout => Outcome::Timeout,
            Status::Failed(r) => Outcome::Failed(r.clone()),
        }
    }
    fn instruction(&self) -> &str {
        self.env.instruction()
    }
    fn ltm_h(&self, k: usize) -> Result<LtmH> {
        let cam = camera_of(self.env.data(), self.cam, SHAPE.width, SHAPE.height)?;
        let mut h = ltm_sim::ltm_h::for_env(&self.env, &cam)?;
        let mut cfg = h.config().clone();
        cfg.horizon = k;
        h = LtmH::new(cfg)?;
        Ok(h)
    }
    fn name(&self) -> String {
        format!("sim:{}", self.env.task().name())
    }
}

/// Synthetic scene: a top-down camera over a textured table, a red puck and the hand (a
/// grey disc at the end effector). Task "reach": bring the hand over the puck (3 cm), then
/// over the next one (a new puck appears where the rng puts it), [`REACH_GOAL`] times.
pub struct Synthetic {
    cam: Pinhole,
    rng: ltm_core::rng::NoiseRng,
    reached: usize,
    ee: [f32; 3],
    puck: [f32; 2],
    steps: usize,
    max_steps: usize,
    outcome: Outcome,
}

pub const SYN_TABLE: i32 = 1;
pub const SYN_HAND: i32 = 2;
pub const SYN_PUCK: i32 = 5;
pub const HAND_RGB: [u8; 3] = [90, 90, 100];
pub const PUCK_RGB: [u8; 3] = [200, 30, 30];
const CAM_Z: f32 = 1.0;
const PUCK_R: f32 = 0.03;
const PUCK_H: f32 = 0.04;
const HAND_R: f32 = 0.025;
const SCALE: f32 = 0.01;
/// Pucks to reach for success.
pub const REACH_GOAL: usize = 4;
const WORKSPACE: [[f32; 2]; 3] = [[-0.35, 0.35], [0.2, 0.72], [0.0, 0.45]];

impl Synthetic {
    pub fn new(seed: u64, max_steps: usize) -> Result<Self> {
        let f = SHAPE.width as f32 / (2.0 * (22.5f32).to_radians().tan());
        let c = SHAPE.width as f32 / 2.0;
        let id = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let cam = Pinhole::from_mujoco(SHAPE.width, SHAPE.height, f, f, c, c, [0.0, 0.45, CAM_Z], id)?;
        let rng = ltm_core::rng::NoiseRng::new(seed);
        let ee = [0.0, 0.45, 0.15];
        let mut w =
            Synthetic { cam, rng, reached: 0, ee, puck: [0.0; 2], steps: 0, max_steps, outcome: Outcome::Running };
        w.place_puck();
        Ok(w)
    }

    /// A new puck 15–25 cm from the hand, in any direction, inside the workspace.
    fn place_puck(&mut self) {
        let u = self.rng.next_uniform() as f32;
        let v = self.rng.next_uniform() as f32;
        let (a, r) = (u * std::f32::consts::TAU, 0.15 + 0.1 * v);
        self.puck = [(self.ee[0] + r * a.cos()).clamp(-0.3, 0.3), (self.ee[1] + 0.8 * r * a.sin()).clamp(0.25, 0.65)];
    }

    /// Pucks reached.
    #[allow(dead_code)]
    pub fn reached(&self) -> usize {
        self.reached
    }
}

impl World for Synthetic {
    fn render(&mut self, slot: &mut FrameSlot) -> Result<()> {
        let (w, h) = (SHAPE.width, SHAPE.height);
        let cam = &self.cam;
        for r in 0..h {
            for c in 0..w {
                let p = r * w + c;
                let (u, v) = (c as f32 + 0.5, r as f32 + 0.5);
                let at = |z: f32| {
                    let d = CAM_Z - z;
                    (cam.position.x + (u - cam.cx) / cam.fx * d, cam.position.y - (v - cam.cy) / cam.fy * d, d)
                };
                let (hx, hy, hd) = at(self.ee[2]);
                let (px, py, pd) = at(PUCK_H);
                let (tx, ty, td) = at(0.0);
                let hand = (hx - self.ee[0]).hypot(hy - self.ee[1]) < HAND_R;
                let puck = (px - self.puck[0]).hypot(py - self.puck[1]) < PUCK_R;
                let (rgb, depth, seg) = if hand && (self.ee[2] >= PUCK_H || !puck) {
                    (HAND_RGB, hd, SYN_HAND)
                } else if puck {
                    (PUCK_RGB, pd, SYN_PUCK)
                } else {
                    // a texture, so that dense flow has something to track
                    let t = ((tx * 40.0).sin() * (ty * 40.0).cos() * 40.0) as i32;
                    let g = (150 + t).clamp(0, 255) as u8;
                    ([g, g.saturating_sub(20), 120], td, SYN_TABLE)
                };
                slot.rgb[3 * p..3 * p + 3].copy_from_slice(&rgb);
                slot.depth[p] = depth;
                slot.seg[p] = seg;
            }
        }
        Ok(())
    }
    fn ee(&self) -> [f32; 3] {
        self.ee
    }
    fn step(&mut self, action: [f32; 4]) {
        if self.outcome != Outcome::Running {
            return;
        }
        for i in 0..3 {
            let a = if action[i].is_finite() { action[i].clamp(-1.0, 1.0) } else { 0.0 };
            self.ee[i] = (self.ee[i] + SCALE * a).clamp(WORKSPACE[i][0], WORKSPACE[i][1]);
        }
        self.steps += 1;
        let d = (self.ee[0] - self.puck[0]).hypot(self.ee[1] - self.puck[1]);
        if d < 0.03 {
            self.reached += 1;
            if self.reached >= REACH_GOAL {
                self.outcome = Outcome::Success;
            } else {
                self.place_puck();
            }
        } else if self.steps >= self.max_steps {
            self.outcome = Outcome::Timeout;
        }
    }
    fn outcome(&self) -> Outcome {
        self.outcome.clone()
    }
    fn instruction(&self) -> &str {
        "move the hand over the red puck"
    }
    fn ltm_h(&self, k: usize) -> Result<LtmH> {
        let mut cfg = LtmHConfig::new(self.cam);
        cfg.gripper_ids.push(SYN_HAND).ok().context("gripper ids")?;
        cfg.static_ids.push(SYN_TABLE).ok().context("static ids")?;
        cfg.action_scale = SCALE;
        cfg.horizon = k;
        Ok(LtmH::new(cfg)?)
    }
    fn name(&self) -> String {
        format!("synthetic:reach-{REACH_GOAL}")
    }
}
