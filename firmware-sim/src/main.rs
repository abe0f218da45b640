//! `ltm-firmware-sim`: links `ltm-core` the way robot firmware does and runs one episode.
//!
//! The firmware (the `ltm_firmware_sim` library: static memory, the control task, the link,
//! faults) runs on a virtual clock at 50 Hz, the sim's control rate. Around it this binary
//! is the world: the MuJoCo sim or a synthetic scene renders onto the sensor bus, System 2
//! runs through tract in-process (`edge`) or on a simulated co-processor (`mcu`), and faults
//! are injected by seeded schedules.
//!
//! Rooms: `guard.rs` the per-task allocation guard (after init the control task may not
//! allocate; `World` (physics, rendering) and `Inference` (tract, the co-processor) may, and
//! are counted), `coproc.rs` System 2's side of the link, `world.rs` the world on the sensor
//! bus, `report.rs` the summary and its golden files; this file the command line and the run.

mod coproc;
mod guard;
mod record;
mod report;
mod world;

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Parser;
use ltm_core::control::{ControllerBuffers, PrevMotion};
use ltm_core::system2::System2Buffers;
use ltm_firmware_sim::bus::{FrameBus, FrameSlot};
use ltm_firmware_sim::cell::StaticCell;
use ltm_firmware_sim::clock::{Timer, VirtualClock};
use ltm_firmware_sim::fault::{FaultKind, FaultPlan, Injector, ResponseTable};
use ltm_firmware_sim::firmware::{Firmware, FirmwareBuffers, FirmwareConfig, State};
use ltm_firmware_sim::link::{LinkBuffers, LinkConfig};
use ltm_firmware_sim::memory::{self, MemoryMap};

use coproc::{Coproc, Latency, Model};
use guard::{Tag, counts, tagged};
use world::{Outcome, Sim, Synthetic, World};

struct HostTimer(Instant);

impl Timer for HostTimer {
    fn now_ns(&mut self) -> u64 {
        self.0.elapsed().as_nanos() as u64
    }
}

