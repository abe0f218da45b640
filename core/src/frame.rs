//! The frame-source seam: where camera frames come from, as the loop sees them.
//!
//! A [`FrameSource`] writes the next frame as interleaved RGB8 into a buffer its caller owns and
//! says which frame it was ([`FrameInfo`]: sequence number, capture time, size). Cameras, video
//! files, frame folders, the simulator's camera and synthetic test patterns all sit behind it
//! (the host implements them; firmware implements it over its camera bus). What can go wrong is
//! a small `Copy` enum, [`FrameError`], so that a loop can answer each kind the way a robot
//! should (hold and retry on a lost camera, stop at the end of a file).
//!
//! [`FrameGate`] is the freshness check every consumer runs on what a source hands over: the
//! same sequence number twice, a capture time that goes backwards, or a frame older than the
//! allowed age are refused, never acted on.
//!
//! ```
//! use ltm_core::frame::{FrameError, FrameGate, FrameInfo};
//!
//! let mut gate = FrameGate::new(100_000); // frames older than 100 ms are stale
//! let f = FrameInfo { seq: 7, stamp_us: 1_000, width: 4, height: 4 };
//! assert_eq!(gate.admit(&f, 2_000), Ok(()));
//! assert_eq!(gate.admit(&f, 3_000), Err(FrameError::Repeated)); // the same frame again
//! let old = FrameInfo { seq: 8, stamp_us: 5_000, width: 4, height: 4 };
//! assert_eq!(gate.admit(&old, 500_000), Err(FrameError::Stale));
//! ```

use core::fmt;

/// Which frame a source delivered.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameInfo {
    /// Sequence number: increases by at least one per delivered frame (a gap = frames dropped).
    pub seq: u64,
    /// Capture time (µs) on the source's monotonic clock.
    pub stamp_us: u64,
    /// Frame width (pixels).
    pub width: usize,
    /// Frame height (pixels).
    pub height: usize,
}

impl FrameInfo {
    /// Bytes of the frame as interleaved RGB8.
    pub fn rgb_len(&self) -> usize {
        self.width * self.height * 3
    }
}

/// Checks that `rgb` holds exactly one interleaved RGB8 frame of `size` (width, height): what
/// every [`FrameSource::next_frame`] does before it writes.
pub fn check_rgb_len(size: (usize, usize), rgb: &[u8]) -> Result<(), FrameError> {
    if rgb.len() == size.0 * size.1 * 3 { Ok(()) } else { Err(FrameError::Length) }
}

/// Why a source gave no frame, or why a frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// A finite source (a file, a folder) has no more frames.
    End,
    /// The device does not exist.
    NoDevice,
    /// The device exists but another process holds it.
    Busy,
    /// The device or file offers no pixel format or size this source can decode.
    Unsupported,
    /// The device went away while streaming (unplugged); the source may reopen it.
    Disconnected,
    /// No frame arrived within the source's timeout.
    Timeout,
    /// A frame's data could not be decoded (a corrupt JPEG, a truncated file).
    Undecodable,
    /// The caller's buffer does not hold `width · height · 3` bytes.
    Length,
    /// The same sequence number as the last admitted frame.
    Repeated,
    /// A capture time older than allowed, or earlier than the last admitted frame's.
    Stale,
    /// Any other I/O failure.
    Io,
}

impl FrameError {
    /// Whether a retry may succeed (the loop holds and tries again), as opposed to a source
    /// that is done or cannot work at all.
    pub fn is_transient(self) -> bool {
        matches!(
            self,
            FrameError::Disconnected
                | FrameError::Timeout
                | FrameError::Undecodable
                | FrameError::Repeated
                | FrameError::Stale
        )
    }

    /// A short name for logs and fault reports.
    pub fn name(self) -> &'static str {
        match self {
            FrameError::End => "end of source",
            FrameError::NoDevice => "no such device",
            FrameError::Busy => "device busy",
            FrameError::Unsupported => "unsupported format",
            FrameError::Disconnected => "camera disconnected",
            FrameError::Timeout => "no frame in time",
            FrameError::Undecodable => "undecodable frame",
            FrameError::Length => "frame buffer length",
            FrameError::Repeated => "repeated frame",
            FrameError::Stale => "stale frame",
            FrameError::Io => "I/O error",
        }
    }
}

