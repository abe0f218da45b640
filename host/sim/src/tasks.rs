//! The task suite: scenes, instructions, seeded randomisation and success predicates.
//!
//! Every task has at least three phrasings of its instruction (the episode's phrasing is
//! chosen by its seed), randomises its objects' positions from the seed, and ends after
//! [`crate::env::MAX_STEPS`] control steps. `pick-red` and `pick-blue` lay out the *same*
//! scene for a seed (a red and a blue block): only the instruction tells them apart.

use anyhow::{Result, bail};
use ltm_core::rng::NoiseRng;
use serde::{Deserialize, Serialize};

use crate::env::Env;
use crate::scene::{Value, fill, objects};

/// A task of the suite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Task {
    /// Press a button on top of a box (top-down).
    ButtonTop,
    /// Press a button on the front face of a box.
    ButtonFront,
    /// Pull a cabinet door open by its handle.
    DoorOpen,
    /// Push an open cabinet door shut.
    DoorClose,
    /// Pull a drawer out by its handle.
    DrawerOpen,
    /// Push an open drawer shut.
    DrawerClose,
    /// Push a puck onto a target disc.
    Push,
    /// Pick a block and place it in a bowl.
    PickPlaceBowl,
    /// Pick a block and place it in a tray.
    PickPlaceTray,
    /// Turn a faucet lever counter-clockwise.
    FaucetTurn,
    /// Pick up the red one of two blocks.
    PickRed,
    /// Pick up the blue one of two blocks.
    PickBlue,
}

/// Every task, in listing order.
pub const ALL_TASKS: [Task; 12] = [
    Task::ButtonTop,
    Task::ButtonFront,
    Task::DoorOpen,
    Task::DoorClose,
    Task::DrawerOpen,
    Task::DrawerClose,
    Task::Push,
    Task::PickPlaceBowl,
    Task::PickPlaceTray,
    Task::FaucetTurn,
    Task::PickRed,
    Task::PickBlue,
];

/// A scene laid out for one seed.
#[derive(Debug, Clone)]
pub struct Layout {
    /// MJCF inserted into the world body.
    pub objects: String,
    /// Initial joint positions `(joint, value)` applied after reset.
    pub joints: Vec<(&'static str, f64)>,
}

fn uniform(rng: &mut NoiseRng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.next_uniform()
}

fn xy(rng: &mut NoiseRng, x: [f64; 2], y: [f64; 2]) -> [f64; 2] {
    let a = uniform(rng, x[0], x[1]);
    [a, uniform(rng, y[0], y[1])]
}

/// Two points at least `min_dist` apart (deterministic rejection sampling).
fn two_apart(
    rng: &mut NoiseRng,
    a: ([f64; 2], [f64; 2]),
    b: ([f64; 2], [f64; 2]),
    min_dist: f64,
) -> Result<[[f64; 2]; 2]> {
    for _ in 0..1000 {
        let p = xy(rng, a.0, a.1);
        let q = xy(rng, b.0, b.1);
        if (p[0] - q[0]).hypot(p[1] - q[1]) >= min_dist {
            return Ok([p, q]);
        }
    }
    bail!("could not place two objects {min_dist} m apart")
}

fn at(template: &str, p: [f64; 2]) -> Result<String> {
    fill(template, &[("X", Value::Num(p[0])), ("Y", Value::Num(p[1]))])
}

fn block(name: &str, p: [f64; 2], rgb: [f64; 3]) -> Result<String> {
    fill(
        objects::BLOCK,
        &[
            ("NAME", Value::Text(name)),
            ("X", Value::Num(p[0])),
            ("Y", Value::Num(p[1])),
            ("R", Value::Num(rgb[0])),
            ("G", Value::Num(rgb[1])),
            ("B", Value::Num(rgb[2])),
        ],
    )
}

/// Radius around the bowl's centre a placed block must be within (m).
pub const BOWL_RADIUS: f64 = 0.05;
/// Half-extents of the tray's floor a placed block's centre must be within (m).
pub const TRAY_HALF: [f64; 2] = [0.065, 0.045];
/// Distance from the puck to the target centre that counts as on target (m).
pub const PUSH_TOLERANCE: f64 = 0.035;

impl Task {
    /// Kebab-case name used on the command line and in datasets.
    pub fn name(self) -> &'static str {
        match self {
            Task::ButtonTop => "button-top",
            Task::ButtonFront => "button-front",
            Task::DoorOpen => "door-open",
            Task::DoorClose => "door-close",
            Task::DrawerOpen => "drawer-open",
            Task::DrawerClose => "drawer-close",
            Task::Push => "push",
            Task::PickPlaceBowl => "pick-place-bowl",
            Task::PickPlaceTray => "pick-place-tray",
            Task::FaucetTurn => "faucet-turn",
            Task::PickRed => "pick-red",
            Task::PickBlue => "pick-blue",
        }
    }

