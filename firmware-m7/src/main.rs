//! The firmware image for a Cortex-M7 (STM32H7-class: 2 MB flash, 1 MB RAM; `memory.x`):
//! `ltm-core` and firmware-sim's control task on the `mcu` profile's static buffers, System 1
//! = LTM-H, System 2 answered from a canned recording embedded in flash. It replays the
//! recording's ticks through `Firmware::tick`, prints every command and whether it equals the
//! one x86 firmware-sim sent, the control step's time, and exits 0 only when all match.
//!
//! No heap (no allocator is linked); a panic enters the safe state (hold) and exits 1.
//!
//! ```sh
//! cargo run -p ltm-firmware-sim -- --profile mcu --world synthetic --seed 7 --max-ticks 60 --record-canned /tmp/canned.bin
//! cd firmware-m7 && LTM_CANNED=/tmp/canned.bin cargo run --release
//! ```
#![no_std]
#![no_main]

use core::panic::PanicInfo;

use cortex_m::peripheral::SYST;
use cortex_m::peripheral::syst::SystClkSource;
use cortex_m_rt::entry;
use cortex_m_semihosting::{debug, hprintln};
use ltm_core::control::{ControllerBuffers, PrevMotion};
use ltm_firmware_sim::bus::{FrameBus, FrameSlot};
use ltm_firmware_sim::canned::{Canned, replay};
use ltm_firmware_sim::cell::StaticCell;
use ltm_firmware_sim::clock::Timer;
use ltm_firmware_sim::firmware::{Firmware, FirmwareBuffers, State};
use ltm_firmware_sim::link::LinkBuffers;
use ltm_firmware_sim::memory;

/// The recording, in flash.
static CANNED: &[u8] = include_bytes!(env!("LTM_CANNED_PATH"));

static FIRMWARE: StaticCell<State> = StaticCell::new();

/// SysTick counting down from 2^24 at the core clock, widened to 64 bits by polling.
struct SysTickTimer {
    syst: SYST,
    last: u32,
    total: u64,
}

impl SysTickTimer {
    fn new(mut syst: SYST) -> Self {
        syst.set_clock_source(SystClkSource::Core);
        syst.set_reload(0x00FF_FFFF);
        syst.clear_current();
        syst.enable_counter();
        SysTickTimer { syst, last: SYST::get_current(), total: 0 }
    }
}

impl Timer for SysTickTimer {
    /// Core-clock ticks (reported as such; the firmware only takes differences).
    fn now_ns(&mut self) -> u64 {
        let now = SYST::get_current();
        self.total += u64::from(self.last.wrapping_sub(now) & 0x00FF_FFFF);
        self.last = now;
        let _ = &self.syst;
        self.total
    }
}

fn fail(what: &str) -> ! {
    hprintln!("ltm-firmware-m7: {}", what);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}

#[entry]
fn main() -> ! {
    let Some(p) = cortex_m::Peripherals::take() else { fail("peripherals taken twice") };
    let mut timer = SysTickTimer::new(p.SYST);
    let canned = match Canned::parse(CANNED) {
        Ok(c) => c,
        Err(_) => fail("the embedded recording does not parse"),
    };
    let (Some(fc), Some(pv), Some(st), Some(text)) =
        (memory::FORECAST.take(), memory::PREV.take(), memory::START_RGB.take(), memory::TEXT_EMB.take())
    else {
        fail("static buffers taken twice")
    };
    let (Some(tx), Some(txp), Some(rx), Some(last)) =
        (memory::TX_FRAME.take(), memory::TX_PREV.take(), memory::RX_FORECAST.take(), memory::LAST_FORECAST.take())
    else {
        fail("link buffers taken twice")
    };
    let flow_scratch = match canned.firmware.prev_motion {
        PrevMotion::Estimated => memory::FLOW_SCRATCH_BUF.take(),
        _ => None,
    };
    let (Ok(work), Ok(a), Ok(b)) = (
        memory::WORK_FRAME.init(FrameSlot::EMPTY),
        memory::BUS_A.init(FrameSlot::EMPTY),
        memory::BUS_B.init(FrameSlot::EMPTY),
    ) else {
        fail("frame slots taken twice")
    };
    let bufs = FirmwareBuffers {
        ctl: ControllerBuffers::new(fc, pv, st),
        text,
        flow_scratch,
        work,
        link: LinkBuffers { tx_frame: tx, tx_prev: txp, rx, last },
    };
    let Ok(ltm_h) = canned.system1() else { fail("LTM-H refuses the recorded settings") };
    let Ok(fw) = Firmware::new(canned.firmware, ltm_h, bufs) else { fail("firmware init") };
    let Ok(fw) = FIRMWARE.init(fw) else { fail("firmware initialised twice") };
    let fw: &mut Firmware<'static> = fw;
    let mut bus = FrameBus::new(a, b);
    hprintln!(
        "ltm-firmware-m7: Cortex-M7, profile mcu, {} ticks recorded ({} bytes in flash)",
        canned.ticks,
        CANNED.len()
    );
    let (mut sum, mut worst, mut n) = (0u64, 0u64, 0u64);
    let differ = replay(&canned, fw, &mut bus, &mut timer, |t| {
        hprintln!(
            "tick {:3} action [{:+.6}, {:+.6}, {:+.6}, {:+.6}] {} {} ticks",
            t.tick,
            t.sent[0],
            t.sent[1],
            t.sent[2],
            t.sent[3],
            if t.matches() { "= x86" } else { "!= x86" },
            t.elapsed_ns
        );
        sum += t.elapsed_ns;
        worst = worst.max(t.elapsed_ns);
        n += 1;
    });
    match differ {
        Ok(0) => {
            hprintln!(
                "ltm-firmware-m7: all {} commands equal x86 firmware-sim's; control step mean {} ticks, worst {} \
                 (SysTick at the core clock under QEMU -icount: instruction counts, not M7 cycles)",
                n,
                sum / n.max(1),
                worst
            );
            debug::exit(debug::EXIT_SUCCESS);
        }
        Ok(d) => {
            hprintln!("ltm-firmware-m7: {} of {} commands differ from x86 firmware-sim's", d, n);
            debug::exit(debug::EXIT_FAILURE);
        }
        Err(_) => fail("the recording is cut or corrupt"),
    }
    loop {
        cortex_m::asm::wfi();
    }
}

/// The safe state: the actuator gets nothing more (the arm holds), the host learns why.
#[panic_handler]
fn panic(info: &PanicInfo) -> ! {
    hprintln!("ltm-firmware-m7: PANIC, safe state (hold): {}", info);
    debug::exit(debug::EXIT_FAILURE);
    loop {
        cortex_m::asm::wfi();
    }
}
