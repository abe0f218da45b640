//! Pixel-motion encoding (paper §3.2 "Calculating Pixel Motion Ground-truth" and appendix
//! "Relative Pixel Motion").
//!
//! A motion field y(i, j) has two channels `[dx, dy]`: for every pixel p of frame x_i, the
//! point it shows is at `p + (dx, dy)` in frame x_j (dx to the right, dy downwards, pixels).
//! Motion is always expressed relative to the **current** frame: the forecast is
//! y(i, i+k), and the previous motion handed to System 2 is y(i, i−k) (x_i → x_{i−k}), not
//! y(i−k, i).
//!
//! Encoded value per channel, with side `S` (width for dx, height for dy):
//! `enc = clamp(0.5 + d / (2 · MOTION_RANGE · S), 0, 1)`, so zero motion is exactly 0.5 and
//! `±MOTION_RANGE · S` pixels saturate to 0 / 1. Model space is `2·enc − 1 = d / (MOTION_RANGE · S)`.

use crate::config::{ImageShape, MOTION_RANGE};
use crate::error::{Error, Slot, check_len};
use crate::scalar::Scalar;

/// Encoded value of zero motion.
pub const ZERO_MOTION: f32 = 0.5;

/// Encodes a displacement of `d` pixels along an axis of `side` pixels.
#[inline]
pub fn encode(d: f32, side: usize) -> f32 {
    let v = 0.5 + d / (2.0 * MOTION_RANGE * side as f32);
    if v.is_nan() { ZERO_MOTION } else { v.clamp(0.0, 1.0) }
}

/// Decodes an encoded value back to pixels along an axis of `side` pixels.
#[inline]
pub fn decode(enc: f32, side: usize) -> f32 {
    (enc - 0.5) * 2.0 * MOTION_RANGE * side as f32
}

/// Encoded value → model space ([-1, 1]).
#[inline]
pub fn enc_to_model(enc: f32) -> f32 {
    2.0 * enc - 1.0
}

/// Model space → encoded value, clamped to [0, 1].
#[inline]
pub fn model_to_enc(m: f32) -> f32 {
    let v = 0.5 * (m + 1.0);
    if v.is_nan() { ZERO_MOTION } else { v.clamp(0.0, 1.0) }
}

/// 8-bit colour → model space.
#[inline]
pub fn rgb_to_model(v: u8) -> f32 {
    f32::from(v) / 127.5 - 1.0
}

/// Fills an encoded flow buffer with zero motion.
pub fn fill_zero_motion<S: Scalar>(flow: &mut [S]) {
    let z = S::from_f32(ZERO_MOTION);
    flow.iter_mut().for_each(|v| *v = z);
}

/// Writes an interleaved `H×W×3` 8-bit frame as three planar model-space channels into `dst`
/// (`3·H·W` elements).
pub fn frame_to_planes<S: Scalar>(shape: ImageShape, frame: &[u8], dst: &mut [S]) -> Result<(), Error> {
    let n = shape.pixels();
    check_len(Slot::Frame, 3 * n, frame.len())?;
    check_len(Slot::Frame, 3 * n, dst.len())?;
    let (r, gb) = dst.split_at_mut(n);
    let (g, b) = gb.split_at_mut(n);
    for (((px, r), g), b) in frame.chunks_exact(3).zip(r).zip(g).zip(b) {
        if let [pr, pg, pb] = *px {
            *r = S::from_f32(rgb_to_model(pr));
            *g = S::from_f32(rgb_to_model(pg));
            *b = S::from_f32(rgb_to_model(pb));
        }
    }
    Ok(())
}

/// Copies an encoded flow field into model space (`dst`, same length).
pub fn flow_enc_to_model<S: Scalar, T: Scalar>(src: &[S], dst: &mut [T]) -> Result<(), Error> {
    check_len(Slot::Flow, src.len(), dst.len())?;
    for (s, d) in src.iter().zip(dst) {
        *d = T::from_f32(enc_to_model(s.to_f32()));
    }
    Ok(())
}

/// Copies a model-space flow field into the encoding (`dst`, same length), clamping to [0, 1].
pub fn flow_model_to_enc<S: Scalar, T: Scalar>(src: &[S], dst: &mut [T]) -> Result<(), Error> {
    check_len(Slot::Flow, src.len(), dst.len())?;
    for (s, d) in src.iter().zip(dst) {
        *d = T::from_f32(model_to_enc(s.to_f32()));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_motion_is_half_and_roundtrips() {
        assert_eq!(encode(0.0, 64), 0.5);
        for d in [-15.9f32, -3.25, 0.0, 1.0, 7.5, 15.9] {
            assert!((decode(encode(d, 64), 64) - d).abs() < 1e-5, "{d}");
        }
        // the range saturates at ±MOTION_RANGE · side
        assert_eq!(encode(100.0, 64), 1.0);
        assert_eq!(encode(-100.0, 64), 0.0);
        assert_eq!(encode(f32::NAN, 64), 0.5);
        assert_eq!(enc_to_model(encode(8.0, 64)), 0.5);
    }

    #[test]
    fn frame_planes_are_channel_first() {
        let shape = ImageShape { height: 1, width: 2 };
        let frame = [0u8, 255, 0, 255, 0, 255];
        let mut planes = [0.0f32; 6];
        frame_to_planes(shape, &frame, &mut planes).unwrap();
        assert_eq!(planes, [-1.0, 1.0, 1.0, -1.0, -1.0, 1.0]);
        assert!(matches!(
            frame_to_planes(shape, &frame[..5], &mut planes),
            Err(Error::Length { slot: Slot::Frame, expected: 6, got: 5 })
        ));
    }
}
