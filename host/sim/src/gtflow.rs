//! Exact ground-truth pixel motion from simulator state (paper §3.2 computes it with an
//! optical-flow network on real video; in simulation it is known).
//!
//! For every pixel p of frame i: back-project it with its depth to the 3D point X it shows,
//! express X in the frame of the body it lies on (segmentation), move that body to its pose at
//! frame j, and project again: `y(i, j)[p] = π_j(T_j · T_i⁻¹ · X) − p`. The point is **visible**
//! at j when it lands inside the image, in front of the camera, and agrees with frame j's
//! depth there (so it is not hidden behind something else). Pixels of the background (no
//! geom) do not move (the cameras are fixed).
//!
//! The result is encoded exactly as [`ltm_core::motion`]: channels `[dx, dy]`, `[2, H, W]`,
//! `motion::encode(dx, W)`, `motion::encode(dy, H)`.

use anyhow::{Result, bail};
use ltm_core::motion;

use crate::camera::Camera;
use crate::render::Frame;

/// A body pose `[x, y, z, qw, qx, qy, qz]` (world frame; MuJoCo's quaternion order).
pub type Pose = [f64; 7];

/// Depth agreement for visibility: `|z_j − depth_j| ≤ DEPTH_TOL_ABS + DEPTH_TOL_REL · z_j`.
pub const DEPTH_TOL_ABS: f64 = 0.01;
/// See [`DEPTH_TOL_ABS`].
pub const DEPTH_TOL_REL: f64 = 0.01;

/// A dense motion field between two frames, in pixels.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// Width.
    pub width: usize,
    /// Height.
    pub height: usize,
    /// Displacement to the right (pixels), `H·W`.
    pub dx: Vec<f32>,
    /// Displacement downwards (pixels), `H·W`.
    pub dy: Vec<f32>,
    /// 1 where the point is visible in the target frame, 0 where it is occluded or leaves
    /// the image.
    pub visible: Vec<u8>,
}

impl Motion {
    /// Zero motion, everything visible.
    pub fn zero(width: usize, height: usize) -> Self {
        let n = width * height;
        Motion { width, height, dx: vec![0.0; n], dy: vec![0.0; n], visible: vec![1; n] }
    }

    /// The field in the model's encoding, `[2, H, W]` (`ltm_core::motion::encode`).
    pub fn encoded(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(2 * self.dx.len());
        out.extend(self.dx.iter().map(|&d| motion::encode(d, self.width)));
        out.extend(self.dy.iter().map(|&d| motion::encode(d, self.height)));
        out
    }
}

/// Rotation matrix (row-major) of a unit quaternion `(w, x, y, z)`.
pub fn quat_to_mat(q: [f64; 4]) -> [f64; 9] {
    let n = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt();
    let [w, x, y, z] = if n > 0.0 { [q[0] / n, q[1] / n, q[2] / n, q[3] / n] } else { [1.0, 0.0, 0.0, 0.0] };
    [
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    ]
}

/// Moves a world point rigidly with a body from pose `a` to pose `b`.
#[inline]
fn carry(p: [f64; 3], a: &[f64; 12], b: &[f64; 12]) -> [f64; 3] {
    // a, b: [R (row-major 9), t (3)]
    let d = [p[0] - a[9], p[1] - a[10], p[2] - a[11]];
    let l = [
        a[0] * d[0] + a[3] * d[1] + a[6] * d[2],
        a[1] * d[0] + a[4] * d[1] + a[7] * d[2],
        a[2] * d[0] + a[5] * d[1] + a[8] * d[2],
    ];
    [
        b[0] * l[0] + b[1] * l[1] + b[2] * l[2] + b[9],
        b[3] * l[0] + b[4] * l[1] + b[5] * l[2] + b[10],
        b[6] * l[0] + b[7] * l[1] + b[8] * l[2] + b[11],
    ]
}

fn rigid(p: &Pose) -> [f64; 12] {
    let r = quat_to_mat([p[3], p[4], p[5], p[6]]);
    [r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], p[0], p[1], p[2]]
}

