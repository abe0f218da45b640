//! Scripted experts: one small state machine per task, reading privileged simulator state
//! (object poses, joint angles) and emitting MetaWorld-style actions. They close the loop on
//! the measured fingertip position every step, so pushes and grasps that slip are corrected
//! or retried.

use anyhow::Result;

use crate::env::Env;
use crate::tasks::Task;

/// Proportional gain from position error (m) to action units (1 = 1 cm per step).
const GAIN: f64 = 25.0;
const OPEN: f32 = -1.0;
const CLOSE: f32 = 1.0;
/// Half-depth (y) of the closed fingers, as a paddle (m).
const PADDLE: f64 = 0.016;
/// Safe travel height of the fingertips (m).
const TRAVEL_Z: f64 = 0.2;
/// A teacher ([`Expert::teacher`]) whose hand is low (below [`TEACH_LOW_Z`]) and within this xy
/// distance of an arc's start lines up over the start at the hand's height instead of rising to
/// [`TRAVEL_Z`] first (m); a teacher whose hand strays this far from the start or the handle it
/// was on starts the approach over.
const TEACH_NEAR: f64 = 0.05;
/// Below this fingertip height a teacher's approach counts as low (m).
const TEACH_LOW_Z: f64 = TRAVEL_Z - 0.05;
/// Finger travel (m per finger, [`crate::arm::FINGER_OPEN`] open) of a hand closed on a 4 cm block
/// (about 0.018): between these a teacher of a pick whose block is at the fingertips counts it
/// as grasped.
const TEACH_GRIP_MIN: f64 = 0.008;
const TEACH_GRIP_MAX: f64 = 0.03;

/// A teacher pressing a button or a drawer ([`Expert::teacher`]) whose hand strays this much
/// further from the line of the press than it may start pressing from approaches again (m).
const TEACH_PRESS_STRAY: f64 = 0.015;
/// A teacher presses from where the hand is once it is this far past the approach point along
/// the line of the press (m): the expert itself, whose start can lie a little below a button's
/// approach point, rises to that point from there.
const TEACH_PRESS_PAST: f64 = 0.03;

