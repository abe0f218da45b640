//! Camera geometry: intrinsics, extrinsics, projection and back-projection.
//!
//! Conventions (also in DATASET.md):
//! - **pixel coordinates** are continuous, `u` to the right and `v` downwards, with the centre
//!   of pixel `(col, row)` at `(col + 0.5, row + 0.5)`; the image is row 0 at the top;
//! - **depth** is metric distance along the optical axis (not along the ray);
//! - MuJoCo's camera frame has x right, y up and looks along −z; `rot` holds its axes as
//!   columns (world-from-camera), row-major. The OpenCV view (x right, y down, z forward) is
//!   `world_to_cv` below.

use serde::{Deserialize, Serialize};

/// One camera at one image size.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Image width (pixels).
    pub width: usize,
    /// Image height (pixels).
    pub height: usize,
    /// MuJoCo's vertical field of view (degrees).
    pub fovy_deg: f64,
    /// Focal length in pixels, x.
    pub fx: f64,
    /// Focal length in pixels, y.
    pub fy: f64,
    /// Principal point, x (pixels).
    pub cx: f64,
    /// Principal point, y (pixels).
    pub cy: f64,
    /// Camera position, world frame (m).
    pub pos: [f64; 3],
    /// World-from-camera rotation, row-major; columns are MuJoCo's camera x (right), y (up)
    /// and z (backwards) axes.
    pub rot: [f64; 9],
}

impl Camera {
    /// A pinhole camera with MuJoCo's symmetric frustum.
    pub fn new(width: usize, height: usize, fovy_deg: f64, pos: [f64; 3], rot: [f64; 9]) -> Self {
        let fy = 0.5 * height as f64 / (0.5 * fovy_deg.to_radians()).tan();
        Camera { width, height, fovy_deg, fx: fy, fy, cx: 0.5 * width as f64, cy: 0.5 * height as f64, pos, rot }
    }

    /// The 3×3 intrinsic matrix `K`, row-major (OpenCV convention).
    pub fn k(&self) -> [f64; 9] {
        [self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0]
    }

    /// The 4×4 world-to-camera transform in OpenCV axes (x right, y down, z forward),
    /// row-major: `p_cv = R · p_world + t`.
    pub fn world_to_cv(&self) -> [f64; 16] {
        let r = &self.rot;
        // rows of R_cv = (x_cam, -y_cam, -z_cam)ᵀ
        let rows = [[r[0], r[3], r[6]], [-r[1], -r[4], -r[7]], [-r[2], -r[5], -r[8]]];
        let t: [f64; 3] = core::array::from_fn(|i| -(0..3).map(|j| rows[i][j] * self.pos[j]).sum::<f64>());
        [
            rows[0][0], rows[0][1], rows[0][2], t[0], rows[1][0], rows[1][1], rows[1][2], t[1], rows[2][0], rows[2][1],
            rows[2][2], t[2], 0.0, 0.0, 0.0, 1.0,
        ]
    }

    /// Projects a world point: `(u, v, depth)`, depth > 0 in front of the camera.
    #[inline]
    pub fn project(&self, p: [f64; 3]) -> (f64, f64, f64) {
        let d = [p[0] - self.pos[0], p[1] - self.pos[1], p[2] - self.pos[2]];
        let r = &self.rot;
        let x = r[0] * d[0] + r[3] * d[1] + r[6] * d[2];
        let y = r[1] * d[0] + r[4] * d[1] + r[7] * d[2];
        let z = -(r[2] * d[0] + r[5] * d[1] + r[8] * d[2]);
        (self.cx + self.fx * x / z, self.cy - self.fy * y / z, z)
    }

    /// The world point at pixel coordinates `(u, v)` and depth `depth`.
    #[inline]
    pub fn unproject(&self, u: f64, v: f64, depth: f64) -> [f64; 3] {
        let x = (u - self.cx) / self.fx * depth;
        let y = -(v - self.cy) / self.fy * depth;
        let z = -depth;
        let r = &self.rot;
        [
            self.pos[0] + r[0] * x + r[1] * y + r[2] * z,
            self.pos[1] + r[3] * x + r[4] * y + r[5] * z,
            self.pos[2] + r[6] * x + r[7] * y + r[8] * z,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn project_unproject_roundtrip_and_cv_agrees() {
        // camera at (0, -1, 0.5) looking along +y (camera z = -y), up = +z
        let rot = [1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0];
        let cam = Camera::new(64, 64, 45.0, [0.0, -1.0, 0.5], rot);
        let p = [0.1, 0.3, 0.6];
        let (u, v, d) = cam.project(p);
        assert!((d - 1.3).abs() < 1e-12);
        assert!(u > 32.0 && v < 32.0, "right of centre and above it: {u} {v}");
        let q = cam.unproject(u, v, d);
        assert!(p.iter().zip(q).all(|(a, b)| (a - b).abs() < 1e-12));
        let m = cam.world_to_cv();
        let pc: [f64; 3] =
            core::array::from_fn(|i| m[4 * i] * p[0] + m[4 * i + 1] * p[1] + m[4 * i + 2] * p[2] + m[4 * i + 3]);
        assert!((pc[2] - d).abs() < 1e-12);
        assert!(
            (cam.fx * pc[0] / pc[2] + cam.cx - u).abs() < 1e-9 && (cam.fy * pc[1] / pc[2] + cam.cy - v).abs() < 1e-9
        );
    }
}
