//! One pyramid level of Dense Inverse Search (Kroeger et al., ECCV 2016): a grid of patches of
//! the reference image, each aligned to the target by inverse-compositional Gauss–Newton on a
//! translation (the Hessian depends only on the reference patch, so it is built once), then
//! densified into a per-pixel field by residual-weighted averaging (paper eq. 3).

use super::MAX_PATCH;
use super::image::{sample, warp_block};

const PATCH_PX: usize = MAX_PATCH * MAX_PATCH;
/// A patch's bilinear support, `(MAX_PATCH + 1)²`.
const BLOCK_PX: usize = (MAX_PATCH + 1) * (MAX_PATCH + 1);
/// How much better (grey levels² per pixel of mean-normalised SSD) zero motion must fit than
/// the propagated starts to replace them.
const ZERO_MARGIN: f32 = 1.0;
/// A Gauss–Newton step shorter than this (pixels²) ends a patch's iterations.
const CONVERGED: f32 = 1e-4;

/// One pyramid level's images and their side lengths.
#[derive(Clone, Copy)]
pub(super) struct Level<'a> {
    pub rf: &'a [f32],
    pub tg: &'a [f32],
    pub w: usize,
    pub h: usize,
}

/// Patch placement along one axis: `count` patches of side `p`, top-left at
/// `min(i·stride, n − p)`, so the last one touches the far border.
#[derive(Clone, Copy)]
pub(super) struct Grid {
    pub p: usize,
    pub stride: usize,
    pub count: usize,
    n: usize,
}

impl Grid {
    pub fn new(n: usize, patch: usize, stride: usize) -> Grid {
        let p = patch.min(n);
        Grid { p, stride, count: (n - p).div_ceil(stride) + 1, n }
    }
    #[inline]
    pub fn pos(&self, i: usize) -> usize {
        (i * self.stride).min(self.n - self.p)
    }
}

/// Search parameters for one level.
#[derive(Clone, Copy)]
pub(super) struct Search {
    pub iterations: usize,
    pub zero_start: bool,
    /// A patch whose plain SSD between the two frames, in place, is at most this many grey
    /// levels² per pixel is still: zero motion, no search (negative = never).
    pub still_ssd: f32,
    pub gx: Grid,
    pub gy: Grid,
}

/// The reference patch with its zero-mean Gauss–Newton system.
struct Template {
    t: [f32; PATCH_PX],
    gx: [f32; PATCH_PX],
    gy: [f32; PATCH_PX],
    n: usize,
    sgx: f32,
    sgy: f32,
    /// Inverse of the 2×2 mean-normalised Hessian, `[a, b; b, c]`.
    inv: [f32; 3],
}

/// Working space of [`Template::residual`], allocated once per level (on the stack).
struct Work {
    /// A border patch's clamped bilinear support (also the general path's warped block).
    block: [f32; BLOCK_PX],
    /// Horizontally interpolated support rows.
    hb: [f32; (MAX_PATCH + 1) * MAX_PATCH],
    /// The residual `d` per patch pixel.
    d: [f32; PATCH_PX],
}

impl Work {
    fn new() -> Work {
        Work { block: [0.0; BLOCK_PX], hb: [0.0; (MAX_PATCH + 1) * MAX_PATCH], d: [0.0; PATCH_PX] }
    }
}

/// Sums over a patch of the residual `d = I_t(x + u) − T(x)`.
struct Residual {
    sd: f32,
    sgd_x: f32,
    sgd_y: f32,
    /// Mean-normalised SSD, `Σd² − (Σd)²/n`.
    cost: f32,
}

impl Template {
    fn new() -> Template {
        Template {
            t: [0.0; PATCH_PX],
            gx: [0.0; PATCH_PX],
            gy: [0.0; PATCH_PX],
            n: 0,
            sgx: 0.0,
            sgy: 0.0,
            inv: [0.0; 3],
        }
    }

