//! Dense optical flow between two camera frames, computed on the robot.
//!
//! System 2 is conditioned on the previous pixel motion y(i, i−k) (paper eq. 1), measured from
//! the current frame x_i and the frame x_{i−k}; the paper extracts training motion with RAFT on a
//! GPU. This module gives the core its own estimator for an edge CPU: **Dense Inverse Search**
//! (Kroeger, Timofte, Dai, Van Gool, "Fast Optical Flow using Dense Inverse Search", ECCV 2016):
//!
//! 1. both frames → luma → 2×2 box pyramid;
//! 2. coarse to fine, on each level: a grid of reference patches, each aligned to the target by
//!    inverse-compositional Gauss–Newton on a translation (mean-normalised SSD), started from
//!    the coarser level's field, a better-fitting neighbour (spatial propagation) or, where it
//!    fits clearly better, zero motion;
//! 3. densification: per-pixel residual-weighted average of the covering patches' flows;
//! 4. optional variational refinement of the dense field;
//! 5. bilinear upsampling from the finest searched level to full resolution;
//! 6. optional still-pixel test at full resolution: where zero motion explains
//!    the frames over a small window as well as the field does, the pixel gets zero motion,
//!    which removes the halo of motion that patches and smoothing spread from moving parts
//!    onto a fixed camera's static background. Patches whose frames are (almost) identical
//!    in place skip the search altogether.
//!
//! **Reference frame.** A field is indexed by the pixels of the frame passed as `reference`:
//! for each pixel p of `reference`, `p + (dx, dy)` is where the point it shows is in `target`
//! (the [`crate::motion`] convention y(reference, target)). The controller's previous motion
//! y(i, i−k) is therefore `estimate(x_i, x_{i−k})`, also spelled [`DenseFlow::previous_motion`].
//!
//! Memory: one `&mut [f32]` of [`scratch_len`] elements is handed in once; nothing allocates,
//! results are bit-identical for identical inputs, and no input (textureless, saturated, any
//! size in `1..=MAX_SIDE`) produces NaN or a panic.

mod dis;
mod image;
mod refine;
mod still;

use core::fmt;

use half::f16;

use crate::config::{self, ImageShape, MAX_SIDE};
use crate::error::{Error, Slot, check_len};
use crate::motion;
use crate::storage::Storage;

/// Largest patch side a configuration may ask for.
pub const MAX_PATCH: usize = 16;
/// Smallest patch side a configuration may ask for.
pub const MIN_PATCH: usize = 4;
/// Largest window side of the still-pixel test.
pub const MAX_STILL_WINDOW: usize = 15;
/// Smallest patch grid stride (it bounds the patch table in the scratch buffer).
pub const MIN_STRIDE: usize = 2;

/// Pyramid levels of a `side`-pixel axis, halving (rounding up) down to one pixel.
const fn levels_of(side: usize) -> usize {
    let (mut n, mut l) = (side, 1);
    while n > 1 {
        n = image::half(n);
        l += 1;
    }
    l
}

/// Most pyramid levels any shape up to [`MAX_SIDE`] has.
pub const MAX_LEVELS: usize = levels_of(MAX_SIDE);

const fn levels(shape: ImageShape) -> usize {
    let (a, b) = (levels_of(shape.height), levels_of(shape.width));
    if a > b { a } else { b }
}

/// Pixels of all pyramid levels of `shape` together.
const fn pyramid_len(shape: ImageShape) -> usize {
    let (mut w, mut h, mut total, mut l) = (shape.width, shape.height, 0, 0);
    while l < levels(shape) {
        total += w * h;
        w = image::half(w);
        h = image::half(h);
        l += 1;
    }
    total
}

/// Most patches one level of `shape` can hold (stride ≥ [`MIN_STRIDE`], patch ≥ [`MIN_PATCH`]).
const fn max_patches(shape: ImageShape) -> usize {
    (shape.width / MIN_STRIDE + 2) * (shape.height / MIN_STRIDE + 2)
}

