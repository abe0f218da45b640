//! Camera calibration for the table plane: the JSON file `host run --calib` and `host serve
//! --calib` read, and the solver `host calibrate` runs.
//!
//! The method is the simplest that is accurate enough for LTM-planar: **a few clicked points**.
//! Jog the gripper's fingertip to four or more spots on the table (the corners of a sheet of
//! paper, marks on the table), note the end-effector position the arm reports for each, and
//! read each spot's pixel in a frame of the camera (`host run --source … --png-dir` writes
//! them; any image viewer shows pixel coordinates). The points are in the arm's own frame,
//! so the calibration comes out in the frame `ee_pos` is reported in, and the table plane is
//! the plane through them.
//!
//! The solver: the plane fitted to the points (they must lie on it within 1 cm); the
//! homography from the plane to the image (normalised DLT); the focal length from the
//! homography when it is not given (square pixels, principal point at the image centre; a
//! camera looking straight down cannot tell its focal length this way: pass `--fx`); the pose
//! from the homography; then Levenberg–Marquardt on pose (and focal length) over the
//! reprojection error. With 0.5 px of click noise on 8 points, a 640×480 camera 0.85 m from
//! the table puts a pixel's ray onto the table within 5 mm of where the true camera puts it
//! (`cargo test -p ltm-host --lib calib`); the focal length comes out within 5 %.

use std::path::Path;

use anyhow::{Context, Result, bail};
use ltm_core::camera::{Mat3, Pinhole, Vec3};
use serde::{Deserialize, Serialize};

/// The calibration file's format tag.
pub const FORMAT: &str = "ltm-calib/1";

/// A camera calibrated against the table plane, in the arm's world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// [`FORMAT`].
    pub format: String,
    /// Image width and height the calibration was made at (pixels).
    pub image_size: [usize; 2],
    /// Intrinsics `[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`, pixel centres at `i + 0.5`.
    #[serde(rename = "camera_K")]
    pub camera_k: [[f64; 3]; 3],
    /// Camera pose, OpenCV axes (x right, y down, z forward), row-major 4×4.
    pub world_from_camera: [[f64; 4]; 4],
    /// A point of the table plane (world, m).
    pub table_point: [f64; 3],
    /// The table plane's unit normal (world), pointing up, towards the camera.
    pub table_normal: [f64; 3],
    /// Reprojection error of the points it was made from (px, RMS); `None` when it was not
    /// made from points (the simulator's exact camera).
    #[serde(default)]
    pub rms_px: Option<f64>,
    /// How it was made.
    #[serde(default)]
    pub method: String,
}

impl Calibration {
    /// Reads and checks a calibration file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).with_context(|| format!("reading calibration {}", path.display()))?;
        let c: Calibration = serde_json::from_str(&text)
            .with_context(|| format!("calibration {}: not a {FORMAT} file", path.display()))?;
        if c.format != FORMAT {
            bail!("calibration {}: format `{}`, expected `{FORMAT}`", path.display(), c.format);
        }
        c.pinhole().with_context(|| format!("calibration {}", path.display()))?;
        let n = c.table_normal;
        if ((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt() - 1.0).abs() > 1e-3 {
            bail!("calibration {}: `table_normal` must be a unit vector", path.display());
        }
        Ok(c)
    }