/// Ground-truth motion y(i, j) from frame i (`cam_i`, `frame_i`, body poses `poses_i`) to
/// frame j. Both frames must have the same size; the pose lists cover every body of the model.
pub fn pixel_motion(
    cam_i: &Camera,
    frame_i: &Frame,
    poses_i: &[Pose],
    cam_j: &Camera,
    frame_j: &Frame,
    poses_j: &[Pose],
) -> Result<Motion> {
    let (w, h) = (frame_i.width, frame_i.height);
    let n = w * h;
    if (frame_j.width, frame_j.height) != (w, h)
        || (cam_i.width, cam_i.height) != (w, h)
        || (cam_j.width, cam_j.height) != (w, h)
    {
        bail!("frame/camera sizes differ");
    }
    for f in [frame_i, frame_j] {
        if f.depth.len() != n || f.seg.len() != n {
            bail!("a frame's depth/segmentation has the wrong length");
        }
    }
    if poses_i.len() != poses_j.len() {
        bail!("pose lists differ in length ({} vs {})", poses_i.len(), poses_j.len());
    }
    let (ri, rj): (Vec<_>, Vec<_>) = poses_i.iter().zip(poses_j).map(|(a, b)| (rigid(a), rigid(b))).unzip();
    let mut m = Motion::zero(w, h);
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let (u, v) = (col as f64 + 0.5, row as f64 + 0.5);
            let Ok(body) = usize::try_from(frame_i.seg[i]) else {
                // background: static; visible unless something now covers it
                m.visible[i] = u8::from(frame_j.seg[i] < 0);
                continue;
            };
            let (Some(a), Some(b)) = (ri.get(body), rj.get(body)) else {
                m.visible[i] = 0;
                continue;
            };
            let x = cam_i.unproject(u, v, f64::from(frame_i.depth[i]));
            let (u2, v2, z2) = cam_j.project(carry(x, a, b));
            m.dx[i] = (u2 - u) as f32;
            m.dy[i] = (v2 - v) as f32;
            let inside = z2 > 0.0 && u2 >= 0.0 && v2 >= 0.0 && u2 < w as f64 && v2 < h as f64;
            m.visible[i] = u8::from(
                inside && {
                    let j = v2 as usize * w + u2 as usize;
                    (f64::from(frame_j.depth[j]) - z2).abs() <= DEPTH_TOL_ABS + DEPTH_TOL_REL * z2
                },
            );
        }
    }
    Ok(m)
}

/// Frame j warped back to frame i by the motion y(i, j): pixel p takes frame j's colour at
/// `p + y(i, j)[p]` (bilinear). On visible pixels this reproduces frame i.
pub fn warp_back(rgb_j: &[u8], m: &Motion) -> Vec<u8> {
    let (w, h) = (m.width, m.height);
    let mut out = vec![0u8; 3 * w * h];
    let px = |x: usize, y: usize, c: usize| f32::from(rgb_j.get(3 * (y * w + x) + c).copied().unwrap_or(0));
    for row in 0..h {
        for col in 0..w {
            let i = row * w + col;
            let x = (col as f32 + m.dx[i]).clamp(0.0, (w - 1) as f32);
            let y = (row as f32 + m.dy[i]).clamp(0.0, (h - 1) as f32);
            let (x0, y0) = (x.floor() as usize, y.floor() as usize);
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (fx, fy) = (x - x0 as f32, y - y0 as f32);
            for c in 0..3 {
                let top = px(x0, y0, c) * (1.0 - fx) + px(x1, y0, c) * fx;
                let bot = px(x0, y1, c) * (1.0 - fx) + px(x1, y1, c) * fx;
                out[3 * i + c] = (top * (1.0 - fy) + bot * fy).round().clamp(0.0, 255.0) as u8;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_matrix_matches_rotation_about_z() {
        let a = 0.3f64;
        let m = quat_to_mat([(a / 2.0).cos(), 0.0, 0.0, (a / 2.0).sin()]);
        let want = [a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0];
        assert!(m.iter().zip(want).all(|(x, y)| (x - y).abs() < 1e-12));
    }

    #[test]
    fn a_translated_plane_moves_by_its_projection() {
        // top-down camera 1 m above a body at the origin; the body moves 0.1 m along +x
        let cam = Camera::new(16, 16, 60.0, [0.0, 0.0, 1.0], [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        let frame =
            |seg: i32| Frame { width: 16, height: 16, rgb: vec![0; 768], depth: vec![1.0; 256], seg: vec![seg; 256] };
        let p0 = [[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]];
        let p1 = [[0.1, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]];
        let m = pixel_motion(&cam, &frame(0), &p0, &cam, &frame(0), &p1).unwrap();
        let want = 0.1 * cam.fx as f32;
        assert!(m.dx.iter().all(|d| (d - want).abs() < 1e-4) && m.dy.iter().all(|d| d.abs() < 1e-4));
        // columns whose point leaves the image are not visible, the rest are
        assert_eq!(m.visible[0], 1);
        assert_eq!(m.visible[15], 0);
        let enc = m.encoded();
        assert_eq!(enc.len(), 512);
        assert!((motion::decode(enc[0], 16) - want).abs() < 1e-4 && enc[256] == 0.5);
        // background stays put
        let bg = pixel_motion(&cam, &frame(-1), &p0, &cam, &frame(-1), &p1).unwrap();
        assert!(bg.dx.iter().all(|d| *d == 0.0) && bg.visible.iter().all(|v| *v == 1));
        assert!(pixel_motion(&cam, &frame(0), &p0, &cam, &frame(0), &[]).is_err());
    }
}
