//! Pixel formats cameras send, to interleaved RGB8: YUYV 4:2:2 and (M)JPEG.

use std::io::Cursor;

use image::ImageDecoder;
use image::codecs::jpeg::JpegDecoder;
use ltm_core::frame::FrameError;

/// YUYV 4:2:2 (`Y0 U Y1 V` per two pixels, BT.601 limited range, as UVC cameras send it) to
/// RGB8. `stride` is the bytes per source row (≥ `2 · width`, V4L2's `bytesperline`); `width`
/// must be even.
pub fn yuyv_to_rgb(src: &[u8], width: usize, height: usize, stride: usize, out: &mut [u8]) -> Result<(), FrameError> {
    if !width.is_multiple_of(2) || stride < 2 * width || out.len() != width * height * 3 {
        return Err(FrameError::Length);
    }
    if height > 0 && src.len() < stride * (height - 1) + 2 * width {
        return Err(FrameError::Undecodable);
    }
    for (y, row_out) in out.chunks_exact_mut(width * 3).enumerate() {
        let row = &src[y * stride..y * stride + 2 * width];
        for (quad, px) in row.chunks_exact(4).zip(row_out.chunks_exact_mut(6)) {
            let (u, v) = (i32::from(quad[1]) - 128, i32::from(quad[3]) - 128);
            // fixed point (× 256) BT.601: R = 1.164 (Y−16) + 1.596 V, G = … − 0.392 U − 0.813 V,
            // B = … + 2.017 U
            let (ru, gu, bu) = (409 * v, -100 * u - 208 * v, 516 * u);
            for (k, &yy) in [quad[0], quad[2]].iter().enumerate() {
                let c = 298 * (i32::from(yy) - 16) + 128;
                px[3 * k] = clamp8((c + ru) >> 8);
                px[3 * k + 1] = clamp8((c + gu) >> 8);
                px[3 * k + 2] = clamp8((c + bu) >> 8);
            }
        }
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
    if out.len() != width * height * 3 {
        return Err(FrameError::Length);
    }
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
