//! V4L2 capture (Linux webcams and capture cards) through `linuxvideo` (plain ioctls, no C
//! library): MJPEG or YUYV chosen by flag or by what the device offers, decoded here.
//!
//! Faults are the seam's kinds: a missing node is `NoDevice`, a node another process streams
//! from is `Busy`, no MJPEG/YUYV is `Unsupported`, a camera unplugged mid-stream is
//! `Disconnected` (then [`FrameSource::recover`] reopens it), no frame within the timeout is
//! `Timeout`. Capture times are this process's monotonic clock at dequeue.

use std::io;
use std::os::fd::AsRawFd;
use std::path::{Path, PathBuf};

use linuxvideo::format::{PixFormat, PixelFormat};
use linuxvideo::stream::ReadStream;
use linuxvideo::{BufType, Device, Fract};
use ltm_core::frame::{FrameError, FrameInfo, FrameSource, check_rgb_len};

use super::convert::{decode_jpeg, yuyv_to_rgb, yuyv_to_square};
use super::monotonic_us;
use crate::geometry::Geometry;

/// Which pixel format to ask the camera for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PixelChoice {
    /// YUYV if offered (cheap to convert), else MJPEG.
    Auto,
    /// Uncompressed YUYV 4:2:2.
    Yuyv,
    /// Motion JPEG.
    Mjpeg,
}

/// Capture settings.
#[derive(Debug, Clone, Copy)]
pub struct V4l2Opts {
    /// Requested width (the driver picks the nearest it has).
    pub width: u32,
    /// Requested height.
    pub height: u32,
    /// Requested frames per second.
    pub fps: u32,
    /// Pixel format.
    pub format: PixelChoice,
    /// How long to wait for a frame (ms).
    pub timeout_ms: i32,
}

/// A streaming V4L2 camera.
pub struct V4l2Source {
    path: PathBuf,
    opts: V4l2Opts,
    stream: Option<ReadStream>,
    fourcc: PixelFormat,
    size: (usize, usize),
    stride: usize,
    seq: u64,
    detail: String,
}

impl std::fmt::Debug for V4l2Source {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4l2Source").field("path", &self.path).field("size", &self.size).finish()
    }
}

fn kind_of(e: &io::Error, streaming: bool) -> FrameError {
    match e.raw_os_error() {
        Some(libc::ENOENT) | Some(libc::ENXIO) => FrameError::NoDevice,
        Some(libc::ENODEV) if streaming => FrameError::Disconnected,
        Some(libc::ENODEV) => FrameError::NoDevice,
        Some(libc::EBUSY) => FrameError::Busy,
        Some(libc::EINVAL) | Some(libc::ENOTTY) => FrameError::Unsupported,
        Some(libc::EAGAIN) | Some(libc::ETIMEDOUT) => FrameError::Timeout,
        Some(libc::EIO) if streaming => FrameError::Disconnected,
        _ => FrameError::Io,
    }
}

impl V4l2Source {
    /// Opens `path` and starts streaming; an error names the fault kind and says why.
    pub fn open(path: &Path, opts: V4l2Opts) -> Result<Self, (FrameError, String)> {
        let mut s = V4l2Source {
            path: path.to_owned(),
            opts,
            stream: None,
            fourcc: PixelFormat::YUYV,
            size: (0, 0),
            stride: 0,
            seq: 0,
            detail: String::new(),
        };
        s.start().map_err(|k| (k, s.detail.clone()))?;
        Ok(s)
    }

    /// The negotiated pixel format's name (`YUYV`, `MJPG`).
    pub fn fourcc(&self) -> String {
        format!("{}", self.fourcc)
    }

    fn fail(&mut self, kind: FrameError, what: &str, e: &io::Error) -> FrameError {
        self.detail = format!("{}: {what}: {e}", self.path.display());
        kind
    }

