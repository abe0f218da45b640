//! LTM-planar: the hand-crafted System 1 for a real table top (paper appendix "Real World
//! Environments", after LLaRA): no depth, no segmentation, only the camera frame, a camera
//! calibration (intrinsics and pose) with the table plane, and the end effector's position.
//!
//! At each forecast ([`ActionMapper::plan`]):
//! 1. **Where the gripper is seen.** The end effector is projected into the image; the
//!    gripper's pixels are those within `gripper_radius_m` of it (the radius projected at the
//!    end effector's depth, clamped to `1..=max_radius_px` pixels).
//! 2. **Where it goes.** The gripper's forecast motion is the median of the decoded motion
//!    over those of its pixels that move (at least `min_motion_px`; the end effector sits
//!    between the fingertips, so most pixels around it see the still background), when at
//!    least `min_moving_pixels` do, else zero. Its end
//!    point in the image is back-projected along its camera ray onto the plane through the
//!    end effector parallel to the table (the single-plane assumption): that point is the
//!    subgoal. A motion below `min_motion_px`, a ray parallel to the plane or a subgoal behind
//!    the camera hold the hand; a subgoal further than `max_step_m` is pulled in to that
//!    distance. That is [`Lift::Horizontal`]: the hand moves in its own horizontal plane.
//!    The default, [`Lift::Scale`], reads the height change from the forecast itself: the
//!    hand's depth is known (end effector + calibration), so the scale change of its moving
//!    pixels says how much nearer or further it gets, and its moved pixel is back-projected at
//!    that depth. The pixels get an affine fit, not a similarity: fingers that close or open
//!    stretch the hand's image along their axis only, so of the fit's two principal stretches
//!    the one nearer 1 is the hand's. [`Lift::MinNorm`] (the smallest displacement that explains
//!    the image motion) is the fallback where the pixels show no scale.
//! 3. **Grip.** Without segmentation the fingers cannot be told apart, so the grip follows what
//!    is under the gripper: the ring of pixels from the gripper's radius out to
//!    `carry_radius_m`. When the ring's median motion (over its moving pixels) goes with the
//!    gripper's (both above
//!    `min_motion_px`, cosine ≥ `carry_cos`, lengths within a factor 2) something around the
//!    hand moves with it and the gripper closes (`+1`), otherwise it opens (`−1`). Right after
//!    a close the hand waits `grip_settle_steps` steps.
//!
//! At every step the hand is steered to the subgoal exactly as LTM-H steers it.
//! Storage is fixed (two buffers of [`MAX_DISC`] values); nothing allocates.

use glam::{Vec2, Vec3};
use half::f16;
use heapless::Vec as HVec;

use crate::camera::Pinhole;
use crate::config::{self, FORECAST_STEPS};
use crate::control::{Act, ActionMapper, Observation};
use crate::error::{Error, Slot, Stage, check_len};
use crate::ltm_h::{History, MAX_STALL_STEPS, Steer};
use crate::motion;
use crate::scalar::all_finite;

/// Largest gripper radius in pixels.
pub const MAX_RADIUS_PX: f32 = 8.0;

/// Most pixels read per region (a disc or ring of radius up to 2 · [`MAX_RADIUS_PX`]).
pub const MAX_DISC: usize = 1089;

/// How the gripper's image motion becomes a 3D displacement (one image vector, three unknowns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lift {
    /// Onto the plane through the hand parallel to the table: the hand keeps its height.
    Horizontal,
    /// The smallest displacement whose (linearised) image motion is the forecast one: height
    /// changes where the camera sees them, split with the horizontal where it is ambiguous.
    MinNorm,
    /// From the gripper's image translation *and* scale change: its depth is known (the end
    /// effector's position and the calibration), an image scale `s` puts it at depth `z / s`
    /// (a fronto-parallel patch), and its moved pixel back-projected at that depth is the
    /// subgoal. Falls back to [`Lift::MinNorm`] where the moving pixels are too few or too
    /// close together to show a scale.
    Scale,
}

/// Least mean squared distance (px²) of the gripper's moving pixels from their centroid, along
/// their narrower direction, for a scale to be read from them.
pub const MIN_SCALE_SPREAD_PX2: f32 = 0.5;

/// The image scale change one forecast may show (and its inverse): beyond it the fit is noise.
pub const MAX_SCALE: f32 = 1.25;

