//! Where `host run --source` gets its frames: every source behind the core's
//! [`ltm_core::frame::FrameSource`] seam.
//!
//! | spec | source |
//! | --- | --- |
//! | `v4l2:/dev/video0` | a V4L2 camera (feature `v4l2`): MJPEG or YUYV, decoded here ([`v4l2`]) |
//! | `file:clip.gif` | an animated GIF, APNG or WebP ([`files::AnimSource`]) |
//! | `dir:frames/` | a folder of PNG/JPEG frames in name order ([`files::DirSource`]) |
//! | `synthetic:320x240` | a test pattern ([`synthetic::SyntheticSource`]) |
//! | `sim:door-open/corner_left/3` | the simulator's camera on a live simulated arm ([`sim::SimRig`]) |

pub mod convert;
pub mod files;
pub mod sim;
pub mod synthetic;
#[cfg(feature = "v4l2")]
pub mod v4l2;

use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Instant;

use anyhow::{Result, bail};

/// A parsed `--source`.
#[derive(Debug, Clone, PartialEq)]
pub enum SourceSpec {
    /// A V4L2 device node.
    V4l2(PathBuf),
    /// An animated image file.
    File(PathBuf),
    /// A folder of frames.
    Dir(PathBuf),
    /// The synthetic pattern at this size.
    Synthetic(usize, usize),
    /// The simulator: task, camera, seed.
    Sim(String, String, u64),
}

impl std::str::FromStr for SourceSpec {
    type Err = anyhow::Error;

    fn from_str(s: &str) -> Result<Self> {
        let Some((kind, rest)) = s.split_once(':') else {
            bail!(
                "--source `{s}`: expected v4l2:/dev/videoN, file:clip.gif, dir:frames/, synthetic:WxH or sim:task/camera/seed"
            );
        };
        if rest.is_empty() {
            bail!("--source `{s}`: nothing after `{kind}:`");
        }
        Ok(match kind {
            "v4l2" => SourceSpec::V4l2(rest.into()),
            "file" => SourceSpec::File(rest.into()),
            "dir" => SourceSpec::Dir(rest.into()),
            "synthetic" => {
                let (w, h) = parse_size(rest)?;
                SourceSpec::Synthetic(w, h)
            }
            "sim" => {
                let parts: Vec<&str> = rest.split('/').collect();
                match parts[..] {
                    [task, camera] => SourceSpec::Sim(task.into(), camera.into(), 0),
                    [task, camera, seed] => SourceSpec::Sim(
                        task.into(),
                        camera.into(),
                        seed.parse().map_err(|_| anyhow::anyhow!("--source `{s}`: seed `{seed}` is not a number"))?,
                    ),
                    _ => bail!("--source `{s}`: expected sim:task/camera[/seed]"),
                }
            }
            _ => bail!("--source `{s}`: unknown kind `{kind}` (v4l2, file, dir, synthetic, sim)"),
        })
    }
}

/// `WxH` → (width, height).
pub fn parse_size(s: &str) -> Result<(usize, usize)> {
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| anyhow::anyhow!("size `{s}`: expected WIDTHxHEIGHT"))?;
    let (w, h): (usize, usize) = (
        w.trim().parse().map_err(|_| anyhow::anyhow!("size `{s}`: width is not a number"))?,
        h.trim().parse().map_err(|_| anyhow::anyhow!("size `{s}`: height is not a number"))?,
    );
    if w == 0 || h == 0 || w > 8192 || h > 8192 {
        bail!("size `{s}`: each side must be 1..=8192");
    }
    Ok((w, h))
}

/// Microseconds on the process's monotonic clock: the capture time of live frames.
pub fn monotonic_us() -> u64 {
    static START: OnceLock<Instant> = OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_micros() as u64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_bad_ones_are_named() {
        assert_eq!("v4l2:/dev/video0".parse::<SourceSpec>().unwrap(), SourceSpec::V4l2("/dev/video0".into()));
        assert_eq!("dir:frames/".parse::<SourceSpec>().unwrap(), SourceSpec::Dir("frames/".into()));
        assert_eq!("synthetic:320x240".parse::<SourceSpec>().unwrap(), SourceSpec::Synthetic(320, 240));
        assert_eq!(
            "sim:door-open/top/4".parse::<SourceSpec>().unwrap(),
            SourceSpec::Sim("door-open".into(), "top".into(), 4)
        );
        for (bad, says) in [
            ("clip.gif", "expected"),
            ("rtsp://x", "unknown kind"),
            ("file:", "nothing after"),
            ("synthetic:12", "WIDTHxHEIGHT"),
            ("synthetic:0x5", "1..=8192"),
            ("sim:a/b/c", "not a number"),
        ] {
            let e = bad.parse::<SourceSpec>().unwrap_err().to_string();
            assert!(e.contains(says), "{bad}: {e}");
        }
    }
}
