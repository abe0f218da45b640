//! Pixel formats cameras send, to interleaved RGB8: YUYV 4:2:2 and (M)JPEG.

use std::io::Cursor;

use image::ImageDecoder;
use image::codecs::jpeg::JpegDecoder;
use ltm_core::frame::{FrameError, check_rgb_len};

use crate::geometry::{Geometry, area_taps};

/// YUYV 4:2:2 (`Y0 U Y1 V` per two pixels, BT.601 limited range, as UVC cameras send it) to
/// RGB8. `stride` is the bytes per source row (≥ `2 · width`, V4L2's `bytesperline`); `width`
/// must be even.
pub fn yuyv_to_rgb(src: &[u8], width: usize, height: usize, stride: usize, out: &mut [u8]) -> Result<(), FrameError> {
    check_rgb_len((width, height), out)?;
    check_yuyv(src, width, height, stride)?;
    for (y, row_out) in out.chunks_exact_mut(width * 3).enumerate() {
        let row = &src[y * stride..y * stride + 2 * width];
        for (q, o) in row.as_chunks::<4>().0.iter().zip(row_out.as_chunks_mut::<6>().0) {
            // fixed point (× 256) BT.601: R = 1.164 (Y−16) + 1.596 V, G = … − 0.392 U − 0.813 V,
            // B = … + 2.017 U; +128 rounds
            let (u, v) = (i32::from(q[1]) - 128, i32::from(q[3]) - 128);
            let (r, g, b) = (409 * v + 128, -100 * u - 208 * v + 128, 516 * u + 128);
            let (c0, c1) = (298 * (i32::from(q[0]) - 16), 298 * (i32::from(q[2]) - 16));
            o[0] = clamp8((c0 + r) >> 8);
            o[1] = clamp8((c0 + g) >> 8);
            o[2] = clamp8((c0 + b) >> 8);
            o[3] = clamp8((c1 + r) >> 8);
            o[4] = clamp8((c1 + g) >> 8);
            o[5] = clamp8((c1 + b) >> 8);
        }
    }
    Ok(())
}

/// YUYV straight to the model's square frame: the centre crop of Y, U and V area-averaged to
/// `g.side` (chroma at its own half horizontal resolution), then converted — 4,096 colour
/// conversions instead of 307,200 for a 640×480 camera. Resampling and the affine BT.601 map
/// commute, so this differs from converting first only where colours clip (at most a few
/// levels; `tests::fused_matches_convert_then_resize`).
pub fn yuyv_to_square(src: &[u8], stride: usize, g: &Geometry, out: &mut [u8]) -> Result<(), FrameError> {
    let (w, h) = g.src;
    let n = g.side;
    check_rgb_len((n, n), out)?;
    check_yuyv(src, w, h, stride)?;
    let taps = area_taps(g.crop_side, n);
    // per output column: luma taps over pixels, chroma taps over pixel pairs (as luma taps
    // applied to the pair each pixel belongs to)
    let (mut yrow, mut urow, mut vrow) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
    let (mut ya, mut ua, mut va) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
    for (oy, (y0, wy)) in taps.iter().enumerate() {
        ya.fill(0.0);
        ua.fill(0.0);
        va.fill(0.0);
        for (k, &wk) in wy.iter().enumerate() {
            let line = &src[(g.crop.1 + y0 + k) * stride..][..2 * w];
            for (ox, (x0, wx)) in taps.iter().enumerate() {
                let (mut ys, mut us, mut vs) = (0f32, 0f32, 0f32);
                for (j, &wv) in wx.iter().enumerate() {
                    let x = g.crop.0 + x0 + j;
                    let pair = 4 * (x / 2);
                    ys += wv * f32::from(line[2 * x]);
                    us += wv * f32::from(line[pair + 1]);
                    vs += wv * f32::from(line[pair + 3]);
                }
                yrow[ox] = ys;
                urow[ox] = us;
                vrow[ox] = vs;
            }
            for i in 0..n {
                ya[i] += wk * yrow[i];
                ua[i] += wk * urow[i];
                va[i] += wk * vrow[i];
            }
        }
        for (i, o) in out[oy * n * 3..(oy + 1) * n * 3].chunks_exact_mut(3).enumerate() {
            let (c, u, v) = (1.164 * (ya[i] - 16.0), ua[i] - 128.0, va[i] - 128.0);
            o[0] = (c + 1.596 * v).round().clamp(0.0, 255.0) as u8;
            o[1] = (c - 0.391 * u - 0.813 * v).round().clamp(0.0, 255.0) as u8;
            o[2] = (c + 2.018 * u).round().clamp(0.0, 255.0) as u8;
        }
    }
    Ok(())
}

