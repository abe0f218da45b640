//! `--record-canned FILE`: the episode as a canned recording (`ltm_firmware_sim::canned`), for
//! replaying the control task on another target (the Cortex-M7 image under QEMU).

use half::f16;
use ltm_core::control::PrevMotion;
use ltm_core::ltm_h::LtmHConfig;
use ltm_firmware_sim::bus::FrameSlot;
use ltm_firmware_sim::canned::{MAGIC, VERSION};
use ltm_firmware_sim::firmware::FirmwareConfig;

/// What the co-processor did in one tick, in order.
#[derive(Debug, Clone)]
pub enum Event {
    /// It took the firmware's request.
    Take,
    /// It delivered an answer.
    Answer { seq: u32, crc: u32, payload: Vec<f16> },
}

/// The recording being written.
#[derive(Debug)]
pub struct Recorder {
    buf: Vec<u8>,
    ticks_at: usize,
    ticks: u32,
}

impl Recorder {
    /// Writes the head: firmware and LTM-H settings.
    pub fn new(fw: &FirmwareConfig, h: &LtmHConfig) -> Self {
        let mut r = Recorder { buf: Vec::new(), ticks_at: 0, ticks: 0 };
        r.buf.extend_from_slice(MAGIC);
        r.u32(VERSION);
        r.u32(fw.period_us);
        r.u32(fw.k as u32);
        r.u64(fw.camera_every);
        r.u64(fw.stale_ticks);
        r.u64(fw.link.timeout_ticks);
        r.u64(fw.link.max_age_ticks);
        r.u64(fw.link.stop_age_ticks);
        r.f32(fw.slow_factor);
        r.u32(fw.sat_ticks);
        r.f32(fw.sat_min_m);
        r.buf.push(u8::from(fw.prev_motion != PrevMotion::Estimated));
        for [lo, hi] in fw.safety.workspace {
            r.f32(lo);
            r.f32(hi);
        }
        r.f32(fw.safety.action_scale);
        r.u64(fw.seed);
        r.f32(fw.cpu_factor);
        let c = &h.camera;
        for v in [c.fx, c.fy, c.cx, c.cy] {
            r.f32(v);
        }
        r.u32(c.width as u32);
        r.u32(c.height as u32);
        for v in c.world_from_cv.to_cols_array() {
            r.f32(v);
        }
        for v in c.position.to_array() {
            r.f32(v);
        }
        r.u32(h.gripper_ids.len() as u32);
        for &id in &h.gripper_ids {
            r.i32(id);
        }
        r.u32(h.static_ids.len() as u32);
        for &id in &h.static_ids {
            r.i32(id);
        }
        let [a, b] = h.finger_ids.unwrap_or([-1, -1]);
        r.i32(a);
        r.i32(b);
        r.u32(h.graspable_ids.len() as u32);
        for &id in &h.graspable_ids {
            r.i32(id);
        }
        r.f32(h.action_scale);
        r.u32(h.horizon as u32);
        r.ticks_at = r.buf.len();
        r.u32(0);
        r
    }

    fn u32(&mut self, v: u32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn u64(&mut self, v: u64) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn i32(&mut self, v: i32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    fn f32(&mut self, v: f32) {
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// One tick: the end effector, the frame published before it (if any), what the
    /// co-processor did after it, and the command sent.
    pub fn tick(&mut self, ee: [f32; 3], frame: Option<&FrameSlot>, events: &[Event], command: [f32; 4]) {
        for v in ee {
            self.f32(v);
        }
        match frame {
            Some(f) => {
                self.buf.push(1);
                self.u64(f.stamp);
                self.buf.extend_from_slice(&f.rgb);
                for &d in &f.depth {
                    self.f32(d);
                }
                for &s in &f.seg {
                    self.i32(s);
                }
            }
            None => self.buf.push(0),
        }
        self.u32(events.len() as u32);
        for e in events {
            match e {
                Event::Take => self.buf.push(1),
                Event::Answer { seq, crc, payload } => {
                    self.buf.push(2);
                    self.u32(*seq);
                    self.u32(*crc);
                    for v in payload {
                        self.buf.extend_from_slice(&v.to_bits().to_le_bytes());
                    }
                }
            }
        }
        for v in command {
            self.f32(v);
        }
        self.ticks += 1;
    }

    /// The finished recording.
    pub fn finish(mut self) -> Vec<u8> {
        let at = self.ticks_at;
        self.buf[at..at + 4].copy_from_slice(&self.ticks.to_le_bytes());
        self.buf
    }
}
