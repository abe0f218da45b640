//! A synthetic camera for tests and demos: a textured table with a square sliding across it,
//! at a fixed rate, with scripted faults (unplugged for a while, a frame delivered twice, a
//! frame captured long ago).

use ltm_core::frame::{FrameError, FrameInfo, FrameSource, check_rgb_len};

/// A scripted fault at a frame index (counted over delivered frames and failed calls alike).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SynthFault {
    /// The camera is gone for this many calls (each returns `Disconnected`) until
    /// [`FrameSource::recover`] is called after them.
    Unplug(u32),
    /// The previous frame again, same sequence number.
    Repeat,
    /// A frame whose capture time lies `0.n` s in the past.
    Old(u64),
    /// Undecodable data.
    Corrupt,
}

/// The synthetic camera.
#[derive(Debug, Clone)]
pub struct SyntheticSource {
    size: (usize, usize),
    frames: Option<u64>,
    period_us: u64,
    call: u64,
    seq: u64,
    last: Option<FrameInfo>,
    unplugged: u32,
    needs_recover: bool,
    faults: Vec<(u64, SynthFault)>,
    /// Times `recover` was called.
    pub recoveries: u32,
}

impl SyntheticSource {
    /// `frames` frames (`None`: endless) of `width × height` at `fps`.
    pub fn new(width: usize, height: usize, fps: f64, frames: Option<u64>) -> Self {
        let period_us = if fps > 0.0 && fps.is_finite() { (1e6 / fps) as u64 } else { 33_333 };
        SyntheticSource {
            size: (width, height),
            frames,
            period_us,
            call: 0,
            seq: 0,
            last: None,
            unplugged: 0,
            needs_recover: false,
            faults: vec![],
            recoveries: 0,
        }
    }

    /// Adds a fault at call `at`.
    pub fn with_fault(mut self, at: u64, fault: SynthFault) -> Self {
        self.faults.push((at, fault));
        self
    }

    /// Draws frame `seq`: a colour gradient with a checker texture (so optical flow has
    /// something to hold on to) and a red square moving one pixel right per frame.
    pub fn draw(&self, seq: u64, rgb: &mut [u8]) {
        let (w, h) = self.size;
        let side = (w.min(h) / 5).max(2);
        let x0 = (w / 6 + seq as usize) % w.max(1);
        let y0 = h / 2 - side / 2;
        for y in 0..h {
            for x in 0..w {
                let i = 3 * (y * w + x);
                let checker = if ((x / 4) + (y / 4)) % 2 == 0 { 30 } else { 0 };
                let mut px = [(60 + 120 * x / w.max(1)) as u8 + checker, (80 + 100 * y / h.max(1)) as u8, 90 + checker];
                if (x0..x0 + side).contains(&x) && (y0..y0 + side).contains(&y) {
                    px = [220, 40, 40];
                }
                rgb[i..i + 3].copy_from_slice(&px);
            }
        }
    }
}

impl FrameSource for SyntheticSource {
    fn size(&self) -> (usize, usize) {
        self.size
    }

    fn next_frame(&mut self, rgb: &mut [u8]) -> Result<FrameInfo, FrameError> {
        let (w, h) = self.size;
        check_rgb_len((w, h), rgb)?;
        let call = self.call;
        self.call += 1;
        if self.unplugged > 0 || self.needs_recover {
            if self.unplugged > 0 {
                self.unplugged -= 1;
            }
            self.needs_recover = true;
            return Err(FrameError::Disconnected);
        }
        if self.frames.is_some_and(|n| self.seq >= n) {
            return Err(FrameError::End);
        }
        let fault = self.faults.iter().find(|(at, _)| *at == call).map(|(_, f)| *f);
        match fault {
            Some(SynthFault::Unplug(n)) => {
                self.unplugged = n.saturating_sub(1);
                self.needs_recover = true;
                return Err(FrameError::Disconnected);
            }
            Some(SynthFault::Repeat) => {
                if let Some(last) = self.last {
                    self.draw(last.seq, rgb);
                    return Ok(last);
                }
            }
            Some(SynthFault::Corrupt) => return Err(FrameError::Undecodable),
            Some(SynthFault::Old(_)) | None => {}
        }
        let seq = self.seq;
        self.seq += 1;
        self.draw(seq, rgb);
        let mut stamp_us = seq * self.period_us;
        if let Some(SynthFault::Old(tenths)) = fault {
            stamp_us = stamp_us.saturating_sub(tenths * 100_000);
        }
        let info = FrameInfo { seq, stamp_us, width: w, height: h };
        self.last = Some(info);
        Ok(info)
    }

    fn clock_us(&self) -> Option<u64> {
        // the synthetic clock runs at the frame rate: now is the newest frame's nominal time
        Some(self.seq.saturating_sub(1) * self.period_us)
    }

    fn recover(&mut self) -> Result<(), FrameError> {
        self.recoveries += 1;
        if self.unplugged > 0 {
            return Err(FrameError::NoDevice);
        }
        self.needs_recover = false;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ltm_core::frame::FrameGate;

    #[test]
    fn scripted_faults_come_out_as_named_errors() {
        let mut s = SyntheticSource::new(8, 6, 10.0, Some(6))
            .with_fault(1, SynthFault::Repeat)
            .with_fault(2, SynthFault::Unplug(2))
            .with_fault(4, SynthFault::Corrupt);
        let mut rgb = vec![0u8; 8 * 6 * 3];
        let mut gate = FrameGate::new(u64::MAX);
        let f0 = s.next_frame(&mut rgb).unwrap();
        gate.admit(&f0, 0).unwrap();
        let again = s.next_frame(&mut rgb).unwrap();
        assert_eq!(gate.admit(&again, 0), Err(FrameError::Repeated));
        assert_eq!(s.next_frame(&mut rgb), Err(FrameError::Disconnected));
        assert_eq!(s.recover(), Err(FrameError::NoDevice), "still unplugged");
        assert_eq!(s.next_frame(&mut rgb), Err(FrameError::Disconnected));
        assert_eq!(s.recover(), Ok(()));
        assert_eq!(s.next_frame(&mut rgb), Err(FrameError::Undecodable));
        let f1 = s.next_frame(&mut rgb).unwrap();
        assert_eq!(f1.seq, 1);
        gate.admit(&f1, 0).unwrap();
        for _ in 2..6 {
            s.next_frame(&mut rgb).unwrap();
        }
        assert_eq!(s.next_frame(&mut rgb), Err(FrameError::End));
        assert_eq!(s.next_frame(&mut [0; 3]), Err(FrameError::Length));
    }

    #[test]
    fn the_square_moves() {
        let s = SyntheticSource::new(32, 32, 10.0, None);
        let (mut a, mut b) = (vec![0u8; 32 * 32 * 3], vec![0u8; 32 * 32 * 3]);
        s.draw(0, &mut a);
        s.draw(3, &mut b);
        assert_ne!(a, b);
        let red = |f: &[u8]| f.chunks(3).position(|p| p == [220, 40, 40]).unwrap() % 32;
        assert_eq!(red(&b), red(&a) + 3);
    }
}
