//! LTM-H: the hand-crafted System 1 for simulation (paper appendix "Hand-Crafted Mapping
//! Functions", following AVDC, Ko et al. 2023): the forecast pixel motion ŷ(i, i+k) is lifted
//! to 3D with the depth and segmentation of x_i and turned into an end-effector subgoal.
//!
//! At each forecast ([`ActionMapper::plan`]):
//! 1. **Gripper.** Pixels whose segment is one of `gripper_ids`, on a grid, are lifted to
//!    world points with the depth; their targets are the pixels moved by the decoded flow. A
//!    translation fit ([`rigid::fit`], [`Motion::Translation`]) is the hand's displacement
//!    over the k steps; the subgoal is `start.ee + displacement`. When the fingers are told
//!    apart (`finger_ids`) and enough of the rest is seen, they are left out of this fit
//!    (they slide on the hand).
//! 2. **Objects.** Every other segment id ≥ 0 that is not in `static_ids` is an object; each
//!    is fitted with [`Motion::Rigid`] on its own. The object that moves most (largest
//!    displacement of its lifted points) is *the* object.
//! 3. **Grasp or push.** When the two fingers are told apart (`finger_ids`), the grip follows
//!    the forecast itself: each finger's pixels are fitted with a slide along the line between
//!    the fingers on top of the hand's translation (one pixel per finger is enough), and the
//!    gripper closes (`grip = +1`) when the forecast gap between them shrinks by more than
//!    `grip_change_m`, opens (`−1`) when it grows by that much, and keeps its last command
//!    otherwise (a pushing expert holds its fingers shut as a paddle, a carrying one holds the
//!    object). Without `finger_ids`, or while the fingers are hidden, AVDC's rule applies: the
//!    gripper closes when the most-moving object is predicted to move more than
//!    `object_moving_m` and the end effector is within `grasp_radius_m` of its nearest lifted
//!    point; otherwise it opens (without `finger_ids`) or keeps its command (fingers hidden).
//!    Right after a close, the hand waits `grip_settle_steps` steps so the fingers shut before
//!    it moves.
//!    **Grasp** (`graspable_ids`, the objects the hand may pick up): when the forecast lifts
//!    one of them (its centroid rises more than `object_moving_m`) with the end effector within
//!    `grasp_radius_m` of it, and the hand holds nothing (open, or closed with its measured
//!    finger gap below `empty_gap_m`), a grasp begins and overrides the forecast's grip and
//!    subgoal until it closes or `grasp_max_plans` plans pass: a closed hand opens (waiting
//!    `grasp_settle_steps`); the hand goes to `grasp_approach_m` above the grasp point (below
//!    the centroid of the object's lifted points, `grasp_depth_m` under the highest one), and
//!    once over it (within `grasp_reach_m` horizontally) down to it, keeping that point (the
//!    hand then hides the object); within `grasp_reach_m` of it, the gripper closes and waits
//!    `grasp_settle_steps`. A forecast that closes the fingers where nothing is lifted (the
//!    first forecast of a pick) is undone where the grasp is, and no forecast needs to show the
//!    fingers closing at the right moment. Nor does an open hand that the forecast brought over
//!    a graspable object's grasp point itself (within `grasp_reach_m` of it horizontally and
//!    lower than `grasp_approach_m` above it, where the expert closes, its fingers reaching
//!    down around the object): it closes there and waits `grasp_settle_steps`, once it has
//!    been farther than `grasp_approach_m` from every graspable object since it last opened
//!    (a hand that has just let go of something does not close on it again).
//!    **Release**: the fingers opening over a bowl move about a pixel each at 64 px, which a
//!    learned forecast does not show, so the release does not wait for it: a closed hand that
//!    holds something (its measured gap at least `empty_gap_m`, or the fingers hidden),
//!    carried it up by `release_rise_m` from where it closed and brought it down again by
//!    `release_lower_m` from the top of the carry, opens (and waits `grasp_settle_steps`,
//!    holding still) when the forecast moves it less than `release_still_m`: what the expert
//!    does over a place. A pick that lifts its object and holds it up is never lowered, so it
//!    keeps the grip. Like the grasp rule, it is off without `graspable_ids` (a drawer's
//!    handle is never let go).
//! 4. **Hidden gripper** (fewer than `min_points` gripper pixels, or no consensus): the hand
//!    follows the moving object, `subgoal = ee + displacement of the object point nearest the
//!    hand` (a hand that cannot be seen while an object moves is most likely holding or
//!    pushing it; driving the fingertips onto that surface point itself would push into the
//!    object). With no moving object the hand holds (`subgoal = ee`).
//!
//! At every step ([`ActionMapper::act`]) the action spreads the remaining way over the
//! remaining steps, `gain · (subgoal − ee) / (action_scale · max(1, horizon − j))`, scaled
//! down as a whole (direction kept) when a component exceeds 1, and asks for a new forecast
//! when the subgoal is reached ([`Replan::Converged`]) or the hand stopped short of it
//! ([`Replan::Stalled`]). The measured hand is steered, not an estimate of the arm's position
//! target: presses and pushes need that target to lead into what the hand touches (the
//! measurement is in `results/HISTORY.md`).
//!
//! Storage is fixed: at most [`MAX_POINTS`] lifted pixels per part (the grid stride grows
//! until they fit) and [`MAX_OBJECTS`] object ids (further ids, in raster order, are ignored).

use glam::{Vec2, Vec3};
use half::f16;
use heapless::{Deque, Vec as HVec};

use crate::camera::Pinhole;
use crate::config::{self, FORECAST_STEPS};
use crate::control::{Act, ActionMapper, Observation, Replan};
use crate::error::{Error, Slot, Stage, check_len};
use crate::motion;
use crate::rigid::{self, FitError, MAX_POINTS, Motion, RansacConfig, RigidFit};
use crate::scalar::all_finite;

/// Most gripper segment ids.
pub const MAX_GRIPPER_IDS: usize = 8;
/// Most static segment ids.
pub const MAX_STATIC_IDS: usize = 16;
/// Most distinct object ids fitted per forecast.
pub const MAX_OBJECTS: usize = 8;
/// Longest stall window (steps).
pub const MAX_STALL_STEPS: usize = 32;

/// LTM-H settings.
#[derive(Debug, Clone, PartialEq)]
pub struct LtmHConfig {
    /// The camera the forecast, depth and segmentation come from (its size is the image shape).
    pub camera: Pinhole,
    /// Segment ids of the gripper (non-negative, at least one).
    pub gripper_ids: HVec<i32, MAX_GRIPPER_IDS>,
    /// Segment ids that are never objects (table, arm links, world); −1 (background) never is.
    pub static_ids: HVec<i32, MAX_STATIC_IDS>,
    /// Control steps the forecast spans (k).
    pub horizon: usize,
    /// Metres the position target moves per unit action per control step.
    pub action_scale: f32,
    /// Grid spacing (pixels) of the sampled pixels; grows by itself when a part has more than
    /// [`MAX_POINTS`] of them.
    pub sample_stride: usize,
    /// Fewest lifted pixels a part needs to be fitted (3..=[`MAX_POINTS`]).
    pub min_points: usize,
    /// RANSAC settings of every fit.
    pub ransac: RansacConfig,
    /// Subgoal reached below this distance (m).
    pub converge_m: f32,
    /// Stall window (steps, 1..=[`MAX_STALL_STEPS`]).
    pub stall_steps: usize,
    /// The hand stalled when it moved less than this over the window (m).
    pub stall_m: f32,
    /// Grasp only when the end effector is this close to the object (m; the default 7 cm:
    /// learned forecasts often lift the block while the hand is still 5–7 cm from it).
    pub grasp_radius_m: f32,
    /// An object moves when some lifted point of it is predicted to move further (m).
    pub object_moving_m: f32,
    /// Proportional gain on the remaining way (> 0).
    pub gain: f32,
    /// Steps to hold still after the gripper was told to close.
    pub grip_settle_steps: usize,
    /// Segment ids of the two fingers (each also in `gripper_ids`), when they are told
    /// apart: the grip then follows the forecast change of the gap between them.
    pub finger_ids: Option<[i32; 2]>,
    /// The fingers close (open) when the forecast gap shrinks (grows) by more than this (m).
    pub grip_change_m: f32,
    /// Objects the hand may pick up (in simulation: the bodies on a free joint), for the grasp
    /// rule (module docs, step 3; [`Grasp`]). Empty: the rule is off.
    pub graspable_ids: HVec<i32, MAX_OBJECTS>,
    /// The world's up direction (unit; MuJoCo's +z), for "below the object's top".
    pub up: Vec3,
    /// The grasp point is this far below the highest lifted point of the object (m).
    pub grasp_depth_m: f32,
    /// The gripper closes on a graspable object when the end effector is this close to its
    /// grasp point (m).
    pub grasp_reach_m: f32,
    /// A hand not yet over the grasp point goes first to this height above it (m).
    pub grasp_approach_m: f32,
    /// A grasp not closed after this many plans is given up (≥ 1).
    pub grasp_max_plans: usize,
    /// Steps to hold still after closing on a graspable object, or opening to grasp one.
    pub grasp_settle_steps: usize,
    /// A closed hand whose measured finger gap is below this holds nothing (m; the simulated
    /// gripper's fingers shut are ~2 cm apart, around a 4 cm block ~5 cm).
    pub empty_gap_m: f32,
    /// **Release** (module docs, step 3): a hand that closed on something and carried it up by
    /// at least this much (m, along `up`, from where it closed to the highest point of the
    /// carry)...
    pub release_rise_m: f32,
    /// ...and has brought it down again by at least this much from that highest point (m)...
    pub release_lower_m: f32,
    /// ...opens when the forecast moves it less than this (m): it was set down where the
    /// forecast keeps the hand still. 0 turns the rule off.
    pub release_still_m: f32,
}

