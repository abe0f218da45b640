//! Robust fit of the 3D motion that best explains where a camera should see a set of points
//! next: given world points `X_j` and their target pixels `u'_j` in one [`Pinhole`] camera,
//! find the motion `M` minimising `Σ ‖π(M·X_j) − u'_j‖²` (AVDC's flow-to-motion step, which
//! LTM-H uses, paper appendix "Hand-Crafted Mapping Functions").
//!
//! - Models ([`Motion`]): a translation (3 parameters) or a rigid motion (rotation about
//!   the points' centroid, as an axis-angle, plus a translation: 6 parameters).
//! - Solver: Levenberg–Marquardt with analytic Jacobians; the normal equations are
//!   accumulated and solved in f64, the geometry is f32.
//! - Robustness: RANSAC with minimal samples (2 correspondences for a translation, 3 for a
//!   rigid motion) drawn by [`NoiseRng`] from the configured seed, a fixed iteration count,
//!   truncated-quadratic (MSAC) scoring against a pixel threshold, the zero motion as an extra
//!   hypothesis, then refits on all inliers until the inlier set is stable (at most 3 times).
//! - Input is validated, never skipped: a NaN/Inf anywhere, a point behind the camera, more
//!   than [`MAX_POINTS`] or fewer than a minimal sample give a [`FitError`].
//!
//! Same inputs and seed ⇒ the same fit. Nothing allocates (inlier sets live on the stack).

use core::fmt;

use glam::{Mat3, Quat, Vec2, Vec3};
use heapless::Vec as HVec;

use crate::camera::Pinhole;
use crate::error::{Error, Stage};
use crate::rng::NoiseRng;

/// Most correspondences one fit takes.
pub const MAX_POINTS: usize = 256;
/// Most RANSAC iterations a configuration may ask for.
pub const MAX_RANSAC_ITERATIONS: usize = 4096;
/// Most Levenberg–Marquardt iterations a refit may ask for.
pub const MAX_REFINE_ITERATIONS: usize = 100;

/// Levenberg–Marquardt iterations spent on a minimal sample.
const MINIMAL_ITERATIONS: usize = 10;
/// Damping increases tried per Levenberg–Marquardt iteration before giving up.
const MAX_DAMPING_TRIES: usize = 8;
/// Squared pixel error charged for a point that a motion puts behind the camera.
const BEHIND_PENALTY_PX2: f32 = 1.0e6;
/// Ridge added to the normal equations, relative to their largest diagonal entry.
const RIDGE_REL: f64 = 1e-9;
/// Refits on the inlier set until it is stable, at most this often.
const MAX_REFITS: usize = 3;

/// The motion model to fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// A translation only (3 parameters); minimal sample 2 correspondences.
    Translation,
    /// A rotation about the points' centroid and a translation (6 parameters); minimal
    /// sample 3 correspondences.
    Rigid,
}

impl Motion {
    /// Free parameters.
    pub const fn params(self) -> usize {
        match self {
            Motion::Translation => 3,
            Motion::Rigid => 6,
        }
    }

    /// Correspondences in a minimal RANSAC sample.
    pub const fn min_sample(self) -> usize {
        match self {
            Motion::Translation => 2,
            Motion::Rigid => 3,
        }
    }
}

/// RANSAC and refit settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacConfig {
    /// Minimal samples drawn (1..=[`MAX_RANSAC_ITERATIONS`]).
    pub iterations: usize,
    /// A correspondence is an inlier when its reprojection error is below this (pixels).
    pub threshold_px: f32,
    /// Levenberg–Marquardt iterations of each refit on the inliers (1..=[`MAX_REFINE_ITERATIONS`]).
    pub refine_iterations: usize,
    /// Seed of the sampler.
    pub seed: u64,
}

impl Default for RansacConfig {
    fn default() -> Self {
        RansacConfig { iterations: 64, threshold_px: 1.0, refine_iterations: 20, seed: 0 }
    }
}

impl RansacConfig {
    /// Checks every field's range.
    pub fn validate(&self) -> Result<(), Error> {
        if !(1..=MAX_RANSAC_ITERATIONS).contains(&self.iterations) {
            return Err(Error::Config("ransac: iterations must be in 1..=MAX_RANSAC_ITERATIONS"));
        }
        if !(self.threshold_px.is_finite() && self.threshold_px > 0.0) {
            return Err(Error::Config("ransac: threshold_px must be finite and > 0"));
        }
        if !(1..=MAX_REFINE_ITERATIONS).contains(&self.refine_iterations) {
            return Err(Error::Config("ransac: refine_iterations must be in 1..=MAX_REFINE_ITERATIONS"));
        }
        Ok(())
    }
}

