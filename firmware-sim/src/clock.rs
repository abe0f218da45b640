//! Virtual time: the loop's clock advances by one period per tick, whatever the host does.
//! Execution times are read from a [`Timer`] (wall clock on the host, a cycle counter on a
//! board) and only feed the deadline monitor.

/// A monotonic nanosecond counter (the host's `Instant`, a board's DWT cycle counter).
pub trait Timer {
    /// Nanoseconds since an arbitrary origin.
    fn now_ns(&mut self) -> u64;
}

/// The fixed-rate loop's clock.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VirtualClock {
    period_us: u32,
    tick: u64,
}

impl VirtualClock {
    /// A clock at tick 0 with `period_us` per tick (at least 1).
    pub const fn new(period_us: u32) -> Self {
        VirtualClock { period_us: if period_us == 0 { 1 } else { period_us }, tick: 0 }
    }
    /// The current tick.
    pub const fn tick(&self) -> u64 {
        self.tick
    }
    /// Microseconds per tick.
    pub const fn period_us(&self) -> u32 {
        self.period_us
    }
    /// Virtual microseconds since start.
    pub const fn now_us(&self) -> u64 {
        self.tick * self.period_us as u64
    }
    /// Ends the current tick.
    pub fn advance(&mut self) {
        self.tick += 1;
    }
    /// Ticks that `ns` of execution span, rounded up (0 for 0 ns).
    pub const fn ticks_for_ns(&self, ns: u64) -> u64 {
        let p = self.period_us as u64 * 1000;
        ns.div_ceil(p)
    }
    /// Ticks in `ms` milliseconds, rounded up.
    pub const fn ticks_for_ms(&self, ms: u32) -> u64 {
        self.ticks_for_ns(ms as u64 * 1_000_000)
    }
}
