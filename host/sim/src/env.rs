//! One episode of one task: the MuJoCo model and data, the arm controller, the step cap and
//! the episode's status.
//!
//! Control runs at [`CONTROL_DT`] (50 Hz): each [`Env::step`] turns the action into a new
//! fingertip target, solves the closed-form IK into joint set points and advances physics by
//! [`SUBSTEPS`] steps of 2 ms. A MuJoCo warning (instability, exhausted contact buffer, bad
//! values) or a non-finite state ends the episode as failed with the reason; the episode also
//! ends on success or after [`MAX_STEPS`] control steps.

use std::collections::HashMap;
use std::sync::Once;

use anyhow::{Context, Result, bail};
use ltm_core::rng::NoiseRng;
use mujoco_rs::mujoco_c::mjtWarning;
use mujoco_rs::prelude::MjtObjBase as Obj;
use mujoco_rs::prelude::*;
use serde::{Deserialize, Serialize};

use crate::arm;
use crate::scene;
use crate::tasks::Task;

/// Physics steps per control step.
pub const SUBSTEPS: usize = 10;
/// Seconds per control step.
pub const CONTROL_DT: f64 = 0.02;
/// Control steps before an episode times out.
pub const MAX_STEPS: usize = 500;
/// Physics steps run at reset (arm holding home) so objects come to rest.
const SETTLE_STEPS: usize = 50;

/// Where an episode stands.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "status", content = "reason", rename_all = "snake_case")]
pub enum Status {
    /// Still going.
    Running,
    /// The task's success predicate held.
    Success,
    /// [`MAX_STEPS`] control steps without success.
    Timeout,
    /// The simulation went wrong (warning, instability, internal error); the reason says how.
    Failed(String),
}

impl Status {
    /// Whether the episode has ended.
    pub fn is_done(&self) -> bool {
        !matches!(self, Status::Running)
    }
}

/// Routes MuJoCo's messages away from stdout and `MUJOCO_LOG.TXT`: warnings are read from
/// `mjData.warning` instead; errors (fatal in MuJoCo) are printed before MuJoCo exits.
pub(crate) fn init_mujoco() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        fn handler(m: &MjLogMessage) {
            if m.level() == MjtLogLevel::mjLOG_ERROR {
                eprintln!("MuJoCo error: {}", m.subject());
            }
        }
        // SAFETY: runs once, before this crate creates any model, data or context, and every
        // entry point of this crate that touches MuJoCo calls it first.
        unsafe { mujoco_rs::logging::set_log_handler(handler) };
    });
}

/// Per-name lookup tables of the model.
#[derive(Debug, Default, Clone)]
struct Names {
    bodies: HashMap<String, usize>,
    geoms: HashMap<String, usize>,
    joints: HashMap<String, usize>,
    sites: HashMap<String, usize>,
}

impl Names {
    fn new(m: &MjModel) -> Self {
        let f = m.ffi();
        let table = |kind: Obj, n: i64| {
            (0..n.max(0) as usize).filter_map(|i| m.id_to_name(kind, i).map(|s| (s.to_owned(), i))).collect()
        };
        Names {
            bodies: table(Obj::mjOBJ_BODY, f.nbody),
            geoms: table(Obj::mjOBJ_GEOM, f.ngeom),
            joints: table(Obj::mjOBJ_JOINT, f.njnt),
            sites: table(Obj::mjOBJ_SITE, f.nsite),
        }
    }
}

fn lookup(map: &HashMap<String, usize>, kind: &str, name: &str) -> Result<usize> {
    map.get(name).copied().with_context(|| format!("the scene has no {kind} named {name:?}"))
}

const ARM_JOINTS: [&str; 5] = ["yaw", "shoulder", "elbow", "wrist_pitch", "wrist_roll"];
const FINGERS: [&str; 2] = ["finger_left", "finger_right"];

/// A running episode. `clone` forks it: the copy holds the whole physics state and continues
/// bit-identically under the same actions (used to look ahead, e.g. the expert's next k steps).
#[derive(Debug, Clone)]
pub struct Env {
    task: Task,
    seed: u64,
    instruction: &'static str,
    data: MjData<Box<MjModel>>,
    names: Names,
    ee_site: usize,
    arm_act: [usize; 5],
    finger_act: [usize; 2],
    finger_qadr: [usize; 2],
    target: [f64; 3],
    steps: usize,
    status: Status,
}

