//! Variational refinement of a dense field on one level (the DIS paper's last stage): around
//! the current field `(u₀, v₀)`, minimise
//! `E(u, v) = Σ_p w_p (I_x (u − u₀) + I_y (v − v₀) + I_z)² + α Σ_{p~q} |(u, v)_p − (u, v)_q|²`
//! over the 4-neighbourhood, with `I_z = I_t(x + u₀) − I_r(x)`, `I_x, I_y` the mean of the
//! reference's and the warped target's gradients, and `w_p = 1 / √(I_z² + ε²)` a Charbonnier
//! (robust L1) weight frozen per re-linearisation. Solved by red-black successive over-relaxation on
//! the per-pixel 2×2 normal equations, whose inverse is precomputed once per re-linearisation.

use super::image::sample;

/// Charbonnier ε, grey levels.
const EPS: f32 = 1.0;
/// SOR relaxation factor.
const OMEGA: f32 = 1.6;

/// At least `6·w·h` elements: per-pixel coefficients (interleaved, so the sweeps stream one
/// array instead of five planes that alias each other's cache sets) and the warped target.
pub(super) struct Scratch<'a> {
    pub buf: &'a mut [f32],
}

/// Per-pixel coefficients: the inverse normal matrix `[i11, i12, i22]` and the data
/// right-hand side `[b1, b2]`.
const K: usize = 5;

#[inline(always)]
fn grad(img: &[f32], w: usize, h: usize, x: usize, y: usize) -> (f32, f32) {
    let (xl, xr) = (x.saturating_sub(1), (x + 1).min(w - 1));
    let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
    let sx = if xr - xl == 2 { 0.5 } else { 1.0 };
    let sy = if yd - yu == 2 { 0.5 } else { 1.0 };
    (sx * (img[y * w + xr] - img[y * w + xl]), sy * (img[yd * w + x] - img[yu * w + x]))
}

/// Refines `(u, v)` (`w × h`, pixels) in place: `outer` re-linearisations, each followed by
/// `sweeps` SOR sweeps, with smoothness weight `alpha`.
#[allow(clippy::too_many_arguments)]
pub(super) fn refine(
    rf: &[f32],
    tg: &[f32],
    w: usize,
    h: usize,
    u: &mut [f32],
    v: &mut [f32],
    s: Scratch<'_>,
    outer: usize,
    sweeps: usize,
    alpha: f32,
) {
    let n = w * h;
    if n < 2 {
        return;
    }
    let (coef, rest) = s.buf.split_at_mut(K * n);
    let warped = &mut rest[..n];
    let (u, v) = (&mut u[..n], &mut v[..n]);
    for _ in 0..outer {
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                warped[p] = sample(tg, w, h, x as f32 + u[p], y as f32 + v[p]);
            }
        }
        for y in 0..h {
            for x in 0..w {
                let p = y * w + x;
                let (rx, ry) = grad(rf, w, h, x, y);
                let (tx, ty) = grad(warped, w, h, x, y);
                let (ix, iy) = (0.5 * (rx + tx), 0.5 * (ry + ty));
                let iz = warped[p] - rf[p];
                let wd = 1.0 / libm::sqrtf(iz * iz + EPS * EPS);
                let cnt = (x > 0) as u32 + (x + 1 < w) as u32 + (y > 0) as u32 + (y + 1 < h) as u32;
                let ac = alpha * cnt as f32;
                let (a11, a12, a22) = (wd * ix * ix + ac, wd * ix * iy, wd * iy * iy + ac);
                // det ≥ (α·cnt)² > 0: every pixel of an image with ≥ 2 pixels has a neighbour.
                let inv_det = 1.0 / (a11 * a22 - a12 * a12);
                let iz0 = iz - ix * u[p] - iy * v[p];
                coef[K * p..K * p + K].copy_from_slice(&[
                    a22 * inv_det,
                    -a12 * inv_det,
                    a11 * inv_det,
                    -wd * ix * iz0,
                    -wd * iy * iz0,
                ]);
            }
        }
        // Red-black ordering: pixels of one colour only read the other colour, so a half-sweep
        // has no loop-carried dependency (a raster Gauss–Seidel sweep is latency-bound).
        for _ in 0..sweeps {
            for colour in 0..2 {
                for y in 0..h {
                    let edge_row = y == 0 || y + 1 == h;
                    for x in ((y + colour) % 2..w).step_by(2) {
                        let p = y * w + x;
                        let (su, sv) = if edge_row || x == 0 || x + 1 == w {
                            let (mut su, mut sv) = (0.0, 0.0);
                            let nbs = [
                                (x > 0, p.wrapping_sub(1)),
                                (x + 1 < w, p + 1),
                                (y > 0, p.wrapping_sub(w)),
                                (y + 1 < h, p + w),
                            ];
                            for (ok, q) in nbs {
                                if ok {
                                    su += u[q];
                                    sv += v[q];
                                }
                            }
                            (su, sv)
                        } else {
                            (u[p - 1] + u[p + 1] + u[p - w] + u[p + w], v[p - 1] + v[p + 1] + v[p - w] + v[p + w])
                        };
                        let Some(&[i11, i12, i22, b1, b2]) = coef.get(K * p..K * p + K) else { continue };
                        let (r1, r2) = (b1 + alpha * su, b2 + alpha * sv);
                        let nu = i11 * r1 + i12 * r2;
                        let nv = i12 * r1 + i22 * r2;
                        u[p] += OMEGA * (nu - u[p]);
                        v[p] += OMEGA * (nv - v[p]);
                    }
                }
            }
        }
    }
}