impl LtmHConfig {
    /// Defaults for `camera`, with no ids set.
    pub fn new(camera: Pinhole) -> Self {
        LtmHConfig {
            camera,
            gripper_ids: HVec::new(),
            static_ids: HVec::new(),
            horizon: FORECAST_STEPS,
            action_scale: 0.01,
            sample_stride: 1,
            min_points: 4,
            ransac: RansacConfig { threshold_px: 1.5, ..RansacConfig::default() },
            converge_m: 0.004,
            stall_steps: 4,
            stall_m: 0.001,
            grasp_radius_m: 0.07,
            object_moving_m: 0.01,
            gain: 1.0,
            grip_settle_steps: 3,
            finger_ids: None,
            grip_change_m: 0.02,
            graspable_ids: HVec::new(),
            up: Vec3::Z,
            grasp_depth_m: 0.03,
            grasp_reach_m: 0.015,
            grasp_approach_m: 0.06,
            grasp_max_plans: 8,
            grasp_settle_steps: 10,
            empty_gap_m: 0.035,
            release_rise_m: 0.07,
            release_lower_m: 0.04,
            release_still_m: 0.015,
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), Error> {
        self.camera.validate()?;
        config::validate_shape(self.camera.shape())?;
        if self.gripper_ids.is_empty() || self.gripper_ids.iter().any(|&id| id < 0) {
            return Err(Error::Config("ltm_h: gripper_ids must be non-empty and non-negative"));
        }
        if self.horizon == 0 || self.sample_stride == 0 {
            return Err(Error::Config("ltm_h: horizon and sample_stride must be ≥ 1"));
        }
        if !(3..=MAX_POINTS).contains(&self.min_points) {
            return Err(Error::Config("ltm_h: min_points must be in 3..=MAX_POINTS"));
        }
        if !(1..=MAX_STALL_STEPS).contains(&self.stall_steps) {
            return Err(Error::Config("ltm_h: stall_steps must be in 1..=MAX_STALL_STEPS"));
        }
        let non_negative = [
            self.stall_m,
            self.grasp_radius_m,
            self.object_moving_m,
            self.grasp_approach_m,
            self.empty_gap_m,
            self.release_rise_m,
            self.release_lower_m,
            self.release_still_m,
        ];
        if self.finger_ids.is_some_and(|f| f[0] == f[1] || f.iter().any(|id| !self.gripper_ids.contains(id))) {
            return Err(Error::Config("ltm_h: finger_ids must be two distinct gripper_ids"));
        }
        if self.graspable_ids.iter().any(|&id| !self.is_object(id)) {
            return Err(Error::Config(
                "ltm_h: graspable_ids must be objects (non-negative, not gripper or static ids)",
            ));
        }
        if !(self.up.is_finite() && (self.up.length() - 1.0).abs() < 1e-3) {
            return Err(Error::Config("ltm_h: up must be a unit vector"));
        }
        if !self.grasp_depth_m.is_finite() || self.grasp_max_plans == 0 {
            return Err(Error::Config("ltm_h: grasp_depth_m must be finite, grasp_max_plans ≥ 1"));
        }
        let positive = [self.action_scale, self.converge_m, self.gain, self.grip_change_m, self.grasp_reach_m];
        if !positive.iter().all(|v| v.is_finite() && *v > 0.0)
            || !non_negative.iter().all(|v| v.is_finite() && *v >= 0.0)
        {
            return Err(Error::Config(
                "ltm_h: action_scale, converge_m, gain, grip_change_m, grasp_reach_m must be > 0; stall_m, grasp_radius_m, object_moving_m, grasp_approach_m, empty_gap_m, release_rise_m, release_lower_m, release_still_m ≥ 0",
            ));
        }
        self.ransac.validate()
    }

    fn is_object(&self, id: i32) -> bool {
        id >= 0 && !self.gripper_ids.contains(&id) && !self.static_ids.contains(&id)
    }
}

/// Where the subgoal of a plan came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubgoalSource {
    /// The gripper's own fitted motion.
    Gripper,
    /// The gripper was not found; the hand follows the moving object.
    Object,
    /// Neither: the hand holds where it is.
    Hold,
    /// The grasp point of a graspable object the forecast lifts ([`LtmHConfig::graspable_ids`]).
    Grasp,
}

/// The graspable object the forecast moves most, and where to grasp it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grasp {
    /// Its segment id.
    pub id: i32,
    /// Below the centroid of its lifted points, `grasp_depth_m` under the highest one (world, m).
    pub point: Vec3,
    /// Largest displacement of its lifted points over the forecast (m).
    pub moved_m: f32,
    /// How far the forecast raises its centroid (m, along `up`).
    pub lift_m: f32,
    /// Distance from the end effector to its nearest lifted point (m).
    pub ee_distance_m: f32,
}

/// The graspable object nearest the hand, and how the forecast moves it (for telling a carry,
/// where it moves with the hand, from a release, where the hand leaves it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Held {
    /// Its segment id.
    pub id: i32,
    /// Distance from the end effector to its nearest lifted point (m).
    pub ee_distance_m: f32,
    /// The forecast displacement of the centroid of its lifted points (m).
    pub displacement: Vec3,
    /// Its grasp point (as [`Grasp::point`]; world, m).
    pub point: Vec3,
}

/// The predicted motion of the object that moves most.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectMotion {
    /// Its segment id.
    pub id: i32,
    /// Its rigid motion over the forecast.
    pub fit: RigidFit,
    /// Largest displacement of its lifted points (m).
    pub moved_m: f32,
    /// Its lifted point nearest the end effector (world, m).
    pub nearest: Vec3,
    /// Distance from the end effector to `nearest` (m).
    pub ee_distance_m: f32,
}

/// What [`ActionMapper::plan`] decided for the current forecast.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// End-effector target for the end of the forecast (world, m).
    pub subgoal: Vec3,
    /// Gripper command: +1 close, −1 open.
    pub grip: f32,
    /// Where `subgoal` came from.
    pub source: SubgoalSource,
    /// The gripper's fitted translation, when it was found.
    pub gripper: Option<RigidFit>,
    /// The object that moves most, when any object was fitted.
    pub object: Option<ObjectMotion>,
    /// Steps (from `j = 0`) the hand holds still for the gripper to close.
    pub settle_steps: usize,
    /// The gap between the fingers now and at the end of the forecast (m), when both were
    /// seen and fitted.
    pub finger_gap: Option<FingerGap>,
    /// The graspable object the hand reaches for or closes on, when the grasp rule applies.
    pub grasp: Option<Grasp>,
    /// The graspable object nearest the hand, when one was fitted.
    pub held: Option<Held>,
    /// The release rule opened the hand ([`LtmHConfig::release_still_m`]).
    pub release: bool,
}

/// The gap between the two fingers' lifted points (distance of their centroids).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FingerGap {
    /// Now (m).
    pub now: f32,
    /// At the end of the forecast (m).
    pub then: f32,
}

/// How a hand-crafted mapping steers the hand to its subgoal over the forecast's horizon
/// (LTM-H's and LTM-planar's [`ActionMapper::act`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Steer {
    pub(crate) horizon: usize,
    pub(crate) action_scale: f32,
    pub(crate) gain: f32,
    pub(crate) converge_m: f32,
    pub(crate) stall_steps: usize,
    pub(crate) stall_m: f32,
}

/// The hand's recent positions, for stall detection.
pub(crate) type History = Deque<Vec3, { MAX_STALL_STEPS + 1 }>;