impl Env {
    /// Builds the scene of `task` randomised by `seed` and resets it. Same task and seed give a
    /// bit-identical episode for the same actions.
    pub fn new(task: Task, seed: u64) -> Result<Self> {
        init_mujoco();
        let mut rng = NoiseRng::new(seed);
        let layout = task.layout(&mut rng).with_context(|| format!("laying out {}", task.name()))?;
        let phrasings = task.instructions();
        let instruction = phrasings[(rng.next_u64() % phrasings.len() as u64) as usize];
        let xml = scene::compose(&layout.objects)?;
        let model =
            MjModel::from_xml_string(&xml).map_err(|e| anyhow::anyhow!("{e}")).context("compiling the scene")?;
        let names = Names::new(&model);
        let data = MjData::new(Box::new(model));
        let mut env = Env {
            task,
            seed,
            instruction,
            data,
            ee_site: lookup(&names.sites, "site", "ee")?,
            arm_act: [0; 5],
            finger_act: [0; 2],
            finger_qadr: [0; 2],
            names,
            target: arm::HOME,
            steps: 0,
            status: Status::Running,
        };
        let m = env.data.model();
        let act = |n: &str| m.name_to_id(Obj::mjOBJ_ACTUATOR, n).with_context(|| format!("no actuator {n:?}"));
        let mut arm_act = [0; 5];
        for (a, n) in arm_act.iter_mut().zip(ARM_JOINTS) {
            *a = act(n)?;
        }
        env.arm_act = arm_act;
        env.finger_act = [act(FINGERS[0])?, act(FINGERS[1])?];
        env.finger_qadr = [env.joint_qadr(FINGERS[0])?, env.joint_qadr(FINGERS[1])?];

        let home = arm::ik(arm::HOME);
        for (j, q) in ARM_JOINTS.iter().zip(home) {
            let a = env.joint_qadr(j)?;
            env.data.qpos_mut()[a] = q;
        }
        for a in env.finger_qadr {
            env.data.qpos_mut()[a] = arm::FINGER_OPEN;
        }
        for (j, q) in &layout.joints {
            let a = env.joint_qadr(j)?;
            env.data.qpos_mut()[a] = *q;
        }
        env.set_ctrl(-1.0);
        env.data.forward();
        for _ in 0..SETTLE_STEPS {
            env.data.step();
        }
        if let Some(w) = env.warning() {
            bail!("the scene of {} (seed {seed}) is unstable at reset: {w}", task.name());
        }
        env.target = env.ee();
        Ok(env)
    }

    fn set_ctrl(&mut self, grip: f64) {
        let q = arm::ik(self.target);
        let f = arm::finger_target(grip);
        let (arm_act, finger_act) = (self.arm_act, self.finger_act);
        let ctrl = self.data.ctrl_mut();
        for (a, q) in arm_act.iter().zip(q) {
            ctrl[*a] = q;
        }
        for a in finger_act {
            ctrl[a] = f;
        }
    }

    fn warning(&self) -> Option<String> {
        let d = self.data.ffi();
        let names = [
            (mjtWarning::mjWARN_INERTIA, "bad inertia"),
            (mjtWarning::mjWARN_CONTACTFULL, "contact buffer full"),
            (mjtWarning::mjWARN_CNSTRFULL, "constraint buffer full"),
            (mjtWarning::mjWARN_BADQPOS, "bad qpos (NaN/Inf/huge)"),
            (mjtWarning::mjWARN_BADQVEL, "bad qvel (NaN/Inf/huge)"),
            (mjtWarning::mjWARN_BADQACC, "bad qacc: the simulation is unstable"),
            (mjtWarning::mjWARN_BADCTRL, "bad ctrl (NaN/Inf/huge)"),
        ];
        for (w, what) in names {
            let s = &d.warning[w as usize];
            if s.number > 0 {
                return Some(format!("MuJoCo warning: {what} (info {}) at t = {:.3} s", s.lastinfo, d.time));
            }
        }
        if !self.data.qpos().iter().chain(self.data.qvel()).all(|v| v.is_finite()) {
            return Some(format!("non-finite state at t = {:.3} s", d.time));
        }
        None
    }

    /// Applies one action `[dx, dy, dz, grip]` for one control step and returns the status
    /// after it. After the episode has ended the action is ignored.
    pub fn step(&mut self, action: [f32; 4]) -> &Status {
        if self.status.is_done() {
            return &self.status;
        }
        self.target = arm::next_target(self.target, self.ee(), action);
        let g = f64::from(action[3]);
        self.set_ctrl(if g.is_finite() { g } else { 0.0 });
        self.steps += 1;
        for _ in 0..SUBSTEPS {
            self.data.step();
            if let Some(w) = self.warning() {
                self.status = Status::Failed(w);
                return &self.status;
            }
        }
        self.status = match self.task.success(self) {
            Ok(true) => Status::Success,
            Ok(false) if self.steps >= MAX_STEPS => Status::Timeout,
            Ok(false) => Status::Running,
            Err(e) => Status::Failed(format!("{e:#}")),
        };
        &self.status
    }