/// Working planes shared by the patch search (three full-size planes) and the refinement.
const fn work_len(shape: ImageShape) -> usize {
    let r = refine::scratch_len(shape.width, shape.height);
    if r > 3 * shape.pixels() { r } else { 3 * shape.pixels() }
}

/// `f32` elements of the scratch buffer a [`DenseFlow`] for `shape` needs: two image pyramids,
/// a flow pyramid (two channels), about eight full-size working planes and the patch table.
/// For 128×128 that is about 14 floats (56 bytes) per pixel.
pub const fn scratch_len(shape: ImageShape) -> usize {
    4 * pyramid_len(shape) + work_len(shape) + 2 * max_patches(shape)
}

/// Estimator settings. Every field is checked by [`DenseFlow::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FlowConfig {
    /// Patch side, pixels (`MIN_PATCH..=MAX_PATCH`; clipped to a level's size).
    pub patch: usize,
    /// Patch grid step, pixels (`MIN_STRIDE..=patch`): overlap is `patch − stride`.
    pub stride: usize,
    /// Most Gauss–Newton iterations per patch (`1..=256`); a patch stops early once a step is
    /// below 0.01 px.
    pub iterations: usize,
    /// Finest pyramid level searched (0 = full resolution); the field is upsampled from there.
    pub finest_level: usize,
    /// The search starts at the deepest level whose both sides are at least this (`≥ 1`), so
    /// the largest recoverable motion is about a patch side at that level.
    pub coarsest_side: usize,
    /// Variational refinement re-linearisations per level (0 = off, `..=16`).
    pub refine_outer: usize,
    /// Red-black SOR sweeps per re-linearisation (`..=64`).
    pub refine_sweeps: usize,
    /// Smoothness weight α of the refinement (`1e-3..=1e4`; the data term is in grey levels).
    pub smoothness: f32,
    /// Also refine on the levels below `finest_level`, down to full resolution (each the
    /// doubled field of the level above); otherwise the finest searched field is upsampled.
    pub refine_below: bool,
    /// Coarsest level that is refined: coarser levels only get the patch search.
    pub refine_max_level: usize,
    /// Also offer every patch zero motion as a start, taken when it fits clearly better than
    /// the propagated ones (by 1 grey level² per pixel of mean-normalised SSD): static regions
    /// then drop motion smeared into them from a coarser level or a moving neighbour, while
    /// textureless ones, where zero fits no better, keep the propagated field.
    pub zero_start: bool,
    /// Side of the window of the full-resolution still-pixel test (odd, `..=MAX_STILL_WINDOW`;
    /// 0 = off): a pixel where zero motion explains the two frames over the window about as
    /// well as the estimated field does gets zero motion (ties go to zero).
    pub still_window: usize,
    /// A patch whose frames differ, in place, by at most this mean square (grey levels²) is
    /// still: zero motion without a search (negative = off; `..=1e4`).
    pub still_ssd: f32,
}

impl FlowConfig {
    /// The default, for accuracy and with no assumption about the scene: patch search down to
    /// full resolution, refinement on every level. On `models/flow_compare.py --sim` (64 and
    /// 128 px, both directions) its end-point error is 0.87–1.0× OpenCV DIS "medium"'s
    /// (0.84–0.93× on moving pixels), at 0.4–0.75× its single-thread speed. With
    /// `still_window: 3` its error on the simulator drops to 0.5–0.6× DIS's.
    pub const DEFAULT: FlowConfig = FlowConfig {
        patch: 8,
        stride: 4,
        iterations: 6,
        finest_level: 0,
        coarsest_side: 16,
        refine_outer: 1,
        refine_sweeps: 5,
        smoothness: 2.0,
        refine_below: true,
        refine_max_level: MAX_LEVELS,
        zero_start: true,
        still_window: 0,
        still_ssd: -1.0,
    };