/// Why a fit was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FitError {
    /// `points` and `targets` differ in length.
    LengthMismatch {
        /// World points handed in.
        points: usize,
        /// Target pixels handed in.
        targets: usize,
    },
    /// Fewer correspondences than a minimal sample.
    TooFewPoints {
        /// The minimal sample of the model.
        needed: usize,
        /// Correspondences handed in.
        got: usize,
    },
    /// More correspondences than [`MAX_POINTS`].
    TooManyPoints {
        /// Correspondences handed in.
        got: usize,
    },
    /// A point or target is NaN/Inf (such input is rejected, not skipped).
    NonFinite,
    /// A world point is not in front of the camera.
    BehindCamera,
    /// Every drawn sample was degenerate (coincident or collinear points).
    Degenerate,
    /// No motion has a minimal sample's worth of inliers.
    NoConsensus,
    /// The RANSAC configuration is out of range.
    Config(&'static str),
}

impl fmt::Display for FitError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            FitError::LengthMismatch { points, targets } => {
                write!(f, "motion fit: {points} points but {targets} targets")
            }
            FitError::TooFewPoints { needed, got } => write!(f, "motion fit: {got} correspondences, needs {needed}"),
            FitError::TooManyPoints { got } => write!(f, "motion fit: {got} correspondences, at most {MAX_POINTS}"),
            FitError::NonFinite => f.write_str("motion fit: NaN or Inf in the correspondences"),
            FitError::BehindCamera => f.write_str("motion fit: a point is behind the camera"),
            FitError::Degenerate => f.write_str("motion fit: degenerate (coincident or collinear) points"),
            FitError::NoConsensus => f.write_str("motion fit: no motion has enough inliers"),
            FitError::Config(what) => write!(f, "motion fit: {what}"),
        }
    }
}

impl core::error::Error for FitError {}

impl From<FitError> for Error {
    fn from(e: FitError) -> Self {
        match e {
            FitError::NonFinite => Error::NonFinite(Stage::Input),
            FitError::Config(what) => Error::Config(what),
            e => Error::Fit(e),
        }
    }
}

/// A fitted motion: `X ↦ pivot + rotation·(X − pivot) + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidFit {
    /// Rotation about `pivot` (identity for [`Motion::Translation`]).
    pub rotation: Quat,
    /// Translation (m), world frame.
    pub translation: Vec3,
    /// Centre of the rotation: the centroid of the inliers (m).
    pub pivot: Vec3,
    /// Correspondences within the threshold.
    pub inliers: usize,
    /// Root-mean-square reprojection error over the inliers (pixels).
    pub rms_px: f32,
}

impl RigidFit {
    /// Where the motion takes world point `x`.
    #[inline]
    pub fn apply(&self, x: Vec3) -> Vec3 {
        self.pivot + Mat3::from_quat(self.rotation) * (x - self.pivot) + self.translation
    }

    /// How far the motion moves `x`: `apply(x) − x`.
    #[inline]
    pub fn displacement(&self, x: Vec3) -> Vec3 {
        self.apply(x) - x
    }
}

