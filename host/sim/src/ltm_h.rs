//! LTM-H's configuration from the simulated scene: the camera's matrices and which bodies
//! are the gripper, the static scene and the arm (everything else is an object); and
//! LTM-planar's (the camera and the table plane).

use crate::{Camera, Env};
use anyhow::{Context, Result};
use ltm_core::camera::Pinhole;
use ltm_core::ltm_h::{LtmH, LtmHConfig};
use ltm_core::ltm_planar::{LtmPlanar, PlanarConfig};

/// Bodies that move with the fingertips (the end-effector site is between the fingers).
pub const GRIPPER_BODIES: [&str; 3] = ["hand", "finger_left", "finger_right"];
/// The two fingers (also in [`GRIPPER_BODIES`]): the grip follows the forecast gap between them.
pub const FINGER_BODIES: [&str; 2] = ["finger_left", "finger_right"];
/// Bodies that are never objects: the world, the table, the workspace marker and the arm links.
pub const STATIC_BODIES: [&str; 7] = ["world", "table", "ws_center", "arm_base", "upper_arm", "forearm", "wrist"];

fn body_ids(env: &Env, names: &[&str]) -> Result<Vec<i32>> {
    names.iter().map(|n| i32::try_from(env.body_id(n)?).context("body id")).collect()
}

/// The scene's body ids as LTM-H takes them (what a remote client sends at an episode's start).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SceneIds {
    /// [`GRIPPER_BODIES`].
    pub gripper: Vec<i32>,
    /// [`STATIC_BODIES`].
    pub statics: Vec<i32>,
    /// [`FINGER_BODIES`], left then right.
    pub fingers: [i32; 2],
    /// The bodies on a free joint (blocks, puck): what the hand may pick up.
    pub graspable: Vec<i32>,
}

/// The body ids of this episode's scene.
pub fn scene_ids(env: &Env) -> Result<SceneIds> {
    let [l, r] = body_ids(env, &FINGER_BODIES)?[..] else { anyhow::bail!("two finger bodies expected") };
    let graspable = env.free_bodies().into_iter().map(i32::try_from).collect::<Result<_, _>>().context("body id")?;
    Ok(SceneIds {
        gripper: body_ids(env, &GRIPPER_BODIES)?,
        statics: body_ids(env, &STATIC_BODIES)?,
        fingers: [l, r],
        graspable,
    })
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

/// A point on the table's top surface (world, m; the table body's origin, its top at z = 0).
pub const TABLE_POINT: [f32; 3] = [0.0, 0.4, 0.0];
/// The table top's normal (world).
pub const TABLE_NORMAL: [f32; 3] = [0.0, 0.0, 1.0];

/// LTM-planar for the scene seen through `cam`: its calibration and the table plane, nothing
/// else of the simulator.
pub fn planar_for(cam: &Camera) -> Result<LtmPlanar> {
    let mut cfg = PlanarConfig::new(pinhole(cam)?, TABLE_POINT.into(), TABLE_NORMAL.into());
    cfg.action_scale = crate::arm::ACTION_SCALE as f32;
    Ok(LtmPlanar::new(cfg)?)
}

/// LTM-H for this episode's scene seen through `cam`.
pub fn for_env(env: &Env, cam: &Camera) -> Result<LtmH> {
    let mut cfg = LtmHConfig::new(pinhole(cam)?);
    let ids = scene_ids(env)?;
    for id in ids.gripper {
        cfg.gripper_ids.push(id).map_err(|_| anyhow::anyhow!("too many gripper bodies"))?;
    }
    for id in ids.statics {
        cfg.static_ids.push(id).map_err(|_| anyhow::anyhow!("too many static bodies"))?;
    }
    cfg.finger_ids = Some(ids.fingers);
    for id in ids.graspable {
        cfg.graspable_ids.push(id).map_err(|_| anyhow::anyhow!("too many graspable bodies"))?;
    }
    cfg.action_scale = crate::arm::ACTION_SCALE as f32;
    Ok(LtmH::new(cfg)?)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Task;
    use crate::render::{camera_id, camera_of};

    #[test]
    fn the_scene_tells_the_two_fingers_apart() {
        let env = Env::new(Task::PickRed, 0).unwrap();
        let cam = camera_of(env.data(), camera_id(env.model(), "top").unwrap(), 64, 64).unwrap();
        let h = for_env(&env, &cam).unwrap();
        let c = h.config();
        let fingers = body_ids(&env, &FINGER_BODIES).unwrap();
        assert_eq!(c.finger_ids, Some([fingers[0], fingers[1]]));
        assert!(fingers.iter().all(|id| c.gripper_ids.contains(id)));
        assert_eq!(c.action_scale, crate::arm::ACTION_SCALE as f32);
    }
}