    /// The controller's setting (the hosts' and the firmware's previous-motion estimator), for a
    /// fixed camera: patch search from an 8-pixel coarsest level down to half resolution, no
    /// refinement, the full-resolution field bilinear from there and then the still-pixel test
    /// (3×3 window), still patches skipped. On `models/flow_compare.py --sim` (held-out seeds,
    /// single thread, same run): 0.51–0.58× DIS "medium"'s end-point error at 64 px and
    /// 0.58–0.67× at 128 px (moving pixels: 0.86–0.96× and 0.92–1.02×), at 3.3–3.8× its speed
    /// at 64 px and 4.9–5.7× at 128 px (static background lets still patches skip the search;
    /// on a frame that moves everywhere, as in the criterion bench, about half that).
    pub const FAST: FlowConfig = FlowConfig {
        finest_level: 1,
        coarsest_side: 8,
        refine_outer: 0,
        still_window: 3,
        still_ssd: 1.0,
        ..FlowConfig::DEFAULT
    };

    /// [`FlowConfig::FAST`] with at most 3 Gauss–Newton iterations per patch: the cheapest
    /// setting: the same error on the simulator's static pixels, 1–2 % more on moving ones, for
    /// about 10 % fewer instructions.
    pub const ULTRAFAST: FlowConfig = FlowConfig { iterations: 3, ..FlowConfig::FAST };

    fn validate(&self) -> Result<(), Error> {
        let ok = |c: bool, what| if c { Ok(()) } else { Err(Error::Config(what)) };
        ok((MIN_PATCH..=MAX_PATCH).contains(&self.patch), "flow patch must be in MIN_PATCH..=MAX_PATCH")?;
        ok((MIN_STRIDE..=self.patch).contains(&self.stride), "flow stride must be in MIN_STRIDE..=patch")?;
        ok((1..=256).contains(&self.iterations), "flow iterations must be in 1..=256")?;
        ok(self.finest_level < MAX_LEVELS, "flow finest_level must be below MAX_LEVELS")?;
        ok(self.coarsest_side >= 1, "flow coarsest_side must be at least 1")?;
        ok(self.refine_outer <= 16 && self.refine_sweeps <= 64, "flow refinement iterations out of range")?;
        ok((1e-3..=1e4).contains(&self.smoothness), "flow smoothness must be in 1e-3..=1e4")?;
        let sw = self.still_window;
        ok(
            sw == 0 || (sw % 2 == 1 && sw <= MAX_STILL_WINDOW),
            "flow still_window must be 0 or odd, ..=MAX_STILL_WINDOW",
        )?;
        // NaN fails the comparison; −∞ is "off" like any negative value.
        ok(self.still_ssd <= 1e4, "flow still_ssd must be at most 1e4 (negative = off)")
    }
}

impl Default for FlowConfig {
    fn default() -> Self {
        FlowConfig::DEFAULT
    }
}

/// A dense optical-flow estimator bound to one image shape, one configuration and one
/// caller-provided scratch buffer.
pub struct DenseFlow<'a> {
    shape: ImageShape,
    cfg: FlowConfig,
    /// `(width, height)` per pyramid level.
    dims: [(usize, usize); MAX_LEVELS],
    /// Offset of each level in a pyramid-layout plane.
    offs: [usize; MAX_LEVELS],
    finest: usize,
    coarsest: usize,
    scratch: Storage<'a, f32>,
}

impl fmt::Debug for DenseFlow<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("DenseFlow")
            .field("shape", &self.shape)
            .field("cfg", &self.cfg)
            .field("levels", &(self.finest..=self.coarsest))
            .finish_non_exhaustive()
    }
}

