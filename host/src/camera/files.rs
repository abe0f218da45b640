//! Recorded frames: a folder of PNG/JPEG images (sorted by name) and animated files (GIF,
//! APNG, WebP) decoded one frame at a time.

use std::fs::File;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use image::codecs::gif::GifDecoder;
use image::codecs::png::PngDecoder;
use image::codecs::webp::WebPDecoder;
use image::{AnimationDecoder, Frames};
use ltm_core::frame::{FrameError, FrameInfo, FrameSource, check_rgb_len};

/// Frames from a folder of `.png` / `.jpg` / `.jpeg` files, in name order; capture times are
/// `seq · period`. Every file must have the first file's size.
pub struct DirSource {
    files: Vec<PathBuf>,
    next: usize,
    size: (usize, usize),
    period_us: u64,
    detail: String,
}

impl std::fmt::Debug for DirSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DirSource").field("files", &self.files.len()).field("next", &self.next).finish()
    }
}

impl DirSource {
    /// Lists `dir`; `fps` sets the capture times.
    pub fn open(dir: &Path, fps: f64) -> anyhow::Result<Self> {
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| anyhow::anyhow!("frame folder {}: {e}", dir.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().and_then(|x| x.to_str()).is_some_and(|x| {
                    let x = x.to_ascii_lowercase();
                    x == "png" || x == "jpg" || x == "jpeg"
                })
            })
            .collect();
        files.sort();
        let first = files
            .first()
            .ok_or_else(|| anyhow::anyhow!("frame folder {} holds no .png/.jpg/.jpeg files", dir.display()))?;
        let (w, h) = image::image_dimensions(first).map_err(|e| anyhow::anyhow!("{}: {e}", first.display()))?;
        Ok(DirSource {
            files,
            next: 0,
            size: (w as usize, h as usize),
            period_us: period_us(fps),
            detail: String::new(),
        })
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.files.len()
    }

    /// Whether the folder holds no frames (never: `open` refuses that).
    pub fn is_empty(&self) -> bool {
        self.files.is_empty()
    }
}

fn period_us(fps: f64) -> u64 {
    if fps.is_finite() && fps > 0.0 { (1e6 / fps).round() as u64 } else { 100_000 }
}

impl FrameSource for DirSource {
    fn size(&self) -> (usize, usize) {
        self.size
    }

    fn next_frame(&mut self, rgb: &mut [u8]) -> Result<FrameInfo, FrameError> {
        let (w, h) = self.size;
        check_rgb_len((w, h), rgb)?;
        let Some(path) = self.files.get(self.next) else {
            self.detail.clear();
            return Err(FrameError::End);
        };
        let seq = self.next as u64;
        self.next += 1;
        let img = match image::open(path) {
            Ok(i) => i.to_rgb8(),
            Err(e) => {
                self.detail = format!("{}: {e}", path.display());
                return Err(FrameError::Undecodable);
            }
        };
        if (img.width() as usize, img.height() as usize) != self.size {
            self.detail =
                format!("{} is {}×{}, the folder's first frame {w}×{h}", path.display(), img.width(), img.height());
            return Err(FrameError::Unsupported);
        }
        rgb.copy_from_slice(img.as_raw());
        Ok(FrameInfo { seq, stamp_us: seq * self.period_us, width: w, height: h })
    }

    fn detail(&self) -> &str {
        &self.detail
    }
}

/// Frames of an animated GIF, APNG or WebP file, decoded as they are read; capture times are
/// the sum of the file's frame delays.
pub struct AnimSource {
    frames: Frames<'static>,
    size: (usize, usize),
    seq: u64,
    stamp_us: u64,
    path: PathBuf,
    detail: String,
    done: bool,
}

impl std::fmt::Debug for AnimSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("AnimSource").field("path", &self.path).field("seq", &self.seq).finish()
    }
}