    /// Writes it as pretty JSON.
    pub fn save(&self, path: &Path) -> Result<()> {
        let text = serde_json::to_string_pretty(self)? + "\n";
        std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))
    }

    /// The camera at the calibrated image size.
    pub fn pinhole(&self) -> Result<Pinhole> {
        let k: Vec<f32> = self.camera_k.iter().flatten().map(|&v| v as f32).collect();
        let t: Vec<f32> = self.world_from_camera.iter().flatten().map(|&v| v as f32).collect();
        pinhole_from(&k, &t, self.image_size[0], self.image_size[1]).map_err(anyhow::Error::msg)
    }

    /// The camera for frames of `width × height`: the calibrated one, its intrinsics scaled
    /// when the frames are a resized copy (same aspect ratio); a different aspect ratio is an
    /// error (the crop is unknown).
    pub fn pinhole_for(&self, width: usize, height: usize) -> Result<Pinhole> {
        let mut p = self.pinhole()?;
        let [w0, h0] = self.image_size;
        if (w0, h0) == (width, height) {
            return Ok(p);
        }
        if w0 * height != h0 * width {
            bail!(
                "the calibration was made on {w0}×{h0} frames, the source gives {width}×{height} (another aspect ratio)"
            );
        }
        let s = width as f32 / w0 as f32;
        p.fx *= s;
        p.fy *= s;
        p.cx *= s;
        p.cy *= s;
        p.width = width;
        p.height = height;
        Ok(p)
    }

    /// The exact calibration of a camera whose geometry is known (the simulator's), on the
    /// simulator's table plane.
    pub fn from_pinhole(cam: &Pinhole, table_point: [f32; 3], table_normal: [f32; 3], method: &str) -> Self {
        let (k, t) = camera_keys(cam);
        let d = |v: f32| f64::from(v);
        let row = |i: usize| [d(t[4 * i]), d(t[4 * i + 1]), d(t[4 * i + 2]), d(t[4 * i + 3])];
        Calibration {
            format: FORMAT.into(),
            image_size: [cam.width, cam.height],
            camera_k: [[d(k[0]), d(k[1]), d(k[2])], [d(k[3]), d(k[4]), d(k[5])], [d(k[6]), d(k[7]), d(k[8])]],
            world_from_camera: [row(0), row(1), row(2), row(3)],
            table_point: table_point.map(d),
            table_normal: table_normal.map(d),
            rms_px: None,
            method: method.into(),
        }
    }
}

/// `camera_K` (3×3) and `world_from_camera` (4×4, OpenCV axes), both row-major, of a camera:
/// the inverse of [`pinhole_from`], what a client sends and the calibration file stores.
pub fn camera_keys(cam: &Pinhole) -> ([f32; 9], [f32; 16]) {
    let k = [cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0];
    // glam's columns are the camera axes in the world: row i = (x_i, y_i, z_i, p_i)
    let mut t = [0.0f32; 16];
    for row in 0..3 {
        for col in 0..3 {
            t[row * 4 + col] = cam.world_from_cv.col(col)[row];
        }
        t[row * 4 + 3] = cam.position[row];
    }
    t[15] = 1.0;
    (k, t)
}

/// A camera from `camera_K` (3×3) and `world_from_camera` (4×4, OpenCV axes), both row-major,
/// for a `w × h` image; the message names what is wrong.
pub fn pinhole_from(k: &[f32], t: &[f32], w: usize, h: usize) -> Result<Pinhole, String> {
    if k.len() != 9 || t.len() != 16 {
        return Err(format!("`camera_K` needs 9 numbers and `world_from_camera` 16, got {} and {}", k.len(), t.len()));
    }
    if k[1] != 0.0 || k[3] != 0.0 || k[6] != 0.0 || k[7] != 0.0 || k[8] != 1.0 {
        return Err("`camera_K`: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] (no skew)".into());
    }
    if t[12] != 0.0 || t[13] != 0.0 || t[14] != 0.0 || t[15] != 1.0 {
        return Err("`world_from_camera`: the last row must be [0, 0, 0, 1]".into());
    }
    let col = |j: usize| Vec3::new(t[j], t[4 + j], t[8 + j]);
    let cam = Pinhole {
        fx: k[0],
        fy: k[4],
        cx: k[2],
        cy: k[5],
        width: w,
        height: h,
        world_from_cv: Mat3::from_cols(col(0), col(1), col(2)),
        position: Vec3::new(t[3], t[7], t[11]),
    };
    cam.validate().map_err(|e| format!("`camera_K` / `world_from_camera`: {e}"))?;
    Ok(cam)
}

/// One clicked point: its pixel and where it is in the world (m).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Correspondence {
    /// Pixel (continuous, pixel centres at `i + 0.5`).
    pub uv: [f64; 2],
    /// World position (m), on the table.
    pub xyz: [f64; 3],
}

