//! The deadline monitor: per-task execution times in fixed-size log histograms (4 buckets
//! per octave of nanoseconds, so a percentile is exact to within 25 %), worst case and
//! overrun counts against each task's budget.

use core::fmt;

/// Buckets per histogram: 4 per octave up to 2^37 ns (≈ 137 s).
pub const BUCKETS: usize = 144;

/// Execution times of one task.
#[derive(Debug, Clone, Copy)]
pub struct Histogram {
    counts: [u32; BUCKETS],
    n: u64,
    worst_ns: u64,
    sum_ns: u64,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

const fn bucket(ns: u64) -> usize {
    if ns < 4 {
        return ns as usize;
    }
    let msb = 63 - ns.leading_zeros() as usize;
    let sub = ((ns >> (msb - 2)) & 3) as usize;
    let i = 4 * (msb - 1) + sub;
    if i < BUCKETS { i } else { BUCKETS - 1 }
}

/// Largest value of bucket `i`.
const fn upper(i: usize) -> u64 {
    if i < 4 {
        return i as u64;
    }
    let msb = i / 4 + 1;
    let sub = (i % 4) as u64;
    ((4 + sub) << (msb - 2)) + (1u64 << (msb - 2)) - 1
}

impl Histogram {
    /// Empty.
    pub const fn new() -> Self {
        Histogram { counts: [0; BUCKETS], n: 0, worst_ns: 0, sum_ns: 0 }
    }
    /// Adds one execution time.
    pub fn record(&mut self, ns: u64) {
        let b = bucket(ns);
        self.counts[b] = self.counts[b].saturating_add(1);
        self.n += 1;
        self.sum_ns = self.sum_ns.saturating_add(ns);
        self.worst_ns = self.worst_ns.max(ns);
    }
    /// Samples recorded.
    pub const fn count(&self) -> u64 {
        self.n
    }
    /// The longest time seen (ns).
    pub const fn worst_ns(&self) -> u64 {
        self.worst_ns
    }
    /// Mean (ns); 0 when empty.
    pub const fn mean_ns(&self) -> u64 {
        match self.sum_ns.checked_div(self.n) {
            Some(m) => m,
            None => 0,
        }
    }
    /// The `q`-quantile (0..=1) as its bucket's upper bound, capped at the worst time (ns).
    pub fn quantile_ns(&self, q: f32) -> u64 {
        if self.n == 0 {
            return 0;
        }
        let want = ((q.clamp(0.0, 1.0) * self.n as f32) as u64).clamp(1, self.n);
        let mut seen = 0u64;
        for (i, &c) in self.counts.iter().enumerate() {
            seen += u64::from(c);
            if seen >= want {
                return upper(i).min(self.worst_ns);
            }
        }
        self.worst_ns
    }
}

/// The tasks the monitor tracks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Task {
    /// Reading and checking the camera frame on the bus.
    Sensor,
    /// The controller step: System 1 (LTM-H), dense flow at forecast steps, the link.
    Control,
    /// Supervisor and actuator command.
    Actuator,
    /// The whole control-task tick (budget: one period).
    Tick,
    /// One System-2 forecast on the inference core / co-processor (budget: k periods).
    System2,
}

impl Task {
    /// Every task, in table order.
    pub const ALL: [Task; 5] = [Task::Sensor, Task::Control, Task::Actuator, Task::Tick, Task::System2];
    /// Row name.
    pub const fn name(self) -> &'static str {
        match self {
            Task::Sensor => "sensor",
            Task::Control => "control (sys1)",
            Task::Actuator => "actuator",
            Task::Tick => "tick (total)",
            Task::System2 => "system2",
        }
    }
}

/// One task's statistics and budget.
#[derive(Debug, Clone, Copy, Default)]
pub struct TaskStats {
    /// Execution times.
    pub hist: Histogram,
    /// Budget (ns).
    pub budget_ns: u64,
    /// Runs longer than the budget.
    pub overruns: u64,
}

/// Per-task execution statistics. Times are multiplied by `cpu_factor` (a slower target
/// CPU than the host's) before they are recorded.
#[derive(Debug, Clone, Copy)]
pub struct DeadlineMonitor {
    tasks: [TaskStats; 5],
    cpu_factor: f32,
}