/// Fits `motion` to the correspondences `points[j] ↦ targets[j]` seen by `camera`.
pub fn fit(
    camera: &Pinhole,
    points: &[Vec3],
    targets: &[Vec2],
    motion: Motion,
    cfg: &RansacConfig,
) -> Result<RigidFit, FitError> {
    cfg.validate().map_err(|e| match e {
        Error::Config(what) => FitError::Config(what),
        _ => FitError::Config("ransac: invalid configuration"),
    })?;
    let n = points.len();
    if n != targets.len() {
        return Err(FitError::LengthMismatch { points: n, targets: targets.len() });
    }
    let k = motion.min_sample();
    if n < k {
        return Err(FitError::TooFewPoints { needed: k, got: n });
    }
    if n > MAX_POINTS {
        return Err(FitError::TooManyPoints { got: n });
    }
    if !points.iter().all(|p| p.is_finite()) || !targets.iter().all(|t| t.is_finite()) {
        return Err(FitError::NonFinite);
    }
    if !points.iter().all(|p| camera.project(*p).is_some()) {
        return Err(FitError::BehindCamera);
    }
    let prob = Problem { cam: camera, points, targets, motion };
    let th2 = cfg.threshold_px * cfg.threshold_px;
    let all: HVec<u16, MAX_POINTS> = (0..n as u16).collect();

    let mut best = Pose::identity(centroid(points, &all));
    let mut best_cost = prob.msac(&best, th2);
    let mut rng = NoiseRng::new(cfg.seed);
    let mut sample = [0u16; 3];
    let mut usable = 0usize;
    for _ in 0..cfg.iterations {
        let s = &mut sample[..k];
        if !draw(&mut rng, n, s) || degenerate(points, s) {
            continue;
        }
        usable += 1;
        let pose = prob.refine(s, Pose::identity(centroid(points, s)), MINIMAL_ITERATIONS);
        let cost = prob.msac(&pose, th2);
        if cost < best_cost {
            best = pose;
            best_cost = cost;
        }
    }

    if usable == 0 {
        return Err(FitError::Degenerate);
    }
    let mut inl = prob.inliers(&best, th2);
    if inl.len() < k {
        return Err(FitError::NoConsensus);
    }
    let mut pose = best;
    for _ in 0..MAX_REFITS {
        pose = prob.refine(&inl, pose.with_pivot(centroid(points, &inl)), cfg.refine_iterations);
        let next = prob.inliers(&pose, th2);
        if next.len() < k {
            return Err(FitError::NoConsensus);
        }
        let stable = next == inl;
        inl = next;
        if stable {
            break;
        }
    }
    let sse: f64 = inl.iter().map(|&i| f64::from(prob.sq_err(&pose, usize::from(i)))).sum();
    Ok(RigidFit {
        rotation: Quat::from_mat3(&pose.r).normalize(),
        translation: pose.t,
        pivot: pose.pivot,
        inliers: inl.len(),
        rms_px: libm::sqrt(sse / inl.len() as f64) as f32,
    })
}

/// A motion during the search; the rotation is kept as a matrix (scalar maths only).
#[derive(Debug, Clone, Copy)]
struct Pose {
    r: Mat3,
    t: Vec3,
    pivot: Vec3,
}

impl Pose {
    fn identity(pivot: Vec3) -> Self {
        Pose { r: Mat3::IDENTITY, t: Vec3::ZERO, pivot }
    }

    #[inline]
    fn apply(&self, x: Vec3) -> Vec3 {
        self.pivot + self.r * (x - self.pivot) + self.t
    }

    /// The same motion expressed about another pivot.
    fn with_pivot(self, pivot: Vec3) -> Self {
        Pose { r: self.r, t: self.apply(pivot) - pivot, pivot }
    }
}

struct Problem<'a> {
    cam: &'a Pinhole,
    points: &'a [Vec3],
    targets: &'a [Vec2],
    motion: Motion,
}