/// A YUYV buffer of `width × height` with rows `stride` bytes apart: even width and a stride
/// that holds a row (`Length`, the caller's shapes), and enough bytes (`Undecodable`, the data).
fn check_yuyv(src: &[u8], width: usize, height: usize, stride: usize) -> Result<(), FrameError> {
    if !width.is_multiple_of(2) || stride < 2 * width {
        return Err(FrameError::Length);
    }
    if height > 0 && src.len() < stride * (height - 1) + 2 * width {
        return Err(FrameError::Undecodable);
    }
    Ok(())
}

fn clamp8(v: i32) -> u8 {
    v.clamp(0, 255) as u8
}

/// RGB8 to YUYV (the inverse of [`yuyv_to_rgb`], for tests and the synthetic camera): each
/// pixel pair shares the mean chroma.
pub fn rgb_to_yuyv(rgb: &[u8], width: usize, height: usize) -> Vec<u8> {
    let mut out = vec![0u8; width * height * 2];
    for (px, quad) in rgb.chunks_exact(6).zip(out.chunks_exact_mut(4)) {
        let yuv = |p: &[u8]| {
            let (r, g, b) = (f32::from(p[0]), f32::from(p[1]), f32::from(p[2]));
            let y = 16.0 + 0.257 * r + 0.504 * g + 0.098 * b;
            let u = 128.0 - 0.148 * r - 0.291 * g + 0.439 * b;
            let v = 128.0 + 0.439 * r - 0.368 * g - 0.071 * b;
            (y, u, v)
        };
        let (y0, u0, v0) = yuv(&px[..3]);
        let (y1, u1, v1) = yuv(&px[3..]);
        let q = |v: f32| v.round().clamp(0.0, 255.0) as u8;
        quad.copy_from_slice(&[q(y0), q((u0 + u1) / 2.0), q(y1), q((v0 + v1) / 2.0)]);
    }
    out
}