impl DeadlineMonitor {
    /// Budgets from the period and the System-2 cadence `k`: sensor 10 %, control 80 %,
    /// actuator 10 %, tick 100 % of a period; System 2 `k` periods.
    pub fn new(period_us: u32, k: u32, cpu_factor: f32) -> Self {
        let p = u64::from(period_us) * 1000;
        let budgets = [p / 10, p * 8 / 10, p / 10, p, p * u64::from(k.max(1))];
        let mut tasks = [TaskStats::default(); 5];
        for (t, b) in tasks.iter_mut().zip(budgets) {
            t.budget_ns = b;
        }
        let cpu_factor = if cpu_factor.is_finite() && cpu_factor > 0.0 { cpu_factor } else { 1.0 };
        DeadlineMonitor { tasks, cpu_factor }
    }

    /// The CPU factor in use.
    pub fn cpu_factor(&self) -> f32 {
        self.cpu_factor
    }

    /// `ns` measured on the host, scaled to the target.
    pub fn scale(&self, ns: u64) -> u64 {
        (ns as f64 * f64::from(self.cpu_factor)) as u64
    }

    /// Records one run of `task` that took `ns` on the host; returns the scaled time.
    pub fn record(&mut self, task: Task, ns: u64) -> u64 {
        let ns = self.scale(ns);
        let t = &mut self.tasks[task as usize];
        t.hist.record(ns);
        if ns > t.budget_ns {
            t.overruns += 1;
        }
        ns
    }

    /// Statistics of `task`.
    pub fn stats(&self, task: Task) -> &TaskStats {
        &self.tasks[task as usize]
    }
}

struct Ms(u64);

impl fmt::Display for Ms {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        use core::fmt::Write as _;
        let us = self.0 / 1000;
        let mut s: heapless::String<24> = heapless::String::new();
        let _ = write!(s, "{}.{:03}", us / 1000, us % 1000);
        f.pad(&s)
    }
}

impl fmt::Display for DeadlineMonitor {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "deadline table (ms, execution time x cpu factor {:.2}; percentiles to within 25 %)",
            self.cpu_factor
        )?;
        writeln!(
            f,
            "  {:<15} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8}",
            "task", "runs", "mean", "p50", "p99", "worst", "budget", "overruns"
        )?;
        for (i, task) in Task::ALL.iter().enumerate() {
            let t = &self.tasks[i];
            let h = &t.hist;
            write!(
                f,
                "  {:<15} {:>6} {:>9} {:>9} {:>9} {:>9} {:>9} {:>8}",
                task.name(),
                h.count(),
                Ms(h.mean_ns()),
                Ms(h.quantile_ns(0.5)),
                Ms(h.quantile_ns(0.99)),
                Ms(h.worst_ns()),
                Ms(t.budget_ns),
                t.overruns
            )?;
            if i + 1 < Task::ALL.len() {
                writeln!(f)?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn buckets_cover_their_values() {
        for v in [0u64, 1, 3, 4, 5, 7, 8, 9, 15, 16, 100, 1_000, 12_345, 1 << 30, 987_654_321] {
            let b = bucket(v);
            assert!(upper(b) >= v, "{v} in bucket {b} with upper {}", upper(b));
            if b > 0 {
                assert!(upper(b - 1) < v, "{v}: bucket {b} too high");
            }
            assert!(upper(b) as f64 <= v.max(4) as f64 * 1.25 + 1.0, "{v}: bucket too wide");
        }
    }

    #[test]
    fn quantiles_and_overruns() {
        let mut m = DeadlineMonitor::new(10_000, 10, 2.0);
        for i in 0..100u64 {
            m.record(Task::Tick, 1_000_000 + i * 10_000); // 1.0..1.99 ms, x2
        }
        m.record(Task::Tick, 8_000_000); // 16 ms: one overrun of 10 ms
        let s = m.stats(Task::Tick);
        assert_eq!(s.overruns, 1);
        assert_eq!(s.hist.worst_ns(), 16_000_000);
        let p50 = s.hist.quantile_ns(0.5);
        assert!((2_900_000..=3_700_000).contains(&p50), "{p50}");
        assert_eq!(s.hist.quantile_ns(1.0), 16_000_000);
    }
}
