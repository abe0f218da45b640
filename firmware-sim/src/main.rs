//! `ltm-firmware-sim`: links `ltm-core` the way robot firmware does and runs one episode.
//!
//! The firmware (the `ltm_firmware_sim` library: static memory, the control task, the link,
//! faults) runs on a virtual clock at 50 Hz, the sim's control rate. Around it this binary
//! is the world: the MuJoCo sim or a synthetic scene renders onto the sensor bus, System 2
//! runs through tract in-process (`edge`) or on a simulated co-processor (`mcu`), and faults
//! are injected by seeded schedules.
//!
//! The global allocator counts allocations per task tag. After init the `Control` tag (the
//! firmware's control task) may not allocate at all: such an allocation fails and the
//! process aborts. `World` (physics, rendering) and `Inference` (tract, the co-processor)
//! may allocate; their counts are reported.

mod coproc;
mod world;

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::io::Write;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Parser;
use half::f16;
use ltm_core::control::{ControllerBuffers, PrevMotion, Safety};
use ltm_core::system2::System2Buffers;
use ltm_firmware_sim::bus::{FrameBus, FrameSlot};
use ltm_firmware_sim::cell::StaticCell;
use ltm_firmware_sim::clock::{Timer, VirtualClock};
use ltm_firmware_sim::fault::{FaultKind, FaultPlan, Injector, ResponseTable};
use ltm_firmware_sim::firmware::{Firmware, FirmwareBuffers, FirmwareConfig, State};
use ltm_firmware_sim::link::{LinkBuffers, LinkConfig, LinkSignals};
use ltm_firmware_sim::memory::{self, MemoryMap};

use coproc::{Coproc, Latency, Model};
use world::{Outcome, Sim, Synthetic, World};

// ---- allocation guard -----------------------------------------------------------------

/// Who is running: the allocator's accounting tag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Tag {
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
fn tagged<T>(tag: Tag, f: impl FnOnce() -> T) -> T {
    let old = TAG.with(|t| t.replace(tag as u8));
    let r = f();
    TAG.with(|t| t.set(old));
    r
}

fn counts() -> [(u64, u64); 3] {
    std::array::from_fn(|i| (ALLOCS[i].load(Ordering::SeqCst), BYTES[i].load(Ordering::SeqCst)))
}

struct HostTimer(Instant);

impl Timer for HostTimer {
    fn now_ns(&mut self) -> u64 {
        self.0.elapsed().as_nanos() as u64
    }
}