/// The table-top calibration and tuning of LTM-planar.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarConfig {
    /// The camera as the model sees it (the profile's size; see the host's frame geometry).
    pub camera: Pinhole,
    /// The table plane's normal (world, unit length, pointing up from the table).
    pub plane_normal: Vec3,
    /// A point on the table plane (world, m).
    pub plane_point: Vec3,
    /// Radius around the end effector whose pixels are the gripper's (m).
    pub gripper_radius_m: f32,
    /// Largest gripper radius in pixels (≤ [`MAX_RADIUS_PX`]).
    pub max_radius_px: f32,
    /// Outer radius of the ring "under the gripper" that decides the grip (m).
    pub carry_radius_m: f32,
    /// Least cosine between the ring's and the gripper's motion for a carry.
    pub carry_cos: f32,
    /// Forecast motion (px) below which a pixel, or the gripper, counts as still.
    pub min_motion_px: f32,
    /// Fewest moving pixels that make a region's motion (else it is still).
    pub min_moving_pixels: usize,
    /// Furthest subgoal from the end effector (m).
    pub max_step_m: f32,
    /// How the image motion is lifted to 3D.
    pub lift: Lift,
    /// Steps the forecast spans (k).
    pub horizon: usize,
    /// Metres the position target moves per unit of action per step.
    pub action_scale: f32,
    /// Fraction of the remaining way asked for per remaining step.
    pub gain: f32,
    /// Subgoal reached within this distance (m): ask for a new forecast.
    pub converge_m: f32,
    /// Stall window (steps, 1..=[`MAX_STALL_STEPS`]).
    pub stall_steps: usize,
    /// The hand moved less than this over the stall window (m): ask for a new forecast.
    pub stall_m: f32,
    /// Steps the hand holds still after the gripper closes.
    pub grip_settle_steps: usize,
}

impl PlanarConfig {
    /// Defaults for `camera` and the table plane through `plane_point` with normal `plane_normal`.
    pub fn new(camera: Pinhole, plane_point: Vec3, plane_normal: Vec3) -> Self {
        PlanarConfig {
            camera,
            plane_normal,
            plane_point,
            gripper_radius_m: 0.04,
            max_radius_px: 6.0,
            carry_radius_m: 0.08,
            carry_cos: 0.9,
            min_motion_px: 0.25,
            min_moving_pixels: 3,
            max_step_m: 0.3,
            lift: Lift::Scale,
            horizon: FORECAST_STEPS,
            action_scale: 0.01,
            gain: 1.0,
            converge_m: 0.004,
            stall_steps: 4,
            stall_m: 0.001,
            grip_settle_steps: 3,
        }
    }

    /// Checks every field.
    pub fn validate(&self) -> Result<(), Error> {
        self.camera.validate()?;
        config::validate_shape(self.camera.shape())?;
        let n = self.plane_normal;
        if !n.is_finite() || (n.length() - 1.0).abs() > 1e-3 || !self.plane_point.is_finite() {
            return Err(Error::Config("ltm_planar: plane_normal must be a unit vector, plane_point finite"));
        }
        if !(1.0..=MAX_RADIUS_PX).contains(&self.max_radius_px) {
            return Err(Error::Config("ltm_planar: max_radius_px must be in 1..=MAX_RADIUS_PX"));
        }
        if self.horizon == 0 || !(1..=MAX_STALL_STEPS).contains(&self.stall_steps) || self.min_moving_pixels == 0 {
            return Err(Error::Config(
                "ltm_planar: horizon ≥ 1, stall_steps in 1..=MAX_STALL_STEPS, min_moving_pixels ≥ 1",
            ));
        }
        let positive = [self.gripper_radius_m, self.action_scale, self.gain, self.converge_m, self.max_step_m];
        let non_negative = [self.min_motion_px, self.stall_m];
        let ok = positive.iter().all(|v| v.is_finite() && *v > 0.0)
            && non_negative.iter().all(|v| v.is_finite() && *v >= 0.0)
            && self.carry_radius_m.is_finite()
            && self.carry_radius_m >= self.gripper_radius_m
            && (-1.0..=1.0).contains(&self.carry_cos);
        if !ok {
            return Err(Error::Config(
                "ltm_planar: gripper_radius_m, action_scale, gain, converge_m, max_step_m > 0; min_motion_px, \
                 stall_m ≥ 0; carry_radius_m ≥ gripper_radius_m; carry_cos in [-1, 1]",
            ));
        }
        Ok(())
    }

    fn steer(&self) -> Steer {
        Steer {
            horizon: self.horizon,
            action_scale: self.action_scale,
            gain: self.gain,
            converge_m: self.converge_m,
            stall_steps: self.stall_steps,
            stall_m: self.stall_m,
        }
    }
}

