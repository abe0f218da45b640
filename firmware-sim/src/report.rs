//! The run's report: the deterministic summary the golden files hold, and blessing them.

use std::path::PathBuf;

use anyhow::{Context, Result};
use ltm_firmware_sim::clock::VirtualClock;
use ltm_firmware_sim::fault::{FaultKind, Injector};
use ltm_firmware_sim::firmware::State;
use ltm_firmware_sim::memory::MemoryMap;

use crate::coproc::Coproc;
use crate::world::World;
use crate::{Args, Profile, WorldChoice};

/// The deterministic part of the report (no execution times): what the golden file holds.
pub fn summary(
    args: &Args,
    header: &str,
    clock: &VirtualClock,
    world: &dyn World,
    fw: &State,
    coproc: &Coproc,
    inj: &Injector,
) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let ee = world.ee();
    let st = &fw.stats;
    let l = &fw.link().stats;
    let _ = writeln!(s, "== summary ==");
    let _ = writeln!(s, "{header}");
    let _ = writeln!(
        s,
        "episode: {} after {} ticks ({:.2} s virtual); final ee [{:.3}, {:.3}, {:.3}] m",
        world.outcome(),
        clock.tick(),
        clock.now_us() as f64 / 1e6,
        ee[0],
        ee[1],
        ee[2]
    );
    let _ = writeln!(
        s,
        "loop: ticks {}, acted {}, held {} (waiting for first forecast {}), new forecasts {}, other controller faults {}",
        st.ticks, st.acted, st.held, st.waiting, st.fresh_forecasts, st.other_faults
    );
    let _ = writeln!(
        s,
        "link: requests {}, delivered {}, system-2 late (kept last forecast) {}, timeouts {}, bad crc {}, bad seq {}, non-finite {}",
        l.requests, l.delivered, l.late, l.timeouts, l.bad_crc, l.bad_seq, l.non_finite
    );
    let _ = writeln!(
        s,
        "co-processor: answered {}, swallowed while silent {}, forecast errors {}",
        coproc.answered, coproc.swallowed, coproc.errors
    );
    let _ = write!(s, "injected:");
    for k in FaultKind::ALL {
        let _ = write!(s, " {}={}", k.name(), inj.injected[k as usize]);
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "{}", fw.faults);
    let _ = write!(s, "== end summary ==");
    let _ = args;
    s
}

/// `firmware-sim/golden/<profile>-<world>-seed<S>.{memory,summary}.txt`.
fn golden_stem(args: &Args) -> PathBuf {
    let world = match args.world {
        WorldChoice::Sim => format!("sim-{}", args.task),
        WorldChoice::Synthetic => "synthetic".into(),
    };
    let profile = profile_name(args.profile);
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/golden")).join(format!("{profile}-{world}-seed{}", args.seed))
}

pub fn bless(args: &Args, map: &MemoryMap, summary: &str) -> Result<()> {
    let stem = golden_stem(args);
    let dir = stem.parent().context("golden dir")?;
    std::fs::create_dir_all(dir)?;
    let mem = stem.with_extension("memory.txt");
    let sum = stem.with_extension("summary.txt");
    std::fs::write(&mem, format!("{map}\n"))?;
    std::fs::write(&sum, format!("{summary}\n"))?;
    println!("blessed {} and {}", mem.display(), sum.display());
    Ok(())
}

pub fn profile_name(p: Profile) -> &'static str {
    match p {
        Profile::Edge => "edge",
        Profile::Mcu => "mcu",
    }
}