impl Steer {
    /// The action `j` steps after the plan: the remaining way spread over the remaining steps,
    /// `gain · (subgoal − ee) / (action_scale · max(1, horizon − j))`, scaled down as a whole
    /// when a component exceeds 1; a replan request when the subgoal is reached or the hand
    /// stalled; a still hand for the first `settle_steps` (the gripper closing).
    pub(crate) fn act(
        &self,
        history: &mut History,
        subgoal: Vec3,
        grip: f32,
        settle_steps: usize,
        ee: Vec3,
        j: usize,
    ) -> Act {
        let rest = subgoal - ee;
        if j < settle_steps {
            history.clear();
            return Act { action: [0.0, 0.0, 0.0, grip], replan: None };
        }
        if history.len() > self.stall_steps {
            history.pop_front();
        }
        // the window holds at most stall_steps + 1 ≤ capacity entries
        let _ = history.push_back(ee);
        let steps_left = self.horizon.saturating_sub(j).max(1) as f32;
        let mut a = rest * (self.gain / (self.action_scale * steps_left));
        let peak = a.abs().max_element();
        if peak > 1.0 {
            a /= peak;
        }
        let replan = if rest.length() < self.converge_m {
            Some(Replan::Converged)
        } else if history.len() > self.stall_steps && history.front().is_some_and(|old| old.distance(ee) < self.stall_m)
        {
            Some(Replan::Stalled)
        } else {
            None
        };
        Act { action: [a.x, a.y, a.z, grip], replan }
    }
}

/// The LTM-H action mapping. Holds its point buffers; allocates nothing.
#[derive(Debug)]
pub struct LtmH {
    cfg: LtmHConfig,
    points: HVec<Vec3, MAX_POINTS>,
    targets: HVec<Vec2, MAX_POINTS>,
    plan: Option<Plan>,
    history: History,
    grip: f32,
    grasping: Option<Grasping>,
    carry: Option<Carry>,
    /// The open hand has been farther than `grasp_approach_m` from every graspable object since
    /// it last opened: only then does reaching a grasp point close it (a hand that has just let
    /// go of something beside it does not close on it again).
    clear: bool,
}

/// What one forecast does to the objects ([`LtmH::most_moving_object`]).
struct Objects {
    /// The object that moves most.
    moving: Option<ObjectMotion>,
    /// The graspable object that moves most.
    graspable: Option<Grasp>,
    /// The graspable object nearest the hand.
    held: Option<Held>,
}

/// Something the closed hand holds (the release rule): heights of the end effector along `up`.
#[derive(Debug, Clone, Copy)]
struct Carry {
    /// Where the hand closed on it (m).
    close_m: f32,
    /// The highest point since (m).
    peak_m: f32,
}

/// A grasp under way (the grasp rule).
#[derive(Debug, Clone, Copy)]
struct Grasping {
    grasp: Grasp,
    /// Plans since it began.
    plans: usize,
    /// The hand was over the grasp point and goes down to it.
    descending: bool,
}

