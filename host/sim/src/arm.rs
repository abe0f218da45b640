//! The arm's kinematics and its end-effector position controller.
//!
//! The arm (assets/base.xml) is yaw–shoulder–elbow–wrist-pitch–wrist-roll with 0.4 m links.
//! The gripper always points straight down with its fingers closing along world x, so the
//! end effector has three position degrees of freedom and the inverse kinematics is closed
//! form: yaw aims the arm plane, a two-link solution (elbow up) places the wrist 0.132 m above
//! the fingertips, wrist pitch makes the chain vertical and wrist roll undoes the yaw.
//!
//! Actions follow MetaWorld: `[dx, dy, dz, grip]` in [-1, 1]; the position target moves by
//! `ACTION_SCALE · [dx, dy, dz]` metres per control step, clipped to [`WORKSPACE`]; `grip`
//! −1 opens the fingers fully, +1 closes them (force-limited, so they squeeze what they hold).

/// Height of the shoulder axis above the table (m).
pub const SHOULDER_Z: f64 = 0.15;
/// Upper-arm length, shoulder to elbow (m).
pub const L1: f64 = 0.4;
/// Forearm length, elbow to wrist pitch axis (m).
pub const L2: f64 = 0.4;
/// Wrist pitch axis to the fingertips (the `ee` site) along the gripper (m).
pub const L3: f64 = 0.132;
/// Metres the position target moves per control step at action ±1.
pub const ACTION_SCALE: f64 = 0.01;
/// Most the target may lead the measured end effector (m), so a blocked arm does not wind up.
pub const MAX_LEAD: f64 = 0.04;
/// Reachable end-effector box `[min, max]` per axis (m, world frame).
pub const WORKSPACE: [[f64; 2]; 3] = [[-0.35, 0.35], [0.2, 0.72], [0.0, 0.45]];
/// Where every episode starts: fingertips above the middle of the table.
pub const HOME: [f64; 3] = [0.0, 0.35, 0.25];
/// Finger joint travel (m per finger) at `grip = -1`.
pub const FINGER_OPEN: f64 = 0.045;

/// Joint targets `[yaw, shoulder, elbow, wrist_pitch, wrist_roll]` (rad) that put the
/// fingertips at `p` with the gripper pointing down. Points beyond reach give the stretched
/// arm pointing at them.
pub fn ik(p: [f64; 3]) -> [f64; 5] {
    let yaw = (-p[0]).atan2(p[1]);
    let r = p[0].hypot(p[1]);
    let (u, v) = (r, p[2] + L3 - SHOULDER_Z);
    let c = ((u * u + v * v - L1 * L1 - L2 * L2) / (2.0 * L1 * L2)).clamp(-1.0, 1.0);
    let elbow = -c.acos();
    let shoulder = v.atan2(u) - (L2 * elbow.sin()).atan2(L1 + L2 * elbow.cos());
    let wrist = -core::f64::consts::FRAC_PI_2 - shoulder - elbow;
    [yaw, shoulder, elbow, wrist, yaw]
}

/// [`WORKSPACE`] and [`ACTION_SCALE`] as the core's controller clamps every action to them.
pub fn safety() -> ltm_core::control::Safety {
    let f = |i: usize| [WORKSPACE[i][0] as f32, WORKSPACE[i][1] as f32];
    ltm_core::control::Safety { workspace: [f(0), f(1), f(2)], action_scale: ACTION_SCALE as f32 }
}

/// Clips a point into [`WORKSPACE`].
pub fn clip_to_workspace(p: [f64; 3]) -> [f64; 3] {
    core::array::from_fn(|i| p[i].clamp(WORKSPACE[i][0], WORKSPACE[i][1]))
}

/// Finger joint target (m per finger) for a grip command in [-1, 1].
pub fn finger_target(grip: f64) -> f64 {
    FINGER_OPEN * 0.5 * (1.0 - grip.clamp(-1.0, 1.0))
}

/// Next position target for an action: the old target moved by the action, kept within
/// [`MAX_LEAD`] of the measured fingertips and inside the workspace.
pub fn next_target(target: [f64; 3], ee: [f64; 3], action: [f32; 4]) -> [f64; 3] {
    let moved: [f64; 3] = core::array::from_fn(|i| {
        let a = f64::from(action[i]);
        let a = if a.is_finite() { a.clamp(-1.0, 1.0) } else { 0.0 };
        let t = target[i] + ACTION_SCALE * a;
        t.clamp(ee[i] - MAX_LEAD, ee[i] + MAX_LEAD)
    });
    clip_to_workspace(moved)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ik_is_planar_two_link_consistent() {
        for p in [HOME, [0.2, 0.5, 0.05], [-0.3, 0.65, 0.0], [0.0, 0.25, 0.4]] {
            let [yaw, sh, el, wr, roll] = ik(p);
            // forward kinematics in the arm plane
            let r = L1 * sh.cos() + L2 * (sh + el).cos();
            let z = SHOULDER_Z + L1 * sh.sin() + L2 * (sh + el).sin() - L3;
            let (x, y) = (-r * yaw.sin(), r * yaw.cos());
            assert!((x - p[0]).abs() < 1e-9 && (y - p[1]).abs() < 1e-9 && (z - p[2]).abs() < 1e-9, "{p:?}");
            assert!((sh + el + wr + core::f64::consts::FRAC_PI_2).abs() < 1e-12);
            assert_eq!(roll, yaw);
            assert!(el <= 0.0, "elbow up");
        }
    }

    #[test]
    fn targets_stay_in_the_workspace_and_near_the_hand() {
        let t = next_target([0.0, 0.3, 0.0], [0.0, 0.3, 0.0], [1.0, -1.0, -1.0, 0.0]);
        assert_eq!(t, [0.01, 0.29, 0.0]);
        let t = next_target([0.2, 0.4, 0.2], [0.0, 0.4, 0.2], [1.0, 0.0, 0.0, 0.0]);
        assert!((t[0] - MAX_LEAD).abs() < 1e-12);
        let t = next_target(HOME, HOME, [f32::NAN, 0.0, 0.0, 0.0]);
        assert_eq!(t, HOME);
        assert_eq!(finger_target(-1.0), FINGER_OPEN);
        assert_eq!(finger_target(1.0), 0.0);
    }
}
