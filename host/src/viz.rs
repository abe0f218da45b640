//! Pixel-motion pictures as in the paper's figures: a colour wheel (hue = direction,
//! saturation = magnitude) and arrows overlaid on the frame.

use half::f16;
use image::{Rgb, RgbImage};
use ltm_core::config::ImageShape;
use ltm_core::motion;

/// Decodes an encoded `[2, H, W]` flow into per-pixel `(dx, dy)` in pixels.
pub fn decode_flow(shape: ImageShape, flow: &[f16]) -> Vec<(f32, f32)> {
    let n = shape.pixels();
    (0..n)
        .map(|i| {
            let dx = flow.get(i).map_or(0.0, |v| motion::decode(v.to_f32(), shape.width));
            let dy = flow.get(n + i).map_or(0.0, |v| motion::decode(v.to_f32(), shape.height));
            (dx, dy)
        })
        .collect()
}

fn hsv(h: f32, s: f32, v: f32) -> [u8; 3] {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let c = v * s;
    let x = c * (1.0 - (h6 % 2.0 - 1.0).abs());
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [((r + m) * 255.0) as u8, ((g + m) * 255.0) as u8, ((b + m) * 255.0) as u8]
}

/// Colour-wheel image of a decoded flow; `max_mag` pixels is full saturation
/// (`None`: the field's own maximum).
pub fn flow_to_color(shape: ImageShape, d: &[(f32, f32)], max_mag: Option<f32>) -> RgbImage {
    let max = max_mag.unwrap_or_else(|| d.iter().map(|(x, y)| x.hypot(*y)).fold(1e-6, f32::max));
    RgbImage::from_fn(shape.width as u32, shape.height as u32, |x, y| {
        let (dx, dy) = d.get(y as usize * shape.width + x as usize).copied().unwrap_or((0.0, 0.0));
        let mag = (dx.hypot(dy) / max).min(1.0);
        let hue = (dy.atan2(dx) / core::f32::consts::TAU).rem_euclid(1.0);
        Rgb(hsv(hue, mag, 1.0))
    })
}

fn line(img: &mut RgbImage, (x0, y0): (f32, f32), (x1, y1): (f32, f32), c: Rgb<u8>) {
    let steps = (x1 - x0).abs().max((y1 - y0).abs()).ceil().max(1.0) as usize;
    for s in 0..=steps {
        let t = s as f32 / steps as f32;
        let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
        if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
            img.put_pixel(x as u32, y as u32, c);
        }
    }
}

/// Draws arrows of the decoded flow on `img` (which may be upscaled by `scale` from `shape`)
/// every `stride` source pixels, skipping motions shorter than `min_len` pixels.
pub fn draw_arrows(img: &mut RgbImage, shape: ImageShape, d: &[(f32, f32)], scale: f32, stride: usize, min_len: f32) {
    let stride = stride.max(1);
    for y in (stride / 2..shape.height).step_by(stride) {
        for x in (stride / 2..shape.width).step_by(stride) {
            let Some(&(dx, dy)) = d.get(y * shape.width + x) else { continue };
            let len = dx.hypot(dy);
            if len < min_len {
                continue;
            }
            let hue = (dy.atan2(dx) / core::f32::consts::TAU).rem_euclid(1.0);
            let c = Rgb(hsv(hue, 1.0, 1.0));
            let p0 = ((x as f32 + 0.5) * scale, (y as f32 + 0.5) * scale);
            let p1 = (p0.0 + dx * scale, p0.1 + dy * scale);
            line(img, p0, p1, c);
            // arrow head: two short strokes back from the tip
            let (ux, uy) = (dx / len, dy / len);
            let h = (3.0 * scale).min(len * scale * 0.5);
            for (sx, sy) in [(-uy, ux), (uy, -ux)] {
                line(img, p1, (p1.0 - h * (ux - 0.5 * sx), p1.1 - h * (uy - 0.5 * sy)), c);
            }
        }
    }
}

/// The paper-style picture: the frame with motion arrows (every `stride` pixels) on the left,
/// the colour wheel of the same field on the right, both upscaled by `scale`.
pub fn frame_and_wheel(
    shape: ImageShape,
    frame: &[u8],
    d: &[(f32, f32)],
    scale: u32,
    stride: usize,
    max_mag: Option<f32>,
) -> RgbImage {
    let mut left = frame_image(shape, frame, scale);
    draw_arrows(&mut left, shape, d, scale as f32, stride, 0.25);
    let right = image::imageops::resize(
        &flow_to_color(shape, d, max_mag),
        left.width(),
        left.height(),
        image::imageops::FilterType::Nearest,
    );
    let mut canvas = RgbImage::new(left.width() * 2, left.height());
    image::imageops::replace(&mut canvas, &left, 0, 0);
    image::imageops::replace(&mut canvas, &right, i64::from(left.width()), 0);
    canvas
}

/// An interleaved RGB frame as an image, upscaled by an integer factor (nearest).
pub fn frame_image(shape: ImageShape, frame: &[u8], scale: u32) -> RgbImage {
    let s = scale.max(1);
    RgbImage::from_fn(shape.width as u32 * s, shape.height as u32 * s, |x, y| {
        let i = 3 * ((y / s) as usize * shape.width + (x / s) as usize);
        match frame.get(i..i + 3) {
            Some(&[r, g, b]) => Rgb([r, g, b]),
            _ => Rgb([0, 0, 0]),
        }
    })
}