    /// The task called `name`; an unknown name's error lists the valid ones.
    pub fn from_name(name: &str) -> Result<Task> {
        ALL_TASKS.iter().copied().find(|t| t.name() == name).ok_or_else(|| {
            anyhow::anyhow!(
                "unknown task {name:?}; valid tasks: {}",
                ALL_TASKS.iter().map(|t| t.name()).collect::<Vec<_>>().join(", ")
            )
        })
    }

    /// Parses a comma-separated task list; `all` is every task.
    pub fn parse_list(s: &str) -> Result<Vec<Task>> {
        if s == "all" {
            return Ok(ALL_TASKS.to_vec());
        }
        s.split(',').map(|n| Task::from_name(n.trim())).collect()
    }

    /// Phrasings of the instruction (at least three).
    pub fn instructions(self) -> &'static [&'static str] {
        match self {
            Task::ButtonTop => {
                &["press the button on top of the box", "push the red button down", "press down the button"]
            }
            Task::ButtonFront => &[
                "press the button on the front of the box",
                "push the red button from the front",
                "press the front button",
            ],
            Task::DoorOpen => {
                &["open the cabinet door", "pull the door open", "swing the cabinet door open by its handle"]
            }
            Task::DoorClose => &["close the cabinet door", "push the door shut", "shut the open cabinet door"],
            Task::DrawerOpen => &["open the drawer", "pull the drawer out", "slide the drawer open by its handle"],
            Task::DrawerClose => &["close the drawer", "push the drawer shut", "slide the drawer closed"],
            Task::Push => &[
                "push the puck onto the green target",
                "slide the blue puck to the green circle",
                "push the puck to the goal",
            ],
            Task::PickPlaceBowl => &[
                "put the block in the bowl",
                "pick up the green block and place it in the bowl",
                "move the block into the bowl",
            ],
            Task::PickPlaceTray => &[
                "put the block in the tray",
                "pick up the yellow block and place it in the tray",
                "move the block onto the tray",
            ],
            Task::FaucetTurn => &[
                "turn the faucet handle to the left",
                "rotate the faucet lever counter-clockwise",
                "turn the tap handle left",
            ],
            Task::PickRed => &["pick up the red block", "lift the red cube", "grab the red block and raise it"],
            Task::PickBlue => &["pick up the blue block", "lift the blue cube", "grab the blue block and raise it"],
        }
    }

    /// Lays out the scene for one seed.
    pub(crate) fn layout(self, rng: &mut NoiseRng) -> Result<Layout> {
        let mut joints = Vec::new();
        let objects = match self {
            Task::ButtonTop => at(objects::BUTTON_TOP, xy(rng, [-0.2, 0.2], [0.4, 0.62]))?,
            Task::ButtonFront => at(objects::BUTTON_FRONT, xy(rng, [-0.2, 0.2], [0.5, 0.65]))?,
            Task::DoorOpen | Task::DoorClose => {
                let p = xy(rng, [-0.1, 0.15], [0.55, 0.65]);
                if self == Task::DoorClose {
                    joints.push(("door", uniform(rng, -1.35, -0.95)));
                }
                at(objects::DOOR, p)?
            }
            Task::DrawerOpen | Task::DrawerClose => {
                let p = xy(rng, [-0.15, 0.15], [0.6, 0.66]);
                if self == Task::DrawerClose {
                    joints.push(("drawer", uniform(rng, 0.1, 0.14)));
                }
                at(objects::DRAWER, p)?
            }
            Task::Push => {
                let [puck, goal] = two_apart(rng, ([-0.15, 0.15], [0.38, 0.46]), ([-0.2, 0.2], [0.55, 0.65]), 0.12)?;
                fill(
                    objects::PUCK,
                    &[
                        ("X", Value::Num(puck[0])),
                        ("Y", Value::Num(puck[1])),
                        ("GX", Value::Num(goal[0])),
                        ("GY", Value::Num(goal[1])),
                    ],
                )?
            }
            Task::PickPlaceBowl | Task::PickPlaceTray => {
                let [b, r] = two_apart(rng, ([-0.22, 0.22], [0.32, 0.45]), ([-0.2, 0.2], [0.52, 0.62]), 0.16)?;
                let (receptacle, rgb) = if self == Task::PickPlaceBowl {
                    (objects::BOWL, [0.2, 0.75, 0.25])
                } else {
                    (objects::TRAY, [0.95, 0.8, 0.15])
                };
                block("block", b, rgb)? + &at(receptacle, r)?
            }
            Task::FaucetTurn => {
                let p = xy(rng, [-0.15, 0.15], [0.5, 0.6]);
                let yaw = uniform(rng, -core::f64::consts::FRAC_PI_2 - 0.4, -core::f64::consts::FRAC_PI_2 + 0.4);
                fill(objects::FAUCET, &[("X", Value::Num(p[0])), ("Y", Value::Num(p[1])), ("YAW", Value::Num(yaw))])?
            }
            Task::PickRed | Task::PickBlue => {
                let [r, b] = two_apart(rng, ([-0.2, 0.2], [0.35, 0.6]), ([-0.2, 0.2], [0.35, 0.6]), 0.1)?;
                block("red_block", r, [0.85, 0.12, 0.1])? + &block("blue_block", b, [0.12, 0.25, 0.85])?
            }
        };
        Ok(Layout { objects, joints })
    }

    /// Whether the task is solved in the current state.
    pub(crate) fn success(self, env: &Env) -> Result<bool> {
        Ok(match self {
            Task::ButtonTop => env.joint_q("button")? < -0.014,
            Task::ButtonFront => env.joint_q("button")? > 0.014,
            Task::DoorOpen => env.joint_q("door")? < -1.0,
            Task::DoorClose => env.joint_q("door")? > -0.12,
            Task::DrawerOpen => env.joint_q("drawer")? > 0.1,
            Task::DrawerClose => env.joint_q("drawer")? < 0.02,
            Task::Push => {
                let (p, g) = (env.body_pos("puck")?, env.geom_pos("goal")?);
                (p[0] - g[0]).hypot(p[1] - g[1]) < PUSH_TOLERANCE
            }
            Task::PickPlaceBowl | Task::PickPlaceTray => {
                let b = env.body_pos("block")?;
                let inside = if self == Task::PickPlaceBowl {
                    let c = env.body_pos("bowl")?;
                    (b[0] - c[0]).hypot(b[1] - c[1]) < BOWL_RADIUS
                } else {
                    let c = env.body_pos("tray")?;
                    (b[0] - c[0]).abs() < TRAY_HALF[0] && (b[1] - c[1]).abs() < TRAY_HALF[1]
                };
                let released = !env.touching("block", "finger_left")? && !env.touching("block", "finger_right")?;
                inside && b[2] < 0.045 && released
            }
            Task::FaucetTurn => env.joint_q("faucet")? > 1.0,
            Task::PickRed | Task::PickBlue => {
                let (want, other) =
                    if self == Task::PickRed { ("red_block", "blue_block") } else { ("blue_block", "red_block") };
                env.body_pos(want)?[2] > 0.08 && env.body_pos(other)?[2] < 0.03
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_roundtrip_and_unknown_lists_valid() {
        for t in ALL_TASKS {
            assert_eq!(Task::from_name(t.name()).unwrap(), t);
            assert!(t.instructions().len() >= 3);
        }
        let e = Task::from_name("fly").unwrap_err().to_string();
        assert!(e.contains("fly") && e.contains("button-top") && e.contains("pick-blue"), "{e}");
        assert_eq!(Task::parse_list("all").unwrap().len(), ALL_TASKS.len());
        assert_eq!(Task::parse_list("push, pick-red").unwrap(), vec![Task::Push, Task::PickRed]);
    }

    #[test]
    fn red_and_blue_share_the_scene() {
        for seed in 0..5 {
            let a = Task::PickRed.layout(&mut NoiseRng::new(seed)).unwrap();
            let b = Task::PickBlue.layout(&mut NoiseRng::new(seed)).unwrap();
            assert_eq!(a.objects, b.objects);
        }
    }
}
