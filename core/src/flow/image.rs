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
    for (y, out) in dst[..dw * dh].chunks_exact_mut(dw).enumerate() {
        let r0 = &src[2 * y * w..][..w];
        let r1 = &src[(2 * y + 1).min(h - 1) * w..][..w];
        let pairs = w / 2;
        for ((o, a), b) in out.iter_mut().zip(r0.chunks_exact(2)).zip(r1.chunks_exact(2)) {
            *o = 0.25 * ((a[0] + a[1]) + (b[0] + b[1]));
        }
        if w % 2 == 1 {
            let (a, b) = (r0[w - 1], r1[w - 1]);
            out[pairs] = 0.25 * ((a + a) + (b + b));
        }
    }
}

/// Central-difference gradients `(∂x, ∂y)` of `img` (`w × h`), one-sided at the border.
pub(super) fn gradients(img: &[f32], w: usize, h: usize, gx: &mut [f32], gy: &mut [f32]) {
    for y in 0..h {
        row_gradients(img, w, h, y, &mut gx[y * w..][..w], &mut gy[y * w..][..w]);
    }
}

/// [`gradients`] of row `y` only, into `gx`, `gy` (`w` each).
#[inline(always)]
pub(super) fn row_gradients(img: &[f32], w: usize, h: usize, y: usize, gx: &mut [f32], gy: &mut [f32]) {
    let row = &img[y * w..][..w];
    let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
    let sy = if yd - yu == 2 { 0.5 } else { 1.0 };
    let (up, dn) = (&img[yu * w..][..w], &img[yd * w..][..w]);
    for ((g, &a), &b) in gy[..w].iter_mut().zip(up).zip(dn) {
        *g = sy * (b - a);
    }
    if w == 1 {
        gx[0] = 0.0;
        return;
    }
    gx[0] = row[1] - row[0];
    gx[w - 1] = row[w - 1] - row[w - 2];
    for ((g, &a), &b) in gx[1..w - 1].iter_mut().zip(&row[..w - 2]).zip(&row[2..]) {
        *g = 0.5 * (b - a);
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
    let Some(taps) = Taps::new(img, w, h) else {
        for (p, o) in out[..w * h].iter_mut().enumerate() {
            *o = sample(img, w, h, (p % w) as f32 + u[p], (p / w) as f32 + v[p]);
        }
        return;
    };
    for y in 0..h {
        let p0 = y * w;
        let (ur, vr, or) = (&u[p0..p0 + w], &v[p0..p0 + w], &mut out[p0..p0 + w]);
        let yf = y as i32 as f32;
        let mut xf = 0.0f32;
        for ((o, &du), &dv) in or.iter_mut().zip(ur).zip(vr) {
            *o = taps.at(xf + du, yf + dv);
            xf += 1.0;
        }
    }
}

/// Branch-free clamped bilinear sampling of an image with both sides ≥ 2 (same values as
/// [`sample`] up to rounding).
#[derive(Clone, Copy)]
pub(super) struct Taps<'a> {
    img: &'a [f32],
    w: usize,
    xmax: f32,
    ymax: f32,
    cx: i32,
    cy: i32,
}

impl<'a> Taps<'a> {
    /// `None` if a side is below 2 or `img` is shorter than `w·h`.
    pub fn new(img: &'a [f32], w: usize, h: usize) -> Option<Taps<'a>> {
        if w < 2 || h < 2 || w > MAX_SIDE || h > MAX_SIDE || img.len() < w * h {
            return None;
        }
        // Sides ≤ MAX_SIDE: the i32 round trips are exact (and cheaper than usize ↔ f32).
        let (xmax, ymax) = ((w as i32 - 1) as f32, (h as i32 - 1) as f32);
        Some(Taps { img: &img[..w * h], w, xmax, ymax, cx: w as i32 - 2, cy: h as i32 - 2 })
    }

    /// The image at `(x, y)`, clamped to the border.
    #[inline(always)]
    pub fn at(&self, x: f32, y: f32) -> f32 {
        // max/min (not clamp) so a NaN lands on 0. The cell is the last full one at the far
        // border (fraction 1 there), so all four taps always exist.
        let sx = x.max(0.0).min(self.xmax);
        let sy = y.max(0.0).min(self.ymax);
        let (ix, iy) = ((sx as i32).min(self.cx), (sy as i32).min(self.cy));
        let (fx, fy) = (sx - ix as f32, sy - iy as f32);
        let (i, w) = (iy as usize * self.w + ix as usize, self.w);
        // One bounds check for the four taps.
        let q = &self.img[i..i + w + 2];
        let (a0, a1, b0, b1) = (q[0], q[1], q[w], q[w + 1]);
        let a = a0 + fx * (a1 - a0);
        let b = b0 + fx * (b1 - b0);
        a + fy * (b - a)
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
/// its 2×2 nearest coarse pixels with weights ¾/¼ — and displacements ×2. Separable: each fine
/// row is first interpolated vertically at coarse width, then doubled horizontally.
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
    let mut tmp = [0.0f32; MAX_SIDE];
    let tmp = &mut tmp[..sw];
    for y in 0..dh {
        // Fine row y sits at coarse (y − ½)/2: its two neighbour rows and the first's weight.
        let i = y / 2;
        let (r0, r1, wy) = if y.is_multiple_of(2) {
            (i.saturating_sub(1), i.min(sh - 1), 0.25)
        } else {
            (i, (i + 1).min(sh - 1), 0.75)
        };
        for (src, dst) in [(su, &mut du[y * dw..][..dw]), (sv, &mut dv[y * dw..][..dw])] {
            let (a, b) = (&src[r0 * sw..][..sw], &src[r1 * sw..][..sw]);
            for ((t, &a), &b) in tmp.iter_mut().zip(a).zip(b) {
                *t = 2.0 * (wy * a + (1.0 - wy) * b);
            }
            double_row(tmp, dst);
        }
    }
}

/// Bilinear doubling of one row (`dst.len() ∈ {2·src.len() − 1, 2·src.len()}`): fine `2i` is
/// `¼ src[i−1] + ¾ src[i]`, fine `2i + 1` is `¾ src[i] + ¼ src[i+1]`, clamped at the ends.
fn double_row(src: &[f32], dst: &mut [f32]) {
    let n = src.len();
    dst[0] = src[0];
    if n >= 2 {
        for (d, s) in dst[1..].chunks_exact_mut(2).zip(src.windows(2)) {
            d[0] = 0.75 * s[0] + 0.25 * s[1];
            d[1] = 0.25 * s[0] + 0.75 * s[1];
        }
    }
    if dst.len() == 2 * n {
        dst[2 * n - 1] = src[n - 1];
    }
}