/// What [`ActionMapper::plan`] decided for the current forecast.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlanarPlan {
    /// End-effector target (world, m).
    pub subgoal: Vec3,
    /// Gripper command: +1 close, −1 open.
    pub grip: f32,
    /// The end effector's pixel, when it is in view.
    pub ee_px: Option<Vec2>,
    /// The gripper's forecast motion (median over its pixels, px).
    pub motion_px: Vec2,
    /// The ring's forecast motion (px).
    pub ring_px: Vec2,
    /// Gripper radius used (px).
    pub radius_px: f32,
    /// Steps (from `j = 0`) the hand holds still for the gripper to close.
    pub settle_steps: usize,
    /// The image scale change the subgoal was lifted with ([`Lift::Scale`]), when one was read.
    pub scale: Option<f32>,
    /// That fit's root mean squared residual (px).
    pub fit_rms_px: Option<f32>,
}

/// The LTM-planar action mapping. Allocates nothing.
#[derive(Debug)]
pub struct LtmPlanar {
    cfg: PlanarConfig,
    xs: HVec<f32, MAX_DISC>,
    ys: HVec<f32, MAX_DISC>,
    plan: Option<PlanarPlan>,
    history: History,
    grip: f32,
}

impl LtmPlanar {
    /// A mapping for `cfg` (validated).
    pub fn new(cfg: PlanarConfig) -> Result<Self, Error> {
        cfg.validate()?;
        Ok(LtmPlanar { cfg, xs: HVec::new(), ys: HVec::new(), plan: None, history: History::new(), grip: -1.0 })
    }

    /// Its configuration.
    pub fn config(&self) -> &PlanarConfig {
        &self.cfg
    }

    /// The plan of the last forecast.
    pub fn last_plan(&self) -> Option<&PlanarPlan> {
        self.plan.as_ref()
    }

    /// Median forecast motion (px) over the moving pixels (at least `min_motion_px`) whose
    /// centre lies at a distance in `(r0, r1]` from `c`; `None` when fewer than
    /// `min_moving_pixels` move.
    fn median_motion(&mut self, forecast: &[f16], c: Vec2, r0: f32, r1: f32) -> Option<Vec2> {
        self.xs.clear();
        self.ys.clear();
        let (xs, ys) = (&mut self.xs, &mut self.ys);
        moving_pixels(&self.cfg, forecast, c, r0, r1, |_, f| {
            // a ring of radius 2·MAX_RADIUS_PX fits MAX_DISC
            xs.push(f.x).is_ok() && ys.push(f.y).is_ok()
        });
        if self.xs.len() < self.cfg.min_moving_pixels {
            return None;
        }
        Some(Vec2::new(median(&mut self.xs)?, median(&mut self.ys)?))
    }
}

/// Visits the pixels whose centre lies at a distance in `(r0, r1]` from `c` and whose decoded
/// forecast motion is at least `min_motion_px`, row by row, with the pixel's centre and its
/// motion (px); stops when `visit` returns false.
fn moving_pixels(
    cfg: &PlanarConfig,
    forecast: &[f16],
    c: Vec2,
    r0: f32,
    r1: f32,
    mut visit: impl FnMut(Vec2, Vec2) -> bool,
) {
    let (w, h) = (cfg.camera.width, cfg.camera.height);
    let n = w * h;
    let lo = |v: f32| libm::floorf(v).max(0.0) as usize;
    let hi = |v: f32, n: usize| (libm::ceilf(v).max(0.0) as usize).min(n);
    let min2 = cfg.min_motion_px * cfg.min_motion_px;
    for row in lo(c.y - r1)..hi(c.y + r1, h) {
        for col in lo(c.x - r1)..hi(c.x + r1, w) {
            let p = Vec2::new(col as f32 + 0.5, row as f32 + 0.5);
            let d = p.distance(c);
            if d <= r0 || d > r1 {
                continue;
            }
            let i = row * w + col;
            let f = Vec2::new(motion::decode(forecast[i].to_f32(), w), motion::decode(forecast[n + i].to_f32(), h));
            if f.length_squared() < min2 {
                continue;
            }
            if !visit(p, f) {
                return;
            }
        }
    }
}

/// The eigenvalues (smaller, larger) of the symmetric 2×2 matrix `[[p, q], [q, r]]`.
fn sym_eigen(p: f32, q: f32, r: f32) -> (f32, f32) {
    let (mean, half) = (0.5 * (p + r), libm::sqrtf(0.25 * (p - r) * (p - r) + q * q));
    (mean - half, mean + half)
}

/// An affine fit of a region's forecast motion: pixels `p` moved to `p + f` are
/// `to + A (p − from)`, least squares, and the depth scale read from `A`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct ScaleFit {
    /// Centroid of the moving pixels (px).
    from: Vec2,
    /// Centroid of where they go (px).
    to: Vec2,
    /// Image scale change of the hand as a whole (see [`depth_scale`]).
    scale: f32,
    /// Root mean squared distance of the pixels from their centroid along their narrower
    /// direction (px).
    spread: f32,
    /// Root mean squared residual of the affine fit (px): what moves there but not as one
    /// rigid patch (arm links that turn, a door).
    rms_px: f32,
}

