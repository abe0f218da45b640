//! Latency of the core's dense optical flow (`ltm_core::flow`) on a textured frame pair moved
//! by a sub-pixel translation, per preset, at the two model profiles. One thread.
//! `cargo bench -p ltm-benches --bench flow`

use std::hint::black_box;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use half::f16;
use ltm_core::config::{self, ImageShape, PROFILE_64, PROFILE_128};
use ltm_core::flow::{DenseFlow, FlowConfig, scratch_len};

/// A smooth colour texture sampled at `(x − dx, y − dy)`: the second frame of a pair whose
/// motion is `(dx, dy)` everywhere.
fn textured(shape: ImageShape, dx: f32, dy: f32) -> Vec<u8> {
    let mut f = Vec::with_capacity(config::frame_len(shape));
    for y in 0..shape.height {
        for x in 0..shape.width {
            let (u, v) = (x as f32 - dx, y as f32 - dy);
            for c in 0..3 {
                let c = c as f32;
                let s =
                    (0.21 * u + 0.07 * v + c).sin() + (0.05 * u - 0.17 * v + 2.0 * c).sin() + (0.11 * (u + v)).cos();
                f.push((128.0 + 40.0 * s).clamp(0.0, 255.0) as u8);
            }
        }
    }
    f
}

fn bench_shape(c: &mut Criterion, name: &str, shape: ImageShape) {
    let a = textured(shape, 0.0, 0.0);
    let b = textured(shape, 2.3, -1.6);
    let mut scratch = vec![0.0f32; scratch_len(shape)];
    let mut out = vec![f16::ZERO; config::flow_len(shape)];
    let mut g = c.benchmark_group(name);
    g.throughput(Throughput::Elements(shape.pixels() as u64));
    for (preset, cfg) in
        [("default", FlowConfig::DEFAULT), ("fast", FlowConfig::FAST), ("ultrafast", FlowConfig::ULTRAFAST)]
    {
        let mut est = match DenseFlow::new(shape, cfg, &mut scratch) {
            Ok(e) => e,
            Err(e) => panic!("{e}"),
        };
        g.bench_function(BenchmarkId::from_parameter(preset), |bn| {
            bn.iter(|| est.estimate(black_box(&a), black_box(&b), &mut out))
        });
    }
    g.finish();
}

fn flow_64(c: &mut Criterion) {
    bench_shape(c, "flow_64", PROFILE_64);
}

fn flow_128(c: &mut Criterion) {
    bench_shape(c, "flow_128", PROFILE_128);
}

criterion_group!(benches, flow_64, flow_128);
criterion_main!(benches);
