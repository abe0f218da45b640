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

    /// Resizes interleaved RGB (`src.0 · src.1 · 3` bytes) into `out` (`side² · 3`): each
    /// output pixel the mean of the crop's pixels under it, weighted by overlap. Separable:
    /// every source row of the crop is reduced horizontally once per output row it touches,
    /// then weighted into that row.
    pub fn rgb(&self, src: &[u8], out: &mut [u8]) {
        if self.is_identity() {
            out.copy_from_slice(src);
            return;
        }
        let (w, n) = (self.src.0, self.side);
        let taps = area_taps(self.crop_side, n);
        let mut acc = vec![0f32; n * 3];
        let mut row = vec![0f32; n * 3];
        for (oy, (y0, wy)) in taps.iter().enumerate() {
            acc.fill(0.0);
            for (k, &wk) in wy.iter().enumerate() {
                let base = ((self.crop.1 + y0 + k) * w + self.crop.0) * 3;
                let line = &src[base..base + self.crop_side * 3];
                for ((x0, wx), r) in taps.iter().zip(row.chunks_exact_mut(3)) {
                    let mut a = [0f32; 3];
                    for (px, &wv) in line[x0 * 3..(x0 + wx.len()) * 3].chunks_exact(3).zip(wx) {
                        a[0] += wv * f32::from(px[0]);
                        a[1] += wv * f32::from(px[1]);
                        a[2] += wv * f32::from(px[2]);
                    }
                    r.copy_from_slice(&a);
                }
                for (a, r) in acc.iter_mut().zip(&row) {
                    *a += wk * r;
                }
            }
            for (dst, a) in out[oy * n * 3..(oy + 1) * n * 3].iter_mut().zip(&acc) {
                *dst = a.round().clamp(0.0, 255.0) as u8;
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

/// Area-resize taps from `len` source pixels to `n`: for each output pixel its first source
/// pixel and the normalised overlap weights of the pixels from there on.
pub(crate) fn area_taps(len: usize, n: usize) -> Vec<(usize, Vec<f32>)> {
    let step = len as f64 / n as f64;
    (0..n)
        .map(|o| {
            let (a, b) = (o as f64 * step, (o + 1) as f64 * step);
            let first = a.floor() as usize;
            let last = (b.ceil() as usize).min(len);
            let w: Vec<f64> = (first..last).map(|s| (b.min(s as f64 + 1.0) - a.max(s as f64)).max(0.0)).collect();
            let total: f64 = w.iter().sum();
            (first, w.iter().map(|v| (v / total.max(1e-12)) as f32).collect())
        })
        .collect()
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
    fn area_resize_is_the_mean_under_each_output_pixel() {
        // 6×6 → 4×4 (1.5 source pixels per output): output (0, 0) covers source x, y ∈ [0, 1.5)
        let g = Geometry::new(6, 6, 4).unwrap();
        let src: Vec<u8> = (0..36).flat_map(|i| [(i * 7) as u8, 0, 255]).collect();
        let mut out = vec![0u8; 4 * 4 * 3];
        g.rgb(&src, &mut out);
        let v = |x: usize, y: usize| f64::from(src[(y * 6 + x) * 3]);
        let want = (v(0, 0) + 0.5 * v(1, 0) + 0.5 * v(0, 1) + 0.25 * v(1, 1)) / 2.25;
        assert_eq!(f64::from(out[0]), want.round());
        assert!(out.chunks_exact(3).all(|p| p[1] == 0 && p[2] == 255));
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