/// The image scale change of a hand whose pixels moved by the affine map `a` (columns): a
/// move along the camera's ray scales the image evenly (`a ≈ s I`), fingers that close or
/// open scale it along their own axis only. Of the two principal stretches (the eigenvalues
/// of `a`'s symmetric part) the one nearer 1 is the hand's, the other is the fingers' on top of
/// it; with the fingers still both are the same.
fn depth_scale(a: glam::Mat2) -> Option<f32> {
    let (lo, hi) = sym_eigen(a.x_axis.x, 0.5 * (a.x_axis.y + a.y_axis.x), a.y_axis.y);
    let s = if (hi - 1.0).abs() <= (lo - 1.0).abs() { hi } else { lo };
    s.is_finite().then_some(s)
}

/// Sums of a least-squares affine fit `b ≈ mb + A (a − ma)` over pixel pairs `a → b`
/// (relative to the region's centre, so they stay small).
#[derive(Debug, Clone, Copy, Default)]
struct AffineSums {
    k: usize,
    sa: Vec2,
    sb: Vec2,
    sbb: f32,
    saa: glam::Mat2,
    sba: glam::Mat2,
}

/// A solved [`AffineSums`]: centroids, the map, the narrower spread and the residual.
#[derive(Debug, Clone, Copy)]
struct Affine {
    ma: Vec2,
    mb: Vec2,
    a: glam::Mat2,
    narrow_px2: f32,
    rms_px: f32,
}

impl Affine {
    /// Where the map sends `a` (relative to the region's centre).
    fn apply(&self, a: Vec2) -> Vec2 {
        self.mb + self.a * (a - self.ma)
    }
}

impl AffineSums {
    fn add(&mut self, a: Vec2, b: Vec2) {
        self.k += 1;
        self.sa += a;
        self.sb += b;
        self.sbb += b.length_squared();
        self.saa += outer(a, a);
        self.sba += outer(b, a);
    }

    /// The fit; `None` with fewer than `min_pixels` pairs or pixels that spread less than
    /// [`MIN_SCALE_SPREAD_PX2`] along their narrower direction.
    fn solve(&self, min_pixels: usize) -> Option<Affine> {
        if self.k < min_pixels.max(3) {
            return None;
        }
        let kf = self.k as f32;
        let (ma, mb) = (self.sa / kf, self.sb / kf);
        let caa = self.saa * (1.0 / kf) - outer(ma, ma);
        let cba = self.sba * (1.0 / kf) - outer(mb, ma);
        // the narrower direction's variance: the smaller eigenvalue of caa
        let narrow_px2 = sym_eigen(caa.x_axis.x, caa.x_axis.y, caa.y_axis.y).0;
        if narrow_px2.is_nan() || narrow_px2 < MIN_SCALE_SPREAD_PX2 || caa.determinant().abs() < 1e-6 {
            return None;
        }
        let a = cba * caa.inverse();
        // E|b' − A a'|² = tr(Cbb) − tr(A Cbaᵀ) at the least-squares A
        let tr_bb = self.sbb / kf - mb.length_squared();
        let tr_fit = a.x_axis.dot(cba.x_axis) + a.y_axis.dot(cba.y_axis);
        let rms_px = libm::sqrtf((tr_bb - tr_fit).max(0.0));
        a.is_finite().then_some(Affine { ma, mb, a, narrow_px2, rms_px })
    }
}

/// A pixel whose motion is further than this from a first affine fit's (px, and in units of
/// that fit's residual) is left out of the second: what moves there but not as the hand does.
pub const TRIM_PX: f32 = 0.1;
/// See [`TRIM_PX`].
pub const TRIM_RMS: f32 = 1.5;

impl LtmPlanar {
    /// The affine fit over the moving pixels within `r` of `c` that go with the region's
    /// median motion `m` (within what a scale up to [`MAX_SCALE`] adds, plus a pixel and a
    /// quarter of `m`: what else moves there, a door the hand pushes, is left out), fitted
    /// twice: the second time without the pixels the first fit explains worst ([`TRIM_PX`],
    /// [`TRIM_RMS`]: arm links that turn as the hand moves). `None` when fewer than
    /// `min_moving_pixels` are left, they spread less than [`MIN_SCALE_SPREAD_PX2`] in some
    /// direction, or the hand's scale is beyond [`MAX_SCALE`] (then the fit is noise).
    fn scale_fit(&self, forecast: &[f16], c: Vec2, r: f32, m: Vec2) -> Option<ScaleFit> {
        let tol = 1.0 + (MAX_SCALE - 1.0) * r + 0.25 * m.length();
        let sums = |first: Option<&Affine>| {
            let mut s = AffineSums::default();
            moving_pixels(&self.cfg, forecast, c, -1.0, r, |p, f| {
                let (a, b) = (p - c, p + f - c);
                let trimmed = first.is_some_and(|fit| fit.apply(a).distance(b) > TRIM_PX.max(TRIM_RMS * fit.rms_px));
                if f.distance(m) <= tol && !trimmed {
                    s.add(a, b);
                }
                true
            });
            s
        };
        let first = sums(None).solve(self.cfg.min_moving_pixels)?;
        let fit = sums(Some(&first)).solve(self.cfg.min_moving_pixels).unwrap_or(first);
        let scale = depth_scale(fit.a)?;
        if !(1.0 / MAX_SCALE..=MAX_SCALE).contains(&scale) {
            return None;
        }
        Some(ScaleFit {
            from: fit.ma + c,
            to: fit.mb + c,
            scale,
            spread: libm::sqrtf(fit.narrow_px2),
            rms_px: fit.rms_px,
        })
    }
}