impl AnimSource {
    /// Opens `path` by its extension (`.gif`, `.png` / `.apng`, `.webp`).
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let ext = path.extension().and_then(|x| x.to_str()).unwrap_or("").to_ascii_lowercase();
        let open =
            || File::open(path).map(BufReader::new).map_err(|e| anyhow::anyhow!("video file {}: {e}", path.display()));
        let bad = |e: image::ImageError| anyhow::anyhow!("{}: {e}", path.display());
        let (frames, size) = match ext.as_str() {
            "gif" => {
                let d = GifDecoder::new(open()?).map_err(bad)?;
                let (w, h) = image::ImageDecoder::dimensions(&d);
                (d.into_frames(), (w, h))
            }
            "png" | "apng" => {
                let d = PngDecoder::new(open()?).map_err(bad)?;
                let (w, h) = image::ImageDecoder::dimensions(&d);
                if d.is_apng().map_err(bad)? {
                    (d.apng().map_err(bad)?.into_frames(), (w, h))
                } else {
                    (still(d)?, (w, h))
                }
            }
            "webp" => {
                let d = WebPDecoder::new(open()?).map_err(bad)?;
                let (w, h) = image::ImageDecoder::dimensions(&d);
                if d.has_animation() { (d.into_frames(), (w, h)) } else { (still(d)?, (w, h)) }
            }
            "mp4" | "mkv" | "mov" | "avi" | "webm" => anyhow::bail!(
                "{}: no pure-Rust decoder for this container's video is built in; convert it to frames \
                 (e.g. `ffmpeg -i {} frames/%05d.png`) and pass dir:frames/",
                path.display(),
                path.display()
            ),
            _ => anyhow::bail!(
                "{}: unknown video file type (GIF, APNG or WebP; a folder of frames: dir:)",
                path.display()
            ),
        };
        Ok(AnimSource {
            frames,
            size: (size.0 as usize, size.1 as usize),
            seq: 0,
            stamp_us: 0,
            path: path.to_owned(),
            detail: String::new(),
            done: false,
        })
    }
}

/// A still image as a one-frame clip.
fn still(d: impl image::ImageDecoder) -> anyhow::Result<Frames<'static>> {
    let img = image::DynamicImage::from_decoder(d)?.to_rgba8();
    Ok(Frames::new(Box::new(std::iter::once(Ok(image::Frame::new(img))))))
}

impl FrameSource for AnimSource {
    fn size(&self) -> (usize, usize) {
        self.size
    }

    fn next_frame(&mut self, rgb: &mut [u8]) -> Result<FrameInfo, FrameError> {
        let (w, h) = self.size;
        check_rgb_len((w, h), rgb)?;
        if self.done {
            return Err(FrameError::End);
        }
        let frame = match self.frames.next() {
            None => {
                self.done = true;
                return Err(FrameError::End);
            }
            Some(Err(e)) => {
                // a broken frame ends the file: the decoder cannot resynchronise
                self.done = true;
                self.detail = format!("{} frame {}: {e}", self.path.display(), self.seq);
                return Err(FrameError::Undecodable);
            }
            Some(Ok(f)) => f,
        };
        let seq = self.seq;
        let stamp_us = self.stamp_us;
        let (num, den) = frame.delay().numer_denom_ms();
        self.stamp_us += (1000 * u64::from(num)) / u64::from(den.max(1));
        self.seq += 1;
        // the decoders compose each frame onto the full canvas, so the size is the file's
        let buf = frame.into_buffer();
        if (buf.width() as usize, buf.height() as usize) != self.size {
            self.detail = format!("{} frame {seq} is {}×{}", self.path.display(), buf.width(), buf.height());
            return Err(FrameError::Undecodable);
        }
        for (o, p) in rgb.chunks_exact_mut(3).zip(buf.pixels()) {
            o.copy_from_slice(&p.0[..3]);
        }
        Ok(FrameInfo { seq, stamp_us, width: w, height: h })
    }

    fn detail(&self) -> &str {
        &self.detail
    }
}