impl fmt::Display for FrameError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A source of RGB frames.
pub trait FrameSource {
    /// The size (width, height) of the frames [`FrameSource::next_frame`] writes.
    fn size(&self) -> (usize, usize);
    /// Waits for the next frame and writes it into `rgb` (`width · height · 3` bytes,
    /// interleaved RGB8, rows top to bottom).
    fn next_frame(&mut self, rgb: &mut [u8]) -> Result<FrameInfo, FrameError>;
    /// The next frame already reduced to its centre square at `side × side` (area average),
    /// for a source that does that cheaper than delivering the full frame (a YUYV camera
    /// resamples before it converts colour); `None`: not offered, call
    /// [`FrameSource::next_frame`]. The returned info has the full frame's size.
    fn next_square(&mut self, side: usize, rgb: &mut [u8]) -> Option<Result<FrameInfo, FrameError>> {
        let _ = (side, rgb);
        None
    }
    /// What the last error was about, in words (the device path, the file, the errno), for the
    /// message a person reads; empty when there is nothing to add.
    fn detail(&self) -> &str {
        ""
    }
    /// Now on the clock of [`FrameInfo::stamp_us`], for the age check of a live source;
    /// `None` for a recording, whose frames have no age. Default: `None`.
    fn clock_us(&self) -> Option<u64> {
        None
    }
    /// Tries to get the source going again after a transient error (reopens an unplugged
    /// camera); the next frame's sequence may start anew. Default: nothing to do.
    fn recover(&mut self) -> Result<(), FrameError> {
        Ok(())
    }
}

/// The freshness check on delivered frames: refuses a repeated sequence number, a capture time
/// that goes backwards, and a frame older than `max_age_us` at the time it is admitted.
#[derive(Debug, Clone, Copy)]
pub struct FrameGate {
    max_age_us: u64,
    last: Option<FrameInfo>,
    dropped: u64,
}

impl FrameGate {
    /// A gate that allows frames up to `max_age_us` old (`u64::MAX`: any age, e.g. a file).
    pub fn new(max_age_us: u64) -> Self {
        FrameGate { max_age_us, last: None, dropped: 0 }
    }

    /// Admits `frame` at time `now_us` (the source's clock) or says why not. An admitted frame
    /// becomes the reference for the next.
    pub fn admit(&mut self, frame: &FrameInfo, now_us: u64) -> Result<(), FrameError> {
        if let Some(last) = &self.last {
            if frame.seq == last.seq {
                return Err(FrameError::Repeated);
            }
            if frame.seq < last.seq || frame.stamp_us < last.stamp_us {
                return Err(FrameError::Stale);
            }
        }
        if now_us.saturating_sub(frame.stamp_us) > self.max_age_us {
            return Err(FrameError::Stale);
        }
        if let Some(last) = &self.last {
            self.dropped += frame.seq - last.seq - 1;
        }
        self.last = Some(*frame);
        Ok(())
    }

    /// The last admitted frame.
    pub fn last(&self) -> Option<&FrameInfo> {
        self.last.as_ref()
    }

    /// Frames skipped between admitted ones (sequence gaps) so far.
    pub fn dropped(&self) -> u64 {
        self.dropped
    }

    /// Forgets the last frame (a reopened device starts its sequence anew).
    pub fn reset(&mut self) {
        self.last = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(seq: u64, stamp_us: u64) -> FrameInfo {
        FrameInfo { seq, stamp_us, width: 2, height: 2 }
    }

    #[test]
    fn gate_counts_gaps_and_refuses_backwards_time() {
        let mut g = FrameGate::new(u64::MAX);
        assert_eq!(g.admit(&info(0, 10), 10), Ok(()));
        assert_eq!(g.admit(&info(3, 20), 20), Ok(()));
        assert_eq!(g.dropped(), 2);
        assert_eq!(g.admit(&info(2, 30), 30), Err(FrameError::Stale), "sequence went back");
        assert_eq!(g.admit(&info(4, 15), 30), Err(FrameError::Stale), "time went back");
        assert_eq!(g.admit(&info(3, 20), 30), Err(FrameError::Repeated));
        assert_eq!(g.last().map(|f| f.seq), Some(3), "refused frames leave the reference alone");
        g.reset();
        assert_eq!(g.admit(&info(0, 40), 40), Ok(()), "a reopened source starts over");
    }

    #[test]
    fn gate_age_limit() {
        let mut g = FrameGate::new(50);
        assert_eq!(g.admit(&info(0, 100), 150), Ok(()));
        assert_eq!(g.admit(&info(1, 200), 251), Err(FrameError::Stale));
        assert_eq!(g.admit(&info(1, 200), 250), Ok(()));
        // a clock behind the stamp is not "old"
        assert_eq!(g.admit(&info(2, 300), 0), Ok(()));
    }

    #[test]
    fn transient_kinds() {
        assert!(FrameError::Disconnected.is_transient());
        assert!(!FrameError::End.is_transient());
        assert!(!FrameError::NoDevice.is_transient());
        assert_eq!(FrameError::Busy.to_string(), "device busy");
    }
}
