//! The optical-flow estimator allocates nothing after construction: every buffer is the
//! caller's scratch. Counted with the workspace's counting global allocator.

use half::f16;
use ltm_core::config::{self, ImageShape, PROFILE_64, PROFILE_128};
use ltm_core::flow::{DenseFlow, FlowConfig, scratch_len};
use ltm_tests::{CountingAlloc, count_allocs, synthetic_frame};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

#[test]
fn counter_sees_allocations() {
    let (_, n, bytes) = count_allocs(|| std::hint::black_box(vec![0u8; 1000]));
    assert!(n >= 1 && bytes >= 1000);
}

#[test]
fn flow_estimate_allocates_nothing() {
    let shapes = [PROFILE_64, PROFILE_128, ImageShape { height: 37, width: 90 }];
    for shape in shapes {
        for cfg in [FlowConfig::DEFAULT, FlowConfig::FAST, FlowConfig::ULTRAFAST] {
            let a = synthetic_frame(shape.height, shape.width, 0);
            let b = synthetic_frame(shape.height, shape.width, 3);
            let mut scratch = vec![0.0f32; scratch_len(shape)];
            let mut enc = vec![f16::ZERO; config::flow_len(shape)];
            let mut px = vec![0.0f32; config::flow_len(shape)];
            let mut est = DenseFlow::new(shape, cfg, &mut scratch).unwrap();
            let (r, n, bytes) = count_allocs(|| {
                est.previous_motion(&a, &b, &mut enc)?;
                est.estimate_px(&b, &a, &mut px)
            });
            r.unwrap();
            assert_eq!((n, bytes), (0, 0), "{shape:?} {cfg:?}: {n} allocations, {bytes} bytes");
            // The frames differ (a block moved by 3 px), so this exercised the real path.
            assert!(px.iter().any(|&d| d.abs() > 0.5), "{shape:?}: no motion found");
        }
    }
}