/// Where `p` is beside the line from `a` towards `b`: the distance along it from `a` (negative
/// before `a`) and the distance off it (m).
fn along_line(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> (f64, f64) {
    let len = dist(a, b).max(1e-9);
    let u = [(b[0] - a[0]) / len, (b[1] - a[1]) / len, (b[2] - a[2]) / len];
    let r = [p[0] - a[0], p[1] - a[1], p[2] - a[2]];
    let along = r[0] * u[0] + r[1] * u[1] + r[2] * u[2];
    let off = [r[0] - along * u[0], r[1] - along * u[1], r[2] - along * u[2]];
    (along, (off[0] * off[0] + off[1] * off[1] + off[2] * off[2]).sqrt())
}

fn toward(ee: [f64; 3], goal: [f64; 3], grip: f32) -> [f32; 4] {
    let a = |i: usize| ((goal[i] - ee[i]) * GAIN).clamp(-1.0, 1.0) as f32;
    [a(0), a(1), a(2), grip]
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn dist_xy(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// `p` rotated about z by `theta`.
fn rot_z(theta: f64, p: [f64; 2]) -> [f64; 2] {
    let (s, c) = theta.sin_cos();
    [c * p[0] - s * p[1], s * p[0] + c * p[1]]
}

/// The scripted expert of one task.
///
/// Its phases advance on its own progress, which is right when it acts. Shadowing another
/// policy ([`crate::relabel::Relabel`]) it must also answer for states it would never reach;
/// [`Expert::teacher`] is the variant that does: on its own episodes it acts exactly as
/// [`Expert::new`].
#[derive(Debug, Clone)]
pub struct Expert {
    task: Task,
    phase: u8,
    timer: u32,
    teacher: bool,
    /// Grasps closed so far (pick tasks).
    grasps: u32,
}

impl Expert {
    /// The expert for `task`, at its first phase.
    pub fn new(task: Task) -> Self {
        Expert { task, phase: 0, timer: 0, teacher: false, grasps: 0 }
    }

    /// The expert for `task` as a DAgger teacher: where the hand of the policy it shadows is
    /// low beside the start of a door, drawer or faucet arc, it lines up over the start and
    /// descends instead of rising to the travel height first (which is what [`Expert::new`]
    /// says from there, since it has not yet reached the start itself); where that hand strays
    /// from the start or slips off the handle it was on, it approaches again.
    /// In the picks, where that hand holds the block it lifts (and carries) it, and where the
    /// open hand is over the block below the approach waypoint it descends from there: the
    /// expert, whose phases wait for its own waypoints, says "open, go above the block" to the
    /// end of such an episode. In the button presses, drawer-close and push, where that hand is
    /// already on the line of the press or the push past the expert's approach point, it presses
    /// or pushes from there, where the expert says "back to the approach point" to the end; so
    /// it does where the hand is low against the face of an open door (door-close) or just
    /// behind the faucet's lever, nearer than the expert's start.
    pub fn teacher(task: Task) -> Self {
        Expert { teacher: true, ..Expert::new(task) }
    }

    fn go(&mut self, phase: u8) {
        self.phase = phase;
        self.timer = 0;
    }

    /// The next action for the current state of `env`.
    pub fn act(&mut self, env: &Env) -> Result<[f32; 4]> {
        self.timer += 1;
        let ee = env.ee();
        match self.task {
            Task::ButtonTop => {
                let b = env.geom_pos("button")?;
                let top = b[2] + 0.012;
                Ok(self.press(ee, [b[0], b[1], top + 0.05], [b[0], b[1], top - 0.025], 0.01, 0.04))
            }
            Task::ButtonFront => {
                let b = env.geom_pos("button")?;
                let face = b[1] - 0.012;
                let z = b[2] - 0.03;
                Ok(self.press(ee, [b[0], face - PADDLE - 0.05, z], [b[0], face - PADDLE + 0.03, z], 0.01, 0.05))
            }
            Task::DoorOpen => {
                // hook the closed fingers between the door and its bar handle, then follow the arc
                let hinge = env.body_pos("door")?;
                let theta = env.joint_q("door")?;
                let hook = |th: f64| {
                    let p = rot_z(th, [0.155, -0.036]);
                    [hinge[0] + p[0], hinge[1] + p[1], 0.10]
                };
                let h = hook(theta);
                self.follow_arc(ee, h, hook(theta - 0.3), CLOSE)
            }
            Task::DoorClose => {
                let hinge = env.body_pos("door")?;
                let theta = env.joint_q("door")?;
                let point = |th: f64, off: f64| {
                    let p = rot_z(th, [0.16, -0.005 - PADDLE - off]);
                    [hinge[0] + p[0], hinge[1] + p[1], 0.025]
                };
                let start = point(theta, 0.12);
                if self.teacher && self.phase <= 1 {
                    // low against the door's face, nearer than the start: push it shut from there
                    let l = rot_z(-theta, [ee[0] - hinge[0], ee[1] - hinge[1]]);
                    let gap = -0.005 - PADDLE - l[1];
                    if ee[2] < 0.07 && (0.08..0.205).contains(&l[0]) && (-0.005..0.05).contains(&gap) {
                        self.go(2);
                    }
                }
                if self.phase <= 1 {
                    return self.follow_arc(ee, start, start, CLOSE);
                }
                Ok(toward(ee, point((theta + 0.3).min(0.1), 0.004), CLOSE))
            }
            Task::DrawerOpen => {
                let bar = env.geom_pos("drawer_handle")?;
                let hook = [bar[0], bar[1] + 0.031, 0.05];
                self.follow_arc(ee, hook, [hook[0], hook[1] - 0.05, hook[2]], CLOSE)
            }
            Task::DrawerClose => {
                let bar = env.geom_pos("drawer_handle")?;
                let front = [bar[0], bar[1] - 0.008 - PADDLE - 0.04, 0.05];
                Ok(self.press(ee, front, [bar[0], bar[1] + 0.03, 0.05], 0.012, 0.05))
            }
            Task::FaucetTurn => {
                let post = env.body_pos("faucet_lever")?;
                let phi0 = env.body_mat("faucet_lever")?;
                let phi = phi0[3].atan2(phi0[0]);
                let at = |p: f64, back: f64| {
                    let (s, c) = p.sin_cos();
                    // contact point at 9 cm along the lever, backed off along -tangent
                    [post[0] + 0.09 * c + back * s, post[1] + 0.09 * s - back * c, 0.085]
                };
                let start = at(phi, 0.05);
                if self.teacher && self.phase <= 1 {
                    // at the lever's height just behind it, nearer than the start: push from there
                    let (sn, cs) = phi.sin_cos();
                    let (rx, ry) = (ee[0] - post[0], ee[1] - post[1]);
                    let (radial, back) = (rx * cs + ry * sn, rx * sn - ry * cs);
                    if (ee[2] - 0.085).abs() < 0.025
                        && (0.03..0.125).contains(&radial)
                        && (0.015..0.035).contains(&back)
                    {
                        self.go(2);
                    }
                }
                if self.phase <= 1 {
                    return self.follow_arc(ee, start, start, CLOSE);
                }
                Ok(toward(ee, at(phi + 0.3, 0.009 + PADDLE + 0.002), CLOSE))
            }
            Task::Push => self.push(env, ee),
            Task::PickPlaceBowl => {
                let c = env.body_pos("bowl")?;
                self.pick_place(env, ee, "block", Some([c[0], c[1], 0.07]))
            }
            Task::PickPlaceTray => {
                let c = env.body_pos("tray")?;
                self.pick_place(env, ee, "block", Some([c[0], c[1], 0.065]))
            }
            Task::PickRed => self.pick_place(env, ee, "red_block", None),
            Task::PickBlue => self.pick_place(env, ee, "blue_block", None),
        }
    }

    /// Phases 0–1: travel above `start` and descend onto it; phase 2: move towards `next`
    /// (recomputed by the caller every step).
    ///
    /// A teacher also starts over (phase 0) when the hand strays [`TEACH_NEAR`] from the start
    /// in xy during phase 1, or that far from `start` in phase 2: the callers that follow the
    /// arc through here (door-open, drawer-open) pass the handle the hand holds as `start`.
    fn follow_arc(&mut self, ee: [f64; 3], start: [f64; 3], next: [f64; 3], grip: f32) -> Result<[f32; 4]> {
        if self.teacher {
            let strayed = match self.phase {
                1 => dist_xy(ee, start) > TEACH_NEAR,
                0 => false,
                _ => dist(ee, start) > TEACH_NEAR,
            };
            if strayed {
                self.go(0);
            }
        }
        let above = [start[0], start[1], TRAVEL_Z];
        match self.phase {
            0 => {
                if dist_xy(ee, above) < 0.01 {
                    self.go(1);
                }
                let z = if self.teacher && ee[2] < TEACH_LOW_Z && dist_xy(ee, start) < TEACH_NEAR {
                    ee[2].max(start[2])
                } else {
                    ee[2].max(TRAVEL_Z - 0.02)
                };
                Ok(toward(ee, [above[0], above[1], z], grip))
            }
            1 => {
                if dist(ee, start) < 0.008 {
                    self.go(2);
                }
                Ok(toward(ee, start, grip))
            }
            _ => Ok(toward(ee, next, grip)),
        }
    }

    /// Phase 0: move to `approach` (until within `tol`); phase 1: press in a straight line towards
    /// `target`, closed.
    ///
    /// A teacher also presses (phase 1) where the hand is already near that line past `approach`,
    /// within `reach` of it (the closed fingers are a tall paddle: a policy's hand presses a
    /// button or pushes a handle from 3-5 cm off the expert's line) and more than
    /// [`TEACH_PRESS_PAST`] along it, as a policy that comes to the button or handle another way
    /// leaves it; the expert, which never reached `approach`, says "back to `approach`" there to
    /// the end of the episode. Pressing, it converges on the line. A teacher whose hand strays
    /// [`TEACH_PRESS_STRAY`] further off the line while pressing approaches again.
    fn press(&mut self, ee: [f64; 3], approach: [f64; 3], target: [f64; 3], tol: f64, reach: f64) -> [f32; 4] {
        if self.teacher {
            let (along, off) = along_line(ee, approach, target);
            let len = dist(approach, target);
            if self.phase == 0 && off < reach && along > TEACH_PRESS_PAST && along <= len {
                self.go(1);
            } else if self.phase == 1 && off > reach + TEACH_PRESS_STRAY {
                self.go(0);
            }
        }
        if self.phase == 0 && dist(ee, approach) < tol {
            self.go(1);
        }
        toward(ee, if self.phase == 0 { approach } else { target }, CLOSE)
    }

    fn push(&mut self, env: &Env, ee: [f64; 3]) -> Result<[f32; 4]> {
        let p = env.body_pos("puck")?;
        let g = env.geom_pos("goal")?;
        let (dx, dy) = (g[0] - p[0], g[1] - p[1]);
        let len = dx.hypot(dy).max(1e-6);
        let d = [dx / len, dy / len];
        let reach = 0.03 + PADDLE + 0.003;
        let behind = |back: f64| [p[0] - d[0] * back, p[1] - d[1] * back, 0.01];
        // the fingertips' offset from the line through the puck towards the goal: across it, and
        // along it (negative behind the puck)
        let (rx, ry) = (ee[0] - p[0], ee[1] - p[1]);
        let lateral = rx * -d[1] + ry * d[0];
        let along = rx * d[0] + ry * d[1];
        if self.teacher && self.phase != 2 {
            // low behind the puck on its line to the goal, between the expert's descent point and
            // the puck, as a policy that went down another way leaves it: push from there (the
            // expert, off its waypoints, rises to go over them again)
            if ee[2] < 0.035 && lateral.abs() < 0.015 && along > -(reach + 0.015) && along < -(reach - 0.005) {
                self.go(2);
            }
        }
        match self.phase {
            0 => {
                let b = behind(reach + 0.03);
                let above = [b[0], b[1], 0.08];
                if dist_xy(ee, above) < 0.01 {
                    self.go(1);
                }
                Ok(toward(ee, [above[0], above[1], ee[2].max(0.07)], CLOSE))
            }
            1 => {
                let b = behind(reach + 0.03);
                if dist(ee, b) < 0.01 {
                    self.go(2);
                }
                Ok(toward(ee, b, CLOSE))
            }
            2 => {
                if lateral.abs() > 0.02 || along > 0.0 {
                    self.go(3);
                }
                let ahead = len.min(0.03);
                let b = behind(reach - ahead);
                Ok(toward(ee, b, CLOSE))
            }
            _ => {
                if ee[2] > 0.07 {
                    self.go(0);
                }
                Ok(toward(ee, [ee[0], ee[1], 0.09], CLOSE))
            }
        }
    }

    /// Grasps `object` from above and carries it to `place` (fingertip position to release
    /// at); without `place`, lifts and holds it.
    fn pick_place(&mut self, env: &Env, ee: [f64; 3], object: &str, place: Option<[f64; 3]>) -> Result<[f32; 4]> {
        let b = env.body_pos(object)?;
        let grasp = [b[0], b[1], b[2] - 0.012];
        let held = dist(b, [ee[0], ee[1], ee[2] + 0.012]) < 0.03;
        let above = [b[0], b[1], b[2] + 0.09];
        if self.teacher && self.phase <= 1 {
            let opening = env.finger_opening();
            if held && opening > TEACH_GRIP_MIN && opening < TEACH_GRIP_MAX {
                // the policy it shadows holds the block, reached without the waypoints: lift it
                self.go(3);
            } else if self.phase == 0
                && self.grasps == 0
                && dist_xy(ee, grasp) < 0.008
                && ee[2] > grasp[2]
                && ee[2] < above[2] - 0.03
            {
                // lined up over the block below the waypoint before any grasp: descend from here
                // (after a missed grasp the expert rises to the waypoint again, and so does it)
                self.go(1);
            }
        }
        match self.phase {
            0 => {
                if dist(ee, above) < 0.01 {
                    self.go(1);
                }
                Ok(toward(ee, above, OPEN))
            }
            1 => {
                if dist(ee, grasp) < 0.007 {
                    self.grasps += 1;
                    self.go(2);
                } else if dist_xy(ee, grasp) > 0.02 {
                    self.go(0);
                }
                Ok(toward(ee, grasp, OPEN))
            }
            2 => {
                if self.timer > 12 {
                    self.go(if env.finger_opening() < 0.004 { 0 } else { 3 });
                }
                Ok(toward(ee, grasp, CLOSE))
            }
            3 => {
                let lift = [ee[0], ee[1], 0.16];
                if !held {
                    self.go(0);
                } else if ee[2] > 0.13 && place.is_some() {
                    self.go(4);
                }
                Ok(toward(ee, [grasp[0], grasp[1], lift[2]], CLOSE))
            }
            4 => {
                let Some(p) = place else { return Ok(toward(ee, ee, CLOSE)) };
                let over = [p[0], p[1], 0.16];
                if !held {
                    self.go(0);
                } else if dist_xy(ee, over) < 0.01 {
                    self.go(5);
                }
                Ok(toward(ee, over, CLOSE))
            }
            5 => {
                let Some(p) = place else { return Ok(toward(ee, ee, CLOSE)) };
                if !held {
                    self.go(0);
                } else if dist(ee, p) < 0.01 {
                    self.go(6);
                }
                Ok(toward(ee, p, CLOSE))
            }
            6 => {
                if self.timer > 8 {
                    self.go(7);
                }
                Ok(toward(ee, ee, OPEN))
            }
            _ => Ok(toward(ee, [ee[0], ee[1], 0.2], OPEN)),
        }
    }
}