    fn start(&mut self) -> Result<(), FrameError> {
        self.stream = None;
        let dev = Device::open(&self.path).map_err(|e| {
            let k = kind_of(&e, false);
            self.fail(if k == FrameError::Unsupported { FrameError::NoDevice } else { k }, "opening", &e)
        })?;
        let offered: Vec<PixelFormat> =
            dev.formats(BufType::VIDEO_CAPTURE).filter_map(|f| f.ok().map(|f| f.pixel_format())).collect();
        let want: &[PixelFormat] = match self.opts.format {
            PixelChoice::Auto => &[PixelFormat::YUYV, PixelFormat::MJPG, PixelFormat::JPEG],
            PixelChoice::Yuyv => &[PixelFormat::YUYV],
            PixelChoice::Mjpeg => &[PixelFormat::MJPG, PixelFormat::JPEG],
        };
        let Some(&fourcc) = want.iter().find(|f| offered.contains(f)) else {
            let names: Vec<String> = offered.iter().map(|f| f.to_string()).collect();
            self.detail = format!(
                "{}: offers {} and none of the formats asked for ({:?})",
                self.path.display(),
                if names.is_empty() { "no capture format".to_owned() } else { names.join(", ") },
                self.opts.format
            );
            return Err(FrameError::Unsupported);
        };
        let cap = dev.video_capture(PixFormat::new(self.opts.width, self.opts.height, fourcc)).map_err(|e| {
            let k = kind_of(&e, false);
            self.fail(k, "setting the format", &e)
        })?;
        let got = cap.format();
        if got.pixel_format() != fourcc {
            self.detail =
                format!("{}: asked for {fourcc}, the driver chose {}", self.path.display(), got.pixel_format());
            return Err(FrameError::Unsupported);
        }
        if self.opts.fps > 0 {
            // a driver without frame-rate control keeps its own; that is not an error
            let _ = cap.set_frame_interval(Fract::new(1, self.opts.fps));
        }
        let (w, h) = (got.width() as usize, got.height() as usize);
        if w == 0 || h == 0 || (fourcc == PixelFormat::YUYV && !w.is_multiple_of(2)) {
            self.detail = format!("{}: driver gave a {w}×{h} {fourcc} format", self.path.display());
            return Err(FrameError::Unsupported);
        }
        self.size = (w, h);
        self.stride = (got.bytes_per_line() as usize).max(2 * w);
        self.fourcc = fourcc;
        let stream = cap.into_stream().map_err(|e| {
            let k = kind_of(&e, false);
            self.fail(k, "starting the stream", &e)
        })?;
        self.stream = Some(stream);
        Ok(())
    }
}

impl V4l2Source {
    /// Waits (poll, up to the timeout) for a filled buffer and hands its bytes to `decode`.
    fn dequeue(
        &mut self,
        decode: impl FnOnce(PixelFormat, &[u8]) -> Result<(), FrameError>,
    ) -> Result<FrameInfo, FrameError> {
        let (w, h) = self.size;
        let Some(stream) = self.stream.as_mut() else {
            self.detail = format!("{}: not streaming (recover first)", self.path.display());
            return Err(FrameError::Disconnected);
        };
        let mut pfd = libc::pollfd { fd: stream.as_raw_fd(), events: libc::POLLIN, revents: 0 };
        // SAFETY: one valid pollfd, its count 1.
        let n = unsafe { libc::poll(&mut pfd, 1, self.opts.timeout_ms) };
        if n == 0 {
            self.detail = format!("{}: no frame in {} ms", self.path.display(), self.opts.timeout_ms);
            return Err(FrameError::Timeout);
        }
        if n < 0 || pfd.revents & (libc::POLLERR | libc::POLLHUP) != 0 {
            self.stream = None;
            self.detail = format!("{}: the device stopped answering (unplugged?)", self.path.display());
            return Err(FrameError::Disconnected);
        }
        let fourcc = self.fourcc;
        let stamp_us = monotonic_us();
        let res =
            stream.dequeue(|buf| Ok(if buf.is_error() { Err(FrameError::Undecodable) } else { decode(fourcc, &buf) }));
        match res {
            Ok(Ok(())) => {
                let seq = self.seq;
                self.seq += 1;
                Ok(FrameInfo { seq, stamp_us, width: w, height: h })
            }
            Ok(Err(k)) => {
                self.detail = format!("{}: a {fourcc} frame did not decode", self.path.display());
                Err(k)
            }
            Err(e) => {
                let k = kind_of(&e, true);
                if k == FrameError::Disconnected {
                    self.stream = None;
                }
                Err(self.fail(k, "dequeuing a frame", &e))
            }
        }
    }
}

impl FrameSource for V4l2Source {
    fn size(&self) -> (usize, usize) {
        self.size
    }

    fn next_frame(&mut self, rgb: &mut [u8]) -> Result<FrameInfo, FrameError> {
        let (w, h) = self.size;
        check_rgb_len((w, h), rgb)?;
        let stride = self.stride;
        self.dequeue(|fourcc, data| {
            if fourcc == PixelFormat::YUYV {
                yuyv_to_rgb(data, w, h, stride, rgb)
            } else {
                decode_jpeg(data, w, h, rgb)
            }
        })
    }

    fn next_square(&mut self, side: usize, rgb: &mut [u8]) -> Option<Result<FrameInfo, FrameError>> {
        if self.fourcc != PixelFormat::YUYV {
            return None;
        }
        let g = Geometry::new(self.size.0, self.size.1, side)?;
        if let Err(e) = check_rgb_len((side, side), rgb) {
            return Some(Err(e));
        }
        let stride = self.stride;
        Some(self.dequeue(|_, data| yuyv_to_square(data, stride, &g, rgb)))
    }

    fn detail(&self) -> &str {
        &self.detail
    }

    fn clock_us(&self) -> Option<u64> {
        Some(monotonic_us())
    }

    fn recover(&mut self) -> Result<(), FrameError> {
        let size = self.size;
        self.start()?;
        if self.size != size {
            self.detail = format!(
                "{}: came back at {}×{}, was {}×{}",
                self.path.display(),
                self.size.0,
                self.size.1,
                size.0,
                size.1
            );
            return Err(FrameError::Unsupported);
        }
        Ok(())
    }
}
