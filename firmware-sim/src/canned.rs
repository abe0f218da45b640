//! A recorded episode the control task can be replayed on, on any target: what the world
//! handed the firmware at every tick (end-effector position, published camera frames), what
//! the co-processor did (requests taken, answers delivered, in order), the firmware and LTM-H
//! settings, and the command the firmware sent at each tick. Replaying it through
//! [`Firmware::tick`] on another CPU (the Cortex-M7 image under QEMU) must send the same
//! commands; [`replay`] compares them as it goes.
//!
//! The format is one little-endian byte string (`std` writes it, `ltm-firmware-sim
//! --record-canned FILE`; a firmware image embeds it in flash):
//!
//! ```text
//! "LTMC" u32 version=2
//! firmware: period_us u32, k u32, camera_every u64, stale u64, link timeout/max_age/stop_age u64 ×3,
//!           slow_factor f32, sat_ticks u32, sat_min_m f32, prev_motion u8 (0 estimated, 1 zero),
//!           workspace f32 ×6, action_scale f32, seed u64, cpu_factor f32
//! ltm_h:    fx fy cx cy f32, width height u32, world_from_cv f32 ×9 (columns), position f32 ×3,
//!           n_gripper u32 + i32 ×n, n_static u32 + i32 ×n, fingers i32 ×2 (−1 −1: none),
//!           n_graspable u32 + i32 ×n, action_scale f32, horizon u32
//! ticks u32, then per tick: ee f32 ×3, frame u8 (1: a frame was published, then stamp u64,
//!           rgb u8 ×FRAME, depth f32 ×PIXELS, seg i32 ×PIXELS), events u32, then per event
//!           kind u8 (1 take request, 2 answer: seq u32, crc u32, payload f16 ×FLOW),
//!           command f32 ×4
//! ```

use half::f16;
use heapless::Vec as HVec;
use ltm_core::camera::{Mat3, Pinhole, Vec3};
use ltm_core::control::{PrevMotion, Safety};
use ltm_core::error::Error;
use ltm_core::ltm_h::{LtmH, LtmHConfig, MAX_GRIPPER_IDS, MAX_OBJECTS, MAX_STATIC_IDS};

use crate::bus::FrameBus;
use crate::clock::Timer;
use crate::firmware::{Firmware, FirmwareConfig};
use crate::link::LinkConfig;
use crate::memory::{FLOW, FRAME};

/// The format's magic and version.
pub const MAGIC: &[u8; 4] = b"LTMC";
/// Format version.
pub const VERSION: u32 = 2;

/// Why a recording could not be read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CannedError {
    /// Not a recording (magic or version).
    Format,
    /// It ends early, at this byte.
    Truncated(usize),
    /// An event kind that does not exist, at this byte.
    Event(usize),
    /// The settings were refused by the core.
    Core(Error),
}

impl From<Error> for CannedError {
    fn from(e: Error) -> Self {
        CannedError::Core(e)
    }
}

impl core::fmt::Display for CannedError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            CannedError::Format => write!(f, "not an LTMC v{VERSION} recording"),
            CannedError::Truncated(at) => write!(f, "recording ends early at byte {at}"),
            CannedError::Event(at) => write!(f, "unknown event kind at byte {at}"),
            CannedError::Core(e) => write!(f, "settings refused: {e}"),
        }
    }
}

/// A little-endian reader over the recording.
#[derive(Debug, Clone)]
pub struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], CannedError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len()).ok_or(CannedError::Truncated(self.at))?;
        let s = &self.bytes[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn arr<const N: usize>(&mut self) -> Result<[u8; N], CannedError> {
        let mut a = [0u8; N];
        a.copy_from_slice(self.take(N)?);
        Ok(a)
    }
    fn u8(&mut self) -> Result<u8, CannedError> {
        Ok(self.arr::<1>()?[0])
    }
    fn u32(&mut self) -> Result<u32, CannedError> {
        Ok(u32::from_le_bytes(self.arr()?))
    }
    fn u64(&mut self) -> Result<u64, CannedError> {
        Ok(u64::from_le_bytes(self.arr()?))
    }
    fn i32(&mut self) -> Result<i32, CannedError> {
        Ok(i32::from_le_bytes(self.arr()?))
    }
    fn f32(&mut self) -> Result<f32, CannedError> {
        Ok(f32::from_le_bytes(self.arr()?))
    }
    fn f32s<const N: usize>(&mut self) -> Result<[f32; N], CannedError> {
        let mut a = [0f32; N];
        for v in &mut a {
            *v = self.f32()?;
        }
        Ok(a)
    }
}

/// The settings at the head of a recording, and a reader at its first tick.
#[derive(Debug, Clone)]
pub struct Canned<'a> {
    /// The firmware's settings.
    pub firmware: FirmwareConfig,
    /// LTM-H's settings.
    pub ltm_h: LtmHConfig,
    /// Ticks recorded.
    pub ticks: u32,
    body: Reader<'a>,
}

