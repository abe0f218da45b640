//! Variational refinement of a dense field on one level (the DIS paper's last stage): around
//! the current field `(u₀, v₀)`, minimise
//! `E(u, v) = Σ_p w_p (I_x (u − u₀) + I_y (v − v₀) + I_z)² + α Σ_{p~q} |(u, v)_p − (u, v)_q|²`
//! over the 4-neighbourhood, with `I_z = I_t(x + u₀) − I_r(x)`, `I_x, I_y` the mean of the
//! reference's and the warped target's gradients, and `w_p = 1 / √(I_z² + ε²)` a Charbonnier
//! (robust L1) weight frozen per re-linearisation. Solved by red-black successive over-relaxation on
//! the per-pixel 2×2 normal equations, whose inverse is precomputed once per re-linearisation.
//!
//! **Layout.** The sweeps run on a colour-split copy of the field: the red pixels of a row
//! (`(x + y)` even) packed side by side, the black ones likewise, each colour in its own
//! planes. A pixel's four neighbours are then the other colour's elements `i − 1 + off` and
//! `i + off` of the same row and `i` of the rows above and below (`off = (x + y + colour) mod 2`
//! of the row's first pixel), so a half-sweep over a row streams contiguous slices.

use super::image::{row_gradients, warp_field};
use crate::config::MAX_SIDE;

/// Charbonnier ε, grey levels.
const EPS: f32 = 1.0;
/// SOR relaxation factor.
const OMEGA: f32 = 1.6;
/// Planes per colour: the inverse normal matrix `[i11, i12, i22]`, the data right-hand side
/// `[b1, b2]`, and the packed field `[u, v]`.
const PLANES: usize = 7;

/// Elements per row of one colour plane.
const fn half_row(w: usize) -> usize {
    w.div_ceil(2)
}

/// `f32` elements [`refine`] needs for a `w × h` level: the warped target and seven
/// colour-split planes.
pub(super) const fn scratch_len(w: usize, h: usize) -> usize {
    w * h + PLANES * 2 * h * half_row(w)
}

/// Refinement settings.
#[derive(Clone, Copy)]
pub(super) struct Params {
    /// Re-linearisations.
    pub outer: usize,
    /// Red-black SOR sweeps per re-linearisation.
    pub sweeps: usize,
    /// Smoothness weight α.
    pub alpha: f32,
}

/// One colour's planes, each `h · half_row(w)` long, row `y` at `y · half_row(w)`.
struct Colour<'a> {
    i11: &'a mut [f32],
    i12: &'a mut [f32],
    i22: &'a mut [f32],
    b1: &'a mut [f32],
    b2: &'a mut [f32],
    u: &'a mut [f32],
    v: &'a mut [f32],
}