/// Reads points: one per line, `u v X Y [Z]` separated by spaces or commas (`Z` = 0 when
/// left out); `#` starts a comment.
pub fn parse_points(text: &str) -> Result<Vec<Correspondence>> {
    let mut out = vec![];
    for (i, line) in text.lines().enumerate() {
        let line = line.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let v: Vec<f64> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .map(|s| s.parse::<f64>().map_err(|_| anyhow::anyhow!("points line {}: `{s}` is not a number", i + 1)))
            .collect::<Result<_>>()?;
        let p = match v[..] {
            [u, vv, x, y] => Correspondence { uv: [u, vv], xyz: [x, y, 0.0] },
            [u, vv, x, y, z] => Correspondence { uv: [u, vv], xyz: [x, y, z] },
            _ => bail!("points line {}: expected `u v X Y [Z]`, got {} numbers", i + 1, v.len()),
        };
        if !p.uv.iter().chain(&p.xyz).all(|x| x.is_finite()) {
            bail!("points line {}: not finite", i + 1);
        }
        out.push(p);
    }
    Ok(out)
}

/// What the solver found.
#[derive(Debug, Clone)]
pub struct Solved {
    /// The calibration.
    pub calib: Calibration,
    /// Reprojection error of each point (px).
    pub residuals_px: Vec<f64>,
    /// Largest distance of a point from the fitted plane (m).
    pub off_plane_m: f64,
}

type V3 = [f64; 3];

fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot(a: V3, b: V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: V3, b: V3) -> V3 {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}
fn scale(a: V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}
fn norm(a: V3) -> f64 {
    dot(a, a).sqrt()
}
fn unit(a: V3) -> V3 {
    scale(a, 1.0 / norm(a))
}

/// Eigen-decomposition of a symmetric matrix (cyclic Jacobi): eigenvalues ascending with
/// their eigenvectors as columns of the returned row-major matrix.
fn sym_eigen(a: &[f64], n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut a = a.to_vec();
    let mut v = vec![0.0; n * n];
    for i in 0..n {
        v[i * n + i] = 1.0;
    }
    for _sweep in 0..100 {
        let off: f64 = (0..n)
            .flat_map(|i| (0..n).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i * n + j].powi(2))
            .sum();
        if off < 1e-30 {
            break;
        }
        for p in 0..n {
            for q in p + 1..n {
                let apq = a[p * n + q];
                if apq.abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q * n + q] - a[p * n + p]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for k in 0..n {
                    let (akp, akq) = (a[k * n + p], a[k * n + q]);
                    a[k * n + p] = c * akp - s * akq;
                    a[k * n + q] = s * akp + c * akq;
                }
                for k in 0..n {
                    let (apk, aqk) = (a[p * n + k], a[q * n + k]);
                    a[p * n + k] = c * apk - s * aqk;
                    a[q * n + k] = s * apk + c * aqk;
                }
                for k in 0..n {
                    let (vkp, vkq) = (v[k * n + p], v[k * n + q]);
                    v[k * n + p] = c * vkp - s * vkq;
                    v[k * n + q] = s * vkp + c * vkq;
                }
            }
        }
    }
    let mut idx: Vec<usize> = (0..n).collect();
    idx.sort_by(|&i, &j| a[i * n + i].total_cmp(&a[j * n + j]));
    let vals = idx.iter().map(|&i| a[i * n + i]).collect();
    let mut vecs = vec![0.0; n * n];
    for (c, &i) in idx.iter().enumerate() {
        for r in 0..n {
            vecs[r * n + c] = v[r * n + i];
        }
    }
    (vals, vecs)
}

/// Rodrigues: rotation vector → row-major rotation matrix.
fn rodrigues(w: V3) -> [f64; 9] {
    let th = norm(w);
    if th < 1e-12 {
        return [1.0, -w[2], w[1], w[2], 1.0, -w[0], -w[1], w[0], 1.0];
    }
    let k = scale(w, 1.0 / th);
    let (s, c) = th.sin_cos();
    let v = 1.0 - c;
    [
        c + k[0] * k[0] * v,
        k[0] * k[1] * v - k[2] * s,
        k[0] * k[2] * v + k[1] * s,
        k[1] * k[0] * v + k[2] * s,
        c + k[1] * k[1] * v,
        k[1] * k[2] * v - k[0] * s,
        k[2] * k[0] * v - k[1] * s,
        k[2] * k[1] * v + k[0] * s,
        c + k[2] * k[2] * v,
    ]
}

