//! The still-pixel test: a per-pixel choice between the estimated field and zero motion.
//!
//! Patch search and refinement spread motion beyond the moving surfaces: a patch that straddles
//! a moving edge hands its motion to every pixel it covers (on the coarse levels that is many
//! full-resolution pixels), and the smoothness term carries it on into textureless background,
//! where the data cannot pull it back. A fixed camera watching a scene that mostly stands
//! still (the robot's case) sees most of that as a halo of false motion around every moving
//! part. At full resolution the test compares, over a small window `N(p)` around each pixel,
//! the squared brightness residual of zero motion with that of the field:
//!
//! `Σ_{q∈N(p)} (I_t(q) − I_r(q))²  ≤  Σ_{q∈N(p)} (I_t(q + u_q) − I_r(q))² + MARGIN·|N(p)|`
//!
//! and where zero explains the frames about as well, the pixel gets zero motion. Static
//! texture passes (zero fits exactly), moving texture fails (the field fits, zero does not);
//! in textureless regions both fit and zero, the slow-motion prior, wins. That last case also
//! zeroes the inside of a textureless moving surface, whose motion the data cannot show
//! either: a larger window reaches further to its textured edges and keeps more of it.

use super::image::{Taps, warp_field};
use crate::config::MAX_SIDE;

/// How much worse (grey levels² per pixel) zero motion may fit than the field and still be
/// taken. Zero: ties (identical or textureless pixels) go to zero; a positive margin would
/// also zero smooth texture whose motion changes it by less than a grey level (the
/// measurement is in `results/HISTORY.md`).
const MARGIN: f32 = 0.0;

/// Sets `(u, v)` (`w × h`) to zero where zero motion fits `rf` → `tg` as well as the field over
/// the `(2r + 1)²` window (clipped at the border) around the pixel. `work` holds at least
/// `2·w·h` elements; `w ≤ MAX_SIDE`.
#[allow(clippy::too_many_arguments)]
pub(super) fn zero_still(
    rf: &[f32],
    tg: &[f32],
    w: usize,
    h: usize,
    u: &mut [f32],
    v: &mut [f32],
    r: usize,
    work: &mut [f32],
) {
    let n = w * h;
    if n == 0 || w > MAX_SIDE || work.len() < 2 * n {
        return;
    }
    let (u, v) = (&mut u[..n], &mut v[..n]);
    let (gain, rest) = work.split_at_mut(n);
    let hsum = &mut rest[..n];
    // gain = how much worse zero fits than the field, per pixel (≤ 0: zero fits as well).
    // Zero-motion pixels (most of a still scene) need no sample: their gain is −MARGIN.
    match Taps::new(tg, w, h) {
        Some(taps) => {
            for y in 0..h {
                let p0 = y * w;
                let rows = (&rf[p0..p0 + w], &tg[p0..p0 + w], &u[p0..p0 + w], &v[p0..p0 + w]);
                let yf = y as i32 as f32;
                for (x, ((((g, &f), &t), &du), &dv)) in
                    gain[p0..p0 + w].iter_mut().zip(rows.0).zip(rows.1).zip(rows.2).zip(rows.3).enumerate()
                {
                    *g = if du == 0.0 && dv == 0.0 {
                        -MARGIN
                    } else {
                        let (d0, df) = (t - f, taps.at(x as i32 as f32 + du, yf + dv) - f);
                        d0 * d0 - df * df - MARGIN
                    };
                }
            }
        }
        None => {
            warp_field(tg, w, h, u, v, gain);
            for ((g, &t), &f) in gain.iter_mut().zip(&tg[..n]).zip(&rf[..n]) {
                let (d0, df) = (t - f, *g - f);
                *g = d0 * d0 - df * df - MARGIN;
            }
        }
    }
    if r == 0 {
        for ((u, v), &g) in u.iter_mut().zip(v.iter_mut()).zip(&*gain) {
            if g <= 0.0 {
                *u = 0.0;
                *v = 0.0;
            }
        }
        return;
    }
    for (src, dst) in gain.chunks_exact(w).zip(hsum.chunks_exact_mut(w)) {
        box_row(src, dst, r);
    }
    let mut acc = [0.0f32; MAX_SIDE];
    let acc = &mut acc[..w];
    for y in 0..h {
        let (lo, hi) = (y.saturating_sub(r), (y + r + 1).min(h));
        acc.fill(0.0);
        for row in hsum[lo * w..hi * w].chunks_exact(w) {
            for (a, &s) in acc.iter_mut().zip(row) {
                *a += s;
            }
        }
        let (ur, vr) = (&mut u[y * w..][..w], &mut v[y * w..][..w]);
        for ((u, v), &a) in ur.iter_mut().zip(vr.iter_mut()).zip(&*acc) {
            if a <= 0.0 {
                *u = 0.0;
                *v = 0.0;
            }
        }
    }
}

/// `dst[x] = Σ src[x − r ..= x + r]`, the window clipped to the row.
fn box_row(src: &[f32], dst: &mut [f32], r: usize) {
    let w = src.len();
    let clipped = |x: usize| src[x.saturating_sub(r)..(x + r + 1).min(w)].iter().sum::<f32>();
    if w <= 2 * r {
        for (x, d) in dst.iter_mut().enumerate() {
            *d = clipped(x);
        }
        return;
    }
    // Interior x in r..w − r: 2r + 1 shifted, vectorisable passes.
    let m = w - 2 * r;
    let inner = &mut dst[r..r + m];
    inner.copy_from_slice(&src[..m]);
    for k in 1..=2 * r {
        for (d, &s) in inner.iter_mut().zip(&src[k..k + m]) {
            *d += s;
        }
    }
    for x in (0..r).chain(w - r..w) {
        dst[x] = clipped(x);
    }
}