// ---- command line ------------------------------------------------------------------------

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Profile {
    /// Linux-class board: System 2 through tract in-process (a lower-priority task).
    Edge,
    /// Microcontroller: System 1 + loop; System 2 on a co-processor behind a link.
    Mcu,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum WorldKind {
    /// The MuJoCo arm (`--task`).
    Sim,
    /// A synthetic top-down reach scene (no MuJoCo; deterministic).
    Synthetic,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum S2Kind {
    /// The trained U-Net from models/trained/manifest.json through tract.
    Model,
    /// The closed-form stand-in denoiser through the core's sampler.
    ClosedForm,
    /// The synthetic scene's scripted forecaster.
    Scripted,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum PrevFlow {
    /// The core's dense optical flow, in the control task.
    Core,
    /// Zero motion.
    Zero,
}

/// Runs one episode with ltm-core linked like firmware and prints the memory map, the
/// deadline table and the fault counters.
#[derive(Debug, Parser)]
#[command(name = "ltm-firmware-sim")]
struct Args {
    #[arg(long, value_enum, default_value_t = Profile::Edge)]
    profile: Profile,
    #[arg(long, value_enum, default_value_t = WorldKind::Sim)]
    world: WorldKind,
    /// Sim task (see `host sim --help`).
    #[arg(long, default_value = "push")]
    task: String,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Camera of the sim world.
    #[arg(long, default_value = "corner_left")]
    camera: String,
    /// System 2; default: `model` in the sim world, `scripted` in the synthetic one.
    #[arg(long, value_enum)]
    system2: Option<S2Kind>,
    /// DDIM steps for the teacher / the closed form (a student uses its own count).
    #[arg(long, default_value_t = 4)]
    steps: usize,
    /// Control steps between System-2 forecasts.
    #[arg(long, default_value_t = 10)]
    k: usize,
    /// Loop ticks between camera frames (the loop runs at 50 Hz).
    #[arg(long, default_value_t = 1)]
    camera_every: u64,
    /// Frames older than this are stale (ms).
    #[arg(long, default_value_t = 100)]
    stale_ms: u32,
    /// Target CPU time = host time × this (deadline table, edge System-2 latency).
    #[arg(long, default_value_t = 1.0)]
    cpu_factor: f32,
    /// mcu: the co-processor's answer latency (virtual ms).
    #[arg(long, default_value_t = 40)]
    link_latency_ms: u32,
    /// Request unanswered this long → timeout (ms).
    #[arg(long, default_value_t = 2000)]
    link_timeout_ms: u32,
    /// Forecast older than this → slow down (ms).
    #[arg(long, default_value_t = 3000)]
    max_age_ms: u32,
    /// Forecast older than this → stop (ms).
    #[arg(long, default_value_t = 6000)]
    stop_age_ms: u32,
    #[arg(long, value_enum, default_value_t = PrevFlow::Core)]
    prev_flow: PrevFlow,
    /// Faults to inject, `NAME:P,...` (drop-frames, stale-frames, corrupt-frames, nan-model,
    /// coproc-silent, saturation).
    #[arg(long, default_value = "")]
    fault: String,
    /// Seed of the fault schedules (default: --seed).
    #[arg(long)]
    fault_seed: Option<u64>,
    /// Most ticks (the sim also stops at its own step cap).
    #[arg(long, default_value_t = 500)]
    max_ticks: u64,
    /// Folder with manifest.json.
    #[arg(long, default_value_os_t = ltm_host::policy::default_models_dir())]
    models: PathBuf,
    /// Rewrite the golden files of this run (memory map + summary) under firmware-sim/golden/.
    #[arg(long)]
    bless: bool,
    /// Allocate in the control task after init (proves the guard: the process aborts).
    #[arg(long)]
    selftest_alloc_after_init: bool,
}

// ---- static storage ------------------------------------------------------------------------

static FIRMWARE: StaticCell<State> = StaticCell::new();
static SIGNALS: StaticCell<LinkSignals> = StaticCell::new();

fn take<T>(v: Option<T>, what: &str) -> Result<T> {
    v.with_context(|| format!("static buffer {what} taken twice"))
}

fn main() {
    let args = Args::parse();
    match run(&args) {
        Ok(()) => {}
        Err(e) => {
            tagged(Tag::World, || eprintln!("ltm-firmware-sim: {e:#}"));
            std::process::exit(1);
        }
    }
}

fn run(args: &Args) -> Result<()> {
    let period_us = 20_000u32; // the sim's CONTROL_DT
    let mut clock = VirtualClock::new(period_us);
    let ms = |m: u32| clock.ticks_for_ms(m);
    let plan = FaultPlan::parse(&args.fault).map_err(|e| anyhow::anyhow!("--fault {:?}: {e}", args.fault))?;
    let mut inj = Injector::new(plan, args.fault_seed.unwrap_or(args.seed));
    if args.k == 0 || args.camera_every == 0 {
        bail!("--k and --camera-every must be at least 1");
    }

    // world
    let mut world: Box<dyn World> = match args.world {
        WorldKind::Sim => Box::new(Sim::new(&args.task, args.seed, &args.camera)?),
        WorldKind::Synthetic => Box::new(Synthetic::new(args.seed, args.max_ticks as usize)?),
    };
    let s2kind = args.system2.unwrap_or(match args.world {
        WorldKind::Sim => S2Kind::Model,
        WorldKind::Synthetic => S2Kind::Scripted,
    });
    if s2kind == S2Kind::Scripted && args.world != WorldKind::Synthetic {
        bail!("--system2 scripted only understands the synthetic world");
    }

    // static buffers
    let text = take(memory::TEXT_EMB.take(), "text")?;
    let s2 = match s2kind {
        S2Kind::Model => {
            let (path, cfg, desc) = coproc::pick_model(&args.models, args.steps)?;
            let sentence = world.instruction().to_owned();
            let mut enc = ltm_text::TextEncoder::load(ltm_text::default_model_dir())?;
            let e = enc.embed(&sentence)?;
            if e.len() != text.len() {
                bail!("sentence embedding has {} values, expected {}", e.len(), text.len());
            }
            for (t, v) in text.iter_mut().zip(e) {
                *t = f16::from_f32(v);
            }
            let bufs = s2_buffers(args.profile)?;
            (coproc::tract_system2(&path, cfg, bufs)?, desc)
        }
        S2Kind::ClosedForm => {
            (coproc::closed_form(args.steps, s2_buffers(args.profile)?)?, format!("{} DDIM steps", args.steps))
        }
        S2Kind::Scripted => (Model::Scripted, "hand → puck".into()),
    };
    let (model, model_desc) = s2;
    let s2_out = take(memory::S2_OUT.take(), "s2.out")?;
    let latency = match args.profile {
        Profile::Edge => Latency::Measured,
        Profile::Mcu => Latency::Fixed(ms(args.link_latency_ms)),
    };
    let mut coproc = Coproc::new(model, latency, text, s2_out)?;
    let model_name = coproc.model.name();

    let signals: &'static LinkSignals =
        SIGNALS.init(LinkSignals::default()).map_err(|_| anyhow::anyhow!("signals taken twice"))?;
    let work = take(memory::WORK_FRAME.init(FrameSlot::EMPTY).ok(), "work frame")?;
    let bufs = FirmwareBuffers {
        ctl: ControllerBuffers {
            forecast: take(memory::FORECAST.take(), "forecast")?,
            prev: take(memory::PREV.take(), "prev")?,
            start_rgb: take(memory::START_RGB.take(), "start_rgb")?,
        },
        text,
        flow_scratch: match args.prev_flow {
            PrevFlow::Core => Some(take(memory::FLOW_SCRATCH_BUF.take(), "flow scratch")?),
            PrevFlow::Zero => None,
        },
        work,
        link: LinkBuffers {
            tx_frame: take(memory::TX_FRAME.take(), "tx frame")?,
            tx_prev: take(memory::TX_PREV.take(), "tx prev")?,
            rx: take(memory::RX_FORECAST.take(), "rx")?,
            last: take(memory::LAST_FORECAST.take(), "last")?,
        },
        signals,
    };
    let cfg = FirmwareConfig {
        period_us,
        k: args.k,
        camera_every: args.camera_every,
        stale_ticks: ms(args.stale_ms),
        link: LinkConfig {
            timeout_ticks: ms(args.link_timeout_ms),
            max_age_ticks: ms(args.max_age_ms),
            stop_age_ticks: ms(args.stop_age_ms),
        },
        slow_factor: 0.5,
        sat_ticks: 4,
        sat_min_m: 0.002,
        prev_motion: match args.prev_flow {
            PrevFlow::Core => PrevMotion::Estimated,
            PrevFlow::Zero => PrevMotion::Zero,
        },
        safety: safety(),
        seed: args.seed.wrapping_mul(1000),
        cpu_factor: args.cpu_factor,
    };
    let ltm_h = world.ltm_h(args.k)?;
    let fw = Firmware::new(cfg, ltm_h, bufs).map_err(|e| anyhow::anyhow!("firmware init: {e}"))?;
    let fw: &'static mut State = FIRMWARE.init(fw).map_err(|_| anyhow::anyhow!("firmware initialised twice"))?;
    let a = take(memory::BUS_A.init(FrameSlot::EMPTY).ok(), "bus a")?;
    let b = take(memory::BUS_B.init(FrameSlot::EMPTY).ok(), "bus b")?;
    let mut bus = FrameBus::new(a, b);

    let map = match args.profile {
        Profile::Edge => MemoryMap::edge(),
        Profile::Mcu => MemoryMap::mcu(),
    };
    let mut out = std::io::stdout().lock();
    let header = format!(
        "ltm-firmware-sim: profile {}, world {}, seed {}, System 2 {} ({}), k {}, loop 50 Hz, camera every {} tick(s), faults {}",
        profile_name(args.profile),
        world.name(),
        args.seed,
        model_name,
        model_desc,
        args.k,
        args.camera_every,
        inj.plan()
    );
    writeln!(out, "{header}")?;
    writeln!(out, "{map}")?;
    writeln!(out, "{ResponseTable}")?;
    let init = counts();
    writeln!(out, "init done: {} allocations; control task locked", init.iter().map(|c| c.0).sum::<u64>())?;
    out.flush()?;
    let mut timer = HostTimer(Instant::now());

    LOCKED.store(true, Ordering::SeqCst);
    if args.selftest_alloc_after_init {
        // Proves the guard: this allocation must abort the process.
        let v: Vec<u8> = std::hint::black_box(Vec::with_capacity(64));
        tagged(Tag::World, || println!("guard failed: allocated {} bytes after init", v.capacity()));
        return Ok(());
    }

    // ---- the loop -------------------------------------------------------------------------
    let mut sat_until = 0u64;
    let mut world_err: Option<anyhow::Error> = None;
    while clock.tick() < args.max_ticks {
        let now = clock.tick();
        tagged(Tag::World, || {
            if now.is_multiple_of(args.camera_every) && !inj.fires(FaultKind::DroppedFrame) {
                let slot = bus.back_mut();
                if let Err(e) = world.render(slot) {
                    world_err = Some(e);
                    return;
                }
                slot.seal();
                if inj.fires(FaultKind::CorruptFrame) {
                    let i = (now as usize * 7919) % slot.rgb.len();
                    slot.rgb[i] ^= 0x5A;
                }
                let stamp =
                    if inj.fires(FaultKind::StaleFrame) { now.saturating_sub(3 * cfg.stale_ticks) } else { now };
                bus.publish(stamp);
            }
        });
        if world_err.is_some() {
            break;
        }
        let ee = world.ee();
        let cmd = fw.tick(now, &bus, ee, &mut timer);
        tagged(Tag::Inference, || coproc.service(&clock, fw, &mut inj));
        tagged(Tag::World, || {
            if inj.fires(FaultKind::Saturation) {
                sat_until = now + 25;
            }
            let mut a = cmd.action;
            if now < sat_until {
                for v in &mut a[..3] {
                    *v *= 0.05;
                }
            }
            world.step(a);
        });
        clock.advance();
        if world.outcome() != Outcome::Running {
            break;
        }
    }
    let after = counts();
    TAG.with(|t| t.set(Tag::World as u8));
    if let Some(e) = world_err {
        return Err(e.context(format!("world at tick {}", clock.tick())));
    }

    // ---- report ---------------------------------------------------------------------------
    let control_after = after[0].0 - init[0].0 + REFUSED.load(Ordering::SeqCst);
    let summary = summary(args, &header, &clock, world.as_ref(), fw, &coproc, &inj);
    writeln!(out, "{summary}")?;
    writeln!(out, "{}", fw.monitor)?;
    writeln!(
        out,
        "deadline table: virtual time {:.2} s over {} ticks of 20 ms; 'system2' is {} per forecast",
        clock.now_us() as f64 / 1e6,
        clock.tick(),
        match latency {
            Latency::Measured => "the measured in-process inference time (its answer arrives that much later)",
            Latency::Fixed(_) => "the co-processor's configured link latency (virtual)",
        }
    )?;
    writeln!(out, "allocations after init (per task)")?;
    writeln!(out, "  control task   {control_after:>8}")?;
    let d = |i: usize| (after[i].0 - init[i].0, after[i].1 - init[i].1);
    let (wa, wb) = d(1);
    let (ia, ib) = d(2);
    writeln!(out, "  world (sim)    {wa:>8}  ({:.1} MB)", wb as f64 / 1e6)?;
    writeln!(out, "  inference      {ia:>8}  ({:.1} MB; {} answers)", ib as f64 / 1e6, coproc.answered)?;
    writeln!(out, "allocations after init: {control_after}")?;
    if args.bless {
        bless(args, &map, &summary)?;
    }
    if control_after != 0 {
        bail!("the control task allocated after init");
    }
    Ok(())
}

/// The deterministic part of the report (no execution times): what the golden file holds.
fn summary(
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
        WorldKind::Sim => format!("sim-{}", args.task),
        WorldKind::Synthetic => "synthetic".into(),
    };
    let profile = profile_name(args.profile);
    PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/golden")).join(format!("{profile}-{world}-seed{}", args.seed))
}

fn bless(args: &Args, map: &MemoryMap, summary: &str) -> Result<()> {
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

fn profile_name(p: Profile) -> &'static str {
    match p {
        Profile::Edge => "edge",
        Profile::Mcu => "mcu",
    }
}

fn s2_buffers(profile: Profile) -> Result<System2Buffers<'static>> {
    Ok(match profile {
        // the inference task's buffers are part of the image
        Profile::Edge => System2Buffers {
            unet_in: take(memory::UNET_IN_BUF.take(), "unet_in")?,
            unet_out: take(memory::UNET_OUT_BUF.take(), "unet_out")?,
        },
        // the co-processor's memory is not the MCU's
        Profile::Mcu => {
            let (ni, no) = System2Buffers::lens(memory::SHAPE);
            System2Buffers {
                unet_in: Box::leak(vec![f16::ZERO; ni].into_boxed_slice()),
                unet_out: Box::leak(vec![f16::ZERO; no].into_boxed_slice()),
            }
        }
    })
}

/// The simulated arm's workspace and action scale.
fn safety() -> Safety {
    let w = ltm_sim::arm::WORKSPACE;
    let f = |i: usize| [w[i][0] as f32, w[i][1] as f32];
    Safety { workspace: [f(0), f(1), f(2)], action_scale: ltm_sim::arm::ACTION_SCALE as f32 }
}