impl<'a> DenseFlow<'a> {
    /// Checks the shape (sides in `1..=MAX_SIDE`), the configuration and the scratch length
    /// ([`scratch_len`]`(shape)`, else [`Error::Length`] for [`Slot::FlowScratch`]).
    /// `scratch` is a slice (firmware) or a `Vec` (host).
    pub fn new(shape: ImageShape, cfg: FlowConfig, scratch: impl Into<Storage<'a, f32>>) -> Result<Self, Error> {
        let scratch = scratch.into();
        if shape.height == 0 || shape.width == 0 || shape.height > MAX_SIDE || shape.width > MAX_SIDE {
            return Err(Error::Config("image side must be in 1..=MAX_SIDE"));
        }
        cfg.validate()?;
        check_len(Slot::FlowScratch, scratch_len(shape), scratch.len())?;
        let nl = levels(shape);
        let (mut dims, mut offs) = ([(0, 0); MAX_LEVELS], [0; MAX_LEVELS]);
        let (mut w, mut h, mut off) = (shape.width, shape.height, 0);
        for l in 0..nl {
            dims[l] = (w, h);
            offs[l] = off;
            off += w * h;
            w = image::half(w);
            h = image::half(h);
        }
        let finest = cfg.finest_level.min(nl - 1);
        let mut coarsest = finest;
        while coarsest + 1 < nl && dims[coarsest + 1].0.min(dims[coarsest + 1].1) >= cfg.coarsest_side {
            coarsest += 1;
        }
        Ok(DenseFlow { shape, cfg, dims, offs, finest, coarsest, scratch })
    }

    /// The image shape of every frame and field.
    pub fn shape(&self) -> ImageShape {
        self.shape
    }

    /// The configuration.
    pub fn config(&self) -> &FlowConfig {
        &self.cfg
    }

    /// Encoded motion y(reference, target) (`[2, H, W]`, [`motion::encode`]) between two
    /// interleaved `H×W×3` frames: for each pixel of `reference`, where it is in `target`.
    /// Displacements beyond `±MOTION_RANGE · side` saturate.
    pub fn estimate(&mut self, reference: &[u8], target: &[u8], out: &mut [f16]) -> Result<(), Error> {
        check_len(Slot::Flow, config::flow_len(self.shape), out.len())?;
        self.run(reference, target)?;
        let n = self.shape.pixels();
        let (ou, ov) = out.split_at_mut(n);
        let (fu, fv) = self.level0();
        for (o, &d) in ou.iter_mut().zip(fu) {
            *o = f16::from_f32(motion::encode(d, self.shape.width));
        }
        for (o, &d) in ov.iter_mut().zip(fv) {
            *o = f16::from_f32(motion::encode(d, self.shape.height));
        }
        Ok(())
    }

    /// The previous motion y(i, i−k) System 2 is conditioned on: [`DenseFlow::estimate`] with
    /// the current frame x_i as reference and the past frame x_{i−k} as target.
    pub fn previous_motion(&mut self, current: &[u8], past: &[u8], out: &mut [f16]) -> Result<(), Error> {
        self.estimate(current, past, out)
    }

    /// As [`DenseFlow::estimate`], but writes unclamped displacements in pixels (`[2, H, W]`
    /// f32: dx plane, then dy plane).
    pub fn estimate_px(&mut self, reference: &[u8], target: &[u8], out: &mut [f32]) -> Result<(), Error> {
        check_len(Slot::Flow, config::flow_len(self.shape), out.len())?;
        self.run(reference, target)?;
        let n = self.shape.pixels();
        let (fu, fv) = self.level0();
        out[..n].copy_from_slice(fu);
        out[n..].copy_from_slice(fv);
        Ok(())
    }

    /// The full-resolution field left by [`DenseFlow::run`].
    fn level0(&self) -> (&[f32], &[f32]) {
        let (p, n) = (pyramid_len(self.shape), self.shape.pixels());
        let flow = &self.scratch[2 * p..];
        (&flow[..n], &flow[p..p + n])
    }

