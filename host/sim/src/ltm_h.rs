//! LTM-H's configuration from the simulated scene: the camera's matrices and which bodies
//! are the gripper, the static scene and the arm (everything else is an object).

use crate::{Camera, Env};
use anyhow::{Context, Result};
use ltm_core::camera::Pinhole;
use ltm_core::ltm_h::{LtmH, LtmHConfig};

/// Bodies that move with the fingertips (the end-effector site is between the fingers).
pub const GRIPPER_BODIES: [&str; 3] = ["hand", "finger_left", "finger_right"];
/// Bodies that are never objects: the world, the table, the workspace marker and the arm links.
pub const STATIC_BODIES: [&str; 7] = ["world", "table", "ws_center", "arm_base", "upper_arm", "forearm", "wrist"];

fn body_ids(env: &Env, names: &[&str]) -> Result<Vec<i32>> {
    names.iter().map(|n| i32::try_from(env.body_id(n)?).context("body id")).collect()
}

/// The core camera model of a simulator camera.
pub fn pinhole(cam: &Camera) -> Result<Pinhole> {
    let f = |v: f64| v as f32;
    Ok(Pinhole::from_mujoco(
        cam.width,
        cam.height,
        f(cam.fx),
        f(cam.fy),
        f(cam.cx),
        f(cam.cy),
        cam.pos.map(f),
        cam.rot.map(f),
    )?)
}

/// LTM-H for this episode's scene seen through `cam`.
pub fn for_env(env: &Env, cam: &Camera) -> Result<LtmH> {
    let mut cfg = LtmHConfig::new(pinhole(cam)?);
    for id in body_ids(env, &GRIPPER_BODIES)? {
        cfg.gripper_ids.push(id).map_err(|_| anyhow::anyhow!("too many gripper bodies"))?;
    }
    for id in body_ids(env, &STATIC_BODIES)? {
        cfg.static_ids.push(id).map_err(|_| anyhow::anyhow!("too many static bodies"))?;
    }
    cfg.action_scale = crate::arm::ACTION_SCALE as f32;
    Ok(LtmH::new(cfg)?)
}