impl LtmH {
    /// A mapper for a validated `cfg`. The gripper starts open.
    pub fn new(cfg: LtmHConfig) -> Result<Self, Error> {
        cfg.validate()?;
        Ok(LtmH {
            cfg,
            points: HVec::new(),
            targets: HVec::new(),
            plan: None,
            history: Deque::new(),
            grip: -1.0,
            grasping: None,
            carry: None,
            clear: false,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &LtmHConfig {
        &self.cfg
    }

    /// The plan of the current forecast (`None` before the first).
    pub fn last_plan(&self) -> Option<&Plan> {
        self.plan.as_ref()
    }

    /// Forgets the plan and the stall history and opens the gripper (a new episode).
    pub fn reset(&mut self) {
        self.plan = None;
        self.history.clear();
        self.grip = -1.0;
        self.grasping = None;
        self.carry = None;
        self.clear = false;
    }

    /// `ee − point`'s height along `up` and whether `ee` is over `point` (within `grasp_reach_m`
    /// of it horizontally).
    fn offset_over(&self, ee: Vec3, point: Vec3) -> (f32, bool) {
        let (off, up) = (ee - point, self.cfg.up);
        let h = off.dot(up);
        (h, (off - up * h).length() <= self.cfg.grasp_reach_m)
    }

    /// Lifts the grid pixels whose segment satisfies `part` into `points`/`targets`.
    fn collect(&mut self, flow: &[f16], depth: &[f32], seg: &[i32], part: impl Fn(i32) -> bool) {
        let (w, h) = (self.cfg.camera.width, self.cfg.camera.height);
        let n = w * h;
        // nothing is seen nearer than 1 mm; such depths would lift behind the camera
        let valid = |p: usize| part(seg[p]) && depth[p] > 1e-3;
        let mut stride = self.cfg.sample_stride;
        while grid(w, h, stride).filter(|&(c, r)| valid(r * w + c)).count() > MAX_POINTS {
            stride += 1;
        }
        self.points.clear();
        self.targets.clear();
        for (c, r) in grid(w, h, stride) {
            let p = r * w + c;
            if !valid(p) {
                continue;
            }
            let (u, v) = (c as f32 + 0.5, r as f32 + 0.5);
            let x = self.cfg.camera.unproject(u, v, depth[p]);
            let du = motion::decode(flow[p].to_f32(), w);
            let dv = motion::decode(flow[n + p].to_f32(), h);
            // capacity was ensured by the stride above
            if self.points.push(x).is_err() || self.targets.push(Vec2::new(u + du, v + dv)).is_err() {
                break;
            }
        }
    }

    /// Fits the collected points; `None` when there are too few or no motion explains them.
    fn fit_collected(&self, motion: Motion) -> Result<Option<RigidFit>, Error> {
        if self.points.len() < self.cfg.min_points {
            return Ok(None);
        }
        match rigid::fit(&self.cfg.camera, &self.points, &self.targets, motion, &self.cfg.ransac) {
            Ok(f) => Ok(Some(f)),
            Err(FitError::TooFewPoints { .. } | FitError::Degenerate | FitError::NoConsensus) => Ok(None),
            Err(e) => Err(e.into()),
        }
    }

    /// The centroid of the lifted pixels of segment `id`, and how many there are.
    fn part_centroid(&mut self, flow: &[f16], depth: &[f32], seg: &[i32], id: i32) -> (Vec3, usize) {
        self.collect(flow, depth, seg, |s| s == id);
        (self.centroid(), self.points.len())
    }

    /// The centroid of the collected points (zero when there are none).
    fn centroid(&self) -> Vec3 {
        self.points.iter().fold(Vec3::ZERO, |a, &x| a + x) / self.points.len().max(1) as f32
    }

    /// How far segment `id` slides along `axis` on top of the hand's translation `t`: the
    /// least-squares slide (Gauss–Newton, numeric Jacobian) of its lifted pixels towards
    /// their forecast targets. One pixel is enough, so a finger a few pixels wide counts.
    fn slide(&mut self, flow: &[f16], depth: &[f32], seg: &[i32], id: i32, t: Vec3, axis: Vec3) -> Option<f32> {
        const EPS_M: f32 = 1e-3;
        self.collect(flow, depth, seg, |s| s == id);
        let mut s = 0.0f32;
        for _ in 0..3 {
            let (mut num, mut den) = (0.0f32, 0.0f32);
            for (&x, &target) in self.points.iter().zip(&self.targets) {
                let at = x + t + axis * s;
                let (Some((p0, _)), Some((p1, _))) =
                    (self.cfg.camera.project(at), self.cfg.camera.project(at + axis * EPS_M))
                else {
                    continue;
                };
                let j = (p1 - p0) / EPS_M;
                num += j.dot(target - p0);
                den += j.dot(j);
            }
            if !num.is_finite() || !den.is_finite() || den <= 0.0 {
                return None;
            }
            s += num / den;
        }
        s.is_finite().then_some(s)
    }

    /// The finger gap now and at the end of the forecast, given the hand's translation `t`.
    fn finger_gap(&mut self, flow: &[f16], depth: &[f32], seg: &[i32], t: Vec3) -> Option<FingerGap> {
        let [a, b] = self.cfg.finger_ids?;
        let ((ca, na), (cb, nb)) = (self.part_centroid(flow, depth, seg, a), self.part_centroid(flow, depth, seg, b));
        let now = ca.distance(cb);
        if na == 0 || nb == 0 || !now.is_finite() || now <= 1e-4 {
            return None;
        }
        let out = (ca - cb) / now;
        let sa = self.slide(flow, depth, seg, a, t, out)?;
        let sb = self.slide(flow, depth, seg, b, t, -out)?;
        Some(FingerGap { now, then: now + sa + sb })
    }

    /// The object that moves most, the graspable object that moves most (with its grasp
    /// point) and the graspable object nearest the hand.
    fn most_moving_object(&mut self, flow: &[f16], depth: &[f32], seg: &[i32], ee: Vec3) -> Result<Objects, Error> {
        let mut ids: HVec<i32, MAX_OBJECTS> = HVec::new();
        for &id in seg {
            if self.cfg.is_object(id) && !ids.contains(&id) && ids.push(id).is_err() {
                break;
            }
        }
        let (mut best, mut graspable, mut held): (Option<ObjectMotion>, Option<Grasp>, Option<Held>) =
            (None, None, None);
        for &id in &ids {
            self.collect(flow, depth, seg, |s| s == id);
            let Some(fit) = self.fit_collected(Motion::Rigid)? else { continue };
            let moved_m = self.points.iter().map(|&x| fit.displacement(x).length()).fold(0.0f32, f32::max);
            let mut nearest = (Vec3::ZERO, f32::INFINITY);
            for &x in &self.points {
                let d = x.distance(ee);
                if d < nearest.1 {
                    nearest = (x, d);
                }
            }
            let cand = ObjectMotion { id, fit, moved_m, nearest: nearest.0, ee_distance_m: nearest.1 };
            if best.is_none_or(|b| cand.moved_m > b.moved_m) {
                best = Some(cand);
            }
            if !self.cfg.graspable_ids.contains(&id) {
                continue;
            }
            let (up, centroid) = (self.cfg.up, self.centroid());
            let top = self.points.iter().map(|&x| x.dot(up)).fold(f32::NEG_INFINITY, f32::max);
            let point = centroid + up * (top - self.cfg.grasp_depth_m - centroid.dot(up));
            let displacement = fit.displacement(centroid);
            if graspable.is_none_or(|g| moved_m > g.moved_m) {
                let lift_m = displacement.dot(up);
                graspable = Some(Grasp { id, point, moved_m, lift_m, ee_distance_m: nearest.1 });
            }
            if held.is_none_or(|h| nearest.1 < h.ee_distance_m) {
                held = Some(Held { id, ee_distance_m: nearest.1, displacement, point });
            }
        }
        Ok(Objects { moving: best, graspable, held })
    }
}

/// Grid pixels `(col, row)` at spacing `stride`, offset to the cell centres.
fn grid(w: usize, h: usize, stride: usize) -> impl Iterator<Item = (usize, usize)> {
    let o = (stride - 1) / 2;
    (o..h).step_by(stride).flat_map(move |r| (o..w).step_by(stride).map(move |c| (c, r)))
}

impl ActionMapper for LtmH {
    fn plan(&mut self, forecast: &[f16], start: &Observation<'_>) -> Result<(), Error> {
        let shape = self.cfg.camera.shape();
        check_len(Slot::Forecast, config::flow_len(shape), forecast.len())?;
        let (Some(depth), Some(seg)) = (start.depth, start.seg) else {
            return Err(Error::Missing(if start.depth.is_none() { Slot::Depth } else { Slot::Segmentation }));
        };
        start.validate(shape)?;
        if !all_finite(forecast) {
            return Err(Error::NonFinite(Stage::Input));
        }
        let ee = Vec3::from_array(start.ee);

        // the hand without the fingers, which slide on it, when enough of it is seen
        let gripper_ids = self.cfg.gripper_ids.clone();
        let fingers = self.cfg.finger_ids.unwrap_or([-1; 2]);
        self.collect(forecast, depth, seg, |s| gripper_ids.contains(&s) && !fingers.contains(&s));
        if self.points.len() < self.cfg.min_points {
            self.collect(forecast, depth, seg, |s| gripper_ids.contains(&s));
        }
        let gripper = self.fit_collected(Motion::Translation)?;
        let Objects { moving: object, graspable, held } = self.most_moving_object(forecast, depth, seg, ee)?;

        let finger_gap = gripper.and_then(|g| self.finger_gap(forecast, depth, seg, g.translation));

        let moving = object.filter(|o| o.moved_m > self.cfg.object_moving_m);
        let grasp = moving.is_some_and(|o| o.ee_distance_m <= self.cfg.grasp_radius_m);
        let change = self.cfg.grip_change_m;
        let mut grip = match (self.cfg.finger_ids.is_some(), finger_gap) {
            // the forecast shows the fingers closing or opening, or keeping still
            (true, Some(g)) if g.then < g.now - change => 1.0,
            (true, Some(g)) if g.then > g.now + change => -1.0,
            (true, Some(_)) => self.grip,
            // AVDC's rule: grasp what is predicted to move near the hand...
            _ if grasp => 1.0,
            // ...else keep the grip while the fingers are hidden, or (fingers not told
            // apart) push with an open hand
            (true, None) => self.grip,
            (false, _) => -1.0,
        };
        let (mut subgoal, mut source) = match (gripper, moving) {
            (Some(g), _) => (ee + g.translation, SubgoalSource::Gripper),
            (None, Some(o)) => (ee + o.fit.displacement(o.nearest), SubgoalSource::Object),
            (None, None) => (ee, SubgoalSource::Hold),
        };
        let mut settle_steps = if grip > 0.0 && self.grip < 0.0 { self.cfg.grip_settle_steps } else { 0 };
        // a graspable object the forecast lifts near a hand that holds nothing: grasp it
        let empty = self.grip < 0.0 || finger_gap.is_some_and(|f| f.now < self.cfg.empty_gap_m);
        let lifted = graspable
            .filter(|g| empty && g.lift_m > self.cfg.object_moving_m && g.ee_distance_m <= self.cfg.grasp_radius_m);
        let mut grasping = match (self.grasping.take(), lifted) {
            // the newest view of the object, until the hand is over it and descends (then the
            // hand hides it from the camera)
            (Some(t), Some(g)) if g.id == t.grasp.id && !t.descending => Some(Grasping { grasp: g, ..t }),
            (t @ Some(_), _) => t,
            (None, g) => g.map(|grasp| Grasping { grasp, plans: 0, descending: false }),
        }
        .filter(|t| t.plans < self.cfg.grasp_max_plans);
        let mut grasp = None;
        if let Some(t) = grasping.as_mut() {
            let (g, up, settle) = (t.grasp, self.cfg.up, self.cfg.grasp_settle_steps);
            t.descending |= self.offset_over(ee, g.point).1;
            t.plans += 1;
            // not over the grasp point yet: get there from above, clear of the object
            let above = g.point + up * self.cfg.grasp_approach_m;
            (subgoal, source, grasp) = (if t.descending { g.point } else { above }, SubgoalSource::Grasp, Some(g));
            (grip, settle_steps) = if self.grip > 0.0 {
                // closed on nothing: open first, and wait for the fingers
                (-1.0, settle)
            } else if t.descending && ee.distance(g.point) <= self.cfg.grasp_reach_m {
                // at the grasp point: close, and wait for the fingers
                (1.0, settle)
            } else {
                (-1.0, 0)
            };
            if grip > 0.0 {
                grasping = None;
            }
        } else if let Some(h) = held.filter(|h| {
            // an open hand at the grasp point of a graspable object closes on it, whatever the
            // forecast shows of the fingers (about a pixel each at 64 px)
            // (over it, within grasp_reach_m, and lower than grasp_approach_m above it: where
            // the expert closes, its fingers reaching down around the object)
            let (height, over) = self.offset_over(ee, h.point);
            let below = (-self.cfg.grasp_reach_m..self.cfg.grasp_approach_m).contains(&height);
            self.clear && self.grip < 0.0 && grip < 0.0 && over && below
        }) {
            let (moved_m, lift_m) = (h.displacement.length(), h.displacement.dot(self.cfg.up));
            let g = Grasp { id: h.id, point: h.point, moved_m, lift_m, ee_distance_m: h.ee_distance_m };
            (grip, settle_steps, grasp) = (1.0, self.cfg.grasp_settle_steps, Some(g));
        }
        self.grasping = grasping;
        // what the closed hand holds, and whether it was carried up, set down again and the
        // forecast keeps the hand still there: then it lets go (and waits for the fingers)
        let c = &self.cfg;
        let h = ee.dot(c.up);
        let holding = grip > 0.0 && finger_gap.is_none_or(|f| f.now >= c.empty_gap_m);
        let carry = match (self.carry.take(), holding) {
            (_, false) => None,
            (Some(k), true) => Some(Carry { peak_m: k.peak_m.max(h), ..k }),
            (None, true) => Some(Carry { close_m: h, peak_m: h }),
        };
        let set_down =
            carry.is_some_and(|k| k.peak_m - k.close_m >= c.release_rise_m && k.peak_m - h >= c.release_lower_m);
        let release = c.release_still_m > 0.0
            && !c.graspable_ids.is_empty()
            && grasp.is_none()
            && set_down
            && subgoal.distance(ee) < c.release_still_m;
        if release {
            (grip, settle_steps, subgoal) = (-1.0, c.grasp_settle_steps, ee);
        }
        self.carry = carry.filter(|_| !release);
        let far = held.is_none_or(|h| h.ee_distance_m > c.grasp_approach_m);
        self.clear = !(grip < 0.0 && self.grip > 0.0) && (self.clear || far);
        self.grip = grip;
        self.history.clear();
        self.plan =
            Some(Plan { subgoal, grip, source, gripper, object, settle_steps, finger_gap, grasp, held, release });
        Ok(())
    }

    fn act(&mut self, _forecast: &[f16], _start_rgb: &[u8], current: &Observation<'_>, j: usize) -> Result<Act, Error> {
        let Some(plan) = self.plan else {
            return Err(Error::NotReady);
        };
        if !current.ee.iter().all(|v| v.is_finite()) {
            return Err(Error::NonFinite(Stage::Observation));
        }
        let c = &self.cfg;
        let steer = Steer {
            horizon: c.horizon,
            action_scale: c.action_scale,
            gain: c.gain,
            converge_m: c.converge_m,
            stall_steps: c.stall_steps,
            stall_m: c.stall_m,
        };
        let ee = Vec3::from_array(current.ee);
        Ok(steer.act(&mut self.history, plan.subgoal, plan.grip, plan.settle_steps, ee, j))
    }
    fn reset(&mut self) {
        LtmH::reset(self);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Mat3;

    const W: usize = 64;
    const N: usize = W * W;
    const TABLE: i32 = 0;
    const ARM: i32 = 3;
    const HAND: i32 = 5;
    const FINGER: i32 = 6;
    const BLOCK: i32 = 7;
    const FINGER_R: i32 = 8;

    fn top_camera() -> Pinhole {
        // MuJoCo identity orientation looks down −z; image up is world +y
        Pinhole::from_mujoco(W, W, 64.0, 64.0, 32.0, 32.0, [0.0, 0.4, 1.0], [1., 0., 0., 0., 1., 0., 0., 0., 1.])
            .unwrap()
    }

    fn oblique_camera() -> Pinhole {
        let (eye, at) = (Vec3::new(0.3, -0.3, 0.8), Vec3::new(0.0, 0.4, 0.1));
        let z = (at - eye).normalize();
        let x = z.cross(Vec3::Z).normalize();
        let cam = Pinhole {
            fx: 70.0,
            fy: 70.0,
            cx: 32.0,
            cy: 32.0,
            width: W,
            height: W,
            world_from_cv: Mat3::from_cols(x, z.cross(x), z),
            position: eye,
        };
        cam.validate().unwrap();
        cam
    }

    fn config(camera: Pinhole) -> LtmHConfig {
        let mut c = LtmHConfig::new(camera);
        c.gripper_ids.extend([HAND, FINGER]);
        c.static_ids.extend([TABLE, ARM]);
        c
    }

    /// A synthetic view: segment ids and depths, everything else the table at `table_depth`.
    struct Scene {
        seg: [i32; N],
        depth: [f32; N],
        rgb: [u8; 3 * N],
    }

    impl Scene {
        fn new(table_depth: f32) -> Self {
            Scene { seg: [TABLE; N], depth: [table_depth; N], rgb: [0; 3 * N] }
        }
        /// Paints `[c0, c1) × [r0, r1)` with `id` at `depth`.
        fn rect(&mut self, id: i32, (c0, c1): (usize, usize), (r0, r1): (usize, usize), depth: f32) {
            for r in r0..r1 {
                for c in c0..c1 {
                    self.seg[r * W + c] = id;
                    self.depth[r * W + c] = depth;
                }
            }
        }
        fn obs(&self, ee: Vec3) -> Observation<'_> {
            Observation { rgb: &self.rgb, depth: Some(&self.depth), seg: Some(&self.seg), ee: ee.to_array() }
        }
        /// The centroid of the lifted pixels of `id`.
        fn centroid(&self, cam: &Pinhole, id: i32) -> Vec3 {
            let (mut s, mut n) = (Vec3::ZERO, 0.0);
            for p in (0..N).filter(|&p| self.seg[p] == id) {
                s += cam.unproject((p % W) as f32 + 0.5, (p / W) as f32 + 0.5, self.depth[p]);
                n += 1.0;
            }
            s / n
        }
        /// Zero-motion flow, except that the pixels of `ids` show their points moved by `d`.
        fn flow(&self, cam: &Pinhole, ids: &[i32], d: Vec3) -> [f16; 2 * N] {
            let parts: HVec<(i32, Vec3), 8> = ids.iter().map(|&id| (id, d)).collect();
            self.flow_parts(cam, &parts)
        }
        /// Zero-motion flow, except that the pixels of each `(id, d)` show their points moved by `d`.
        fn flow_parts(&self, cam: &Pinhole, parts: &[(i32, Vec3)]) -> [f16; 2 * N] {
            let mut f = [f16::from_f32(motion::ZERO_MOTION); 2 * N];
            for p in 0..N {
                let Some(&(_, d)) = parts.iter().find(|(id, _)| *id == self.seg[p]) else { continue };
                let uv = Vec2::new((p % W) as f32 + 0.5, (p / W) as f32 + 0.5);
                let x = cam.unproject(uv.x, uv.y, self.depth[p]);
                let (to, _) = cam.project(x + d).unwrap();
                f[p] = f16::from_f32(motion::encode(to.x - uv.x, W));
                f[N + p] = f16::from_f32(motion::encode(to.y - uv.y, W));
            }
            f
        }
    }

    /// A gripper (hand + fingers) around column 30, row 30, 0.8 m from the top camera, and a
    /// block at columns 44..48.
    fn top_scene() -> Scene {
        let mut s = Scene::new(1.0);
        s.rect(ARM, (28, 34), (0, 27), 0.7);
        s.rect(HAND, (27, 35), (27, 31), 0.8);
        s.rect(FINGER, (27, 29), (31, 34), 0.82);
        s.rect(FINGER, (33, 35), (31, 34), 0.82);
        s.rect(BLOCK, (44, 48), (40, 44), 0.96);
        s
    }

    /// A hand closed around a block: fingers 6 px, ~7.7 cm apart at 0.82 m (above
    /// `empty_gap_m`), the block beside them, its top 5 cm above the table.
    fn held_scene() -> Scene {
        let mut s = two_finger_scene();
        s.rect(BLOCK, (40, 44), (31, 35), 0.95);
        s
    }

    /// The hand still, each finger sliding `by` towards the other (away from it when negative).
    fn sliding_fingers(s: &Scene, cam: &Pinhole, by: f32) -> [f16; 2 * N] {
        s.flow_parts(cam, &[(HAND, Vec3::ZERO), (FINGER, Vec3::X * by), (FINGER_R, -Vec3::X * by)])
    }

    /// The hand still, each finger sliding 2 cm towards the other.
    fn closing_fingers(s: &Scene, cam: &Pinhole) -> [f16; 2 * N] {
        sliding_fingers(s, cam, 0.02)
    }

    fn act_at(m: &mut LtmH, f: &[f16], s: &Scene, ee: Vec3, j: usize) -> Act {
        m.act(f, &s.rgb, &s.obs(ee), j).unwrap()
    }

    #[test]
    fn recovers_the_gripper_displacement_and_acts_towards_it() {
        let cam = top_camera();
        let s = top_scene();
        let d = Vec3::new(0.03, -0.02, 0.0);
        let ee = s.centroid(&cam, HAND) - Vec3::new(0.0, 0.0, 0.06);
        let f = s.flow(&cam, &[HAND, FINGER], d);
        let mut m = LtmH::new(config(cam)).unwrap();
        m.plan(&f, &s.obs(ee)).unwrap();
        let p = *m.last_plan().unwrap();
        assert_eq!(p.source, SubgoalSource::Gripper);
        assert!((p.subgoal - (ee + d)).length() < 3e-3, "subgoal {} vs {}", p.subgoal, ee + d);
        assert_eq!(p.grip, -1.0, "the block does not move");
        assert_eq!(p.object.map(|o| o.id), Some(BLOCK));
        assert!(p.object.unwrap().moved_m < 1e-3);
        let a = act_at(&mut m, &f, &s, ee, 0);
        let dir = Vec3::new(a.action[0], a.action[1], a.action[2]);
        // the whole way over the horizon: d / (0.01 m · 10 steps)
        assert!((dir - d / 0.1).length() < 0.05, "action {dir}");
        assert_eq!(a.replan, None);
        assert_eq!(a.action[3], -1.0);
    }

    #[test]
    fn recovers_a_3d_displacement_from_an_oblique_camera() {
        let cam = oblique_camera();
        let mut s = Scene::new(1.1);
        s.rect(HAND, (26, 34), (24, 30), 0.85);
        s.rect(FINGER, (26, 29), (30, 34), 0.9);
        s.rect(FINGER, (31, 34), (30, 34), 0.9);
        let d = Vec3::new(-0.02, 0.015, 0.04);
        let ee = Vec3::new(0.0, 0.4, 0.1);
        let mut f = s.flow(&cam, &[HAND, FINGER], d);
        // every fifth hand pixel's forecast is off by 5 px: RANSAC leaves them out
        for p in (0..N).filter(|&p| s.seg[p] == HAND).step_by(5) {
            f[p] = f16::from_f32(f[p].to_f32() + motion::encode(5.0, W) - 0.5);
        }
        let mut m = LtmH::new(config(cam)).unwrap();
        m.plan(&f, &s.obs(ee)).unwrap();
        let p = *m.last_plan().unwrap();
        assert!((p.subgoal - (ee + d)).length() < 3e-3, "subgoal {} vs {}", p.subgoal, ee + d);
        assert_eq!(p.object, None);
        let g = p.gripper.unwrap();
        assert_eq!(g.inliers, 8 * 6 + 2 * 3 * 4 - 10, "the 10 corrupted pixels are outliers");
    }

    #[test]
    fn grasps_when_the_object_moves_near_the_hand_and_pushes_otherwise() {
        let cam = top_camera();
        let mut s = Scene::new(1.0);
        s.rect(HAND, (27, 35), (27, 31), 0.8);
        s.rect(FINGER, (27, 29), (31, 34), 0.9);
        s.rect(FINGER, (33, 35), (31, 34), 0.9);
        s.rect(BLOCK, (29, 33), (31, 34), 0.95);
        let block = s.centroid(&cam, BLOCK);
        let d = Vec3::new(0.0, 0.02, 0.05);
        let f = s.flow(&cam, &[HAND, FINGER, BLOCK], d);
        let mut m = LtmH::new(config(cam)).unwrap();
        m.plan(&f, &s.obs(block)).unwrap();
        let p = *m.last_plan().unwrap();
        assert_eq!(p.grip, 1.0);
        assert!(p.object.unwrap().moved_m > 0.04, "{:?}", p.object);
        assert_eq!(p.settle_steps, 3);
        // the fingers close before the hand moves, without a stall signal
        for j in 0..3 {
            assert_eq!(act_at(&mut m, &f, &s, block, j), Act { action: [0.0, 0.0, 0.0, 1.0], replan: None });
        }
        let a = act_at(&mut m, &f, &s, block, 3);
        assert!(a.action[2] > 0.3 && a.action[3] == 1.0, "{a:?}");
        // a second plan while holding does not wait again
        m.plan(&f, &s.obs(block)).unwrap();
        assert_eq!(m.last_plan().unwrap().settle_steps, 0);

        // the same motion with the hand 10 cm away: push with an open gripper
        m.reset();
        m.plan(&f, &s.obs(block + Vec3::new(0.1, 0.0, 0.0))).unwrap();
        assert_eq!(m.last_plan().unwrap().grip, -1.0);
    }

    #[test]
    fn follows_the_object_when_the_gripper_is_hidden_else_holds() {
        let cam = top_camera();
        let mut s = Scene::new(1.0);
        s.rect(BLOCK, (30, 36), (30, 36), 0.9);
        let ee = s.centroid(&cam, BLOCK) + Vec3::new(0.0, 0.0, 0.01);
        let d = Vec3::new(0.02, 0.01, 0.0);
        let mut m = LtmH::new(config(cam)).unwrap();
        m.plan(&s.flow(&cam, &[BLOCK], d), &s.obs(ee)).unwrap();
        let p = *m.last_plan().unwrap();
        assert_eq!((p.source, p.grip, p.gripper), (SubgoalSource::Object, 1.0, None));
        assert!((p.subgoal - (ee + d)).length() < 5e-3, "subgoal {} vs {}", p.subgoal, ee + d);

        m.plan(&s.flow(&cam, &[], Vec3::ZERO), &s.obs(ee)).unwrap();
        let p = *m.last_plan().unwrap();
        assert_eq!((p.source, p.subgoal, p.grip), (SubgoalSource::Hold, ee, -1.0));
    }

    /// The fingers told apart: left `FINGER`, right `FINGER_R`.
    fn finger_config(camera: Pinhole) -> LtmHConfig {
        let mut c = config(camera);
        c.gripper_ids.push(FINGER_R).unwrap();
        c.finger_ids = Some([FINGER, FINGER_R]);
        c
    }

    /// A gripper with two one-pixel-wide fingers (columns 28 and 34) below the hand.
    fn two_finger_scene() -> Scene {
        let mut s = Scene::new(1.0);
        s.rect(HAND, (27, 36), (27, 31), 0.8);
        s.rect(FINGER, (28, 29), (31, 34), 0.82);
        s.rect(FINGER_R, (34, 35), (31, 34), 0.82);
        s
    }

    #[test]
    fn the_grip_follows_the_forecast_gap_between_the_fingers() {
        let cam = top_camera();
        let s = two_finger_scene();
        let ee = s.centroid(&cam, HAND) - Vec3::new(0.0, 0.0, 0.06);
        let d = Vec3::new(0.01, 0.0, -0.02);
        // each finger slides `c` towards (c > 0) or away from the other, on top of the hand's `d`
        let fingers = |c: f32| s.flow_parts(&cam, &[(HAND, d), (FINGER, d + Vec3::X * c), (FINGER_R, d - Vec3::X * c)]);
        let mut m = LtmH::new(finger_config(cam)).unwrap();
        let plan = |m: &mut LtmH, c: f32| {
            m.plan(&fingers(c), &s.obs(ee)).unwrap();
            *m.last_plan().unwrap()
        };
        // closing by 4 cm: close, and wait for the fingers before moving
        let p = plan(&mut m, 0.02);
        let g = p.finger_gap.unwrap();
        let now = s.centroid(&cam, FINGER).distance(s.centroid(&cam, FINGER_R));
        assert!((g.now - now).abs() < 1e-4 && (g.then - (now - 0.04)).abs() < 2e-3, "{g:?} vs {now}");
        assert_eq!((p.grip, p.settle_steps, p.source), (1.0, 3, SubgoalSource::Gripper));
        assert!((p.subgoal - (ee + d)).length() < 3e-3, "the hand's motion, fingers apart: {}", p.subgoal);
        // fingers still (a closed paddle pushing, or a held object): keep the grip, no new wait
        let p = plan(&mut m, 0.0);
        assert_eq!((p.grip, p.settle_steps), (1.0, 0));
        // a gap change below grip_change_m (2 × 0.5 cm < 2 cm) keeps it too
        assert_eq!(plan(&mut m, -0.005).grip, 1.0);
        // opening: release
        assert_eq!(plan(&mut m, -0.02).grip, -1.0);
        assert_eq!(plan(&mut m, 0.0).grip, -1.0);
        assert_eq!(plan(&mut m, 0.005).grip, -1.0);
    }

    #[test]
    fn hidden_fingers_keep_the_grip_until_a_moving_object_near_the_hand_asks_to_grasp() {
        let cam = top_camera();
        let mut s = Scene::new(1.0);
        s.rect(HAND, (27, 35), (27, 31), 0.8);
        s.rect(BLOCK, (29, 33), (31, 34), 0.95);
        let block = s.centroid(&cam, BLOCK);
        let d = Vec3::new(0.0, 0.02, 0.05);
        let mut m = LtmH::new(finger_config(cam)).unwrap();
        // nothing moves near the hand: the gripper stays open
        m.plan(&s.flow(&cam, &[HAND], d), &s.obs(block)).unwrap();
        assert_eq!((m.last_plan().unwrap().grip, m.last_plan().unwrap().finger_gap), (-1.0, None));
        // the block is lifted with the hand: grasp
        m.plan(&s.flow(&cam, &[HAND, BLOCK], d), &s.obs(block)).unwrap();
        assert_eq!(m.last_plan().unwrap().grip, 1.0);
        // the hand moves on alone while the fingers cannot be seen: keep holding
        m.plan(&s.flow(&cam, &[HAND], d), &s.obs(block)).unwrap();
        assert_eq!(m.last_plan().unwrap().grip, 1.0);
        // without finger_ids the same forecast opens (AVDC's push rule)
        let mut avdc = LtmH::new(config(cam)).unwrap();
        avdc.plan(&s.flow(&cam, &[HAND, BLOCK], d), &s.obs(block)).unwrap();
        avdc.plan(&s.flow(&cam, &[HAND], d), &s.obs(block)).unwrap();
        assert_eq!(avdc.last_plan().unwrap().grip, -1.0);
        // a reset opens
        m.reset();
        m.plan(&s.flow(&cam, &[HAND], d), &s.obs(block)).unwrap();
        assert_eq!(m.last_plan().unwrap().grip, -1.0);
    }

    #[test]
    fn missing_depth_or_segmentation_is_a_named_error() {
        let s = top_scene();
        let f = [f16::from_f32(0.5); 2 * N];
        let mut m = LtmH::new(config(top_camera())).unwrap();
        let no_depth = Observation { depth: None, ..s.obs(Vec3::ZERO) };
        assert_eq!(m.plan(&f, &no_depth), Err(Error::Missing(Slot::Depth)));
        assert_eq!(
            m.plan(&f, &Observation { seg: None, ..s.obs(Vec3::ZERO) }),
            Err(Error::Missing(Slot::Segmentation))
        );
        assert!(matches!(m.plan(&f[1..], &s.obs(Vec3::ZERO)), Err(Error::Length { slot: Slot::Forecast, .. })));
        assert_eq!(m.act(&f, &s.rgb, &s.obs(Vec3::ZERO), 0), Err(Error::NotReady));
    }

    #[test]
    fn nan_in_the_flow_or_the_observation_is_an_error_not_a_panic() {
        let cam = top_camera();
        let mut s = top_scene();
        let mut f = s.flow(&cam, &[HAND, FINGER], Vec3::new(0.01, 0.0, 0.0));
        f[N + 29 * W + 30] = f16::NAN;
        let mut m = LtmH::new(config(cam)).unwrap();
        assert_eq!(m.plan(&f, &s.obs(Vec3::ZERO)), Err(Error::NonFinite(Stage::Input)));
        f[N + 29 * W + 30] = f16::from_f32(0.5);
        s.depth[100] = f32::NAN;
        assert_eq!(m.plan(&f, &s.obs(Vec3::ZERO)), Err(Error::NonFinite(Stage::Observation)));
        s.depth[100] = 1.0;
        m.plan(&f, &s.obs(Vec3::ZERO)).unwrap();
        let bad = Observation { ee: [0.0, f32::NAN, 0.0], ..s.obs(Vec3::ZERO) };
        assert_eq!(m.act(&f, &s.rgb, &bad, 1), Err(Error::NonFinite(Stage::Observation)));
    }

    #[test]
    fn convergence_and_stall_ask_for_a_new_forecast() {
        let cam = top_camera();
        let s = top_scene();
        let d = Vec3::new(0.05, 0.0, 0.0);
        let ee = Vec3::new(0.0, 0.4, 0.15);
        let f = s.flow(&cam, &[HAND, FINGER], d);
        let mut m = LtmH::new(config(cam)).unwrap();
        m.plan(&f, &s.obs(ee)).unwrap();
        let goal = m.last_plan().unwrap().subgoal;
        // moving steadily: no signal; at the subgoal: converged
        for j in 0..5 {
            let a = act_at(&mut m, &f, &s, ee + d * (j as f32 / 10.0), j);
            assert_eq!(a.replan, None, "step {j}");
        }
        assert_eq!(act_at(&mut m, &f, &s, goal + Vec3::splat(0.001), 5).replan, Some(Replan::Converged));
        // blocked 5 cm short: stalled once the window (4 steps) has passed
        m.plan(&f, &s.obs(ee)).unwrap();
        let signals: [Option<Replan>; 6] = core::array::from_fn(|j| act_at(&mut m, &f, &s, ee, j).replan);
        assert_eq!(signals, [None, None, None, None, Some(Replan::Stalled), Some(Replan::Stalled)]);
        // late in the horizon the remaining way is asked for at once, within the action range
        let a = act_at(&mut m, &f, &s, ee, 20);
        assert!((a.action[0] - 1.0).abs() < 1e-6 && a.action[1].abs() < 0.1, "{a:?}");
    }

    #[test]
    fn same_input_same_plan() {
        let cam = top_camera();
        let s = top_scene();
        let f = s.flow(&cam, &[HAND, FINGER, BLOCK], Vec3::new(0.01, 0.02, 0.0));
        let run = || {
            let mut m = LtmH::new(config(cam)).unwrap();
            m.plan(&f, &s.obs(Vec3::new(0.0, 0.4, 0.2))).unwrap();
            *m.last_plan().unwrap()
        };
        assert_eq!(run(), run());
    }

    #[test]
    fn a_graspable_object_the_forecast_lifts_is_grasped_at_its_grasp_point() {
        let cam = top_camera();
        // fingers shut: one-pixel fingers 2 px apart at 0.82 m, ~2.6 cm (below empty_gap_m)
        let mut s = Scene::new(1.0);
        s.rect(HAND, (27, 36), (27, 31), 0.8);
        s.rect(FINGER, (30, 31), (31, 34), 0.82);
        s.rect(FINGER_R, (32, 33), (31, 34), 0.82);
        // a block beside the fingers, its top 5 cm above the table (depth 0.95 from z = 1)
        s.rect(BLOCK, (40, 44), (31, 35), 0.95);
        let block = s.centroid(&cam, BLOCK);
        let grasp_point = Vec3::new(block.x, block.y, 0.05 - 0.03);
        let mut c = finger_config(cam);
        c.graspable_ids.push(BLOCK).unwrap();
        let mut m = LtmH::new(c).unwrap();
        let plan = |m: &mut LtmH, f: &[f16], ee: Vec3| {
            m.plan(f, &s.obs(ee)).unwrap();
            *m.last_plan().unwrap()
        };
        let all = [HAND, FINGER, FINGER_R, BLOCK];
        let lift = s.flow(&cam, &all, Vec3::new(0.0, 0.0, 0.05));
        let slide = s.flow(&cam, &all, Vec3::new(0.05, 0.0, 0.0));
        let above = block + Vec3::new(0.0, 0.0, 0.03);
        // open, the block slides with the hand (a push): no grasp
        let p = plan(&mut m, &slide, above);
        assert_eq!((p.grip, p.source, p.grasp), (-1.0, SubgoalSource::Gripper, None));
        // open, the block is lifted with the hand 3 cm above it: reach its grasp point, open
        let p = plan(&mut m, &lift, above);
        assert_eq!((p.grip, p.source, p.settle_steps), (-1.0, SubgoalSource::Grasp, 0));
        assert!((p.subgoal - grasp_point).length() < 1e-3, "subgoal {} vs {grasp_point}", p.subgoal);
        let g = p.grasp.unwrap();
        assert!(g.id == BLOCK && (g.lift_m - 0.05).abs() < 2e-3 && (g.ee_distance_m - 0.03).abs() < 2e-3, "{g:?}");
        // under way, the grasp goes on whatever the forecast (the hand hides the block), for
        // at most grasp_max_plans plans
        let p = plan(&mut m, &slide, above);
        assert_eq!((p.grip, p.source), (-1.0, SubgoalSource::Grasp));
        assert!((p.subgoal - grasp_point).length() < 1e-3, "subgoal {} vs {grasp_point}", p.subgoal);
        for _ in 2..8 {
            assert_eq!(plan(&mut m, &slide, above).source, SubgoalSource::Grasp);
        }
        assert_eq!(plan(&mut m, &slide, above).source, SubgoalSource::Gripper, "given up");
        // from beside the block: over the grasp point first, clear of the block
        let beside = above + Vec3::new(0.03, 0.0, 0.0);
        let p = plan(&mut m, &lift, beside);
        let over = grasp_point + Vec3::new(0.0, 0.0, 0.06);
        assert_eq!(p.source, SubgoalSource::Grasp);
        assert!((p.subgoal - over).length() < 1e-3, "subgoal {} vs {over}", p.subgoal);
        // the same forecast from farther than grasp_radius_m starts no grasp
        m.reset();
        assert_eq!(plan(&mut m, &lift, block + Vec3::new(0.0, 0.0, 0.09)).source, SubgoalSource::Gripper);
        // at the grasp point: close, and wait for the fingers
        let p = plan(&mut m, &lift, grasp_point);
        assert_eq!((p.grip, p.settle_steps, p.source), (1.0, 10, SubgoalSource::Grasp));
        assert_eq!(act_at(&mut m, &lift, &s, grasp_point, 9), Act { action: [0.0, 0.0, 0.0, 1.0], replan: None });
        // closed with the fingers shut on nothing (the scene's gap): open again before reaching
        let p = plan(&mut m, &lift, above);
        assert!(p.finger_gap.is_some_and(|f| f.now < 0.035), "{:?}", p.finger_gap);
        assert_eq!((p.grip, p.settle_steps, p.source), (-1.0, 10, SubgoalSource::Grasp));

        // closed around the block (fingers 6 px, ~7.7 cm apart): the forecast leads, the grip holds
        let held = held_scene();
        let mut c = finger_config(cam);
        c.graspable_ids.push(BLOCK).unwrap();
        let mut m = LtmH::new(c).unwrap();
        m.plan(&closing_fingers(&held, &cam), &held.obs(above)).unwrap();
        assert_eq!(m.last_plan().unwrap().grip, 1.0, "the forecast closes the fingers");
        m.plan(&held.flow(&cam, &all, Vec3::new(0.0, 0.0, 0.05)), &held.obs(above)).unwrap();
        let p = *m.last_plan().unwrap();
        assert_eq!((p.grip, p.settle_steps, p.source, p.grasp), (1.0, 0, SubgoalSource::Gripper, None));
        assert!((p.subgoal - (above + Vec3::new(0.0, 0.0, 0.05))).length() < 3e-3, "{}", p.subgoal);
    }

    #[test]
    fn an_open_hand_come_down_over_a_grasp_point_closes_on_it_unless_it_just_let_go_there() {
        let cam = top_camera();
        // open fingers ~7.7 cm apart, a block beside them, its top 5 cm above the table
        let s = held_scene();
        let b = s.centroid(&cam, BLOCK);
        let point = Vec3::new(b.x, b.y, 0.05 - 0.03);
        let mut c = finger_config(cam);
        c.graspable_ids.push(BLOCK).unwrap();
        let mut m = LtmH::new(c).unwrap();
        let all = [HAND, FINGER, FINGER_R, BLOCK];
        // the forecast keeps everything still (it shows no closing fingers)
        let still = s.flow(&cam, &all, Vec3::ZERO);
        let opening = sliding_fingers(&s, &cam, -0.02);
        let plan = |m: &mut LtmH, f: &[f16], ee: Vec3| {
            m.plan(f, &s.obs(ee)).unwrap();
            *m.last_plan().unwrap()
        };
        // at the grasp point on the first plan: not yet seen clear of the block, stays open
        assert_eq!(plan(&mut m, &still, point).grip, -1.0);
        // seen far from it, then over it 4 cm above the grasp point: close, and wait for the fingers
        assert_eq!(plan(&mut m, &still, point + Vec3::Z * 0.2).grip, -1.0);
        assert_eq!(plan(&mut m, &still, point + Vec3::Z * 0.08).grip, -1.0, "higher than grasp_approach_m");
        assert_eq!(plan(&mut m, &still, point + Vec3::new(0.03, 0.0, 0.04)).grip, -1.0, "beside it");
        let p = plan(&mut m, &still, point + Vec3::Z * 0.04);
        assert_eq!((p.grip, p.settle_steps, p.source), (1.0, 10, SubgoalSource::Gripper));
        let g = p.grasp.unwrap();
        assert!(g.id == BLOCK && (g.point - point).length() < 1e-4, "{g:?}");
        // let go there (the forecast opens the fingers): it does not close on the block again
        // until the hand has been clear of it
        assert_eq!(plan(&mut m, &opening, point).grip, -1.0);
        assert_eq!(plan(&mut m, &still, point).grip, -1.0);
        assert_eq!(plan(&mut m, &still, point + Vec3::Z * 0.2).grip, -1.0);
        assert_eq!(plan(&mut m, &still, point).grip, 1.0);
        // nothing graspable: the rule is off
        let mut m = LtmH::new(finger_config(cam)).unwrap();
        for z in [0.2, 0.0] {
            assert_eq!(plan(&mut m, &still, point + Vec3::Z * z).grip, -1.0);
        }
    }

    #[test]
    fn a_carried_object_set_down_where_the_forecast_keeps_still_is_let_go() {
        let cam = top_camera();
        let s = held_scene();
        let all = [HAND, FINGER, FINGER_R, BLOCK];
        let closing = closing_fingers(&s, &cam);
        let up = s.flow(&cam, &all, Vec3::Z * 0.05);
        let down = s.flow(&cam, &all, -Vec3::Z * 0.05);
        let still = s.flow(&cam, &all, Vec3::ZERO);
        let at = |z: f32| Vec3::new(0.0, 0.4, z);
        let mapper = |release_still_m: f32| {
            let mut c = finger_config(cam);
            c.graspable_ids.push(BLOCK).unwrap();
            LtmH::new(LtmHConfig { release_still_m, ..c }).unwrap()
        };
        // plans `steps` (forecast, ee height) in order; the last plan
        let run = |m: &mut LtmH, steps: &[(&[f16], f32)]| {
            for &(f, z) in steps {
                m.plan(f, &s.obs(at(z))).unwrap();
            }
            *m.last_plan().unwrap()
        };
        // closed at 2 cm, carried up to 10 cm (rise 8 cm ≥ release_rise_m), back down to 5 cm
        // (lowered 5 cm ≥ release_lower_m) where the forecast keeps the hand still: let go, wait
        let carried: [(&[f16], f32); 3] = [(&closing, 0.02), (&up, 0.06), (&up, 0.10)];
        let mut m = mapper(0.015);
        let p = run(&mut m, &[&carried[..], &[(&down, 0.10), (&still, 0.05)]].concat());
        assert_eq!((p.grip, p.settle_steps, p.release), (-1.0, 10, true));
        assert!((p.subgoal - at(0.05)).length() < 1e-6, "holds still while the fingers open: {}", p.subgoal);
        assert_eq!(act_at(&mut m, &still, &s, at(0.05), 9), Act { action: [0.0, 0.0, 0.0, -1.0], replan: None });
        // each condition alone keeps the grip: still at the top of the carry (a pick that holds
        // its object up), still after a rise too small to be a carry, still at the bottom while
        // the forecast moves the hand on, and the rule turned off
        for (what, still_m, steps) in [
            ("not lowered", 0.015_f32, [&carried[..], &[(&still, 0.08)]].concat()),
            ("not carried", 0.015, vec![(&closing[..], 0.02), (&up, 0.06), (&still, 0.02)]),
            ("moving on", 0.015, [&carried[..], &[(&down, 0.05)]].concat()),
            ("rule off", 0.0, [&carried[..], &[(&still, 0.05)]].concat()),
            ("nothing graspable", -1.0, [&carried[..], &[(&still, 0.05)]].concat()),
        ] {
            let mut m = mapper(still_m.max(0.0));
            if still_m < 0.0 {
                m = LtmH::new(LtmHConfig { graspable_ids: HVec::new(), ..m.config().clone() }).unwrap();
            }
            let p = run(&mut m, &steps);
            assert_eq!((p.grip, p.release), (1.0, false), "{what}");
        }
        // opened by the forecast (or let go), the carry is forgotten: closing again at the
        // bottom and keeping still there is no release
        let mut m = mapper(0.015);
        run(&mut m, &[&carried[..], &[(&still, 0.05)]].concat());
        let p = run(&mut m, &[(&closing, 0.05), (&still, 0.05)]);
        assert_eq!((p.grip, p.release), (1.0, false));
    }

    #[test]
    fn bad_configs_are_refused() {
        let ok = config(top_camera());
        assert!(ok.validate().is_ok());
        assert!(LtmHConfig { finger_ids: Some([HAND, FINGER]), ..ok.clone() }.validate().is_ok());
        let mut c = ok.clone();
        c.gripper_ids.clear();
        assert!(LtmH::new(c).is_err());
        let mut c = ok.clone();
        c.gripper_ids[0] = -1;
        assert!(c.validate().is_err());
        for bad in [
            LtmHConfig { horizon: 0, ..ok.clone() },
            LtmHConfig { gain: f32::NAN, ..ok.clone() },
            LtmHConfig { stall_steps: MAX_STALL_STEPS + 1, ..ok.clone() },
            LtmHConfig { min_points: 2, ..ok.clone() },
            LtmHConfig { action_scale: 0.0, ..ok.clone() },
            LtmHConfig { ransac: RansacConfig { iterations: 0, ..ok.ransac }, ..ok.clone() },
            LtmHConfig { grip_change_m: 0.0, ..ok.clone() },
            LtmHConfig { finger_ids: Some([HAND, HAND]), ..ok.clone() },
            LtmHConfig { finger_ids: Some([HAND, BLOCK]), ..ok.clone() },
            LtmHConfig { graspable_ids: HVec::from_slice(&[HAND]).unwrap(), ..ok.clone() },
            LtmHConfig { graspable_ids: HVec::from_slice(&[TABLE]).unwrap(), ..ok.clone() },
            LtmHConfig { up: Vec3::new(0.0, 0.0, 2.0), ..ok.clone() },
            LtmHConfig { grasp_reach_m: 0.0, ..ok.clone() },
            LtmHConfig { grasp_depth_m: f32::INFINITY, ..ok.clone() },
            LtmHConfig { empty_gap_m: -0.01, ..ok.clone() },
            LtmHConfig { release_rise_m: -0.01, ..ok.clone() },
            LtmHConfig { release_lower_m: f32::NAN, ..ok.clone() },
            LtmHConfig { release_still_m: -1.0, ..ok.clone() },
        ] {
            assert!(matches!(bad.validate(), Err(Error::Config(_))), "{bad:?}");
        }
        let mut big = ok.camera;
        big.width = 200;
        assert!(LtmHConfig { camera: big, ..ok }.validate().is_err());
    }
}
