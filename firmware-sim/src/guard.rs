//! The per-task allocation guard: the global allocator counts allocations per task tag, and
//! after init the control task (`Tag::Control`) may not allocate at all: such an allocation
//! fails and the process aborts.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Who is running: the allocator's accounting tag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Tag {
    /// The firmware's control task: no allocation after init.
    Control = 0,
    /// Physics, rendering, printing: outside the firmware.
    World = 1,
    /// System 2 (tract inference task / co-processor): allowed, counted.
    Inference = 2,
}

thread_local! {
    static TAG: Cell<u8> = const { Cell::new(0) };
}

static LOCKED: AtomicBool = AtomicBool::new(false);
static ALLOCS: [AtomicU64; 3] = [AtomicU64::new(0), AtomicU64::new(0), AtomicU64::new(0)];
static BYTES: [AtomicU64; 3] = [AtomicU64::new(0), AtomicU64::new(0), AtomicU64::new(0)];
static REFUSED: AtomicU64 = AtomicU64::new(0);

struct GuardAlloc;

unsafe impl GlobalAlloc for GuardAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let tag = TAG.try_with(Cell::get).unwrap_or(Tag::World as u8) as usize;
        if tag == Tag::Control as usize && LOCKED.load(Ordering::Relaxed) {
            REFUSED.fetch_add(1, Ordering::Relaxed);
            return std::ptr::null_mut();
        }
        ALLOCS[tag.min(2)].fetch_add(1, Ordering::Relaxed);
        BYTES[tag.min(2)].fetch_add(layout.size() as u64, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: GuardAlloc = GuardAlloc;

/// Runs `f` under `tag`.
pub fn tagged<T>(tag: Tag, f: impl FnOnce() -> T) -> T {
    let old = TAG.with(|t| t.replace(tag as u8));
    let r = f();
    TAG.with(|t| t.set(old));
    r
}

/// `(allocations, bytes)` so far per [`Tag`].
pub fn counts() -> [(u64, u64); 3] {
    std::array::from_fn(|i| (ALLOCS[i].load(Ordering::SeqCst), BYTES[i].load(Ordering::SeqCst)))
}

/// Locks the control task: from now on an allocation under [`Tag::Control`] aborts.
pub fn lock() {
    LOCKED.store(true, Ordering::SeqCst);
}

/// Allocations refused to the control task after the lock.
pub fn refused() -> u64 {
    REFUSED.load(Ordering::SeqCst)
}

/// Makes every later allocation of this thread count as `tag`.
pub fn set_tag(tag: Tag) {
    TAG.with(|t| t.set(tag as u8));
}