/// `u vᵀ`.
fn outer(u: Vec2, v: Vec2) -> glam::Mat2 {
    glam::Mat2::from_cols(u * v.x, u * v.y)
}

fn median(v: &mut [f32]) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable_by(f32::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 { v[m] } else { 0.5 * (v[m - 1] + v[m]) })
}

impl ActionMapper for LtmPlanar {
    fn plan(&mut self, forecast: &[f16], start: &Observation<'_>) -> Result<(), Error> {
        let cam = self.cfg.camera;
        check_len(Slot::Forecast, config::flow_len(cam.shape()), forecast.len())?;
        start.validate(cam.shape())?;
        if !all_finite(forecast) {
            return Err(Error::NonFinite(Stage::Input));
        }
        let ee = Vec3::from_array(start.ee);
        let hold = PlanarPlan {
            subgoal: ee,
            grip: self.grip,
            ee_px: None,
            motion_px: Vec2::ZERO,
            ring_px: Vec2::ZERO,
            radius_px: 0.0,
            settle_steps: 0,
            scale: None,
            fit_rms_px: None,
        };
        let (px, depth) = match cam.project(ee) {
            Some((px, d)) if px.x >= 0.0 && px.y >= 0.0 && px.x < cam.width as f32 && px.y < cam.height as f32 => {
                (px, d)
            }
            // the hand is out of view: hold it where it is
            _ => {
                self.history.clear();
                self.plan = Some(hold);
                return Ok(());
            }
        };
        let radius = (cam.fx * self.cfg.gripper_radius_m / depth).clamp(1.0, self.cfg.max_radius_px);
        let ring_out = (cam.fx * self.cfg.carry_radius_m / depth).clamp(radius + 1.0, 2.0 * MAX_RADIUS_PX);
        let m = self.median_motion(forecast, px, -1.0, radius).unwrap_or(Vec2::ZERO);
        let ring = self.median_motion(forecast, px, radius, ring_out).unwrap_or(Vec2::ZERO);
        let min = self.cfg.min_motion_px;
        let moving = m.length() >= min;

        // a scale moves the hand too (towards or away from the camera) when it moves the
        // region's edge by `min_motion_px`
        // the hand moves at most `action_scale` per axis and step, so over a forecast its depth
        // changes by at most `√3 · horizon · action_scale`: a scale that asks for more is noise
        let reach = libm::sqrtf(3.0) * self.cfg.horizon as f32 * self.cfg.action_scale;
        let scaled = match self.cfg.lift {
            Lift::Scale => self
                .scale_fit(forecast, px, radius, m)
                .filter(|f| moving || (f.to - f.from).length() >= min || (f.scale - 1.0).abs() * f.spread >= min)
                .filter(|f| (depth / f.scale - depth).abs() <= reach),
            _ => None,
        };
        let clamp = |step: Vec3| {
            let len = step.length();
            if len > self.cfg.max_step_m { step * (self.cfg.max_step_m / len) } else { step }
        };
        // the end point's ray onto the plane through the hand, parallel to the table
        let subgoal = if let Some(fit) = scaled {
            // the end effector's pixel moves with the fit; its depth goes from z to z / s
            let to = fit.to + (px - fit.from) * fit.scale;
            ee + clamp(cam.unproject(to.x, to.y, depth / fit.scale) - ee)
        } else if moving && self.cfg.lift != Lift::Horizontal {
            let xc = cam.to_cv(ee);
            let z = xc.z;
            // image motion per world displacement at the hand: [fx/z, 0, −fx x/z²; 0, fy/z, −fy y/z²] · R⁻¹
            let r = cam.world_from_cv;
            let ju = r * Vec3::new(cam.fx / z, 0.0, -cam.fx * xc.x / (z * z));
            let jv = r * Vec3::new(0.0, cam.fy / z, -cam.fy * xc.y / (z * z));
            // D = Jᵀ (J Jᵀ)⁻¹ m
            let (a, b, c) = (ju.dot(ju), ju.dot(jv), jv.dot(jv));
            let det = a * c - b * b;
            if det.abs() > 1e-9 {
                let (l1, l2) = ((c * m.x - b * m.y) / det, (a * m.y - b * m.x) / det);
                let step = ju * l1 + jv * l2;
                let len = step.length();
                ee + if len > self.cfg.max_step_m { step * (self.cfg.max_step_m / len) } else { step }
            } else {
                ee
            }
        } else if moving {
            let q = px + m;
            let dir = cam.world_from_cv * Vec3::new((q.x - cam.cx) / cam.fx, (q.y - cam.cy) / cam.fy, 1.0);
            let n = self.cfg.plane_normal;
            let across = n.dot(dir);
            let t = if across.abs() > 1e-6 { n.dot(ee - cam.position) / across } else { -1.0 };
            if t > 0.0 {
                let step = cam.position + dir * t - ee;
                let len = step.length();
                ee + if len > self.cfg.max_step_m { step * (self.cfg.max_step_m / len) } else { step }
            } else {
                ee
            }
        } else {
            ee
        };
        let carried = moving
            && ring.length() >= min
            && m.dot(ring) >= self.cfg.carry_cos * m.length() * ring.length()
            && (0.5..=2.0).contains(&(ring.length() / m.length()));
        let grip = if carried { 1.0 } else { -1.0 };
        let settle_steps = if grip > 0.0 && self.grip < 0.0 { self.cfg.grip_settle_steps } else { 0 };
        self.grip = grip;
        self.history.clear();
        self.plan = Some(PlanarPlan {
            subgoal,
            grip,
            ee_px: Some(px),
            motion_px: m,
            ring_px: ring,
            radius_px: radius,
            settle_steps,
            scale: scaled.map(|f| f.scale),
            fit_rms_px: scaled.map(|f| f.rms_px),
        });
        Ok(())
    }

