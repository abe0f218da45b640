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
//! 5. bilinear upsampling from the finest searched level to full resolution.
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

use core::fmt;

use half::f16;

use crate::config::{self, ImageShape, MAX_SIDE};
use crate::error::{Error, Slot, check_len};
use crate::motion;

/// Largest patch side a configuration may ask for.
pub const MAX_PATCH: usize = 16;
/// Smallest patch side a configuration may ask for.
pub const MIN_PATCH: usize = 4;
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
}

impl FlowConfig {
    /// The default, for accuracy: patch search down to full resolution, refinement on every
    /// level. On `models/flow_compare.py` its end-point error is 0.72–0.74× OpenCV DIS
    /// "medium"'s on the synthetic scenes and 0.87–1.0× on the simulator's ground truth
    /// (0.84–0.93× on moving pixels), at 0.45–0.65× its single-thread speed.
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
    };

    /// [`FlowConfig::DEFAULT`] with the patch search stopping at half resolution (the full
    /// resolution field is the refined, doubled half-resolution one): about twice as fast. On
    /// `models/flow_compare.py`: 0.96–1.03× DIS "medium"'s error on the synthetic scenes,
    /// 1.05–1.22× on the simulator's (0.85–0.96× on moving pixels), at 1.0–1.5× its speed.
    pub const FAST: FlowConfig = FlowConfig { finest_level: 1, ..FlowConfig::DEFAULT };

    /// Patch search only (no refinement), down to half resolution: the cheapest setting. On
    /// `models/flow_compare.py`: 2.0–3.5× DIS "medium"'s speed at 1.16–1.38× its error
    /// (0.82–1.02× on the simulator's moving pixels).
    pub const ULTRAFAST: FlowConfig = FlowConfig { finest_level: 1, refine_outer: 0, ..FlowConfig::DEFAULT };

    fn validate(&self) -> Result<(), Error> {
        let ok = |c: bool, what| if c { Ok(()) } else { Err(Error::Config(what)) };
        ok((MIN_PATCH..=MAX_PATCH).contains(&self.patch), "flow patch must be in MIN_PATCH..=MAX_PATCH")?;
        ok((MIN_STRIDE..=self.patch).contains(&self.stride), "flow stride must be in MIN_STRIDE..=patch")?;
        ok((1..=256).contains(&self.iterations), "flow iterations must be in 1..=256")?;
        ok(self.finest_level < MAX_LEVELS, "flow finest_level must be below MAX_LEVELS")?;
        ok(self.coarsest_side >= 1, "flow coarsest_side must be at least 1")?;
        ok(self.refine_outer <= 16 && self.refine_sweeps <= 64, "flow refinement iterations out of range")?;
        ok((1e-3..=1e4).contains(&self.smoothness), "flow smoothness must be in 1e-3..=1e4")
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
    scratch: &'a mut [f32],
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
    pub fn new(shape: ImageShape, cfg: FlowConfig, scratch: &'a mut [f32]) -> Result<Self, Error> {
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
        Ok(())
    }
}

#[cfg(test)]
mod tests;