impl Problem<'_> {
    /// Squared reprojection error of correspondence `i` under `pose`.
    fn sq_err(&self, pose: &Pose, i: usize) -> f32 {
        match self.cam.project(pose.apply(self.points[i])) {
            Some((uv, _)) => (uv - self.targets[i]).length_squared(),
            None => BEHIND_PENALTY_PX2,
        }
    }

    fn cost(&self, pose: &Pose, idx: &[u16]) -> f64 {
        idx.iter().map(|&i| f64::from(self.sq_err(pose, usize::from(i)))).sum()
    }

    /// Truncated-quadratic score over all correspondences (lower is better).
    fn msac(&self, pose: &Pose, th2: f32) -> f64 {
        (0..self.points.len()).map(|i| f64::from(self.sq_err(pose, i).min(th2))).sum()
    }

    fn inliers(&self, pose: &Pose, th2: f32) -> HVec<u16, MAX_POINTS> {
        (0..self.points.len() as u16).filter(|&i| self.sq_err(pose, usize::from(i)) < th2).collect()
    }

    /// Gauss–Newton normal equations `(JᵀJ, Jᵀr)` at `pose` over `idx`, with the rotation
    /// parameters scaled by `scale` (m), so that all columns are in pixels per metre.
    fn normal_equations(&self, pose: &Pose, idx: &[u16], scale: f32) -> ([[f64; 6]; 6], [f64; 6]) {
        let d = self.motion.params();
        let (mut h, mut g) = ([[0.0f64; 6]; 6], [0.0f64; 6]);
        let cv_from_world = self.cam.world_from_cv.transpose();
        for &i in idx {
            let i = usize::from(i);
            let x = pose.apply(self.points[i]);
            let c = cv_from_world * (x - self.cam.position);
            if !c.is_finite() || c.z <= 1e-6 {
                continue;
            }
            let iz = 1.0 / c.z;
            let res = [
                self.cam.cx + self.cam.fx * c.x * iz - self.targets[i].x,
                self.cam.cy + self.cam.fy * c.y * iz - self.targets[i].y,
            ];
            // d(u, v)/d(world point) = d(u, v)/d(cv) · cv_from_world
            let du = Vec3::new(self.cam.fx * iz, 0.0, -self.cam.fx * c.x * iz * iz);
            let dv = Vec3::new(0.0, self.cam.fy * iz, -self.cam.fy * c.y * iz * iz);
            let q = pose.r * (self.points[i] - pose.pivot);
            let mut rows = [[0.0f64; 6]; 2];
            for (row, dc) in rows.iter_mut().zip([du, dv]) {
                let jw = cv_from_world.transpose() * dc;
                // left perturbation x' = pivot + exp(ω)·q + t: ∂x'/∂ω = −[q]×, so the row is q × jw
                let jr = q.cross(jw) / scale;
                *row = [jw.x, jw.y, jw.z, jr.x, jr.y, jr.z].map(f64::from);
            }
            for (row, r) in rows.iter().zip(res) {
                for a in 0..d {
                    g[a] += row[a] * f64::from(r);
                    for b in 0..d {
                        h[a][b] += row[a] * row[b];
                    }
                }
            }
        }
        (h, g)
    }

    /// Levenberg–Marquardt on the correspondences `idx`, from `pose` (its pivot is kept).
    fn refine(&self, idx: &[u16], mut pose: Pose, iterations: usize) -> Pose {
        let d = self.motion.params();
        let scale = rms_radius(self.points, idx, pose.pivot).max(1e-3);
        let mut lambda = 1e-3f64;
        let mut cost = self.cost(&pose, idx);
        for _ in 0..iterations {
            if cost <= 0.0 {
                break;
            }
            let (h, g) = self.normal_equations(&pose, idx, scale);
            let max_diag = (0..d).map(|a| h[a][a]).fold(0.0f64, f64::max);
            if !max_diag.is_finite() || max_diag <= 0.0 {
                break;
            }
            let mut accepted = None;
            for _ in 0..MAX_DAMPING_TRIES {
                let mut a = h;
                for (j, row) in a.iter_mut().enumerate().take(d) {
                    row[j] += lambda * h[j][j] + RIDGE_REL * max_diag;
                }
                let rhs = g.map(|v| -v);
                let Some(step) = solve_spd(&a, &rhs, d) else {
                    lambda *= 10.0;
                    continue;
                };
                let cand = self.step(&pose, &step, scale);
                let c = self.cost(&cand, idx);
                if c < cost {
                    accepted = Some((cand, c, step));
                    lambda = (lambda * 0.1).max(1e-9);
                    break;
                }
                lambda *= 10.0;
            }
            let Some((cand, c, step)) = accepted else { break };
            pose = cand;
            cost = c;
            let norm2: f64 = step.iter().take(d).map(|v| v * v).sum();
            if norm2 < 1e-16 {
                break;
            }
        }
        pose
    }

    fn step(&self, pose: &Pose, step: &[f64; 6], scale: f32) -> Pose {
        let t = pose.t + Vec3::new(step[0] as f32, step[1] as f32, step[2] as f32);
        let r = match self.motion {
            Motion::Translation => pose.r,
            Motion::Rigid => exp_so3(Vec3::new(step[3] as f32, step[4] as f32, step[5] as f32) / scale) * pose.r,
        };
        Pose { r, t, pivot: pose.pivot }
    }
}

/// Rodrigues' formula.
fn exp_so3(w: Vec3) -> Mat3 {
    let theta2 = w.length_squared();
    let k = Mat3::from_cols(Vec3::new(0.0, w.z, -w.y), Vec3::new(-w.z, 0.0, w.x), Vec3::new(w.y, -w.x, 0.0));
    let (a, b) = if theta2 < 1e-8 {
        (1.0 - theta2 / 6.0, 0.5 - theta2 / 24.0)
    } else {
        let theta = libm::sqrtf(theta2);
        (libm::sinf(theta) / theta, (1.0 - libm::cosf(theta)) / theta2)
    };
    Mat3::IDENTITY + k * a + (k * k) * b
}

