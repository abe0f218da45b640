//! Frame geometry: a camera image of any size to the model's square profile, and the
//! intrinsics that go with it, so a calibration made on the full frame holds for what the
//! model sees.
//!
//! The map is a centred crop to the largest square, then a resize to `side × side`: RGB by
//! area averaging (each output pixel the mean of the source pixels it covers, weighted by
//! overlap), depth and segmentation by the nearest source pixel (a mean of two depths or two
//! body ids is neither). Pixel centres sit at `i + 0.5`, as in [`ltm_core::camera::Pinhole`],
//! so a source point `u` lands at `(u − crop_x) · scale`.

use ltm_core::camera::Pinhole;

/// The crop and scale from a source frame to the profile.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geometry {
    /// Source width and height (pixels).
    pub src: (usize, usize),
    /// Top-left corner of the square crop in the source (pixels).
    pub crop: (usize, usize),
    /// Side of the square crop (pixels).
    pub crop_side: usize,
    /// Side of the output (the profile: 64 or 128).
    pub side: usize,
}

impl Geometry {
    /// The centred square crop of a `width × height` frame, resized to `side`.
    pub fn new(width: usize, height: usize, side: usize) -> Option<Self> {
        if width == 0 || height == 0 || side == 0 {
            return None;
        }
        let c = width.min(height);
        Some(Geometry { src: (width, height), crop: ((width - c) / 2, (height - c) / 2), crop_side: c, side })
    }

    /// Output pixels per source pixel.
    pub fn scale(&self) -> f32 {
        self.side as f32 / self.crop_side as f32
    }

    /// Whether the map is the identity (the frame already is the profile).
    pub fn is_identity(&self) -> bool {
        self.src == (self.side, self.side)
    }

    /// The camera as the model sees it: the principal point moved by the crop, focal lengths
    /// and principal point scaled, the size the profile's; the pose unchanged.
    pub fn camera(&self, full: &Pinhole) -> Pinhole {
        let s = self.scale();
        Pinhole {
            fx: full.fx * s,
            fy: full.fy * s,
            cx: (full.cx - self.crop.0 as f32) * s,
            cy: (full.cy - self.crop.1 as f32) * s,
            width: self.side,
            height: self.side,
            ..*full
        }
    }

    /// Resizes interleaved RGB (`src.0 · src.1 · 3` bytes) into `out` (`side² · 3`).
    pub fn rgb(&self, src: &[u8], out: &mut [u8]) {
        if self.is_identity() {
            out.copy_from_slice(src);
            return;
        }
        let (w, n) = (self.src.0, self.side);
        let step = self.crop_side as f64 / n as f64;
        for oy in 0..n {
            let (y0, y1) = (oy as f64 * step, (oy + 1) as f64 * step);
            for ox in 0..n {
                let (x0, x1) = (ox as f64 * step, (ox + 1) as f64 * step);
                let mut acc = [0f64; 3];
                let mut area = 0f64;
                for sy in y0.floor() as usize..(y1.ceil() as usize).min(self.crop_side) {
                    let wy = (y1.min(sy as f64 + 1.0) - y0.max(sy as f64)).max(0.0);
                    for sx in x0.floor() as usize..(x1.ceil() as usize).min(self.crop_side) {
                        let wx = (x1.min(sx as f64 + 1.0) - x0.max(sx as f64)).max(0.0);
                        let p = ((self.crop.1 + sy) * w + self.crop.0 + sx) * 3;
                        for (a, &v) in acc.iter_mut().zip(&src[p..p + 3]) {
                            *a += wx * wy * f64::from(v);
                        }
                        area += wx * wy;
                    }
                }
                let o = (oy * n + ox) * 3;
                for (dst, a) in out[o..o + 3].iter_mut().zip(acc) {
                    *dst = (a / area.max(1e-12)).round().clamp(0.0, 255.0) as u8;
                }
            }
        }
    }

    /// Resizes a one-channel image (`src.0 · src.1` values) into `out` (`side²`) by the
    /// nearest source pixel.
    pub fn nearest<T: Copy>(&self, src: &[T], out: &mut [T]) {
        if self.is_identity() {
            out.copy_from_slice(src);
            return;
        }
        let (w, n) = (self.src.0, self.side);
        let step = self.crop_side as f64 / n as f64;
        let at = |o: usize| (((o as f64 + 0.5) * step) as usize).min(self.crop_side - 1);
        for oy in 0..n {
            let row = (self.crop.1 + at(oy)) * w + self.crop.0;
            for ox in 0..n {
                out[oy * n + ox] = src[row + at(ox)];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ltm_core::camera::{Mat3, Vec3};

    fn cam(w: usize, h: usize) -> Pinhole {
        Pinhole {
            fx: 500.0,
            fy: 480.0,
            cx: w as f32 / 2.0 + 3.0,
            cy: h as f32 / 2.0 - 2.0,
            width: w,
            height: h,
            world_from_cv: Mat3::IDENTITY,
            position: Vec3::ZERO,
        }
    }

    #[test]
    fn a_world_point_lands_where_the_resized_camera_projects_it() {
        let g = Geometry::new(640, 480, 64).unwrap();
        assert_eq!((g.crop, g.crop_side), ((80, 0), 480));
        let (full, small) = (cam(640, 480), g.camera(&cam(640, 480)));
        for p in [Vec3::new(0.1, -0.05, 1.0), Vec3::new(-0.2, 0.15, 2.0)] {
            let (uv, _) = full.project(p).unwrap();
            let (uv2, _) = small.project(p).unwrap();
            assert!((uv2.x - (uv.x - 80.0) * g.scale()).abs() < 1e-3 && (uv2.y - uv.y * g.scale()).abs() < 1e-3);
        }
    }

    #[test]
    fn area_resize_keeps_flat_colours_and_nearest_keeps_ids() {
        let g = Geometry::new(300, 200, 64).unwrap();
        let mut src = vec![0u8; 300 * 200 * 3];
        for px in src.chunks_exact_mut(3) {
            px.copy_from_slice(&[10, 200, 77]);
        }
        let mut out = vec![0u8; 64 * 64 * 3];
        g.rgb(&src, &mut out);
        assert!(out.chunks_exact(3).all(|p| p == [10, 200, 77]));
        // ids: left half of the crop 1, right half 2
        let ids: Vec<i32> = (0..300 * 200).map(|i| if (i % 300) < 150 { 1 } else { 2 }).collect();
        let mut o = vec![0i32; 64 * 64];
        g.nearest(&ids, &mut o);
        assert!(o.iter().all(|&v| v == 1 || v == 2));
        assert_eq!(o[0], 1);
        assert_eq!(o[63], 2);
        // identity
        let g = Geometry::new(64, 64, 64).unwrap();
        assert!(g.is_identity());
        let c = cam(64, 64);
        assert_eq!(g.camera(&c), c);
    }
}