impl<'a> Canned<'a> {
    /// Reads the head of `bytes`.
    pub fn parse(bytes: &'a [u8]) -> Result<Self, CannedError> {
        let mut r = Reader { bytes, at: 0 };
        if r.take(4)? != MAGIC || r.u32()? != VERSION {
            return Err(CannedError::Format);
        }
        let period_us = r.u32()?;
        let k = r.u32()? as usize;
        let camera_every = r.u64()?;
        let stale_ticks = r.u64()?;
        let link = LinkConfig { timeout_ticks: r.u64()?, max_age_ticks: r.u64()?, stop_age_ticks: r.u64()? };
        let slow_factor = r.f32()?;
        let sat_ticks = r.u32()?;
        let sat_min_m = r.f32()?;
        let prev_motion = if r.u8()? == 0 { PrevMotion::Estimated } else { PrevMotion::Zero };
        let w = r.f32s::<6>()?;
        let safety = Safety { workspace: [[w[0], w[1]], [w[2], w[3]], [w[4], w[5]]], action_scale: r.f32()? };
        let firmware = FirmwareConfig {
            period_us,
            k,
            camera_every,
            stale_ticks,
            link,
            slow_factor,
            sat_ticks,
            sat_min_m,
            prev_motion,
            safety,
            seed: r.u64()?,
            cpu_factor: r.f32()?,
        };
        let [fx, fy, cx, cy] = r.f32s::<4>()?;
        let (width, height) = (r.u32()? as usize, r.u32()? as usize);
        let m = r.f32s::<9>()?;
        let p = r.f32s::<3>()?;
        let camera = Pinhole {
            fx,
            fy,
            cx,
            cy,
            width,
            height,
            world_from_cv: Mat3::from_cols_array(&m),
            position: Vec3::from_array(p),
        };
        let mut ltm_h = LtmHConfig::new(camera);
        let n = r.u32()? as usize;
        let mut g: HVec<i32, MAX_GRIPPER_IDS> = HVec::new();
        for _ in 0..n {
            g.push(r.i32()?).map_err(|_| CannedError::Core(Error::Config("canned: too many gripper ids")))?;
        }
        let n = r.u32()? as usize;
        let mut s: HVec<i32, MAX_STATIC_IDS> = HVec::new();
        for _ in 0..n {
            s.push(r.i32()?).map_err(|_| CannedError::Core(Error::Config("canned: too many static ids")))?;
        }
        let fingers = [r.i32()?, r.i32()?];
        let n = r.u32()? as usize;
        let mut graspable: HVec<i32, MAX_OBJECTS> = HVec::new();
        for _ in 0..n {
            graspable.push(r.i32()?).map_err(|_| CannedError::Core(Error::Config("canned: too many graspable ids")))?;
        }
        ltm_h.graspable_ids = graspable;
        ltm_h.gripper_ids = g;
        ltm_h.static_ids = s;
        ltm_h.finger_ids = (fingers[0] >= 0).then_some(fingers);
        ltm_h.action_scale = r.f32()?;
        ltm_h.horizon = r.u32()? as usize;
        ltm_h.validate()?;
        let ticks = r.u32()?;
        Ok(Canned { firmware, ltm_h, ticks, body: r })
    }

    /// LTM-H as the recording ran it.
    pub fn system1(&self) -> Result<LtmH, CannedError> {
        Ok(LtmH::new(self.ltm_h.clone())?)
    }
}

/// What one replayed tick sent and what the recording says it sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tick {
    /// Tick number.
    pub tick: u64,
    /// The command the firmware sent now.
    pub sent: [f32; 4],
    /// The command it sent when recorded.
    pub recorded: [f32; 4],
    /// Execution time of the control task (ns of `timer`).
    pub elapsed_ns: u64,
}

impl Tick {
    /// Whether the two commands are the same bits.
    pub fn matches(&self) -> bool {
        self.sent.iter().zip(&self.recorded).all(|(a, b)| a.to_bits() == b.to_bits())
    }
}

/// Replays `canned` through `fw` (built from `canned.firmware` and [`Canned::system1`], on
/// the `mcu` profile's buffers) and `bus`, calling `each` after every tick. Returns the ticks
/// whose command differed from the recorded one.
pub fn replay(
    canned: &Canned<'_>,
    fw: &mut Firmware<'_>,
    bus: &mut FrameBus<'_>,
    timer: &mut dyn Timer,
    mut each: impl FnMut(&Tick),
) -> Result<u32, CannedError> {
    let mut r = canned.body.clone();
    let mut payload = [f16::ZERO; FLOW];
    let mut differ = 0;
    for tick in 0..u64::from(canned.ticks) {
        let ee = r.f32s::<3>()?;
        if r.u8()? == 1 {
            let stamp = r.u64()?;
            let slot = bus.back_mut();
            slot.rgb.copy_from_slice(r.take(FRAME)?);
            for d in slot.depth.iter_mut() {
                *d = r.f32()?;
            }
            for s in slot.seg.iter_mut() {
                *s = r.i32()?;
            }
            slot.seal();
            bus.publish(stamp);
        }
        let t0 = timer.now_ns();
        let cmd = fw.tick(tick, bus, ee, timer);
        let elapsed_ns = timer.now_ns().saturating_sub(t0);
        let events = r.u32()?;
        for _ in 0..events {
            let at = r.at;
            match r.u8()? {
                1 => {
                    let _ = fw.link_mut().take_request();
                }
                2 => {
                    let (seq, crc) = (r.u32()?, r.u32()?);
                    for v in payload.iter_mut() {
                        *v = f16::from_bits(u16::from_le_bytes(r.arr()?));
                    }
                    fw.link_mut().respond(seq, &payload, crc);
                }
                _ => return Err(CannedError::Event(at)),
            }
        }
        let t = Tick { tick, sent: cmd.action, recorded: r.f32s::<4>()?, elapsed_ns };
        differ += u32::from(!t.matches());
        each(&t);
    }
    Ok(differ)
}
