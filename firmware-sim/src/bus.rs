//! The sensor bus: camera frames (RGB + depth + segmentation) in a double buffer of static
//! slots, each with a sequence number, a capture timestamp (virtual tick) and a CRC-32 the
//! camera side computes over the payload, so the firmware can tell a dropped, a stale and a
//! corrupted frame apart.

use crate::memory::{FRAME, PIXELS};

const fn crc_table() -> [u32; 256] {
    let mut t = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            k += 1;
        }
        t[i] = c;
        i += 1;
    }
    t
}

static CRC_TABLE: [u32; 256] = crc_table();

/// A running CRC-32 (IEEE 802.3, reflected).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Crc32(u32);

impl Default for Crc32 {
    fn default() -> Self {
        Self::new()
    }
}

impl Crc32 {
    /// A fresh CRC.
    pub const fn new() -> Self {
        Crc32(0xFFFF_FFFF)
    }
    /// Feeds bytes.
    pub fn update(&mut self, bytes: &[u8]) {
        let mut c = self.0;
        for &b in bytes {
            c = CRC_TABLE[((c ^ u32::from(b)) & 0xFF) as usize] ^ (c >> 8);
        }
        self.0 = c;
    }
    /// The CRC of everything fed.
    pub const fn finish(self) -> u32 {
        !self.0
    }
}

/// CRC-32 of an `f16` field (little-endian bits), as the link protocol sends it.
pub fn crc_f16(v: &[half::f16]) -> u32 {
    let mut c = Crc32::new();
    for x in v {
        c.update(&x.to_bits().to_le_bytes());
    }
    c.finish()
}

/// One camera frame on the bus.
#[derive(Debug, Clone)]
pub struct FrameSlot {
    /// Sequence number, from 1 (0: no frame yet).
    pub seq: u32,
    /// Virtual tick at capture.
    pub stamp: u64,
    /// CRC-32 of `rgb`, `depth` and `seg`, set by the camera side.
    pub crc: u32,
    /// Interleaved RGB.
    pub rgb: [u8; FRAME],
    /// Metric depth (m).
    pub depth: [f32; PIXELS],
    /// Segment id per pixel (−1 background).
    pub seg: [i32; PIXELS],
}

impl Default for FrameSlot {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl FrameSlot {
    /// No frame.
    pub const EMPTY: FrameSlot =
        FrameSlot { seq: 0, stamp: 0, crc: 0, rgb: [0; FRAME], depth: [0.0; PIXELS], seg: [-1; PIXELS] };

    /// The CRC of the payload.
    pub fn checksum(&self) -> u32 {
        let mut c = Crc32::new();
        c.update(&self.rgb);
        for d in &self.depth {
            c.update(&d.to_bits().to_le_bytes());
        }
        for s in &self.seg {
            c.update(&s.to_le_bytes());
        }
        c.finish()
    }

    /// Sets the CRC from the payload (the camera side, after writing it).
    pub fn seal(&mut self) {
        self.crc = self.checksum();
    }

    /// Copies header and payload from `other`.
    pub fn copy_from(&mut self, other: &FrameSlot) {
        self.seq = other.seq;
        self.stamp = other.stamp;
        self.crc = other.crc;
        self.rgb.copy_from_slice(&other.rgb);
        self.depth.copy_from_slice(&other.depth);
        self.seg.copy_from_slice(&other.seg);
    }
}

/// Two slots: the camera writes the back one and publishes it; the firmware reads the front.
#[derive(Debug)]
pub struct FrameBus<'a> {
    slots: [&'a mut FrameSlot; 2],
    front: usize,
    next_seq: u32,
}

impl<'a> FrameBus<'a> {
    /// A bus over two slots.
    pub fn new(a: &'a mut FrameSlot, b: &'a mut FrameSlot) -> Self {
        FrameBus { slots: [a, b], front: 0, next_seq: 1 }
    }
    /// The slot the camera writes next.
    pub fn back_mut(&mut self) -> &mut FrameSlot {
        &mut *self.slots[1 - self.front]
    }
    /// Publishes the back slot with the next sequence number and timestamp `stamp`; the CRC
    /// is whatever the camera side sealed.
    pub fn publish(&mut self, stamp: u64) {
        let seq = self.next_seq;
        self.next_seq = self.next_seq.wrapping_add(1).max(1);
        let back = &mut *self.slots[1 - self.front];
        back.seq = seq;
        back.stamp = stamp;
        self.front = 1 - self.front;
    }
    /// The newest published frame.
    pub fn front(&self) -> &FrameSlot {
        self.slots[self.front]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32_matches_the_standard_check_value() {
        let mut c = Crc32::new();
        c.update(b"123456789");
        assert_eq!(c.finish(), 0xCBF4_3926);
    }
}