// ---- command line ------------------------------------------------------------------------

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum Profile {
    /// Linux-class board: System 2 through tract in-process (a lower-priority task).
    Edge,
    /// Microcontroller: System 1 + loop; System 2 on a co-processor behind a link.
    Mcu,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum WorldChoice {
    /// The MuJoCo arm (`--task`).
    Sim,
    /// A synthetic top-down reach scene (no MuJoCo; deterministic).
    Synthetic,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum System2Choice {
    /// The trained U-Net from models/trained/manifest.json through tract.
    Model,
    /// The closed-form stand-in denoiser through the core's sampler.
    ClosedForm,
    /// The synthetic scene's scripted forecaster.
    Scripted,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum PrevMotionSource {
    /// The core's dense optical flow, in the control task.
    Core,
    /// Zero motion.
    Zero,
}

/// Runs one episode with ltm-core linked like firmware and prints the memory map, the
/// deadline table and the fault counters.
#[derive(Debug, Parser)]
#[command(name = "ltm-firmware-sim")]
pub(crate) struct Args {
    #[arg(long, value_enum, default_value_t = Profile::Edge)]
    pub(crate) profile: Profile,
    #[arg(long, value_enum, default_value_t = WorldChoice::Sim)]
    pub(crate) world: WorldChoice,
    /// Sim task (see `host sim --help`).
    #[arg(long, default_value = "push")]
    pub(crate) task: String,
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Camera of the sim world.
    #[arg(long, default_value = "corner_left")]
    camera: String,
    /// System 2; default: `model` in the sim world, `scripted` in the synthetic one.
    #[arg(long, value_enum)]
    system2: Option<System2Choice>,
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
    #[arg(long, value_enum, default_value_t = PrevMotionSource::Core)]
    prev_flow: PrevMotionSource,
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
    #[arg(long, default_value_os_t = ltm_models::default_models_dir())]
    models: PathBuf,
    /// Rewrite the golden files of this run (memory map + summary) under firmware-sim/golden/.
    #[arg(long)]
    bless: bool,
    /// Allocate in the control task after init (proves the guard: the process aborts).
    #[arg(long)]
    selftest_alloc_after_init: bool,
    /// Write the episode as a canned recording here (`canned.rs`: every tick's input, the
    /// co-processor's answers and the commands sent), for replay on another target; no faults.
    #[arg(long)]
    record_canned: Option<PathBuf>,
}

// ---- static storage ------------------------------------------------------------------------

static FIRMWARE: StaticCell<State> = StaticCell::new();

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
        WorldChoice::Sim => Box::new(Sim::new(&args.task, args.seed, &args.camera)?),
        WorldChoice::Synthetic => Box::new(Synthetic::new(args.seed, args.max_ticks as usize)?),
    };
    let s2kind = args.system2.unwrap_or(match args.world {
        WorldChoice::Sim => System2Choice::Model,
        WorldChoice::Synthetic => System2Choice::Scripted,
    });
    if s2kind == System2Choice::Scripted && args.world != WorldChoice::Synthetic {
        bail!("--system2 scripted only understands the synthetic world");
    }

    // static buffers
    let text = take(memory::TEXT_EMB.take(), "text")?;
    let s2 = match s2kind {
        System2Choice::Model => {
            let (path, cfg, desc) = coproc::pick_model(&args.models, args.steps)?;
            let sentence = world.instruction().to_owned();
            let enc = ltm_text::TextEncoder::load(ltm_text::default_model_dir())?;
            let e = ltm_models::text::embed(&enc, &sentence)?;
            if e.len() != text.len() {
                bail!("sentence embedding has {} values, the static buffer {}", e.len(), text.len());
            }
            text.copy_from_slice(&e);
            let bufs = s2_buffers(args.profile)?;
            (coproc::tract_system2(&path, cfg, bufs)?, desc)
        }
        System2Choice::ClosedForm => {
            (coproc::closed_form(args.steps, s2_buffers(args.profile)?)?, format!("{} DDIM steps", args.steps))
        }
        System2Choice::Scripted => (Model::Scripted, "hand → puck".into()),
    };
    let (model, model_desc) = s2;
    let s2_out = take(memory::S2_OUT.take(), "s2.out")?;
    let latency = match args.profile {
        Profile::Edge => Latency::Measured,
        Profile::Mcu => Latency::Fixed(ms(args.link_latency_ms)),
    };
    let mut coproc = Coproc::new(model, latency, text, s2_out)?;
    let model_name = coproc.model.name();

    let work = take(memory::WORK_FRAME.init(FrameSlot::EMPTY).ok(), "work frame")?;
    let bufs = FirmwareBuffers {
        ctl: ControllerBuffers::new(
            take(memory::FORECAST.take(), "forecast")?,
            take(memory::PREV.take(), "prev")?,
            take(memory::START_RGB.take(), "start_rgb")?,
        ),
        text,
        flow_scratch: match args.prev_flow {
            PrevMotionSource::Core => Some(take(memory::FLOW_SCRATCH_BUF.take(), "flow scratch")?),
            PrevMotionSource::Zero => None,
        },
        work,
        link: LinkBuffers {
            tx_frame: take(memory::TX_FRAME.take(), "tx frame")?,
            tx_prev: take(memory::TX_PREV.take(), "tx prev")?,
            rx: take(memory::RX_FORECAST.take(), "rx")?,
            last: take(memory::LAST_FORECAST.take(), "last")?,
        },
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
            PrevMotionSource::Core => PrevMotion::Estimated,
            PrevMotionSource::Zero => PrevMotion::Zero,
        },
        safety: ltm_sim::arm::safety(),
        seed: args.seed.wrapping_mul(1000),
        cpu_factor: args.cpu_factor,
    };
    let ltm_h = world.ltm_h(args.k)?;
    if args.record_canned.is_some() && !args.fault.is_empty() {
        bail!("--record-canned records a run without faults (a replay injects none)");
    }
    let mut recorder = args.record_canned.as_ref().map(|_| record::Recorder::new(&cfg, ltm_h.config()));
    coproc.record = recorder.is_some();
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
        report::profile_name(args.profile),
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

    guard::lock();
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
        if let Some(r) = &mut recorder {
            tagged(Tag::World, || {
                let published = (bus.front().seq != 0 && bus.front().stamp == now).then(|| bus.front());
                r.tick(ee, published, &coproc.events, cmd.action);
                coproc.events.clear();
            });
        }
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
    guard::set_tag(Tag::World);
    if let Some(e) = world_err {
        return Err(e.context(format!("world at tick {}", clock.tick())));
    }

    if let (Some(r), Some(path)) = (recorder, &args.record_canned) {
        let bytes = r.finish();
        std::fs::write(path, &bytes).with_context(|| format!("writing {}", path.display()))?;
        writeln!(out, "canned recording: {} ({} bytes, {} ticks)", path.display(), bytes.len(), clock.tick())?;
    }

    // ---- report ---------------------------------------------------------------------------
    let control_after = after[0].0 - init[0].0 + guard::refused();
    let summary = report::summary(args, &header, &clock, world.as_ref(), fw, &coproc, &inj);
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
        report::bless(args, &map, &summary)?;
    }
    if control_after != 0 {
        bail!("the control task allocated after init");
    }
    Ok(())
}

fn s2_buffers(profile: Profile) -> Result<System2Buffers<'static>> {
    Ok(match profile {
        // the inference task's buffers are part of the image
        Profile::Edge => System2Buffers::new(
            take(memory::UNET_IN_BUF.take(), "unet_in")?,
            take(memory::UNET_OUT_BUF.take(), "unet_out")?,
        ),
        // the co-processor's memory is not the MCU's: heap, freed with it
        Profile::Mcu => System2Buffers::owned(memory::SHAPE),
    })
}
