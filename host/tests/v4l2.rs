//! V4L2 capture (feature `v4l2`): named faults without hardware, and a real camera where this
//! machine has one (`/dev/video*`; the test says when it is skipped).
#![cfg(feature = "v4l2")]

use std::path::Path;

use ltm_core::frame::{FrameError, FrameGate, FrameSource};
use ltm_host::camera::v4l2::{PixelChoice, V4l2Opts, V4l2Source};

const OPTS: V4l2Opts = V4l2Opts { width: 640, height: 480, fps: 30, format: PixelChoice::Auto, timeout_ms: 3000 };

#[test]
fn a_missing_device_and_a_node_that_is_no_camera_are_named() {
    let (k, detail) = V4l2Source::open(Path::new("/dev/video-does-not-exist"), OPTS).unwrap_err();
    assert_eq!(k, FrameError::NoDevice);
    assert!(detail.contains("/dev/video-does-not-exist"), "{detail}");
    let (k, detail) = V4l2Source::open(Path::new("/dev/null"), OPTS).unwrap_err();
    assert!(matches!(k, FrameError::NoDevice | FrameError::Unsupported), "{k:?}: {detail}");
    assert!(detail.contains("/dev/null"), "{detail}");
}

#[test]
fn a_real_camera_streams_fresh_frames_where_there_is_one() {
    let mut nodes: Vec<_> = std::fs::read_dir("/dev")
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_else(|_| vec![])
        .into_iter()
        .filter(|p: &std::path::PathBuf| p.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.starts_with("video")))
        .collect();
    nodes.sort();
    if nodes.is_empty() {
        eprintln!("skipped: no /dev/video* on this machine");
        return;
    }
    // metadata nodes of UVC cameras refuse capture: take the first node that streams
    let Some(mut cam) = nodes.iter().find_map(|p| V4l2Source::open(p, OPTS).ok()) else {
        eprintln!("skipped: none of {nodes:?} offers YUYV or MJPEG capture");
        return;
    };
    let (w, h) = cam.size();
    let mut rgb = vec![0u8; w * h * 3];
    let mut gate = FrameGate::new(1_000_000);
    for _ in 0..10 {
        let f = cam.next_frame(&mut rgb).unwrap_or_else(|e| panic!("{e}: {}", cam.detail()));
        assert_eq!((f.width, f.height), (w, h));
        gate.admit(&f, cam.clock_us().unwrap()).unwrap();
    }
    eprintln!("{w}×{h} {} from the first capture node", cam.fourcc());
}