/// Decodes one (M)JPEG frame into `out`, which must hold `width · height · 3` bytes of the
/// size the stream promised. Cameras' MJPEG without Huffman tables decodes too (the standard
/// tables are filled in). Greyscale JPEG is expanded to RGB.
pub fn decode_jpeg(data: &[u8], width: usize, height: usize, out: &mut [u8]) -> Result<(), FrameError> {
    check_rgb_len((width, height), out)?;
    let dec = JpegDecoder::new(Cursor::new(data)).map_err(|_| FrameError::Undecodable)?;
    let (w, h) = dec.dimensions();
    if (w as usize, h as usize) != (width, height) {
        return Err(FrameError::Undecodable);
    }
    match dec.color_type() {
        image::ColorType::Rgb8 => dec.read_image(out).map_err(|_| FrameError::Undecodable),
        image::ColorType::L8 => {
            let mut grey = vec![0u8; width * height];
            dec.read_image(&mut grey).map_err(|_| FrameError::Undecodable)?;
            for (px, &g) in out.chunks_exact_mut(3).zip(&grey) {
                px.fill(g);
            }
            Ok(())
        }
        _ => Err(FrameError::Unsupported),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuyv_known_colours() {
        // BT.601 limited range: black (16,128,128), white (235,128,128), pure red (81,90,240)
        let src = [16, 128, 235, 128, 81, 90, 81, 240];
        let mut out = [0u8; 12];
        yuyv_to_rgb(&src, 4, 1, 8, &mut out).unwrap();
        assert_eq!(&out[..6], &[0, 0, 0, 255, 255, 255]);
        let red = &out[6..9];
        assert!(red[0] >= 253 && red[1] <= 2 && red[2] <= 2, "red came out {red:?}");
    }

    #[test]
    fn yuyv_round_trip_and_stride() {
        let (w, h) = (8, 3);
        let rgb: Vec<u8> = (0..w * h).flat_map(|i| [(i * 9) as u8, 200 - (i * 5) as u8, 60]).collect();
        // pairs of equal pixels keep their chroma exactly, so compare on a pair-constant image
        let rgb: Vec<u8> = rgb.chunks(6).flat_map(|p| [p[0], p[1], p[2], p[0], p[1], p[2]]).collect();
        let yuyv = rgb_to_yuyv(&rgb, w, h);
        // rows padded to 24 bytes, as a driver with bytesperline > 2·width sends them
        let stride = 2 * w + 8;
        let mut padded = vec![0xAAu8; stride * h];
        for y in 0..h {
            padded[y * stride..y * stride + 2 * w].copy_from_slice(&yuyv[y * 2 * w..(y + 1) * 2 * w]);
        }
        let mut out = vec![0u8; w * h * 3];
        yuyv_to_rgb(&padded, w, h, stride, &mut out).unwrap();
        let worst = rgb.iter().zip(&out).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
        assert!(worst <= 3, "round trip off by {worst}");
    }

    #[test]
    fn fused_matches_convert_then_resize() {
        let (w, h) = (160, 120);
        let mut rgb = vec![0u8; w * h * 3];
        crate::camera::synthetic::SyntheticSource::new(w, h, 30.0, None).draw(3, &mut rgb);
        let yuyv = rgb_to_yuyv(&rgb, w, h);
        let g = Geometry::new(w, h, 64).unwrap();
        let mut full = vec![0u8; w * h * 3];
        yuyv_to_rgb(&yuyv, w, h, 2 * w, &mut full).unwrap();
        let (mut a, mut b) = (vec![0u8; 64 * 64 * 3], vec![0u8; 64 * 64 * 3]);
        g.rgb(&full, &mut a);
        yuyv_to_square(&yuyv, 2 * w, &g, &mut b).unwrap();
        let diff: Vec<u8> = a.iter().zip(&b).map(|(x, y)| x.abs_diff(*y)).collect();
        let mean = diff.iter().map(|&d| f64::from(d)).sum::<f64>() / diff.len() as f64;
        assert!(*diff.iter().max().unwrap() <= 6 && mean < 0.6, "max {:?} mean {mean}", diff.iter().max());
    }

    #[test]
    fn yuyv_refuses_bad_shapes() {
        let mut out = [0u8; 9];
        assert_eq!(yuyv_to_rgb(&[0; 6], 3, 1, 6, &mut out), Err(FrameError::Length), "odd width");
        let mut out = [0u8; 24];
        assert_eq!(yuyv_to_rgb(&[0; 10], 4, 2, 8, &mut out), Err(FrameError::Undecodable), "short data");
    }

    #[test]
    fn jpeg_decodes_into_the_buffer_and_refuses_garbage() {
        let (w, h) = (16u32, 8u32);
        let img = image::RgbImage::from_fn(w, h, |x, y| image::Rgb([(x * 16) as u8, (y * 32) as u8, 128]));
        let mut jpg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpg, 95).encode_image(&img).unwrap();
        let mut out = vec![0u8; (w * h * 3) as usize];
        decode_jpeg(&jpg, w as usize, h as usize, &mut out).unwrap();
        let worst = img.as_raw().iter().zip(&out).map(|(a, b)| a.abs_diff(*b)).max().unwrap();
        assert!(worst <= 12, "JPEG q95 off by {worst}");
        assert_eq!(decode_jpeg(&jpg[..40], 16, 8, &mut out), Err(FrameError::Undecodable));
        assert_eq!(
            decode_jpeg(&jpg, 8, 16, &mut vec![0; 384]),
            Err(FrameError::Undecodable),
            "size the stream did not promise"
        );
        assert_eq!(decode_jpeg(b"not a jpeg", 16, 8, &mut out), Err(FrameError::Undecodable));
    }
}