    fn act(&mut self, _forecast: &[f16], _start_rgb: &[u8], current: &Observation<'_>, j: usize) -> Result<Act, Error> {
        let Some(plan) = self.plan else {
            return Err(Error::NotReady);
        };
        if !current.ee.iter().all(|v| v.is_finite()) {
            return Err(Error::NonFinite(Stage::Observation));
        }
        let ee = Vec3::from_array(current.ee);
        Ok(self.cfg.steer().act(&mut self.history, plan.subgoal, plan.grip, plan.settle_steps, ee, j))
    }

    fn reset(&mut self) {
        self.plan = None;
        self.history.clear();
        self.grip = -1.0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Mat3;

    const S: usize = 64;

    /// A camera 0.8 m above the origin looking straight down (image x = world x, image y =
    /// world −y), 64 px, f = 64.
    fn down() -> Pinhole {
        Pinhole {
            fx: 64.0,
            fy: 64.0,
            cx: 32.0,
            cy: 32.0,
            width: S,
            height: S,
            world_from_cv: Mat3::from_cols(Vec3::X, -Vec3::Y, -Vec3::Z),
            position: Vec3::new(0.0, 0.0, 0.8),
        }
    }

    fn mapper() -> LtmPlanar {
        LtmPlanar::new(PlanarConfig::new(down(), Vec3::ZERO, Vec3::Z)).unwrap()
    }

    /// A forecast with motion `inner` (px) within `r` px of `c` and `outer` elsewhere.
    fn field(c: Vec2, r: f32, inner: Vec2, outer: Vec2) -> [f16; 2 * S * S] {
        let enc = |px: f32| f16::from_f32(px / (2.0 * config::MOTION_RANGE * S as f32) + 0.5);
        let mut f = [f16::ZERO; 2 * S * S];
        for p in 0..S * S {
            let at = Vec2::new((p % S) as f32 + 0.5, (p / S) as f32 + 0.5);
            let m = if at.distance(c) <= r { inner } else { outer };
            f[p] = enc(m.x);
            f[S * S + p] = enc(m.y);
        }
        f
    }

    fn obs(rgb: &[u8], ee: Vec3) -> Observation<'_> {
        Observation { rgb, depth: None, seg: None, ee: ee.to_array() }
    }

    /// The field where each pixel within `r` px of `c`, at offset `d` from it, moves by
    /// `motion(d)` and the rest stands still.
    fn patch(c: Vec2, r: f32, motion: impl Fn(Vec2) -> Vec2) -> [f16; 2 * S * S] {
        let enc = |px: f32| f16::from_f32(px / (2.0 * config::MOTION_RANGE * S as f32) + 0.5);
        let mut f = [enc(0.0); 2 * S * S];
        for p in 0..S * S {
            let d = Vec2::new((p % S) as f32 + 0.5, (p / S) as f32 + 0.5) - c;
            if d.length() <= r {
                let m = motion(d);
                f[p] = enc(m.x);
                f[S * S + p] = enc(m.y);
            }
        }
        f
    }

