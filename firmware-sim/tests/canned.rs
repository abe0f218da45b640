//! A canned recording (`--record-canned`) replays through the control task to the same
//! commands, bit for bit: here on x86, in the Cortex-M7 image under QEMU in `.ci/run`. A
//! tampered recording is caught.

use std::process::Command;

use half::f16;
use ltm_core::control::{ControllerBuffers, PrevMotion};
use ltm_firmware_sim::bus::{FrameBus, FrameSlot};
use ltm_firmware_sim::canned::{Canned, replay};
use ltm_firmware_sim::clock::Timer;
use ltm_firmware_sim::firmware::{Firmware, FirmwareBuffers};
use ltm_firmware_sim::link::LinkBuffers;
use ltm_firmware_sim::memory::{FLOW, FLOW_SCRATCH, FRAME, TEXT};

struct Zero;
impl Timer for Zero {
    fn now_ns(&mut self) -> u64 {
        0
    }
}

fn record(path: &std::path::Path) -> Vec<u8> {
    let out = Command::new(env!("CARGO_BIN_EXE_ltm-firmware-sim"))
        .args(["--profile", "mcu", "--world", "synthetic", "--seed", "7", "--max-ticks", "60", "--record-canned"])
        .arg(path)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("canned recording:"), "{stdout}");
    std::fs::read(path).unwrap()
}

/// Replays `bytes` on freshly allocated `mcu` buffers; the ticks whose command differed.
fn replayed(bytes: &[u8]) -> (u32, u32, usize) {
    let canned = Canned::parse(bytes).unwrap();
    let (mut fc, mut pv, mut st) = (vec![f16::ZERO; FLOW], vec![f16::ZERO; FLOW], vec![0u8; FRAME]);
    let text = vec![f16::ZERO; TEXT];
    let mut scratch = vec![0.0f32; FLOW_SCRATCH];
    let mut work = Box::new(FrameSlot::EMPTY);
    let (mut tx, mut txp, mut rx, mut last) =
        (vec![0u8; FRAME], vec![f16::ZERO; FLOW], vec![f16::ZERO; FLOW], vec![f16::ZERO; FLOW]);
    let bufs = FirmwareBuffers {
        ctl: ControllerBuffers::new(&mut fc, &mut pv, &mut st),
        text: &text,
        flow_scratch: (canned.firmware.prev_motion == PrevMotion::Estimated).then_some(scratch.as_mut_slice()),
        work: &mut work,
        link: LinkBuffers { tx_frame: &mut tx, tx_prev: &mut txp, rx: &mut rx, last: &mut last },
    };
    let mut fw = Firmware::new(canned.firmware, canned.system1().unwrap(), bufs).unwrap();
    let (mut a, mut b) = (Box::new(FrameSlot::EMPTY), Box::new(FrameSlot::EMPTY));
    let mut bus = FrameBus::new(&mut a, &mut b);
    let mut moved = 0;
    let differ = replay(&canned, &mut fw, &mut bus, &mut Zero, |t| {
        moved += usize::from(t.sent[..3].iter().any(|v| v.abs() > 1e-4));
    })
    .unwrap();
    (differ, canned.ticks, moved)
}

#[test]
fn a_recording_replays_to_the_same_commands_and_a_tampered_one_does_not() {
    let dir = std::env::temp_dir().join(format!("ltm-canned-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bytes = record(&dir.join("canned.bin"));
    let (differ, ticks, moved) = replayed(&bytes);
    assert_eq!(ticks, 60);
    assert_eq!(differ, 0, "{differ} of {ticks} replayed commands differ from the recording");
    assert!(moved > 10, "the hand moved on only {moved} ticks: the recording exercises nothing");
    // the last recorded command changed: exactly that tick differs
    let mut t = bytes.clone();
    let n = t.len();
    t[n - 4..].copy_from_slice(&0.123f32.to_le_bytes());
    assert_eq!(replayed(&t).0, 1);
    // a cut recording is an error, not a panic
    assert!(Canned::parse(&bytes[..100]).is_err());
    std::fs::remove_dir_all(&dir).ok();
}
