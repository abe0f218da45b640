//! A camera frame to what the model takes, per 640×480 frame: YUYV 4:2:2 → RGB8 (or an MJPEG
//! frame decoded), then the centre crop and area resize to the 64 px profile; and the fused
//! YUYV path `host run --source v4l2:…` takes (resample Y/U/V, then convert 64×64) — everything
//! between the driver's buffer and the controller. The V4L2
//! dequeue itself (an ioctl on an mmap'd buffer) needs a device and is not in here.
//! `cargo bench -p ltm-benches --bench camera`

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ltm_host::camera::convert::{decode_jpeg, rgb_to_yuyv, yuyv_to_rgb, yuyv_to_square};
use ltm_host::camera::synthetic::SyntheticSource;
use ltm_host::geometry::Geometry;

const W: usize = 640;
const H: usize = 480;

/// A camera-like frame: the synthetic table with sensor-like noise (so JPEG has detail to code).
fn frame() -> Vec<u8> {
    let mut rgb = vec![0u8; W * H * 3];
    SyntheticSource::new(W, H, 30.0, None).draw(7, &mut rgb);
    let mut s = 0x9E37_79B9_u32;
    for v in &mut rgb {
        s ^= s << 13;
        s ^= s >> 17;
        s ^= s << 5;
        *v = v.saturating_add((s % 12) as u8);
    }
    rgb
}

fn bench(c: &mut Criterion) {
    let rgb = frame();
    let yuyv = rgb_to_yuyv(&rgb, W, H);
    let mut jpg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpg, 80)
        .encode(&rgb, W as u32, H as u32, image::ExtendedColorType::Rgb8)
        .unwrap();
    let g = Geometry::new(W, H, 64).unwrap();
    let (mut full, mut out) = (vec![0u8; W * H * 3], vec![0u8; 64 * 64 * 3]);
    let mut grp = c.benchmark_group("camera_640x480");
    grp.bench_function("yuyv_to_rgb", |b| b.iter(|| yuyv_to_rgb(black_box(&yuyv), W, H, 2 * W, &mut full).unwrap()));
    grp.bench_function("resize_to_64", |b| b.iter(|| g.rgb(black_box(&full), &mut out)));
    grp.bench_function("yuyv_frame_to_64", |b| {
        b.iter(|| {
            yuyv_to_rgb(black_box(&yuyv), W, H, 2 * W, &mut full).unwrap();
            g.rgb(&full, &mut out);
        })
    });
    grp.bench_function("yuyv_frame_to_64_fused", |b| {
        b.iter(|| yuyv_to_square(black_box(&yuyv), 2 * W, &g, &mut out).unwrap())
    });
    grp.bench_function("mjpeg_frame_to_64", |b| {
        b.iter(|| {
            decode_jpeg(black_box(&jpg), W, H, &mut full).unwrap();
            g.rgb(&full, &mut out);
        })
    });
    grp.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