    /// The field of a patch within `r` px of `c` scaled by `s` about `c` and moved by `t`.
    fn scaled(c: Vec2, r: f32, s: f32, t: Vec2) -> [f16; 2 * S * S] {
        patch(c, r, |d| d * (s - 1.0) + t)
    }

    #[test]
    fn a_growing_gripper_comes_closer_to_the_camera() {
        let mut m = mapper();
        assert_eq!(m.config().lift, Lift::Scale);
        let rgb = [0u8; S * S * 3];
        // hand 0.4 m below the camera; its image grows by 1.2 and moves (4, −2) px: it is
        // then at depth 1/3 m, 1/15 m higher, at pixel (36, 30)
        let ee = Vec3::new(0.0, 0.0, 0.4);
        let c = Vec2::new(32.0, 32.0);
        m.plan(&scaled(c, 5.0, 1.2, Vec2::new(4.0, -2.0)), &obs(&rgb, ee)).unwrap();
        let z = 0.4 / 1.2;
        let want = Vec3::new(4.0 * z / 64.0, 2.0 * z / 64.0, 0.8 - z);
        let got = m.last_plan().unwrap().subgoal;
        assert!((got - want).length() < 2e-3, "{got:?} vs {want:?}");
        // shrinking: further away, lower
        m.plan(&scaled(c, 5.0, 0.85, Vec2::ZERO), &obs(&rgb, ee)).unwrap();
        let got = m.last_plan().unwrap().subgoal;
        assert!((got - Vec3::new(0.0, 0.0, 0.8 - 0.4 / 0.85)).length() < 2e-3, "{got:?}");
        // a scale beyond MAX_SCALE is noise: no scale is read, and the median motion of a
        // pure scale is none, so the hand holds
        m.plan(&scaled(c, 5.0, 1.4, Vec2::ZERO), &obs(&rgb, ee)).unwrap();
        assert_eq!((m.last_plan().unwrap().subgoal, m.last_plan().unwrap().scale), (ee, None));
        // four pixels 0.7 px from the centre show no scale: the smallest displacement (here
        // horizontal) of their median motion
        m.plan(&scaled(c, 0.8, 2.0, Vec2::new(4.0, 0.0)), &obs(&rgb, ee)).unwrap();
        let got = m.last_plan().unwrap().subgoal;
        assert!((got - Vec3::new(4.0 * 0.4 / 64.0, 0.0, 0.4)).length() < 1e-4, "{got:?}");
    }

    #[test]
    fn closing_fingers_are_not_read_as_a_move_away_from_the_camera() {
        let mut m = mapper();
        let rgb = [0u8; S * S * 3];
        let ee = Vec3::new(0.0, 0.0, 0.4);
        let c = Vec2::new(32.0, 32.0);
        // the hand comes 10 % nearer (scale 1.1) while its fingers close along x (a further
        // 0.7 along x only): the hand's scale is read, not the fingers'
        let f = patch(c, 5.0, |d| Vec2::new(d.x * 1.1 * 0.7, d.y * 1.1) - d);
        m.plan(&f, &obs(&rgb, ee)).unwrap();
        let p = *m.last_plan().unwrap();
        let s = p.scale.unwrap();
        assert!((s - 1.1).abs() < 0.01, "{p:?}");
        assert!((p.subgoal - Vec3::new(0.0, 0.0, 0.8 - 0.4 / 1.1)).length() < 2e-3, "{p:?}");
    }

    #[test]
    fn what_turns_in_the_patch_is_left_out_and_a_scale_past_the_hands_reach_is_noise() {
        let mut m = mapper();
        let rgb = [0u8; S * S * 3];
        let ee = Vec3::new(0.0, 0.0, 0.4);
        let c = Vec2::new(32.0, 32.0);
        // the hand grows by 1.05 and moves (3, 0) px; a link at the patch's right edge (x > 3
        // px from the centre) swings down by a further 1.5 px
        let f = patch(c, 5.0, |d| {
            let swing = if d.x > 3.0 { Vec2::new(0.0, 1.5) } else { Vec2::ZERO };
            d * 0.05 + Vec2::new(3.0, 0.0) + swing
        });
        m.plan(&f, &obs(&rgb, ee)).unwrap();
        let s = m.last_plan().unwrap().scale.unwrap();
        assert!((s - 1.05).abs() < 0.005, "{:?}", m.last_plan());
        // 1.2 m below the camera a scale of 1.2 would bring the hand 0.2 m nearer in one
        // forecast, more than it can move (√3 · 10 steps · 0.01 m): no scale is read
        let far = Vec3::new(0.0, 0.0, -0.4);
        m.plan(&scaled(c, 5.0, 1.2, Vec2::ZERO), &obs(&rgb, far)).unwrap();
        assert_eq!((m.last_plan().unwrap().subgoal, m.last_plan().unwrap().scale), (far, None));
        // 0.4 m below it the same scale is 0.067 m: read
        m.plan(&scaled(c, 5.0, 1.2, Vec2::ZERO), &obs(&rgb, ee)).unwrap();
        assert!((m.last_plan().unwrap().scale.unwrap() - 1.2).abs() < 1e-3);
    }