/// Rotation matrix (row-major, orthonormal) → rotation vector.
fn log_rotation(r: &[f64; 9]) -> V3 {
    let c = ((r[0] + r[4] + r[8] - 1.0) / 2.0).clamp(-1.0, 1.0);
    let th = c.acos();
    let w = [r[7] - r[5], r[2] - r[6], r[3] - r[1]];
    if th < 1e-9 {
        return scale(w, 0.5);
    }
    if (std::f64::consts::PI - th).abs() < 1e-6 {
        // θ ≈ π: the axis from the diagonal
        let k = [
            ((r[0] + 1.0) / 2.0).max(0.0).sqrt(),
            ((r[4] + 1.0) / 2.0).max(0.0).sqrt(),
            ((r[8] + 1.0) / 2.0).max(0.0).sqrt(),
        ];
        let k = [k[0], if r[1] < 0.0 { -k[1] } else { k[1] }, if r[2] < 0.0 { -k[2] } else { k[2] }];
        return scale(unit(k), th);
    }
    scale(w, th / (2.0 * th.sin()))
}

fn mat_vec(r: &[f64; 9], p: V3) -> V3 {
    [
        r[0] * p[0] + r[1] * p[1] + r[2] * p[2],
        r[3] * p[0] + r[4] * p[1] + r[5] * p[2],
        r[6] * p[0] + r[7] * p[1] + r[8] * p[2],
    ]
}

/// Pose of the camera: `x_cam = R · x_plane + t` with the focal length `f`.
#[derive(Debug, Clone, Copy)]
struct Pose {
    w: V3,
    t: V3,
    f: f64,
}

fn project(p: &Pose, c: (f64, f64), q: V3) -> Option<[f64; 2]> {
    let x = mat_vec(&rodrigues(p.w), q);
    let x = [x[0] + p.t[0], x[1] + p.t[1], x[2] + p.t[2]];
    (x[2] > 1e-6).then(|| [c.0 + p.f * x[0] / x[2], c.1 + p.f * x[1] / x[2]])
}

fn residuals(p: &Pose, c: (f64, f64), plane: &[V3], uv: &[[f64; 2]]) -> Vec<f64> {
    let mut r = Vec::with_capacity(2 * plane.len());
    for (q, m) in plane.iter().zip(uv) {
        match project(p, c, *q) {
            Some(pr) => r.extend([pr[0] - m[0], pr[1] - m[1]]),
            None => r.extend([1e4, 1e4]),
        }
    }
    r
}

/// Solves the small normal equations `A x = b` (Gaussian elimination with pivoting).
fn solve(mut a: Vec<f64>, mut b: Vec<f64>, n: usize) -> Option<Vec<f64>> {
    for col in 0..n {
        let piv = (col..n).max_by(|&i, &j| a[i * n + col].abs().total_cmp(&a[j * n + col].abs()))?;
        if a[piv * n + col].abs() < 1e-300 {
            return None;
        }
        for k in 0..n {
            a.swap(col * n + k, piv * n + k);
        }
        b.swap(col, piv);
        for r in col + 1..n {
            let f = a[r * n + col] / a[col * n + col];
            for k in col..n {
                a[r * n + k] -= f * a[col * n + k];
            }
            b[r] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r * n + k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r * n + r];
    }
    Some(x)
}