    /// Loads the `pw × ph` patch at `(x0, y0)` (reusing the arrays: no per-patch zeroing).
    fn load(&mut self, lv: &Level<'_>, grad: (&[f32], &[f32]), x0: usize, y0: usize, pw: usize, ph: usize) {
        let tp = self;
        tp.n = pw * ph;
        tp.sgx = 0.0;
        tp.sgy = 0.0;
        tp.inv = [0.0; 3];
        let (mut hxx, mut hxy, mut hyy) = (0.0f32, 0.0f32, 0.0f32);
        for r in 0..ph {
            let src = (y0 + r) * lv.w + x0;
            for c in 0..pw {
                let (i, s) = (r * pw + c, src + c);
                let (gx, gy) = (grad.0[s], grad.1[s]);
                tp.t[i] = lv.rf[s];
                tp.gx[i] = gx;
                tp.gy[i] = gy;
                tp.sgx += gx;
                tp.sgy += gy;
                hxx += gx * gx;
                hxy += gx * gy;
                hyy += gy * gy;
            }
        }
        let n = tp.n as f32;
        // Tikhonov term: a patch whose gradients are below ~0.1 grey levels per pixel barely
        // moves, and the system stays invertible on textureless input.
        let reg = 0.01 * n;
        hxx = hxx - tp.sgx * tp.sgx / n + reg;
        hyy = hyy - tp.sgy * tp.sgy / n + reg;
        hxy -= tp.sgx * tp.sgy / n;
        let det = hxx * hyy - hxy * hxy;
        if det > 0.0 && det.is_finite() {
            tp.inv = [hyy / det, -hxy / det, hxx / det];
        }
    }

    /// Sums of the residual with the block's top-left at `at` in the target (`w × h`).
    fn residual(
        &self,
        tg: &[f32],
        w: usize,
        h: usize,
        at: (f32, f32),
        dims: (usize, usize),
        wk: &mut Work,
    ) -> Residual {
        let fast = match dims.0 {
            4 => self.residual_n::<4>(tg, w, h, at, dims.1, wk),
            8 => self.residual_n::<8>(tg, w, h, at, dims.1, wk),
            12 => self.residual_n::<12>(tg, w, h, at, dims.1, wk),
            16 => self.residual_n::<16>(tg, w, h, at, dims.1, wk),
            _ => None,
        };
        if let Some(r) = fast {
            return r;
        }
        let n = self.n;
        let buf = &mut wk.block;
        warp_block(tg, w, h, at, dims, buf);
        let (mut sd, mut sx, mut sy, mut sdd) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
        for (((&i, &t), &gx), &gy) in buf[..n].iter().zip(&self.t[..n]).zip(&self.gx[..n]).zip(&self.gy[..n]) {
            let d = i - t;
            sd += d;
            sx += gx * d;
            sy += gy * d;
            sdd += d * d;
        }
        Residual { sd, sgd_x: sx, sgd_y: sy, cost: sdd - sd * sd / n as f32 }
    }

    /// [`Template::residual`] for blocks `P` wide. A block inside the image is read in place;
    /// one touching the border is first copied, clamped, into a padded local block. `None`
    /// only if a slice-length invariant were broken.
    #[inline(always)]
    fn residual_n<const P: usize>(
        &self,
        tg: &[f32],
        w: usize,
        h: usize,
        at: (f32, f32),
        ph: usize,
        wk: &mut Work,
    ) -> Option<Residual> {
        let xf = libm::floorf(at.0);
        let yf = libm::floorf(at.1);
        let frac = (at.0 - xf, at.1 - yf);
        let (x0, y0) = (xf as isize, yf as isize);
        let inside = x0 >= 0 && y0 >= 0 && x0 + (P as isize) < w as isize && y0 + (ph as isize) < h as isize;
        if inside {
            let start = y0 as usize * w + x0 as usize;
            let src = tg.get(start..start + ph * w + P + 1)?;
            return self.kernel::<P>(src, w, ph, frac, &mut wk.hb, &mut wk.d);
        }
        let clamp = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
        let mut cols = [0usize; MAX_PATCH + 1];
        for (c, col) in cols[..=P].iter_mut().enumerate() {
            *col = clamp(x0 + c as isize, w);
        }
        for (r, dst) in wk.block.chunks_exact_mut(P + 1).take(ph + 1).enumerate() {
            let row = tg.get(clamp(y0 + r as isize, h) * w..)?;
            for (d, &c) in dst.iter_mut().zip(&cols[..=P]) {
                *d = *row.get(c)?;
            }
        }
        self.kernel::<P>(wk.block.get(..(ph + 1) * (P + 1))?, P + 1, ph, frac, &mut wk.hb, &mut wk.d)
    }

