//! The static memory plan: every buffer of the firmware image, sized from `ltm_core::config`
//! at compile time, and the map printed at start.

use core::fmt;

use half::f16;
use ltm_core::config::{self, ImageShape, PROFILE_64};
use ltm_core::flow;

use crate::bus::FrameSlot;
use crate::cell::{StaticBuf, StaticCell};

/// The image shape of the firmware (the 64×64 model profile).
pub const SHAPE: ImageShape = PROFILE_64;
/// Pixels per frame.
pub const PIXELS: usize = SHAPE.pixels();
/// `H×W×3` bytes of one RGB frame.
pub const FRAME: usize = config::frame_len(SHAPE);
/// `[2, H, W]` elements of one encoded motion field.
pub const FLOW: usize = config::flow_len(SHAPE);
/// `[1, 7, H, W]` elements of the U-Net input.
pub const UNET_IN: usize = config::unet_input_len(SHAPE);
/// Elements of the sentence embedding.
pub const TEXT: usize = config::TEXT_LEN;
/// `f32` elements of the dense-flow scratch.
pub const FLOW_SCRATCH: usize = flow::scratch_len(SHAPE);

/// Controller: the current forecast ŷ(i, i+k).
pub static FORECAST: StaticBuf<f16, FLOW> = StaticBuf::new(f16::ZERO);
/// Controller: the previous motion y(i, i−k).
pub static PREV: StaticBuf<f16, FLOW> = StaticBuf::new(f16::ZERO);
/// Controller: the frame x_i of the current forecast.
pub static START_RGB: StaticBuf<u8, FRAME> = StaticBuf::new(0);
/// The instruction's sentence embedding (received once per episode).
pub static TEXT_EMB: StaticBuf<f16, TEXT> = StaticBuf::new(f16::ZERO);
/// Dense optical flow scratch (previous motion on the robot).
pub static FLOW_SCRATCH_BUF: StaticBuf<f32, FLOW_SCRATCH> = StaticBuf::new(0.0);
/// Sensor bus: the two camera slots (double buffer).
pub static BUS_A: StaticCell<FrameSlot> = StaticCell::new();
/// Sensor bus: the second slot.
pub static BUS_B: StaticCell<FrameSlot> = StaticCell::new();
/// The last accepted frame (what the control task works on).
pub static WORK_FRAME: StaticCell<FrameSlot> = StaticCell::new();
/// Link: request frame.
pub static TX_FRAME: StaticBuf<u8, FRAME> = StaticBuf::new(0);
/// Link: request previous motion.
pub static TX_PREV: StaticBuf<f16, FLOW> = StaticBuf::new(f16::ZERO);
/// Link: response forecast.
pub static RX_FORECAST: StaticBuf<f16, FLOW> = StaticBuf::new(f16::ZERO);
/// Link: the last valid forecast.
pub static LAST_FORECAST: StaticBuf<f16, FLOW> = StaticBuf::new(f16::ZERO);
/// Edge profile only: System 2's U-Net input (inference task).
pub static UNET_IN_BUF: StaticBuf<f16, UNET_IN> = StaticBuf::new(f16::ZERO);
/// Edge profile only: System 2's U-Net output.
pub static UNET_OUT_BUF: StaticBuf<f16, FLOW> = StaticBuf::new(f16::ZERO);
/// Edge profile only: the inference task's forecast, committed to the link when due.
pub static S2_OUT: StaticBuf<f16, FLOW> = StaticBuf::new(f16::ZERO);

/// Most rows of a memory map.
pub const MAX_ROWS: usize = 24;

/// One row: a buffer's name and size.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Row {
    /// What the buffer holds.
    pub name: &'static str,
    /// Bytes.
    pub bytes: usize,
}

/// The memory map of one profile: static buffers and state structs, with a total.
#[derive(Debug, Clone, Default)]
pub struct MemoryMap {
    /// Profile name.
    pub profile: &'static str,
    rows: heapless::Vec<Row, MAX_ROWS>,
}

impl MemoryMap {
    /// An empty map for `profile`.
    pub fn new(profile: &'static str) -> Self {
        MemoryMap { profile, rows: heapless::Vec::new() }
    }

    /// Adds a row; a full map hands it back.
    pub fn push(&mut self, name: &'static str, bytes: usize) -> Result<(), Row> {
        self.rows.push(Row { name, bytes })
    }

    /// The rows.
    pub fn rows(&self) -> &[Row] {
        &self.rows
    }

    /// Bytes of all rows.
    pub fn total(&self) -> usize {
        self.rows.iter().map(|r| r.bytes).sum()
    }

    /// The buffers of the `mcu` profile (also the base of `edge`), from the statics above.
    pub fn mcu() -> Self {
        let mut m = MemoryMap::new("mcu");
        let rows: [(&'static str, usize); 13] = [
            ("ctl.forecast  [2,H,W] f16", FORECAST.bytes()),
            ("ctl.prev      [2,H,W] f16", PREV.bytes()),
            ("ctl.start_rgb [H,W,3] u8", START_RGB.bytes()),
            ("text          [384] f16", TEXT_EMB.bytes()),
            ("flow.scratch  f32", FLOW_SCRATCH_BUF.bytes()),
            ("bus.slot_a    frame+depth+seg", BUS_A.bytes()),
            ("bus.slot_b    frame+depth+seg", BUS_B.bytes()),
            ("work.frame    frame+depth+seg", WORK_FRAME.bytes()),
            ("link.tx_frame [H,W,3] u8", TX_FRAME.bytes()),
            ("link.tx_prev  [2,H,W] f16", TX_PREV.bytes()),
            ("link.rx       [2,H,W] f16", RX_FORECAST.bytes()),
            ("link.last     [2,H,W] f16", LAST_FORECAST.bytes()),
            ("firmware state (ltm-h, monitor)", core::mem::size_of::<crate::firmware::State>()),
        ];
        for (n, b) in rows {
            let _ = m.push(n, b);
        }
        m
    }

    /// `mcu` plus the in-process System 2 of the `edge` profile.
    pub fn edge() -> Self {
        let mut m = Self::mcu();
        m.profile = "edge";
        let _ = m.push("s2.unet_in   [1,7,H,W] f16", UNET_IN_BUF.bytes());
        let _ = m.push("s2.unet_out  [1,2,H,W] f16", UNET_OUT_BUF.bytes());
        let _ = m.push("s2.out       [2,H,W] f16", S2_OUT.bytes());
        m
    }
}

impl fmt::Display for MemoryMap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "memory map ({} profile, {}x{})", self.profile, SHAPE.width, SHAPE.height)?;
        for r in &self.rows {
            writeln!(f, "  {:<34} {:>9} B", r.name, r.bytes)?;
        }
        write!(f, "  {:<34} {:>9} B", "total (static)", self.total())
    }
}