/// Levenberg–Marquardt on (w, t[, f]) with a forward-difference Jacobian.
fn refine(mut p: Pose, c: (f64, f64), plane: &[V3], uv: &[[f64; 2]], fit_f: bool) -> Pose {
    let n = if fit_f { 7 } else { 6 };
    let pack = |p: &Pose| {
        let mut v = vec![p.w[0], p.w[1], p.w[2], p.t[0], p.t[1], p.t[2]];
        if fit_f {
            v.push(p.f);
        }
        v
    };
    let unpack =
        |v: &[f64], f0: f64| Pose { w: [v[0], v[1], v[2]], t: [v[3], v[4], v[5]], f: if fit_f { v[6] } else { f0 } };
    let cost = |r: &[f64]| r.iter().map(|x| x * x).sum::<f64>();
    let mut lambda = 1e-3;
    let mut r = residuals(&p, c, plane, uv);
    for _ in 0..100 {
        let x = pack(&p);
        let m = r.len();
        let mut jac = vec![0.0; m * n];
        for k in 0..n {
            let mut xk = x.clone();
            let h = 1e-7 * x[k].abs().max(1e-3);
            xk[k] += h;
            let rk = residuals(&unpack(&xk, p.f), c, plane, uv);
            for i in 0..m {
                jac[i * n + k] = (rk[i] - r[i]) / h;
            }
        }
        let mut jtj = vec![0.0; n * n];
        let mut jtr = vec![0.0; n];
        for i in 0..m {
            for a in 0..n {
                jtr[a] -= jac[i * n + a] * r[i];
                for b in 0..n {
                    jtj[a * n + b] += jac[i * n + a] * jac[i * n + b];
                }
            }
        }
        let mut improved = false;
        for _ in 0..10 {
            let mut damped = jtj.clone();
            for a in 0..n {
                damped[a * n + a] *= 1.0 + lambda;
            }
            let Some(dx) = solve(damped, jtr.clone(), n) else { break };
            let xn: Vec<f64> = x.iter().zip(&dx).map(|(a, d)| a + d).collect();
            let pn = unpack(&xn, p.f);
            let rn = residuals(&pn, c, plane, uv);
            if cost(&rn) < cost(&r) {
                let gain = cost(&r) - cost(&rn);
                p = pn;
                r = rn;
                lambda = (lambda / 3.0).max(1e-12);
                improved = gain > 1e-12 * cost(&r).max(1e-12);
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    p
}

/// Calibrates a `width × height` camera from clicked points; `fx` fixes the focal length
/// (square pixels), otherwise it is estimated.
pub fn calibrate(points: &[Correspondence], width: usize, height: usize, fx: Option<f64>) -> Result<Solved> {
    if points.len() < 4 {
        bail!("calibration needs at least 4 points on the table, got {}", points.len());
    }
    if width == 0 || height == 0 {
        bail!("image size must be positive");
    }
    if let Some(f) = fx
        && !(f.is_finite() && f > 0.0)
    {
        bail!("--fx must be a positive number of pixels");
    }
    let n = points.len() as f64;
    // the table plane through the points
    let centre = points.iter().fold([0.0; 3], |a, p| [a[0] + p.xyz[0] / n, a[1] + p.xyz[1] / n, a[2] + p.xyz[2] / n]);
    let mut cov = [0.0; 9];
    for p in points {
        let d = sub(p.xyz, centre);
        for i in 0..3 {
            for j in 0..3 {
                cov[i * 3 + j] += d[i] * d[j];
            }
        }
    }
    let (vals, vecs) = sym_eigen(&cov, 3);
    if vals[1] < 1e-6 * n {
        bail!("the points lie on one line (or one spot): spread them over the table, at least 3 not in a row");
    }
    let mut normal = unit([vecs[0], vecs[3], vecs[6]]);
    if normal[2] < 0.0 {
        normal = scale(normal, -1.0);
    }
    let off_plane_m = points.iter().map(|p| dot(sub(p.xyz, centre), normal).abs()).fold(0.0, f64::max);
    if off_plane_m > 0.01 {
        bail!("the points are not on one plane: one lies {:.1} mm off it (table points only)", off_plane_m * 1e3);
    }
    // plane axes: e1 along the world x axis projected onto the plane
    let x = [1.0, 0.0, 0.0];
    let e1 = {
        let v = sub(x, scale(normal, dot(x, normal)));
        if norm(v) < 1e-6 { unit(cross([0.0, 1.0, 0.0], normal)) } else { unit(v) }
    };
    let e2 = cross(normal, e1);
    let plane: Vec<V3> = points
        .iter()
        .map(|p| {
            let d = sub(p.xyz, centre);
            [dot(d, e1), dot(d, e2), 0.0]
        })
        .collect();
    let uv: Vec<[f64; 2]> = points.iter().map(|p| p.uv).collect();
    let c = (width as f64 / 2.0, height as f64 / 2.0);
    // normalised DLT homography plane (a, b, 1) → image (u, v, 1)
    let s_plane = plane.iter().map(|q| (q[0] * q[0] + q[1] * q[1]).sqrt()).sum::<f64>() / n;
    let s_img = uv.iter().map(|m| ((m[0] - c.0).powi(2) + (m[1] - c.1).powi(2)).sqrt()).sum::<f64>() / n;
    let (sp, si) = (std::f64::consts::SQRT_2 / s_plane.max(1e-9), std::f64::consts::SQRT_2 / s_img.max(1e-9));
    let mut ata = vec![0.0; 81];
    for (q, m) in plane.iter().zip(&uv) {
        let (a, b) = (q[0] * sp, q[1] * sp);
        let (u, v) = ((m[0] - c.0) * si, (m[1] - c.1) * si);
        let rows = [[-a, -b, -1.0, 0.0, 0.0, 0.0, u * a, u * b, u], [0.0, 0.0, 0.0, -a, -b, -1.0, v * a, v * b, v]];
        for row in rows {
            for i in 0..9 {
                for j in 0..9 {
                    ata[i * 9 + j] += row[i] * row[j];
                }
            }
        }
    }
    let (_, hv) = sym_eigen(&ata, 9);
    let hn: Vec<f64> = (0..9).map(|i| hv[i * 9]).collect();
    // undo the normalisation: H = T_img⁻¹ · Hn · T_plane, in image coordinates centred on c
    let mut h = [0.0; 9];
    for r in 0..3 {
        for col in 0..3 {
            let tp = if col < 2 { sp } else { 1.0 };
            let ti = if r < 2 { 1.0 / si } else { 1.0 };
            h[r * 3 + col] = hn[r * 3 + col] * tp * ti;
        }
    }
    let (h1, h2, h3) = ([h[0], h[3], h[6]], [h[1], h[4], h[7]], [h[2], h[5], h[8]]);
    // focal length: r1 ⟂ r2 and |r1| = |r2| with r = K⁻¹ h (principal point at the centre)
    let f = match fx {
        Some(f) => f,
        None => {
            let cons = [
                (h1[0] * h2[0] + h1[1] * h2[1], h1[2] * h2[2]),
                (h1[0] * h1[0] + h1[1] * h1[1] - h2[0] * h2[0] - h2[1] * h2[1], h1[2] * h1[2] - h2[2] * h2[2]),
            ];
            // num / f² + den = 0 for each: least squares for 1/f²
            let (nn, nd) = cons.iter().fold((0.0, 0.0), |(a, b), (num, den)| (a + num * num, b + num * den));
            let inv_f2 = -nd / nn;
            let f = if inv_f2 > 0.0 { 1.0 / inv_f2.sqrt() } else { f64::NAN };
            if !f.is_finite() || f < 0.1 * width.min(height) as f64 || f > 50.0 * width.max(height) as f64 {
                bail!(
                    "the focal length cannot be told from these points (a camera looking straight down, or points \
                     too close together): pass --fx (pixels) or --fov-deg"
                );
            }
            f
        }
    };
    let kinv = |v: V3| [v[0] / f, v[1] / f, v[2]];
    let (r1, r2, t) = (kinv(h1), kinv(h2), kinv(h3));
    let mut lam = 2.0 / (norm(r1) + norm(r2));
    if t[2] * lam < 0.0 {
        lam = -lam; // the table in front of the camera
    }
    let (r1, r2, t) = (scale(r1, lam), scale(r2, lam), scale(t, lam));
    // nearest rotation to [r1 r2 r1×r2] (polar decomposition by Newton iterations)
    let r3 = cross(r1, r2);
    let mut rm = [r1[0], r2[0], r3[0], r1[1], r2[1], r3[1], r1[2], r2[2], r3[2]];
    for _ in 0..30 {
        // R ← (R + R⁻ᵀ) / 2 in f64
        let inv_t = inverse_transpose(&rm);
        let Some(it) = inv_t else { break };
        for i in 0..9 {
            rm[i] = 0.5 * (rm[i] + it[i]);
        }
    }
    let pose = Pose { w: log_rotation(&rm), t, f };
    let pose = refine(pose, c, &plane, &uv, fx.is_none());
    if !(pose.f.is_finite() && pose.f > 0.0) {
        bail!("the calibration did not converge: check that each pixel belongs to its point");
    }
    let res = residuals(&pose, c, &plane, &uv);
    let residuals_px: Vec<f64> = res.chunks(2).map(|r| (r[0] * r[0] + r[1] * r[1]).sqrt()).collect();
    let rms = (residuals_px.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
    // world_from_camera: x_world = centre + P · x_plane, x_plane = Rᵀ (x_cam − t)
    let r = rodrigues(pose.w);
    let p_cols = [e1, e2, normal];
    // world_from_cam rotation = P · Rᵀ; position = centre − P Rᵀ t
    let mut wr = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            wr[i * 3 + j] = (0..3).map(|k| p_cols[k][i] * r[j * 3 + k]).sum();
        }
    }
    let rt_t = [0, 1, 2].map(|k| (0..3).map(|j| r[j * 3 + k] * pose.t[j]).sum::<f64>());
    let pos = [0, 1, 2].map(|i| centre[i] - (0..3).map(|k| p_cols[k][i] * rt_t[k]).sum::<f64>());
    let calib = Calibration {
        format: FORMAT.into(),
        image_size: [width, height],
        camera_k: [[pose.f, 0.0, c.0], [0.0, pose.f, c.1], [0.0, 0.0, 1.0]],
        world_from_camera: [
            [wr[0], wr[1], wr[2], pos[0]],
            [wr[3], wr[4], wr[5], pos[1]],
            [wr[6], wr[7], wr[8], pos[2]],
            [0.0, 0.0, 0.0, 1.0],
        ],
        table_point: centre,
        table_normal: normal,
        rms_px: Some(rms),
        method: format!(
            "{} clicked points{}",
            points.len(),
            if fx.is_some() { ", fx given" } else { ", fx estimated" }
        ),
    };
    calib.pinhole().context("the solved camera")?;
    Ok(Solved { calib, residuals_px, off_plane_m })
}

fn inverse_transpose(m: &[f64; 9]) -> Option<[f64; 9]> {
    let det =
        m[0] * (m[4] * m[8] - m[5] * m[7]) - m[1] * (m[3] * m[8] - m[5] * m[6]) + m[2] * (m[3] * m[7] - m[4] * m[6]);
    if det.abs() < 1e-12 {
        return None;
    }
    // (M⁻¹)ᵀ = cofactor(M) / det
    let cof = [
        m[4] * m[8] - m[5] * m[7],
        -(m[3] * m[8] - m[5] * m[6]),
        m[3] * m[7] - m[4] * m[6],
        -(m[1] * m[8] - m[2] * m[7]),
        m[0] * m[8] - m[2] * m[6],
        -(m[0] * m[7] - m[1] * m[6]),
        m[1] * m[5] - m[2] * m[4],
        -(m[0] * m[5] - m[2] * m[3]),
        m[0] * m[4] - m[1] * m[3],
    ];
    Some(cof.map(|v| v / det))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 640×480 camera 0.8 m from the table, looking down at it at 45°.
    fn camera() -> Pinhole {
        let pos = Vec3::new(0.1, -0.2, 0.6);
        let target = Vec3::new(0.0, 0.4, 0.0);
        let z = (target - pos).normalize();
        let x = z.cross(Vec3::Z).normalize();
        let y = z.cross(x);
        Pinhole {
            fx: 520.0,
            fy: 520.0,
            cx: 320.0,
            cy: 240.0,
            width: 640,
            height: 480,
            world_from_cv: Mat3::from_cols(x, y, z),
            position: pos,
        }
    }

    fn clicks(cam: &Pinhole, pts: &[[f32; 2]], noise: f64) -> Vec<Correspondence> {
        let mut rng = 12345u64;
        let mut gauss = move || {
            // sum of uniforms ≈ normal, enough for a test
            (0..12)
                .map(|_| {
                    rng ^= rng << 13;
                    rng ^= rng >> 7;
                    rng ^= rng << 17;
                    (rng >> 11) as f64 / (1u64 << 53) as f64
                })
                .sum::<f64>()
                - 6.0
        };
        pts.iter()
            .map(|p| {
                let (uv, _) = cam.project(Vec3::new(p[0], p[1], 0.0)).unwrap();
                Correspondence {
                    uv: [f64::from(uv.x) + noise * gauss(), f64::from(uv.y) + noise * gauss()],
                    xyz: [f64::from(p[0]), f64::from(p[1]), 0.0],
                }
            })
            .collect()
    }

    const SPOTS: [[f32; 2]; 8] =
        [[-0.2, 0.25], [0.2, 0.25], [0.25, 0.55], [-0.25, 0.55], [0.0, 0.3], [0.05, 0.5], [-0.1, 0.4], [0.15, 0.4]];

    /// Where a pixel's ray meets the table.
    fn on_table(cam: &Pinhole, u: f32, v: f32) -> Vec3 {
        let a = cam.unproject(u, v, 1.0) - cam.position;
        cam.position + a * (-cam.position.z / a.z)
    }

    #[test]
    fn recovers_a_known_camera_from_noisy_clicks() {
        let truth = camera();
        let s = calibrate(&clicks(&truth, &SPOTS, 0.5), 640, 480, None).unwrap();
        let cam = s.calib.pinhole().unwrap();
        eprintln!("fx {} at {:?}, rms {:?}", cam.fx, cam.position, s.calib.rms_px);
        assert!((cam.fx - 520.0).abs() / 520.0 < 0.05, "fx {}", cam.fx);
        assert!((cam.position - truth.position).length() < 0.04, "camera at {:?}", cam.position);
        assert!(s.calib.rms_px.unwrap() < 1.0, "rms {:?}", s.calib.rms_px);
        // what LTM-planar needs: a pixel lands where it should on the table
        for (u, v) in [(320.0, 240.0), (100.0, 400.0), (560.0, 120.0)] {
            let err = (on_table(&cam, u, v) - on_table(&truth, u, v)).length();
            eprintln!("pixel ({u}, {v}) lands {:.1} mm off", err * 1e3);
            assert!(err < 0.006, "pixel ({u}, {v}) lands {:.1} mm off", err * 1e3);
        }
        let n = s.calib.table_normal;
        assert!((n[2] - 1.0).abs() < 1e-9);
    }

    #[test]
    fn exact_clicks_and_a_given_focal_length_are_exact() {
        let truth = camera();
        let s = calibrate(&clicks(&truth, &SPOTS[..4], 0.0), 640, 480, Some(520.0)).unwrap();
        let cam = s.calib.pinhole().unwrap();
        assert!((cam.position - truth.position).length() < 1e-3, "{:?}", cam.position);
        assert!((cam.world_from_cv.z_axis - truth.world_from_cv.z_axis).length() < 1e-3);
        assert!(s.calib.rms_px.unwrap() < 0.05);
    }

    #[test]
    fn file_round_trip_and_bad_inputs() {
        let truth = camera();
        let s = calibrate(&clicks(&truth, &SPOTS, 0.2), 640, 480, None).unwrap();
        let path = std::env::temp_dir().join(format!("ltm-calib-{}.json", std::process::id()));
        s.calib.save(&path).unwrap();
        let back = Calibration::load(&path).unwrap();
        let flat = |c: &Calibration| {
            c.world_from_camera.iter().flatten().chain(c.camera_k.iter().flatten()).copied().collect::<Vec<f64>>()
        };
        assert!(flat(&back).iter().zip(flat(&s.calib)).all(|(a, b)| (a - b).abs() < 1e-12));
        assert_eq!(
            (back.image_size, back.table_normal, &back.method),
            (s.calib.image_size, s.calib.table_normal, &s.calib.method)
        );
        std::fs::write(&path, r#"{"format":"other"}"#).unwrap();
        assert!(Calibration::load(&path).unwrap_err().to_string().contains("not a ltm-calib/1 file"));
        std::fs::remove_file(&path).ok();
        // a different aspect ratio is refused, a resized frame scales K
        assert!(s.calib.pinhole_for(320, 320).is_err());
        assert_eq!(s.calib.pinhole_for(320, 240).unwrap().fx * 2.0, s.calib.pinhole().unwrap().fx);

        let line = clicks(&truth, &[[0.0, 0.3], [0.1, 0.3], [0.2, 0.3], [0.3, 0.3]], 0.0);
        assert!(calibrate(&line, 640, 480, None).unwrap_err().to_string().contains("one line"));
        let mut off = clicks(&truth, &SPOTS, 0.0);
        off[2].xyz[2] = 0.05;
        assert!(calibrate(&off, 640, 480, None).unwrap_err().to_string().contains("not on one plane"));
        assert!(calibrate(&off[..3], 640, 480, None).unwrap_err().to_string().contains("at least 4"));
        let pts = parse_points("# u v X Y\n10 20 0.1 0.2\n30,40,0.3,0.4,0.0\n").unwrap();
        assert_eq!(pts[1].xyz, [0.3, 0.4, 0.0]);
        assert!(parse_points("1 2 3").unwrap_err().to_string().contains("line 1"));
        assert!(parse_points("1 2 x 4").unwrap_err().to_string().contains("`x`"));
    }
}
