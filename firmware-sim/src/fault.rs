//! Faults: what can go wrong in the world, how the firmware notices, what it does about it
//! ([`RESPONSES`]) and how often it happened ([`FaultCounters`]). [`FaultPlan`] and
//! [`Injector`] are the seeded schedules the simulated world uses to make them happen.

use core::fmt;

use ltm_core::rng::NoiseRng;

/// A fault the firmware detects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FaultKind {
    /// No new camera frame when one was due.
    DroppedFrame,
    /// A frame whose capture time is older than the staleness bound.
    StaleFrame,
    /// A frame whose CRC does not match its payload.
    CorruptFrame,
    /// System 2 produced NaN/Inf.
    NanModel,
    /// The co-processor (or inference task) did not answer within the link timeout.
    CoprocSilent,
    /// The end effector does not follow the commands (actuator saturated or blocked).
    Saturation,
}

impl FaultKind {
    /// Every fault, in table order.
    pub const ALL: [FaultKind; 6] = [
        FaultKind::DroppedFrame,
        FaultKind::StaleFrame,
        FaultKind::CorruptFrame,
        FaultKind::NanModel,
        FaultKind::CoprocSilent,
        FaultKind::Saturation,
    ];
    /// CLI name (`--fault NAME:P`).
    pub const fn name(self) -> &'static str {
        match self {
            FaultKind::DroppedFrame => "drop-frames",
            FaultKind::StaleFrame => "stale-frames",
            FaultKind::CorruptFrame => "corrupt-frames",
            FaultKind::NanModel => "nan-model",
            FaultKind::CoprocSilent => "coproc-silent",
            FaultKind::Saturation => "saturation",
        }
    }
    /// The kind called `name`.
    pub fn from_name(name: &str) -> Option<FaultKind> {
        Self::ALL.iter().copied().find(|k| k.name() == name)
    }
}

/// What the firmware does at a tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Response {
    /// Act on the last accepted frame (it is still fresh enough).
    ReuseFrame,
    /// Send the hold action (no motion, gripper unchanged) this tick.
    Hold,
    /// Act on the last valid forecast although System 2 is late.
    KeepForecast,
    /// Scale the motion down by [`crate::firmware::FirmwareConfig::slow_factor`].
    SlowDown,
    /// Hold until the fault clears (latched).
    Stop,
}

impl Response {
    /// Every response, in table order.
    pub const ALL: [Response; 5] =
        [Response::ReuseFrame, Response::Hold, Response::KeepForecast, Response::SlowDown, Response::Stop];
    /// Name.
    pub const fn name(self) -> &'static str {
        match self {
            Response::ReuseFrame => "reuse-frame",
            Response::Hold => "hold",
            Response::KeepForecast => "keep-forecast",
            Response::SlowDown => "slow-down",
            Response::Stop => "stop",
        }
    }
}

/// One row of the response table.
#[derive(Debug, Clone, Copy)]
pub struct Rule {
    /// The fault.
    pub kind: FaultKind,
    /// How it is detected.
    pub detect: &'static str,
    /// The defined safe response.
    pub respond: &'static str,
    /// The responses it can lead to (first is the immediate one).
    pub responses: &'static [Response],
}

/// The defined safe response of every fault.
pub const RESPONSES: [Rule; 6] = [
    Rule {
        kind: FaultKind::DroppedFrame,
        detect: "no new sequence number at a camera tick",
        respond: "reuse the last frame while younger than the staleness bound, else hold",
        responses: &[Response::ReuseFrame, Response::Hold],
    },
    Rule {
        kind: FaultKind::StaleFrame,
        detect: "capture stamp older than the staleness bound",
        respond: "discard the frame, hold",
        responses: &[Response::Hold],
    },
    Rule {
        kind: FaultKind::CorruptFrame,
        detect: "CRC-32 of the payload differs from the bus header",
        respond: "discard the frame, hold",
        responses: &[Response::Hold],
    },
    Rule {
        kind: FaultKind::NanModel,
        detect: "System-2 forecast not finite",
        respond: "reject it; the controller holds (Fault::Forecast) and the last forecast stays",
        responses: &[Response::Hold],
    },
    Rule {
        kind: FaultKind::CoprocSilent,
        detect: "request unanswered past the link timeout",
        respond: "keep the last forecast up to max age, then slow down, then stop",
        responses: &[Response::KeepForecast, Response::SlowDown, Response::Stop],
    },
    Rule {
        kind: FaultKind::Saturation,
        detect: "end effector moves < 25 % of the command for several ticks",
        respond: "slow down until it follows again",
        responses: &[Response::SlowDown],
    },
];

/// The response table, printable.
#[derive(Debug, Clone, Copy, Default)]
pub struct ResponseTable;

impl fmt::Display for ResponseTable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "fault response table")?;
        for (i, r) in RESPONSES.iter().enumerate() {
            write!(f, "  {:<15} detect: {:<50} respond: {}", r.kind.name(), r.detect, r.respond)?;
            if i + 1 < RESPONSES.len() {
                writeln!(f)?;
            }
        }
        Ok(())
    }
}

/// Detections per fault and ticks per response.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultCounters {
    /// Detections, indexed like [`FaultKind::ALL`].
    pub faults: [u32; 6],
    /// Ticks (or events) per response, indexed like [`Response::ALL`].
    pub responses: [u32; 5],
}

