//! Storage a buffer holder can borrow or own, the way smoltcp's `ManagedSlice` does.
//!
//! Firmware hands the core `&'static mut` slices carved out of its memory map; a host that
//! builds and drops controllers (an evaluation pool, a server with one controller per
//! connection) hands it `Vec`s, which are freed with the holder. The core reads both the
//! same way, through `Deref<Target = [T]>`, and never grows or shrinks either: the length is
//! checked once, at construction.
//!
//! ```
//! use ltm_core::storage::Storage;
//!
//! let mut stat = [0u8; 4];
//! let borrowed: Storage<'_, u8> = (&mut stat[..]).into(); // firmware: a static
//! let owned: Storage<'static, u8> = std::vec![0u8; 4].into(); // host: freed on drop
//! assert_eq!(borrowed.len(), owned.len());
//! assert!(!borrowed.is_owned() && owned.is_owned());
//! ```

use core::fmt;
use core::ops::{Deref, DerefMut};

/// A fixed-length slice, borrowed for `'a` or (with the `alloc` feature) owned.
pub enum Storage<'a, T> {
    /// Caller memory (a firmware static, a stack array).
    Borrowed(&'a mut [T]),
    /// Heap memory this holder frees when it drops.
    #[cfg(feature = "alloc")]
    Owned(alloc::vec::Vec<T>),
}

impl<T> Storage<'_, T> {
    /// Whether this is heap memory the holder owns.
    pub fn is_owned(&self) -> bool {
        match self {
            Storage::Borrowed(_) => false,
            #[cfg(feature = "alloc")]
            Storage::Owned(_) => true,
        }
    }
}

#[cfg(feature = "alloc")]
impl<T: Clone> Storage<'static, T> {
    /// `n` copies of `v` on the heap.
    pub fn filled(v: T, n: usize) -> Self {
        Storage::Owned(alloc::vec![v; n])
    }
}

impl<T> Deref for Storage<'_, T> {
    type Target = [T];
    fn deref(&self) -> &[T] {
        match self {
            Storage::Borrowed(s) => s,
            #[cfg(feature = "alloc")]
            Storage::Owned(v) => v,
        }
    }
}

impl<T> DerefMut for Storage<'_, T> {
    fn deref_mut(&mut self) -> &mut [T] {
        match self {
            Storage::Borrowed(s) => s,
            #[cfg(feature = "alloc")]
            Storage::Owned(v) => v,
        }
    }
}

impl<'a, T> From<&'a mut [T]> for Storage<'a, T> {
    fn from(s: &'a mut [T]) -> Self {
        Storage::Borrowed(s)
    }
}

impl<'a, T, const N: usize> From<&'a mut [T; N]> for Storage<'a, T> {
    fn from(s: &'a mut [T; N]) -> Self {
        Storage::Borrowed(s)
    }
}

#[cfg(feature = "alloc")]
impl<'a, T> From<&'a mut alloc::vec::Vec<T>> for Storage<'a, T> {
    /// Borrows the `Vec`'s elements (its length is fixed from here on).
    fn from(v: &'a mut alloc::vec::Vec<T>) -> Self {
        Storage::Borrowed(v)
    }
}

#[cfg(feature = "alloc")]
impl<T> From<alloc::vec::Vec<T>> for Storage<'static, T> {
    fn from(v: alloc::vec::Vec<T>) -> Self {
        Storage::Owned(v)
    }
}

impl<T> fmt::Debug for Storage<'_, T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let kind = if self.is_owned() { "Owned" } else { "Borrowed" };
        write!(f, "Storage::{kind}(len {})", self.len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn both_forms_read_and_write_the_same() {
        let mut a = [1u16, 2, 3];
        let mut b: Storage<'_, u16> = (&mut a).into();
        let mut c: Storage<'static, u16> = std::vec![1u16, 2, 3].into();
        b[1] = 7;
        c[1] = 7;
        assert_eq!(&*b, &*c);
        assert_eq!(std::format!("{b:?} {c:?}"), "Storage::Borrowed(len 3) Storage::Owned(len 3)");
        drop(b);
        assert_eq!(a, [1, 7, 3], "a borrowed write lands in the caller's memory");
    }
}
