//! Grey images in `f32` (0–255 luma), their pyramids, gradients and bilinear sampling.
//! Every function takes the image side lengths explicitly and clamps coordinates at the
//! border, so no index can leave a buffer of `w·h` elements.

use crate::config::MAX_SIDE;

/// Interleaved 8-bit RGB → luma (BT.601 weights), 0–255. `rgb` holds `3·dst.len()` bytes.
pub(super) fn luma(rgb: &[u8], dst: &mut [f32]) {
    for (px, d) in rgb.chunks_exact(3).zip(dst) {
        if let [r, g, b] = *px {
            *d = 0.299 * f32::from(r) + 0.587 * f32::from(g) + 0.114 * f32::from(b);
        }
    }
}

/// Side of the next-coarser pyramid level.
pub(super) const fn half(n: usize) -> usize {
    n.div_ceil(2)
}

/// 2×2 box downsampling of `src` (`w × h`) into `dst` (`half(w) × half(h)`); the last row or
/// column of an odd side is repeated.
pub(super) fn downsample(src: &[f32], w: usize, h: usize, dst: &mut [f32]) {
    let (dw, dh) = (half(w), half(h));
    for y in 0..dh {
        let r0 = 2 * y * w;
        let r1 = (2 * y + 1).min(h - 1) * w;
        for x in 0..dw {
            let (c0, c1) = (2 * x, (2 * x + 1).min(w - 1));
            dst[y * dw + x] = 0.25 * (src[r0 + c0] + src[r0 + c1] + src[r1 + c0] + src[r1 + c1]);
        }
    }
}

/// Central-difference gradients `(∂x, ∂y)` of `img` (`w × h`), one-sided at the border.
pub(super) fn gradients(img: &[f32], w: usize, h: usize, gx: &mut [f32], gy: &mut [f32]) {
    for y in 0..h {
        let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
        let sy = if yd - yu == 2 { 0.5 } else { 1.0 };
        for x in 0..w {
            let (xl, xr) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let sx = if xr - xl == 2 { 0.5 } else { 1.0 };
            let i = y * w + x;
            gx[i] = sx * (img[y * w + xr] - img[y * w + xl]);
            gy[i] = sy * (img[yd * w + x] - img[yu * w + x]);
        }
    }
}

/// Integer cell and fraction of a continuous coordinate, clamped to `[0, n-1]`.
#[inline]
fn cell(c: f32, n: usize) -> (usize, usize, f32) {
    // max/min (not clamp) so a NaN lands on 0 instead of propagating.
    let c = c.max(0.0).min((n - 1) as f32);
    let i = c as usize; // c ≥ 0, so truncation is floor
    let f = c - i as f32;
    (i, (i + 1).min(n - 1), f)
}

/// Bilinear sample of `img` (`w × h`) at pixel coordinates `(x, y)` (pixel centres at
/// integers), clamped to the border.
#[inline]
pub(super) fn sample(img: &[f32], w: usize, h: usize, x: f32, y: f32) -> f32 {
    let (x0, x1, fx) = cell(x, w);
    let (y0, y1, fy) = cell(y, h);
    let a = img[y0 * w + x0] + fx * (img[y0 * w + x1] - img[y0 * w + x0]);
    let b = img[y1 * w + x0] + fx * (img[y1 * w + x1] - img[y1 * w + x0]);
    a + fy * (b - a)
}

/// `out[p] = img(p + (u[p], v[p]))` for every pixel of a `w × h` image (bilinear, clamped to
/// the border like [`sample`]).
pub(super) fn warp_field(img: &[f32], w: usize, h: usize, u: &[f32], v: &[f32], out: &mut [f32]) {
    // Sides ≤ MAX_SIDE: the i32 round trips are exact (and cheaper than usize ↔ f32).
    let (xmax, ymax) = ((w as i32 - 1) as f32, (h as i32 - 1) as f32);
    for y in 0..h {
        let p0 = y * w;
        let (ur, vr, or) = (&u[p0..p0 + w], &v[p0..p0 + w], &mut out[p0..p0 + w]);
        let yf = y as i32 as f32;
        let mut xf = 0.0f32;
        for ((o, &du), &dv) in or.iter_mut().zip(ur).zip(vr) {
            let (sx, sy) = (xf + du, yf + dv);
            xf += 1.0;
            // Strictly inside the last cell, the four taps exist without clamping; NaN fails
            // the test and takes the clamped path.
            *o = if sx >= 0.0 && sy >= 0.0 && sx < xmax && sy < ymax {
                let (ix, iy) = (sx as i32, sy as i32);
                let (fx, fy) = (sx - ix as f32, sy - iy as f32);
                let i = iy as usize * w + ix as usize;
                match (img.get(i..i + 2), img.get(i + w..i + w + 2)) {
                    (Some(&[a0, a1]), Some(&[b0, b1])) => {
                        let a = a0 + fx * (a1 - a0);
                        let b = b0 + fx * (b1 - b0);
                        a + fy * (b - a)
                    }
                    _ => sample(img, w, h, sx, sy),
                }
            } else {
                sample(img, w, h, sx, sy)
            };
        }
    }
}

