//! Shared helpers for the workspace's integration tests: a counting global allocator,
//! repository paths, golden-file comparison.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;

use half::f16;

/// A global allocator that counts allocations made by the current thread while armed.
/// Per-thread so the test harness's own threads do not disturb a measurement.
#[derive(Debug)]
pub struct CountingAlloc;

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<u64> = const { Cell::new(0) };
    static BYTES: Cell<u64> = const { Cell::new(0) };
}

unsafe impl GlobalAlloc for CountingAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

fn note(size: usize) {
    // try_with: TLS may be gone during thread teardown.
    let _ = ARMED.try_with(|a| {
        if a.get() {
            COUNT.with(|c| c.set(c.get() + 1));
            BYTES.with(|b| b.set(b.get() + size as u64));
        }
    });
}

/// Allocations and bytes requested by this thread while `f` ran.
/// Only meaningful in a test binary that installs [`CountingAlloc`] as `#[global_allocator]`.
pub fn count_allocs<R>(f: impl FnOnce() -> R) -> (R, u64, u64) {
    COUNT.with(|c| c.set(0));
    BYTES.with(|b| b.set(0));
    ARMED.with(|a| a.set(true));
    let r = f();
    ARMED.with(|a| a.set(false));
    (r, COUNT.with(Cell::get), BYTES.with(Cell::get))
}

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Largest absolute difference between two sequences; `+∞` when the lengths differ or any
/// difference is NaN, so a comparison against it can only pass on equal, finite data.
pub fn max_abs_diff(a: impl IntoIterator<Item = f32>, b: impl IntoIterator<Item = f32>) -> f32 {
    let (a, b): (Vec<f32>, Vec<f32>) = (a.into_iter().collect(), b.into_iter().collect());
    if a.len() != b.len() || a.is_empty() {
        return f32::INFINITY;
    }
    a.iter().zip(&b).map(|(x, y)| (x - y).abs()).fold(0.0, |m, d| if d.is_nan() { f32::INFINITY } else { m.max(d) })
}

/// f32 → f16 buffer.
pub fn to_f16(xs: &[f32]) -> Vec<f16> {
    xs.iter().map(|&x| f16::from_f32(x)).collect()
}

/// A deterministic synthetic RGB frame: smooth gradients plus a bright square.
pub fn synthetic_frame(h: usize, w: usize, phase: usize) -> Vec<u8> {
    let mut f = vec![0u8; h * w * 3];
    for y in 0..h {
        for x in 0..w {
            let i = 3 * (y * w + x);
            f[i] = (x * 255 / w.max(1)) as u8;
            f[i + 1] = (y * 255 / h.max(1)) as u8;
            let inside = (x + w - phase % w) % w < w / 4 && y > h / 3 && y < h / 3 + h / 4;
            f[i + 2] = if inside { 250 } else { 40 };
        }
    }
    f
}

/// A closed-form denoiser (`0.3·x + 0.05·cos(0.01·t + 0.1·j)` on the noisy-flow channels,
/// the same as `models/ddim_golden.py`); allocation-free.
#[derive(Debug)]
pub struct ClosedFormDenoiser {
    /// Shape it claims to be built for.
    pub shape: ltm_core::config::ImageShape,
    /// Calls so far.
    pub calls: usize,
    /// When `Some(n)`, the n-th call (0-based) writes a NaN.
    pub nan_at: Option<usize>,
}

impl ltm_core::model::Denoiser for ClosedFormDenoiser {
    fn shape(&self) -> ltm_core::config::ImageShape {
        self.shape
    }
    fn denoise(
        &mut self,
        input: &[f16],
        timestep: u32,
        _text: &[f16],
        out: &mut [f16],
    ) -> Result<(), ltm_core::ModelError> {
        for (j, (o, x)) in out.iter_mut().zip(input).enumerate() {
            let v = 0.3 * x.to_f32() + 0.05 * (0.01 * timestep as f32 + 0.1 * j as f32).cos();
            *o = f16::from_f32(v);
        }
        if self.nan_at == Some(self.calls)
            && let Some(o) = out.first_mut()
        {
            *o = f16::NAN;
        }
        self.calls += 1;
        Ok(())
    }
}
