//! `static` buffers handed out once, like `static_cell::StaticCell`.

use std::cell::UnsafeCell;
use std::sync::atomic::{AtomicBool, Ordering};

/// `N` elements of `T` in static storage, borrowable mutably exactly once.
pub struct StaticBuf<T, const N: usize> {
    taken: AtomicBool,
    data: UnsafeCell<[T; N]>,
}

// SAFETY: the data is reachable only through `take`, which hands out one `&mut` ever.
unsafe impl<T: Send, const N: usize> Sync for StaticBuf<T, N> {}

impl<T: Copy, const N: usize> StaticBuf<T, N> {
    /// All elements set to `fill`.
    pub const fn new(fill: T) -> Self {
        StaticBuf { taken: AtomicBool::new(false), data: UnsafeCell::new([fill; N]) }
    }

    /// The buffer, the first time; `None` afterwards.
    #[allow(clippy::mut_from_ref)] // the `taken` flag makes this the only `&mut`, ever
    pub fn take(&'static self) -> Option<&'static mut [T]> {
        if self.taken.swap(true, Ordering::AcqRel) {
            return None;
        }
        // SAFETY: `taken` was false, so no other reference to `data` exists or ever will.
        Some(unsafe { &mut *self.data.get() })
    }
}
