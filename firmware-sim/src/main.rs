//! `ltm-firmware-sim`: links `ltm-core` the way robot firmware does.
//!
//! All state lives in statically sized storage whose sizes come from `ltm_core::config`; a
//! global allocator counts allocations and, once init is over, refuses every one (the
//! process aborts loudly). Today it runs System 2 with an allocation-free closed-form
//! denoiser standing in for the network (the fixed-rate loop, the tract `edge` profile, the
//! co-processor `mcu` profile and fault injection come with the firmware-sim issue).

mod arena;

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

use half::f16;
use ltm_core::config::{self, ImageShape, PROFILE_64, TEXT_EMBED_DIM};
use ltm_core::ddim::DdimConfig;
use ltm_core::model::Denoiser;
use ltm_core::system2::{System2, System2Buffers};

use arena::StaticBuf;

/// Counts allocations; after [`lock`] every allocation fails (and the runtime aborts).
struct GuardAlloc;

static LOCKED: AtomicBool = AtomicBool::new(false);
static ALLOCS: AtomicU64 = AtomicU64::new(0);
static REFUSED: AtomicU64 = AtomicU64::new(0);

unsafe impl GlobalAlloc for GuardAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if LOCKED.load(Ordering::Relaxed) {
            REFUSED.fetch_add(1, Ordering::Relaxed);
            return std::ptr::null_mut();
        }
        ALLOCS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: GuardAlloc = GuardAlloc;

fn lock() {
    LOCKED.store(true, Ordering::SeqCst);
}

const SHAPE: ImageShape = PROFILE_64;
const UNET_IN: usize = config::unet_input_len(SHAPE);
const FLOW: usize = config::flow_len(SHAPE);
const FRAME: usize = config::frame_len(SHAPE);

static UNET_IN_BUF: StaticBuf<f16, UNET_IN> = StaticBuf::new(f16::ZERO);
static UNET_OUT_BUF: StaticBuf<f16, FLOW> = StaticBuf::new(f16::ZERO);
static FLOW_BUF: StaticBuf<f16, FLOW> = StaticBuf::new(f16::ZERO);
static PREV_BUF: StaticBuf<f16, FLOW> = StaticBuf::new(f16::ZERO);
static FRAME_BUF: StaticBuf<u8, FRAME> = StaticBuf::new(0);
static TEXT_BUF: StaticBuf<f16, TEXT_EMBED_DIM> = StaticBuf::new(f16::ZERO);

/// Stand-in for the U-Net: ε = 0.3·x + 0.05·cos(0.01·t + 0.1·j) on the flow channels.
struct ClosedForm;

impl Denoiser for ClosedForm {
    fn shape(&self) -> ImageShape {
        SHAPE
    }
    fn denoise(&mut self, input: &[f16], t: u32, _text: &[f16], out: &mut [f16]) -> Result<(), ltm_core::ModelError> {
        for (j, (o, x)) in out.iter_mut().zip(input).enumerate() {
            *o = f16::from_f32(0.3 * x.to_f32() + 0.05 * (0.01 * t as f32 + 0.1 * j as f32).cos());
        }
        Ok(())
    }
}

fn main() {
    let bufs = [
        ("unet_in  [1,7,H,W] f16", UNET_IN * 2),
        ("unet_out [1,2,H,W] f16", FLOW * 2),
        ("forecast [2,H,W] f16", FLOW * 2),
        ("prev     [2,H,W] f16", FLOW * 2),
        ("frame    [H,W,3] u8", FRAME),
        ("text     [384] f16", TEXT_EMBED_DIM * 2),
    ];
    println!("memory map ({}x{} profile)", SHAPE.width, SHAPE.height);
    for (name, bytes) in bufs {
        println!("  {name:<24} {bytes:>8} B");
    }
    println!("  {:<24} {:>8} B", "total", bufs.iter().map(|b| b.1).sum::<usize>());

    let (Some(unet_in), Some(unet_out), Some(flow), Some(prev), Some(frame), Some(text)) =
        (UNET_IN_BUF.take(), UNET_OUT_BUF.take(), FLOW_BUF.take(), PREV_BUF.take(), FRAME_BUF.take(), TEXT_BUF.take())
    else {
        eprintln!("static buffers taken twice");
        std::process::exit(2);
    };
    let cfg = DdimConfig { steps: 4, ..Default::default() };
    let mut s2 = match System2::new(ClosedForm, cfg, System2Buffers { unet_in, unet_out }) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("init failed: {e}");
            std::process::exit(2);
        }
    };
    for (i, px) in frame.iter_mut().enumerate() {
        *px = (i % 251) as u8;
    }
    ltm_core::motion::fill_zero_motion(prev);
    let selftest = std::env::args().any(|a| a == "--selftest-alloc-after-init");
    let init_allocs = ALLOCS.load(Ordering::SeqCst);
    let mut out = std::io::stdout().lock();
    use std::io::Write;
    let _ = writeln!(out, "init done: {init_allocs} allocations; allocator locked");
    let _ = out.flush();
    lock();

    if selftest {
        // Proves the guard: this allocation must abort the process.
        let v: Vec<u8> = std::hint::black_box(Vec::with_capacity(64));
        let _ = writeln!(out, "guard failed: allocated {} bytes after init", v.capacity());
        return;
    }

    let mut ok = 0u32;
    for cycle in 0..10u64 {
        match s2.forecast(frame, Some(prev), text, cycle, flow) {
            // `prev` stays zero motion: with real frames it is the measured y(i, i−k)
            // (core dense flow on x_i, x_{i−k}), never the previous forecast.
            Ok(()) => ok += 1,
            Err(e) => {
                let _ = writeln!(out, "cycle {cycle}: forecast failed: {e}");
            }
        }
    }
    let after = ALLOCS.load(Ordering::SeqCst) - init_allocs + REFUSED.load(Ordering::SeqCst);
    let _ = writeln!(out, "ran {ok}/10 System-2 cycles (4 DDIM steps each); allocations after init: {after}");
}
