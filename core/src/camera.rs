//! A calibrated pinhole camera: intrinsics, pose, projection and back-projection.
//!
//! Conventions (the simulator's, `host/sim/src/camera.rs`):
//! - camera axes are OpenCV's: x right, y down, z forward (the optical axis);
//! - pixel coordinates are continuous, `u` right and `v` down, with the centre of pixel
//!   `(col, row)` at `(col + 0.5, row + 0.5)`;
//! - depth is metric distance along the optical axis (not along the ray).

/// The `glam` types of this API, re-exported so that callers need no `glam` of their own.
pub use glam::{Mat3, Vec2, Vec3};

use crate::config::ImageShape;
use crate::error::Error;

/// Depth (m) below which a point counts as behind the camera.
const MIN_DEPTH: f32 = 1e-6;

/// A pinhole camera without distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    /// Focal length, x (pixels).
    pub fx: f32,
    /// Focal length, y (pixels).
    pub fy: f32,
    /// Principal point, x (pixels).
    pub cx: f32,
    /// Principal point, y (pixels).
    pub cy: f32,
    /// Image width (pixels).
    pub width: usize,
    /// Image height (pixels).
    pub height: usize,
    /// Rotation from OpenCV camera axes to the world frame (columns: camera x, y, z in world).
    pub world_from_cv: Mat3,
    /// Optical centre, world frame (m).
    pub position: Vec3,
}

impl Pinhole {
    /// A camera from MuJoCo's description: `pos` is the camera position and `rot` its
    /// world-from-camera matrix, row-major, whose columns are MuJoCo's camera x (right),
    /// y (up) and z (backwards) axes (`data.cam_xmat`). Checked by [`Pinhole::validate`].
    #[allow(clippy::too_many_arguments)]
    pub fn from_mujoco(
        width: usize,
        height: usize,
        fx: f32,
        fy: f32,
        cx: f32,
        cy: f32,
        pos: [f32; 3],
        rot: [f32; 9],
    ) -> Result<Self, Error> {
        let col = |j: usize| Vec3::new(rot[j], rot[3 + j], rot[6 + j]);
        let cam = Pinhole {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
            world_from_cv: Mat3::from_cols(col(0), -col(1), -col(2)),
            position: Vec3::from_array(pos),
        };
        cam.validate()?;
        Ok(cam)
    }

    /// Checks that every value is finite, the focal lengths positive, the image non-empty
    /// and `world_from_cv` a rotation (orthonormal within 1e-3, determinant +1).
    pub fn validate(&self) -> Result<(), Error> {
        let m = self.world_from_cv;
        let finite = [self.fx, self.fy, self.cx, self.cy].iter().all(|v| v.is_finite())
            && m.is_finite()
            && self.position.is_finite();
        if !finite {
            return Err(Error::Config("camera: intrinsics and pose must be finite"));
        }
        if !(self.fx > 0.0 && self.fy > 0.0) {
            return Err(Error::Config("camera: focal lengths must be positive"));
        }
        if self.width == 0 || self.height == 0 {
            return Err(Error::Config("camera: image width and height must be positive"));
        }
        let g = m.transpose() * m;
        let cols = [g.x_axis, g.y_axis, g.z_axis];
        let ortho = cols.iter().enumerate().all(|(j, c)| {
            (0..3).all(|i| {
                let want = if i == j { 1.0 } else { 0.0 };
                (c[i] - want).abs() <= 1e-3
            })
        });
        if !ortho || (m.determinant() - 1.0).abs() > 1e-3 {
            return Err(Error::Config("camera: rotation must be orthonormal and right-handed"));
        }
        Ok(())
    }

    /// The image shape.
    pub fn shape(&self) -> ImageShape {
        ImageShape { height: self.height, width: self.width }
    }

    /// A world point expressed in camera (OpenCV) axes.
    #[inline]
    pub fn to_cv(&self, world: Vec3) -> Vec3 {
        self.world_from_cv.transpose() * (world - self.position)
    }

    /// The world point seen at pixel coordinates `(u, v)` at `depth` along the optical axis.
    #[inline]
    pub fn unproject(&self, u: f32, v: f32, depth: f32) -> Vec3 {
        let cv = Vec3::new((u - self.cx) / self.fx * depth, (v - self.cy) / self.fy * depth, depth);
        self.position + self.world_from_cv * cv
    }

    /// Pixel coordinates and depth of a world point; `None` when it is not in front of the
    /// camera (depth ≤ 1 µm) or not finite.
    #[inline]
    pub fn project(&self, world: Vec3) -> Option<(Vec2, f32)> {
        let c = self.to_cv(world);
        if !c.is_finite() || c.z <= MIN_DEPTH {
            return None;
        }
        Some((Vec2::new(self.cx + self.fx * c.x / c.z, self.cy + self.fy * c.y / c.z), c.z))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn top_down() -> Pinhole {
        // MuJoCo identity orientation: looking down −z with camera y (up) = world +y
        Pinhole::from_mujoco(64, 48, 60.0, 60.0, 32.0, 24.0, [0.0, 0.4, 1.0], [1., 0., 0., 0., 1., 0., 0., 0., 1.])
            .unwrap()
    }

    #[test]
    fn roundtrip_and_axes() {
        let cam = top_down();
        let p = Vec3::new(0.1, 0.5, 0.2);
        let (uv, d) = cam.project(p).unwrap();
        assert!((d - 0.8).abs() < 1e-6);
        // world +x is image right, world +y is image up
        assert!(uv.x > 32.0 && uv.y < 24.0, "{uv}");
        assert!((cam.unproject(uv.x, uv.y, d) - p).length() < 1e-6);
        assert!((cam.project(cam.unproject(0.5, 0.5, 1.0)).unwrap().0 - Vec2::new(0.5, 0.5)).length() < 1e-4);
        assert_eq!(cam.project(Vec3::new(0.0, 0.4, 1.5)), None, "behind");
        assert_eq!(cam.project(Vec3::NAN), None);
    }

    #[test]
    fn bad_cameras_are_refused() {
        let id = [1., 0., 0., 0., 1., 0., 0., 0., 1.];
        let mk = |fx: f32, rot: [f32; 9]| Pinhole::from_mujoco(64, 64, fx, fx, 32.0, 32.0, [0.0; 3], rot);
        assert!(mk(60.0, id).is_ok());
        assert!(matches!(mk(0.0, id), Err(Error::Config(_))));
        assert!(matches!(mk(f32::NAN, id), Err(Error::Config(_))));
        assert!(matches!(mk(60.0, [1., 0., 0., 0., 1.01, 0., 0., 0., 1.]), Err(Error::Config(_))));
        assert!(matches!(mk(60.0, [1., 0., 0., 0., 1., 0., 0., 0., -1.]), Err(Error::Config(_))), "reflection");
        assert!(Pinhole::from_mujoco(0, 64, 60.0, 60.0, 32.0, 32.0, [0.0; 3], id).is_err());
    }
}