    fn run(&mut self, reference: &[u8], target: &[u8]) -> Result<(), Error> {
        let n = self.shape.pixels();
        check_len(Slot::Frame, config::frame_len(self.shape), reference.len())?;
        check_len(Slot::Frame, config::frame_len(self.shape), target.len())?;
        let p = pyramid_len(self.shape);
        let (rp, rest) = self.scratch.split_at_mut(p);
        let (tp, rest) = rest.split_at_mut(p);
        let (fu, rest) = rest.split_at_mut(p);
        let (fv, rest) = rest.split_at_mut(p);
        let (work, patches) = rest.split_at_mut(work_len(self.shape));
        let (dims, offs) = (&self.dims, &self.offs);
        let nl = levels(self.shape);

        image::luma(reference, &mut rp[..n]);
        image::luma(target, &mut tp[..n]);
        for l in 0..self.coarsest {
            let (w, h) = dims[l];
            for pyr in [&mut *rp, &mut *tp] {
                let (src, dst) = pyr.split_at_mut(offs[l + 1]);
                image::downsample(&src[offs[l]..], w, h, dst);
            }
        }

        let cfg = &self.cfg;
        // Levels below `finest` are visited only to refine them.
        let last = if cfg.refine_outer > 0 && cfg.refine_below { 0 } else { self.finest };
        for l in (last..=self.coarsest).rev() {
            let (w, h) = dims[l];
            let m = w * h;
            let lv = dis::Level { rf: &rp[offs[l]..][..m], tg: &tp[offs[l]..][..m], w, h };
            let split = if l + 1 < nl { offs[l + 1] } else { p };
            let (fu_fine, fu_coarse) = fu.split_at_mut(split);
            let (fv_fine, fv_coarse) = fv.split_at_mut(split);
            let (u, v) = (&mut fu_fine[offs[l]..][..m], &mut fv_fine[offs[l]..][..m]);
            if l >= self.finest {
                let (a, rest) = work.split_at_mut(n);
                let (b, c) = rest.split_at_mut(n);
                image::gradients(lv.rf, w, h, a, b);
                let s = dis::Search {
                    iterations: cfg.iterations,
                    zero_start: cfg.zero_start,
                    still_ssd: cfg.still_ssd,
                    gx: dis::Grid::new(w, cfg.patch, cfg.stride),
                    gy: dis::Grid::new(h, cfg.patch, cfg.stride),
                };
                if l == self.coarsest {
                    dis::search(&lv, (a, b), &s, |_, _| (0.0, 0.0), patches);
                } else {
                    let (cw, ch) = dims[l + 1];
                    let (cu, cv) = (&fu_coarse[..cw * ch], &fv_coarse[..cw * ch]);
                    dis::search(&lv, (a, b), &s, |x, y| dis::from_coarse(cu, cv, cw, ch, x, y), patches);
                }
                dis::densify(&lv, &s, patches, u, v, c);
            } else {
                let (cw, ch) = dims[l + 1];
                let (cu, cv) = (&fu_coarse[..cw * ch], &fv_coarse[..cw * ch]);
                image::upsample_flow(cu, cv, cw, ch, u, v, w, h);
            }
            if cfg.refine_outer > 0 && l <= cfg.refine_max_level {
                let prm = refine::Params { outer: cfg.refine_outer, sweeps: cfg.refine_sweeps, alpha: cfg.smoothness };
                refine::refine(lv.rf, lv.tg, w, h, u, v, work, prm);
            }
        }

        // Without refinement, the finest searched field is doubled level by level to full
        // resolution through the (otherwise unused) finer levels of the flow pyramid.
        for l in (0..last).rev() {
            let ((w, h), (cw, ch)) = (dims[l], dims[l + 1]);
            let (fu_fine, fu_coarse) = fu.split_at_mut(offs[l + 1]);
            let (fv_fine, fv_coarse) = fv.split_at_mut(offs[l + 1]);
            let (u, v) = (&mut fu_fine[offs[l]..][..w * h], &mut fv_fine[offs[l]..][..w * h]);
            image::upsample_flow(&fu_coarse[..cw * ch], &fv_coarse[..cw * ch], cw, ch, u, v, w, h);
        }
        if cfg.still_window > 0 {
            let (w, h) = dims[0];
            still::zero_still(&rp[..n], &tp[..n], w, h, &mut fu[..n], &mut fv[..n], cfg.still_window / 2, work);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