    /// Ends the episode as failed (e.g. the policy could not produce an action).
    pub fn fail(&mut self, reason: String) {
        if !self.status.is_done() {
            self.status = Status::Failed(reason);
        }
    }

    /// The task.
    pub fn task(&self) -> Task {
        self.task
    }
    /// The seed the scene was randomised with.
    pub fn seed(&self) -> u64 {
        self.seed
    }
    /// The instruction of this episode (one of the task's phrasings, chosen by the seed).
    pub fn instruction(&self) -> &'static str {
        self.instruction
    }
    /// Control steps taken.
    pub fn steps(&self) -> usize {
        self.steps
    }
    /// Where the episode stands.
    pub fn status(&self) -> &Status {
        &self.status
    }
    /// The MuJoCo model.
    pub fn model(&self) -> &MjModel {
        self.data.model()
    }
    /// The MuJoCo data (for rendering).
    pub fn data_mut(&mut self) -> &mut MjData<Box<MjModel>> {
        &mut self.data
    }
    /// The MuJoCo data.
    pub fn data(&self) -> &MjData<Box<MjModel>> {
        &self.data
    }

    /// Fingertip position (the `ee` site), world frame.
    pub fn ee(&self) -> [f64; 3] {
        self.data.site_xpos()[self.ee_site]
    }
    /// The controller's current fingertip target.
    pub fn target(&self) -> [f64; 3] {
        self.target
    }
    /// Mean finger travel from closed (m per finger; 0 closed, `FINGER_OPEN` open).
    pub fn finger_opening(&self) -> f64 {
        let q = self.data.qpos();
        0.5 * (q[self.finger_qadr[0]] + q[self.finger_qadr[1]])
    }

    fn joint_qadr(&self, name: &str) -> Result<usize> {
        let j = lookup(&self.names.joints, "joint", name)?;
        let adr = self.data.model().jnt_qposadr()[j];
        usize::try_from(adr).with_context(|| format!("joint {name:?} has no qpos"))
    }

    /// Position of joint `name` (rad or m).
    pub fn joint_q(&self, name: &str) -> Result<f64> {
        Ok(self.data.qpos()[self.joint_qadr(name)?])
    }
    /// Id of body `name` (its value in segmentation images).
    pub fn body_id(&self, name: &str) -> Result<usize> {
        lookup(&self.names.bodies, "body", name)
    }
    /// Ids of the bodies on a free joint (what can be picked up), ascending.
    pub fn free_bodies(&self) -> Vec<usize> {
        let m = self.data.model();
        let mut ids: Vec<usize> = m
            .jnt_type()
            .iter()
            .zip(m.jnt_bodyid())
            .filter(|(t, _)| **t == MjtJoint::mjJNT_FREE)
            .filter_map(|(_, &b)| usize::try_from(b).ok())
            .collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }
    /// World position of body `name`.
    pub fn body_pos(&self, name: &str) -> Result<[f64; 3]> {
        Ok(self.data.xpos()[lookup(&self.names.bodies, "body", name)?])
    }
    /// World rotation (row-major 3×3, columns are the body axes) of body `name`.
    pub fn body_mat(&self, name: &str) -> Result<[f64; 9]> {
        Ok(self.data.xmat()[lookup(&self.names.bodies, "body", name)?])
    }
    /// World position of geom `name`.
    pub fn geom_pos(&self, name: &str) -> Result<[f64; 3]> {
        Ok(self.data.geom_xpos()[lookup(&self.names.geoms, "geom", name)?])
    }
    /// Whether geoms `a` and `b` touch now.
    pub fn touching(&self, a: &str, b: &str) -> Result<bool> {
        let (a, b) = (lookup(&self.names.geoms, "geom", a)?, lookup(&self.names.geoms, "geom", b)?);
        Ok(self.data.contact().iter().any(|c| {
            let (g1, g2) = (c.geom[0] as usize, c.geom[1] as usize);
            (g1 == a && g2 == b) || (g1 == b && g2 == a)
        }))
    }

    /// Poses of all bodies, `[x, y, z, qw, qx, qy, qz]` each, world frame.
    pub fn body_poses(&self) -> Vec<[f64; 7]> {
        self.data
            .xpos()
            .iter()
            .zip(self.data.xquat())
            .map(|(p, q)| [p[0], p[1], p[2], q[0], q[1], q[2], q[3]])
            .collect()
    }

    /// A hash of the full physics state (time, qpos, qvel, ctrl), for determinism checks.
    pub fn state_hash(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let d = self.data.ffi();
        for v in std::iter::once(&d.time).chain(self.data.qpos()).chain(self.data.qvel()).chain(self.data.ctrl()) {
            for b in v.to_bits().to_le_bytes() {
                h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
            }
        }
        h
    }
}