/// Bilinear resampling of a `pw × ph` block of `img` (`w × h`) whose top-left pixel sits at
/// `(x, y)` into `out` (row-major, `pw·ph` values). A translated block has one fractional
/// offset, so the four weights are shared by every pixel; border pixels are clamped.
pub(super) fn warp_block(
    img: &[f32],
    w: usize,
    h: usize,
    (x, y): (f32, f32),
    (pw, ph): (usize, usize),
    out: &mut [f32],
) {
    let xf = libm::floorf(x);
    let yf = libm::floorf(y);
    let (fx, fy) = (x - xf, y - yf);
    // Finite inputs only reach here (the search clamps its flow), but stay safe on the cast.
    let (x0, y0) = (xf as isize, yf as isize);
    let inside = x0 >= 0 && y0 >= 0 && x0 + (pw as isize) < w as isize && y0 + (ph as isize) < h as isize;
    let (w00, w01, w10, w11) = ((1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), (1.0 - fx) * fy, fx * fy);
    if inside {
        let (x0, y0) = (x0 as usize, y0 as usize);
        for (r, o) in out.chunks_exact_mut(pw).take(ph).enumerate() {
            let a = &img[(y0 + r) * w + x0..][..pw + 1];
            let b = &img[(y0 + r + 1) * w + x0..][..pw + 1];
            for c in 0..pw {
                o[c] = w00 * a[c] + w01 * a[c + 1] + w10 * b[c] + w11 * b[c + 1];
            }
        }
    } else {
        let clamp = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
        for (r, o) in out.chunks_exact_mut(pw).take(ph).enumerate() {
            let ra = clamp(y0 + r as isize, h) * w;
            let rb = clamp(y0 + r as isize + 1, h) * w;
            for (c, o) in o.iter_mut().enumerate() {
                let ca = clamp(x0 + c as isize, w);
                let cb = clamp(x0 + c as isize + 1, w);
                *o = w00 * img[ra + ca] + w01 * img[ra + cb] + w10 * img[rb + ca] + w11 * img[rb + cb];
            }
        }
    }
}

/// Doubles a flow field `(su, sv)` of `sw × sh` (in that level's pixels) to `dw × dh`
/// (`dw ∈ {2·sw − 1, 2·sw}`, same for `dh`): bilinear at pixel centres — each fine pixel mixes
/// its 2×2 nearest coarse pixels with weights ¾/¼ — and displacements ×2.
#[allow(clippy::too_many_arguments)]
pub(super) fn upsample_flow(
    su: &[f32],
    sv: &[f32],
    sw: usize,
    sh: usize,
    du: &mut [f32],
    dv: &mut [f32],
    dw: usize,
    dh: usize,
) {
    // Fine index x sits at coarse (x − ½)/2: its two neighbours and the weight of the first.
    let taps = |x: usize, n: usize| -> (usize, usize, f32) {
        let i = x / 2;
        if x.is_multiple_of(2) {
            (i.saturating_sub(1), i.min(n - 1), 0.25)
        } else {
            (i.min(n - 1), (i + 1).min(n - 1), 0.75)
        }
    };
    let mut cols = [(0usize, 0usize, 0.0f32); MAX_SIDE];
    for (x, c) in cols.iter_mut().enumerate().take(dw) {
        *c = taps(x, sw);
    }
    for y in 0..dh {
        let (r0, r1, wy) = taps(y, sh);
        let (r0, r1) = (r0 * sw, r1 * sw);
        let (du, dv) = (&mut du[y * dw..][..dw], &mut dv[y * dw..][..dw]);
        for ((&(c0, c1, wx), ou), ov) in cols[..dw].iter().zip(du).zip(dv) {
            let (a, b, c, d) = (wy * wx, wy * (1.0 - wx), (1.0 - wy) * wx, (1.0 - wy) * (1.0 - wx));
            *ou = 2.0 * (a * su[r0 + c0] + b * su[r0 + c1] + c * su[r1 + c0] + d * su[r1 + c1]);
            *ov = 2.0 * (a * sv[r0 + c0] + b * sv[r0 + c1] + c * sv[r1 + c0] + d * sv[r1 + c1]);
        }
    }
}
