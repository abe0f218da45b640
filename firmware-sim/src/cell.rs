//! `static` storage handed out once, like `static_cell::StaticCell`.

use core::cell::UnsafeCell;
use core::mem::MaybeUninit;
use core::sync::atomic::{AtomicBool, Ordering};

/// `N` elements of `T` in static storage, borrowable mutably exactly once.
#[derive(Debug)]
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

    /// Bytes of storage.
    pub const fn bytes(&self) -> usize {
        N * core::mem::size_of::<T>()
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

/// One `T` in static storage, written once at init and then borrowed mutably forever.
#[derive(Debug)]
pub struct StaticCell<T> {
    used: AtomicBool,
    val: UnsafeCell<MaybeUninit<T>>,
}

// SAFETY: the value is reachable only through `init`, which hands out one `&mut` ever.
unsafe impl<T: Send> Sync for StaticCell<T> {}

impl<T> Default for StaticCell<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T> StaticCell<T> {
    /// An empty cell.
    pub const fn new() -> Self {
        StaticCell { used: AtomicBool::new(false), val: UnsafeCell::new(MaybeUninit::uninit()) }
    }

    /// Bytes of storage.
    pub const fn bytes(&self) -> usize {
        core::mem::size_of::<T>()
    }

    /// Moves `v` into the cell, the first time; hands `v` back afterwards.
    #[allow(clippy::mut_from_ref)] // the `used` flag makes this the only `&mut`, ever
    pub fn init(&'static self, v: T) -> Result<&'static mut T, T> {
        if self.used.swap(true, Ordering::AcqRel) {
            return Err(v);
        }
        // SAFETY: `used` was false, so no other reference to `val` exists or ever will.
        Ok(unsafe { (*self.val.get()).write(v) })
    }
}
