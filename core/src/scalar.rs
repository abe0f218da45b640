//! Storage scalars. Buffers are fp16 at rest; kernels compute in f32. The sampler is generic
//! over [`Scalar`] so the same code runs on `f16` arenas in the product and on `f32` in the
//! golden tests that compare against diffusers' f32 reference.

use half::f16;

/// A value type a buffer may be stored in.
pub trait Scalar: Copy + 'static {
    /// Widen to f32 for computation.
    fn to_f32(self) -> f32;
    /// Narrow from f32 for storage (round to nearest).
    fn from_f32(v: f32) -> Self;
}

impl Scalar for f32 {
    #[inline]
    fn to_f32(self) -> f32 {
        self
    }
    #[inline]
    fn from_f32(v: f32) -> Self {
        v
    }
}

impl Scalar for f16 {
    #[inline]
    fn to_f32(self) -> f32 {
        f16::to_f32(self)
    }
    #[inline]
    fn from_f32(v: f32) -> Self {
        f16::from_f32(v)
    }
}

/// True when every element is finite.
pub fn all_finite<S: Scalar>(xs: &[S]) -> bool {
    xs.iter().all(|x| x.to_f32().is_finite())
}