    /// Residual sums for a `P × ph` block whose `(ph + 1) × (P + 1)` bilinear support starts
    /// at `src[0]` with row pitch `pitch`. Interpolation is separable: each support row is
    /// interpolated horizontally once and shared by the two output rows it touches. Written
    /// as flat passes over the block (interpolate, residual, then one reduction per sum, each
    /// with lane-wise partial sums) so that every pass vectorises without shuffles.
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn kernel<const P: usize>(
        &self,
        src: &[f32],
        pitch: usize,
        ph: usize,
        (fx, fy): (f32, f32),
        hb: &mut [f32],
        d: &mut [f32],
    ) -> Option<Residual> {
        let n = ph * P;
        for (r, out) in hb.chunks_exact_mut(P).take(ph + 1).enumerate() {
            let a = src.get(r * pitch..r * pitch + P + 1)?;
            for ((o, &a0), &a1) in out.iter_mut().zip(&a[..P]).zip(&a[1..]) {
                *o = a0 + fx * (a1 - a0);
            }
        }
        let (top, bot, t) = (hb.get(..n)?, hb.get(P..P + n)?, self.t.get(..n)?);
        for (((d, &a), &b), &t) in d.get_mut(..n)?.iter_mut().zip(top).zip(bot).zip(t) {
            *d = a + fy * (b - a) - t;
        }
        let d = &d[..n];
        let sd = lane_sum(d, d, |x, _| x);
        let sdd = lane_sum(d, d, |x, y| x * y);
        let sx = lane_sum(d, self.gx.get(..n)?, |x, y| x * y);
        let sy = lane_sum(d, self.gy.get(..n)?, |x, y| x * y);
        Some(Residual { sd, sgd_x: sx, sgd_y: sy, cost: sdd - sd * sd / self.n as f32 })
    }
}