    #[test]
    fn the_gripper_motion_lands_on_the_plane_through_the_hand() {
        let mut m = mapper();
        let rgb = [0u8; S * S * 3];
        // hand 0.4 m above the table at the image centre: 1 px there is 0.4/64 m
        let ee = Vec3::new(0.0, 0.0, 0.4);
        let f = field(Vec2::new(32.0, 32.0), 3.0, Vec2::new(4.0, -2.0), Vec2::ZERO);
        m.plan(&f, &obs(&rgb, ee)).unwrap();
        let p = *m.last_plan().unwrap();
        let want = ee + Vec3::new(4.0 * 0.4 / 64.0, 2.0 * 0.4 / 64.0, 0.0);
        assert!((p.subgoal - want).length() < 1e-4, "{p:?}");
        assert_eq!(p.grip, -1.0, "the background stands still: open");
        // at the centre of a straight-down view the smallest displacement is the same
        let mut cfg = *m.config();
        cfg.lift = Lift::MinNorm;
        let mut mn = LtmPlanar::new(cfg).unwrap();
        mn.plan(&f, &obs(&rgb, ee)).unwrap();
        assert!((mn.last_plan().unwrap().subgoal - want).length() < 1e-4, "{:?}", mn.last_plan());
        // steered there like LTM-H: first step a tenth of the way, toward +x and +y
        let a = m.act(&f, &rgb, &obs(&rgb, ee), 0).unwrap();
        assert!(a.action[0] > 0.0 && a.action[1] > 0.0 && a.action[2].abs() < 1e-6, "{a:?}");
    }

    #[test]
    fn what_moves_with_the_hand_closes_the_gripper_and_stillness_holds() {
        let mut m = mapper();
        let rgb = [0u8; S * S * 3];
        let ee = Vec3::new(0.05, -0.05, 0.3);
        let (px, _) = down().project(ee).unwrap();
        // the whole neighbourhood moves with the hand: carried
        let f = field(px, 12.0, Vec2::new(3.0, 1.0), Vec2::ZERO);
        m.plan(&f, &obs(&rgb, ee)).unwrap();
        let p = *m.last_plan().unwrap();
        assert_eq!((p.grip, p.settle_steps), (1.0, 3));
        assert_eq!(m.act(&f, &rgb, &obs(&rgb, ee), 0).unwrap().action, [0.0, 0.0, 0.0, 1.0]);
        // no motion: the subgoal is the hand itself, and a replan is asked for
        let still = field(px, 3.0, Vec2::ZERO, Vec2::ZERO);
        m.plan(&still, &obs(&rgb, ee)).unwrap();
        assert_eq!(m.last_plan().unwrap().subgoal, ee);
        assert!(m.act(&still, &rgb, &obs(&rgb, ee), 0).unwrap().replan.is_some());
        // out of view: hold
        let far = Vec3::new(3.0, 0.0, 0.3);
        m.plan(&still, &obs(&rgb, far)).unwrap();
        assert_eq!(m.last_plan().unwrap().ee_px, None);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let mut m = mapper();
        let rgb = [0u8; S * S * 3];
        let f = [f16::from_f32(0.5); 2 * S * S];
        assert!(matches!(m.act(&f, &rgb, &obs(&rgb, Vec3::ZERO), 0), Err(Error::NotReady)));
        assert!(matches!(m.plan(&f[..10], &obs(&rgb, Vec3::ZERO)), Err(Error::Length { .. })));
        let mut nan = f;
        nan[7] = f16::NAN;
        assert!(matches!(m.plan(&nan, &obs(&rgb, Vec3::ZERO)), Err(Error::NonFinite(_))));
        assert!(m.plan(&f, &obs(&rgb, Vec3::new(f32::NAN, 0.0, 0.0))).is_err());
        let mut cfg = PlanarConfig::new(down(), Vec3::ZERO, Vec3::new(0.0, 0.0, 2.0));
        assert!(LtmPlanar::new(cfg).is_err());
        cfg.plane_normal = Vec3::Z;
        cfg.max_radius_px = 20.0;
        assert!(LtmPlanar::new(cfg).is_err());
    }
}