impl FaultCounters {
    /// Counts one detection.
    pub fn fault(&mut self, k: FaultKind) {
        self.faults[k as usize] = self.faults[k as usize].saturating_add(1);
    }
    /// Counts one response.
    pub fn respond(&mut self, r: Response) {
        self.responses[r as usize] = self.responses[r as usize].saturating_add(1);
    }
    /// Detections of `k`.
    pub fn of(&self, k: FaultKind) -> u32 {
        self.faults[k as usize]
    }
    /// Count of `r`.
    pub fn responded(&self, r: Response) -> u32 {
        self.responses[r as usize]
    }
}

impl fmt::Display for FaultCounters {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "fault counters")?;
        for k in FaultKind::ALL {
            writeln!(f, "  {:<15} {:>6}", k.name(), self.of(k))?;
        }
        write!(f, "  responses:")?;
        for r in Response::ALL {
            write!(f, " {}={}", r.name(), self.responded(r))?;
        }
        Ok(())
    }
}

/// Injection probabilities per fault (per camera frame, per System-2 answer, per tick).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FaultPlan {
    /// Probability per fault, indexed like [`FaultKind::ALL`].
    pub p: [f32; 6],
}

/// Why a fault list did not parse.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlanError {
    /// Not `NAME:P`.
    Syntax,
    /// No such fault.
    UnknownFault,
    /// P not a number in [0, 1].
    Probability,
}

impl fmt::Display for PlanError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            PlanError::Syntax => "expected NAME:P[,NAME:P...]",
            PlanError::UnknownFault => {
                "unknown fault; valid: drop-frames, stale-frames, corrupt-frames, nan-model, coproc-silent, saturation"
            }
            PlanError::Probability => "probability must be a number in [0, 1]",
        })
    }
}

impl FaultPlan {
    /// Parses `drop-frames:0.1,nan-model:0.05` (empty: no faults).
    pub fn parse(s: &str) -> Result<FaultPlan, PlanError> {
        let mut plan = FaultPlan::default();
        for item in s.split(',').map(str::trim).filter(|i| !i.is_empty()) {
            let (name, p) = item.split_once(':').ok_or(PlanError::Syntax)?;
            let kind = FaultKind::from_name(name.trim()).ok_or(PlanError::UnknownFault)?;
            let p: f32 = p.trim().parse().map_err(|_| PlanError::Probability)?;
            if !(0.0..=1.0).contains(&p) {
                return Err(PlanError::Probability);
            }
            plan.p[kind as usize] = p;
        }
        Ok(plan)
    }
    /// The probability of `k`.
    pub fn of(&self, k: FaultKind) -> f32 {
        self.p[k as usize]
    }
}

impl fmt::Display for FaultPlan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut any = false;
        for k in FaultKind::ALL {
            if self.of(k) > 0.0 {
                write!(f, "{}{}:{}", if any { "," } else { "" }, k.name(), self.of(k))?;
                any = true;
            }
        }
        if !any {
            f.write_str("none")?;
        }
        Ok(())
    }
}

/// Seeded schedules: one random stream per fault, so adding a fault leaves the others'
/// schedules as they were.
#[derive(Debug, Clone)]
pub struct Injector {
    plan: FaultPlan,
    rngs: [NoiseRng; 6],
    /// Injections made per fault.
    pub injected: [u32; 6],
}

impl Injector {
    /// Schedules for `plan` from `seed`.
    pub fn new(plan: FaultPlan, seed: u64) -> Self {
        let rngs =
            core::array::from_fn(|i| NoiseRng::new(seed ^ (0x9E37_79B9_7F4A_7C15u64.wrapping_mul(i as u64 + 1))));
        Injector { plan, rngs, injected: [0; 6] }
    }
    /// The plan.
    pub fn plan(&self) -> &FaultPlan {
        &self.plan
    }
    /// Whether `k` strikes at this opportunity.
    pub fn fires(&mut self, k: FaultKind) -> bool {
        let p = self.plan.of(k);
        if p <= 0.0 {
            return false;
        }
        let hit = self.rngs[k as usize].next_uniform() < f64::from(p);
        if hit {
            self.injected[k as usize] = self.injected[k as usize].saturating_add(1);
        }
        hit
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plans_parse_and_name_their_errors() {
        let p = FaultPlan::parse("drop-frames:0.1, nan-model:0.05").unwrap();
        assert_eq!(p.of(FaultKind::DroppedFrame), 0.1);
        assert_eq!(p.of(FaultKind::NanModel), 0.05);
        assert_eq!(p.of(FaultKind::Saturation), 0.0);
        assert_eq!(FaultPlan::parse("").unwrap(), FaultPlan::default());
        assert_eq!(FaultPlan::parse("drop-frames"), Err(PlanError::Syntax));
        assert_eq!(FaultPlan::parse("gremlins:0.1"), Err(PlanError::UnknownFault));
        assert_eq!(FaultPlan::parse("nan-model:2"), Err(PlanError::Probability));
        for r in RESPONSES {
            assert!(!r.responses.is_empty());
        }
        assert_eq!(RESPONSES.map(|r| r.kind), FaultKind::ALL);
    }

    #[test]
    fn schedules_are_seeded_and_independent() {
        let plan = FaultPlan::parse("drop-frames:0.3").unwrap();
        let draws = |plan, seed| {
            let mut i = Injector::new(plan, seed);
            (0..64).map(|_| i.fires(FaultKind::DroppedFrame)).collect::<heapless::Vec<bool, 64>>()
        };
        assert_eq!(draws(plan, 1), draws(plan, 1));
        assert_ne!(draws(plan, 1), draws(plan, 2));
        let both = FaultPlan::parse("drop-frames:0.3,nan-model:0.5").unwrap();
        assert_eq!(draws(plan, 1), draws(both, 1));
    }
}