/// `Σ f(a_i, b_i)` over two slices of a length divisible by 4, accumulated in four lanes.
#[inline(always)]
fn lane_sum(a: &[f32], b: &[f32], f: impl Fn(f32, f32) -> f32) -> f32 {
    let mut acc = [0.0f32; 4];
    for (x, y) in a.chunks_exact(4).zip(b.chunks_exact(4)) {
        for k in 0..4 {
            acc[k] += f(x[k], y[k]);
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

/// Runs the patch search on one level. `init` gives each patch's starting flow (from the
/// coarser level), `patches` receives `(u, v)` per patch in row-major grid order.
pub(super) fn search(
    lv: &Level<'_>,
    grad: (&[f32], &[f32]),
    s: &Search,
    init: impl Fn(f32, f32) -> (f32, f32),
    patches: &mut [f32],
) {
    let (pw, ph) = (s.gx.p, s.gy.p);
    let mut buf = Work::new();
    let mut tp = Template::new();
    // Keeps every sample finite and near the image: a flow past one image side is meaningless.
    let (lim_x, lim_y) = (lv.w as f32, lv.h as f32);
    for j in 0..s.gy.count {
        let y0 = s.gy.pos(j);
        for i in 0..s.gx.count {
            let x0 = s.gx.pos(i);
            let k = j * s.gx.count + i;
            if s.still_ssd >= 0.0 && in_place_ssd(lv, x0, y0, pw, ph) <= s.still_ssd * (pw * ph) as f32 {
                patches[2 * k] = 0.0;
                patches[2 * k + 1] = 0.0;
                continue;
            }
            tp.load(lv, grad, x0, y0, pw, ph);
            let (fx, fy) = (x0 as f32, y0 as f32);
            let centre = (fx + 0.5 * (pw - 1) as f32, fy + 0.5 * (ph - 1) as f32);

            // Spatial propagation: start from whichever of the coarse guess and the already
            // solved left / upper neighbours fits best.
            let mut start = init(centre.0, centre.1);
            let mut best = tp.residual(lv.tg, lv.w, lv.h, (fx + start.0, fy + start.1), (pw, ph), &mut buf);
            let left = (i > 0).then(|| k - 1);
            let up = (j > 0).then(|| k - s.gx.count);
            for nb in [left, up].into_iter().flatten() {
                let cand = (patches[2 * nb], patches[2 * nb + 1]);
                if cand == start {
                    continue;
                }
                let r = tp.residual(lv.tg, lv.w, lv.h, (fx + cand.0, fy + cand.1), (pw, ph), &mut buf);
                if r.cost < best.cost {
                    best = r;
                    start = cand;
                }
            }
            if s.zero_start && start != (0.0, 0.0) {
                let r = tp.residual(lv.tg, lv.w, lv.h, (fx, fy), (pw, ph), &mut buf);
                if r.cost + ZERO_MARGIN * (tp.n as f32) < best.cost {
                    best = r;
                    start = (0.0, 0.0);
                }
            }

            let (mut u, mut v) = start;
            let mut best_uv = start;
            let mut best_cost = best.cost;
            let mut res = best;
            let n = tp.n as f32;
            for it in 0..s.iterations {
                let bx = res.sgd_x - tp.sgx * res.sd / n;
                let by = res.sgd_y - tp.sgy * res.sd / n;
                let du = tp.inv[0] * bx + tp.inv[1] * by;
                let dv = tp.inv[1] * bx + tp.inv[2] * by;
                u = (u - du).clamp(-lim_x, lim_x);
                v = (v - dv).clamp(-lim_y, lim_y);
                res = tp.residual(lv.tg, lv.w, lv.h, (fx + u, fy + v), (pw, ph), &mut buf);
                if res.cost < best_cost {
                    best_cost = res.cost;
                    best_uv = (u, v);
                }
                if du * du + dv * dv < CONVERGED || it + 1 == s.iterations {
                    break;
                }
            }
            patches[2 * k] = best_uv.0;
            patches[2 * k + 1] = best_uv.1;
        }
    }
}

/// `Σ (I_t − I_r)²` over the `pw × ph` patch at `(x0, y0)`, at zero motion.
fn in_place_ssd(lv: &Level<'_>, x0: usize, y0: usize, pw: usize, ph: usize) -> f32 {
    let mut acc = 0.0f32;
    for r in 0..ph {
        let row = (y0 + r) * lv.w + x0;
        let (a, b) = (&lv.rf[row..row + pw], &lv.tg[row..row + pw]);
        acc += a.iter().zip(b).map(|(a, b)| (b - a) * (b - a)).sum::<f32>();
    }
    acc
}

/// Densification (Kroeger et al. eq. 3): every pixel's flow is the average of the flows of the
/// patches covering it, each weighted by `1 / max(1, |I_t(x + u) − I_r(x)|)`. Writes `u`, `v`
/// (`w·h` each) and uses `wsum` (`w·h`) as the weight accumulator.
pub(super) fn densify(lv: &Level<'_>, s: &Search, patches: &[f32], u: &mut [f32], v: &mut [f32], wsum: &mut [f32]) {
    let n = lv.w * lv.h;
    let (u, v, wsum) = (&mut u[..n], &mut v[..n], &mut wsum[..n]);
    u.fill(0.0);
    v.fill(0.0);
    wsum.fill(0.0);
    let (pw, ph) = (s.gx.p, s.gy.p);
    let mut buf = [0.0f32; PATCH_PX];
    for j in 0..s.gy.count {
        let y0 = s.gy.pos(j);
        for i in 0..s.gx.count {
            let x0 = s.gx.pos(i);
            let k = j * s.gx.count + i;
            let (pu, pv) = (patches[2 * k], patches[2 * k + 1]);
            // A still patch reads the target in place.
            let still = pu == 0.0 && pv == 0.0;
            if !still {
                warp_block(lv.tg, lv.w, lv.h, (x0 as f32 + pu, y0 as f32 + pv), (pw, ph), &mut buf);
            }
            for r in 0..ph {
                let row = (y0 + r) * lv.w + x0;
                let warped = if still { &lv.tg[row..row + pw] } else { &buf[r * pw..(r + 1) * pw] };
                let (ur, vr, wr) = (&mut u[row..row + pw], &mut v[row..row + pw], &mut wsum[row..row + pw]);
                for ((((u, v), ws), &a), &b) in ur.iter_mut().zip(vr).zip(wr).zip(warped).zip(&lv.rf[row..row + pw]) {
                    let wt = 1.0 / (a - b).abs().max(1.0);
                    *u += wt * pu;
                    *v += wt * pv;
                    *ws += wt;
                }
            }
        }
    }
    for ((u, v), &ws) in u.iter_mut().zip(v.iter_mut()).zip(wsum.iter()) {
        // The grid covers every pixel, so ws ≥ 1/255; the guard only protects the invariant.
        if ws > 0.0 {
            *u /= ws;
            *v /= ws;
        }
    }
}

/// Initial flow for a patch centred at `(x, y)` on a level: the coarser level's dense field
/// `(cu, cv)` (`cw × ch`) sampled at the same point and scaled ×2.
pub(super) fn from_coarse(cu: &[f32], cv: &[f32], cw: usize, ch: usize, x: f32, y: f32) -> (f32, f32) {
    let (cx, cy) = (0.5 * x - 0.25, 0.5 * y - 0.25);
    (2.0 * sample(cu, cw, ch, cx, cy), 2.0 * sample(cv, cw, ch, cx, cy))
}