impl<'a> Colour<'a> {
    fn split(buf: &'a mut [f32], len: usize) -> Colour<'a> {
        let (i11, r) = buf.split_at_mut(len);
        let (i12, r) = r.split_at_mut(len);
        let (i22, r) = r.split_at_mut(len);
        let (b1, r) = r.split_at_mut(len);
        let (b2, r) = r.split_at_mut(len);
        let (u, r) = r.split_at_mut(len);
        let v = &mut r[..len];
        Colour { i11, i12, i22, b1, b2, u, v }
    }
}

/// Refines `(u, v)` (`w × h`, pixels) in place. `buf` holds at least [`scratch_len`]`(w, h)`
/// elements; `w ≤ MAX_SIDE`.
#[allow(clippy::too_many_arguments)]
pub(super) fn refine(
    rf: &[f32],
    tg: &[f32],
    w: usize,
    h: usize,
    u: &mut [f32],
    v: &mut [f32],
    buf: &mut [f32],
    prm: Params,
) {
    let n = w * h;
    if n < 2 || w > MAX_SIDE {
        return;
    }
    let (u, v) = (&mut u[..n], &mut v[..n]);
    let (warped, planes) = buf.split_at_mut(n);
    let len = h * half_row(w);
    let (red, black) = planes.split_at_mut(PLANES * len);
    let mut cols = [Colour::split(red, len), Colour::split(black, len)];
    let alpha = prm.alpha;
    for _ in 0..prm.outer {
        warp_field(tg, w, h, u, v, warped);
        coefficients(rf, warped, w, h, u, v, alpha, &mut cols);
        for _ in 0..prm.sweeps {
            for c in 0..2 {
                let (a, b) = cols.split_at_mut(1);
                let (own, other) = if c == 0 { (&mut a[0], &b[0]) } else { (&mut b[0], &a[0]) };
                half_sweep(own, other, w, h, c, alpha);
            }
        }
        let hw = half_row(w);
        for y in 0..h {
            for (c, col) in cols.iter().enumerate() {
                let (off, base) = ((y + c) % 2, y * hw);
                for (dst, src) in [(&mut u[y * w..(y + 1) * w], &*col.u), (&mut v[y * w..(y + 1) * w], &*col.v)] {
                    for (d, &s) in dst[off..].iter_mut().step_by(2).zip(&src[base..base + hw]) {
                        *d = s;
                    }
                }
            }
        }
    }
}

/// Builds every pixel's normal equations around the current field and packs them, with the
/// field, into the colour planes. Each row is computed in straight-line passes over row
/// buffers (vectorisable) and then split by colour.
#[allow(clippy::too_many_arguments)]
fn coefficients(
    rf: &[f32],
    warped: &[f32],
    w: usize,
    h: usize,
    u: &[f32],
    v: &[f32],
    alpha: f32,
    cols: &mut [Colour<'_>; 2],
) {
    let mut rows = [[0.0f32; MAX_SIDE]; 11];
    let [rx, ry, tx, ty, wd, i11, i12, i22, b1, b2, ac] = &mut rows;
    let hw = half_row(w);
    for y in 0..h {
        let p0 = y * w;
        let (rfr, wr) = (&rf[p0..p0 + w], &warped[p0..p0 + w]);
        let (ur, vr) = (&u[p0..p0 + w], &v[p0..p0 + w]);
        row_gradients(rf, w, h, y, rx, ry);
        row_gradients(warped, w, h, y, tx, ty);
        let vert = (y > 0) as u32 + (y + 1 < h) as u32;
        ac[..w].fill(alpha * (vert + 2) as f32);
        ac[0] = alpha * (vert + u32::from(w > 1)) as f32;
        ac[w - 1] = alpha * (vert + u32::from(w > 1)) as f32;
        for ((d, &t), &r) in wd[..w].iter_mut().zip(wr).zip(rfr) {
            let iz = t - r;
            *d = iz * iz + EPS * EPS;
        }
        for d in &mut wd[..w] {
            *d = libm::sqrtf(*d);
        }
        for x in 0..w {
            let (ix, iy) = (0.5 * (rx[x] + tx[x]), 0.5 * (ry[x] + ty[x]));
            let iz = wr[x] - rfr[x];
            let wdx = 1.0 / wd[x];
            let (a11, a12, a22) = (wdx * ix * ix + ac[x], wdx * ix * iy, wdx * iy * iy + ac[x]);
            // det ≥ (α·cnt)² > 0: every pixel of an image with ≥ 2 pixels has a neighbour.
            let inv_det = 1.0 / (a11 * a22 - a12 * a12);
            let iz0 = iz - ix * ur[x] - iy * vr[x];
            i11[x] = a22 * inv_det;
            i12[x] = -a12 * inv_det;
            i22[x] = a11 * inv_det;
            b1[x] = -wdx * ix * iz0;
            b2[x] = -wdx * iy * iz0;
        }
        let base = y * hw;
        for (c, col) in cols.iter_mut().enumerate() {
            // Pixels of colour c in row y: x = off, off + 2, …
            let off = (y + c) % 2;
            for (src, dst) in [(&*i11, &mut *col.i11), (i12, col.i12), (i22, col.i22), (b1, col.b1), (b2, col.b2)] {
                for (d, &s) in dst[base..base + hw].iter_mut().zip(src[off..w].iter().step_by(2)) {
                    *d = s;
                }
            }
            for (src, dst) in [(ur, &mut *col.u), (vr, &mut *col.v)] {
                for (d, &s) in dst[base..base + hw].iter_mut().zip(src[off..w].iter().step_by(2)) {
                    *d = s;
                }
            }
        }
    }
}

/// One SOR half-sweep over the pixels of colour `c` (`(x + y) mod 2 == c`), reading the
/// neighbours from `other`.
fn half_sweep(own: &mut Colour<'_>, other: &Colour<'_>, w: usize, h: usize, c: usize, alpha: f32) {
    let hw = half_row(w);
    for y in 0..h {
        // Row y's first pixel of colour c is at x = off; element i is x = 2i + off.
        let off = (y + c) % 2;
        let cnt = (w - off).div_ceil(2);
        let base = y * hw;
        // Elements with a right neighbour (2i + off + 1 < w) and a left one (i ≥ 1 − off).
        let with_right = if w >= off + 2 { (w - off - 2) / 2 + 1 } else { 0 };
        let (lo, hi) = (1 - off, with_right);
        let interior = y > 0 && y + 1 < h && lo < hi;
        let (edge_lo, edge_hi) = if interior {
            sweep_run(own, other, base, hw, off, lo, hi, alpha);
            (lo, hi)
        } else {
            (cnt, cnt)
        };
        for i in (0..edge_lo).chain(edge_hi..cnt) {
            update_edge(own, other, w, h, y, off, i, alpha);
        }
    }
}

/// The vectorisable update of elements `lo..hi` of a row at `base` whose four neighbours all
/// exist.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn sweep_run(
    own: &mut Colour<'_>,
    other: &Colour<'_>,
    base: usize,
    hw: usize,
    off: usize,
    lo: usize,
    hi: usize,
    alpha: f32,
) {
    let m = hi - lo;
    let (s, l, r) = (base + lo, base + lo + off - 1, base + lo + off);
    let (up, dn) = (s - hw, s + hw);
    let (ou_l, ou_r, ou_u, ou_d) = (&other.u[l..l + m], &other.u[r..r + m], &other.u[up..up + m], &other.u[dn..dn + m]);
    let (ov_l, ov_r, ov_u, ov_d) = (&other.v[l..l + m], &other.v[r..r + m], &other.v[up..up + m], &other.v[dn..dn + m]);
    let (i11, i12, i22) = (&own.i11[s..s + m], &own.i12[s..s + m], &own.i22[s..s + m]);
    let (b1, b2) = (&own.b1[s..s + m], &own.b2[s..s + m]);
    let (u, v) = (&mut own.u[s..s + m], &mut own.v[s..s + m]);
    for k in 0..m {
        let su = ou_l[k] + ou_r[k] + ou_u[k] + ou_d[k];
        let sv = ov_l[k] + ov_r[k] + ov_u[k] + ov_d[k];
        let (r1, r2) = (b1[k] + alpha * su, b2[k] + alpha * sv);
        let nu = i11[k] * r1 + i12[k] * r2;
        let nv = i12[k] * r1 + i22[k] * r2;
        u[k] += OMEGA * (nu - u[k]);
        v[k] += OMEGA * (nv - v[k]);
    }
}

/// The update of element `i` of row `y` with whichever neighbours exist.
#[allow(clippy::too_many_arguments)]
fn update_edge(
    own: &mut Colour<'_>,
    other: &Colour<'_>,
    w: usize,
    h: usize,
    y: usize,
    off: usize,
    i: usize,
    alpha: f32,
) {
    let hw = half_row(w);
    let x = 2 * i + off;
    let s = y * hw + i;
    let nbs =
        [(x > 0, (s + off).wrapping_sub(1)), (x + 1 < w, s + off), (y > 0, s.wrapping_sub(hw)), (y + 1 < h, s + hw)];
    let (mut su, mut sv) = (0.0, 0.0);
    for (ok, q) in nbs {
        if ok {
            su += other.u[q];
            sv += other.v[q];
        }
    }
    let (r1, r2) = (own.b1[s] + alpha * su, own.b2[s] + alpha * sv);
    let nu = own.i11[s] * r1 + own.i12[s] * r2;
    let nv = own.i12[s] * r1 + own.i22[s] * r2;
    own.u[s] += OMEGA * (nu - own.u[s]);
    own.v[s] += OMEGA * (nv - own.v[s]);
}