fn centroid(points: &[Vec3], idx: &[u16]) -> Vec3 {
    let mut s = [0.0f64; 3];
    for &i in idx {
        let p = points[usize::from(i)];
        s[0] += f64::from(p.x);
        s[1] += f64::from(p.y);
        s[2] += f64::from(p.z);
    }
    let n = idx.len().max(1) as f64;
    Vec3::new((s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32)
}

fn rms_radius(points: &[Vec3], idx: &[u16], c: Vec3) -> f32 {
    let s: f64 = idx.iter().map(|&i| f64::from((points[usize::from(i)] - c).length_squared())).sum();
    libm::sqrt(s / idx.len().max(1) as f64) as f32
}

/// Draws `out.len()` distinct indices below `n`; false when redraws run out.
fn draw(rng: &mut NoiseRng, n: usize, out: &mut [u16]) -> bool {
    for i in 0..out.len() {
        let mut found = false;
        for _ in 0..16 {
            let c = (rng.next_u64() % n as u64) as u16;
            if !out[..i].contains(&c) {
                out[i] = c;
                found = true;
                break;
            }
        }
        if !found {
            return false;
        }
    }
    true
}

/// Coincident points (any model) or collinear triples (rigid samples).
fn degenerate(points: &[Vec3], s: &[u16]) -> bool {
    let p = |j: usize| points[usize::from(s[j])];
    match s.len() {
        2 => (p(1) - p(0)).length_squared() < 1e-12,
        3 => {
            let (a, b) = (p(1) - p(0), p(2) - p(0));
            let (la, lb) = (a.length(), b.length());
            la < 1e-6 || lb < 1e-6 || a.cross(b).length() < 1e-3 * la * lb
        }
        _ => false,
    }
}

/// Solves `a·x = b` for the leading `d×d` block of a symmetric positive-definite `a`
/// (Cholesky); `None` when it is not positive definite.
fn solve_spd(a: &[[f64; 6]; 6], b: &[f64; 6], d: usize) -> Option<[f64; 6]> {
    let mut l = [[0.0f64; 6]; 6];
    for i in 0..d {
        for j in 0..=i {
            let s = a[i][j] - (0..j).map(|k| l[i][k] * l[j][k]).sum::<f64>();
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return None;
                }
                l[i][i] = libm::sqrt(s);
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    let mut y = [0.0f64; 6];
    for i in 0..d {
        y[i] = (b[i] - (0..i).map(|k| l[i][k] * y[k]).sum::<f64>()) / l[i][i];
    }
    let mut x = [0.0f64; 6];
    for i in (0..d).rev() {
        x[i] = (y[i] - (i + 1..d).map(|k| l[k][i] * x[k]).sum::<f64>()) / l[i][i];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 640×480 camera 0.7 m in front of the points, looking along world +y.
    fn camera() -> Pinhole {
        // MuJoCo axes as columns: x right = +x, y up = +z, z back = −y
        let rot = [1., 0., 0., 0., 0., -1., 0., 1., 0.];
        Pinhole::from_mujoco(640, 480, 500.0, 500.0, 320.0, 240.0, [0.0, -0.7, 0.1], rot).unwrap()
    }

    struct Case {
        points: [Vec3; 100],
        targets: [Vec2; 100],
    }

    /// 100 points in a 20 cm box; 30 % of the targets are gross outliers, the rest carry
    /// 0.3 px Gaussian noise.
    fn case(truth: &impl Fn(Vec3) -> Vec3, seed: u64) -> Case {
        let cam = camera();
        let mut rng = NoiseRng::new(seed);
        let mut u = || rng.next_uniform() as f32;
        let mut points = [Vec3::ZERO; 100];
        for p in &mut points {
            *p = Vec3::new(0.2 * u() - 0.1, 0.2 * u() - 0.1, 0.2 * u());
        }
        let mut noise = NoiseRng::new(seed + 1);
        let mut targets = [Vec2::ZERO; 100];
        for (j, (p, t)) in points.iter().zip(&mut targets).enumerate() {
            let (uv, _) = cam.project(truth(*p)).unwrap();
            *t = if j % 10 < 3 {
                uv + Vec2::new(30.0 + 40.0 * u(), -20.0 - 40.0 * u())
            } else {
                uv + 0.3 * Vec2::new(noise.next_normal(), noise.next_normal())
            };
        }
        Case { points, targets }
    }

    #[test]
    fn recovers_a_rigid_motion_despite_outliers() {
        let rot = Quat::from_axis_angle(Vec3::new(0.3, -0.5, 0.8).normalize(), 10f32.to_radians());
        let t = Vec3::new(0.015, -0.01, 0.008);
        let c0 = Vec3::new(0.02, 0.0, 0.1);
        let truth = |x: Vec3| c0 + rot * (x - c0) + t;
        let c = case(&truth, 11);
        let cfg = RansacConfig { iterations: 200, threshold_px: 1.5, refine_iterations: 30, seed: 5 };
        let f = fit(&camera(), &c.points, &c.targets, Motion::Rigid, &cfg).unwrap();
        // compare as motions: the same rotation and the same image of the pivot
        let ang = f.rotation.angle_between(rot).to_degrees();
        let terr = (f.apply(f.pivot) - truth(f.pivot)).length();
        assert!(ang < 1.0, "rotation error {ang}°");
        assert!(terr < 3e-3, "translation error {terr} m");
        assert!((65..=72).contains(&f.inliers), "inliers {}", f.inliers);
        assert!(f.rms_px < 0.6, "rms {}", f.rms_px);
    }

    #[test]
    fn recovers_a_translation_despite_outliers() {
        let t = Vec3::new(-0.012, 0.015, 0.01);
        let c = case(&|x| x + t, 21);
        let f = fit(&camera(), &c.points, &c.targets, Motion::Translation, &RansacConfig::default()).unwrap();
        assert!((f.translation - t).length() < 3e-3, "{} vs {t}", f.translation);
        assert_eq!(f.rotation, Quat::IDENTITY);
        assert!((65..=72).contains(&f.inliers), "inliers {}", f.inliers);
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let cam = camera();
        let cfg = RansacConfig::default();
        let mut c = case(&|x| x, 3);
        c.targets[4].x = f32::NAN;
        assert_eq!(fit(&cam, &c.points, &c.targets, Motion::Rigid, &cfg), Err(FitError::NonFinite));
        c.targets[4].x = 1.0;
        c.points[7].y = f32::INFINITY;
        assert_eq!(fit(&cam, &c.points, &c.targets, Motion::Translation, &cfg), Err(FitError::NonFinite));
        c.points[7] = Vec3::new(0.0, -1.0, 0.1);
        assert_eq!(fit(&cam, &c.points, &c.targets, Motion::Translation, &cfg), Err(FitError::BehindCamera));
        assert_eq!(
            fit(&cam, &c.points[..2], &c.targets[..2], Motion::Rigid, &cfg),
            Err(FitError::TooFewPoints { needed: 3, got: 2 })
        );
        assert_eq!(
            fit(&cam, &c.points[..5], &c.targets[..4], Motion::Rigid, &cfg),
            Err(FitError::LengthMismatch { points: 5, targets: 4 })
        );
        let many = [Vec3::new(0.0, 0.0, 0.1); MAX_POINTS + 1];
        let many_t = [Vec2::ZERO; MAX_POINTS + 1];
        assert_eq!(fit(&cam, &many, &many_t, Motion::Translation, &cfg), Err(FitError::TooManyPoints { got: 257 }));
        // all points the same: no rigid sample is usable
        let same = [Vec3::new(0.0, 0.0, 0.1); 10];
        let (uv, _) = cam.project(same[0]).unwrap();
        assert_eq!(fit(&cam, &same, &[uv; 10], Motion::Rigid, &cfg), Err(FitError::Degenerate));
        let bad = RansacConfig { threshold_px: f32::NAN, ..cfg };
        assert!(matches!(fit(&cam, &c.points, &c.targets, Motion::Rigid, &bad), Err(FitError::Config(_))));
        assert!(matches!(Error::from(FitError::NonFinite), Error::NonFinite(Stage::Input)));
    }

    #[test]
    fn same_seed_same_fit() {
        let rot = Quat::from_rotation_z(0.1);
        let c = case(&|x| rot * x + Vec3::new(0.01, 0.0, 0.0), 8);
        let cfg = RansacConfig { seed: 99, ..RansacConfig::default() };
        let a = fit(&camera(), &c.points, &c.targets, Motion::Rigid, &cfg).unwrap();
        let b = fit(&camera(), &c.points, &c.targets, Motion::Rigid, &cfg).unwrap();
        assert_eq!(a, b);
        assert_eq!(a.translation.to_array().map(f32::to_bits), b.translation.to_array().map(f32::to_bits));
    }

    #[test]
    fn exp_so3_matches_glam() {
        let w = Vec3::new(0.1, -0.2, 0.3);
        let a = exp_so3(w);
        let b = Mat3::from_axis_angle(w.normalize(), w.length());
        assert!(a.abs_diff_eq(b, 1e-6));
        assert!(exp_so3(Vec3::ZERO).abs_diff_eq(Mat3::IDENTITY, 0.0));
    }
}
