//! Heap allocations per call, counted by a global allocator.
//!
//! - The core's own code (sampler, System 2 loop, System 1 input assembly) must make **zero**
//!   allocations after init: asserted with allocation-free mock models.
//! - tract's share per U-Net / ViT-T call is measured and printed (not asserted: it is the
//!   backend's, reported in ARCHITECTURE.md). Rerun:
//!   `cargo test -p ltm-tests --test alloc_accounting -- --nocapture`

use half::f16;
use ltm_core::config::{ACTION_DIM, ImageShape, PROFILE_64, PROFILE_128, TEXT_EMBED_DIM};
use ltm_core::ddim::DdimConfig;
use ltm_core::model::{ActionHead, Denoiser};
use ltm_core::system1::LearnedSystem1;
use ltm_core::system2::{ForecastInput, System2, System2Buffers};
use ltm_core::tract_rt::{TractUnet, TractVit};
use ltm_core::{ModelError, config};
use ltm_tests::{ClosedFormDenoiser, CountingAlloc, count_allocs, repo, synthetic_frame};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

#[derive(Debug)]
struct ConstHead(ImageShape);

impl ActionHead for ConstHead {
    fn shape(&self) -> ImageShape {
        self.0
    }
    fn act(&mut self, input: &[f16], out: &mut [f32; ACTION_DIM]) -> Result<(), ModelError> {
        let s: f32 = input.iter().take(64).map(|v| v.to_f32()).sum();
        *out = [s * 0.01, -0.2, 0.3, 2.0];
        Ok(())
    }
}

#[test]
fn counter_sees_allocations() {
    let (_, n, bytes) = count_allocs(|| std::hint::black_box(vec![0u8; 1000]));
    assert!(n >= 1 && bytes >= 1000);
}

#[test]
fn core_control_step_allocates_nothing_after_init() {
    for shape in [PROFILE_64, PROFILE_128] {
        // init: buffers, sampler, runners
        let (n_in, n_out) = System2Buffers::lens(shape);
        let (mut a, mut b) = (vec![f16::ZERO; n_in], vec![f16::ZERO; n_out]);
        let den = ClosedFormDenoiser { shape, calls: 0, nan_at: None };
        let mut s2 = System2::new(den, DdimConfig::default(), System2Buffers::new(&mut a, &mut b)).unwrap();
        let mut vit_in = vec![f16::ZERO; config::vit_input_len(shape)];
        let mut s1 = LearnedSystem1::new(ConstHead(shape), &mut vit_in).unwrap();
        let frame0 = synthetic_frame(shape.height, shape.width, 0);
        let frame1 = synthetic_frame(shape.height, shape.width, 2);
        let text = vec![f16::from_f32(0.01); TEXT_EMBED_DIM];
        let (mut flow, prev) = (vec![f16::ZERO; n_out], vec![f16::from_f32(0.5); n_out]);

        // steady state: a System-2 forecast (25 DDIM steps) and ten System-1 steps
        let (r, n, bytes) = count_allocs(|| -> Result<[f32; 4], ltm_core::Error> {
            s2.forecast(&ForecastInput { frame: &frame0, prev: None, text: &text, seed: 5 }, &mut flow)?;
            s2.forecast(&ForecastInput { frame: &frame1, prev: Some(&prev), text: &text, seed: 6 }, &mut flow)?;
            let mut last = [0.0; 4];
            for _ in 0..10 {
                last = s1.act(&flow, &frame0, &frame1)?;
            }
            Ok(last)
        });
        let a = r.unwrap();
        assert_eq!((n, bytes), (0, 0), "{shape:?}: core allocated {n} times ({bytes} bytes)");
        assert_eq!(a[3], 1.0, "actions are clamped to [-1, 1]");
    }
}

fn measure<R>(label: &str, calls: u64, mut f: impl FnMut() -> R) -> (u64, u64) {
    f(); // warm-up: first call may size tract's scratch
    let (_, n, bytes) = count_allocs(|| {
        for _ in 0..calls {
            std::hint::black_box(f());
        }
    });
    let (n, bytes) = (n / calls, bytes / calls);
    println!("{label}: {n} allocations, {bytes} bytes per call (steady state, mean of {calls})");
    (n, bytes)
}

#[test]
fn tract_allocations_per_call_are_measured() {
    let shape = PROFILE_64;
    let mut unet = TractUnet::load(repo().join("models/trained/system2_teacher64.onnx"), shape).unwrap();
    let input = vec![f16::from_f32(0.1); config::unet_input_len(shape)];
    let text = vec![f16::ZERO; TEXT_EMBED_DIM];
    let mut out = vec![f16::ZERO; config::flow_len(shape)];
    let (n, bytes) = measure("U-Net 64 (tract)", 3, || unet.denoise(&input, 500, &text, &mut out).unwrap());
    // ARCHITECTURE.md reports 1,382 / 60.3 MB; a regression past ~1.5× of that fails here.
    assert!(n <= 2_100 && bytes <= 90_000_000, "U-Net call now makes {n} allocations, {bytes} bytes");

    let mut vit = TractVit::load(repo().join("models/trained/system1_vit64.onnx"), shape).unwrap();
    let obs = vec![f16::from_f32(0.1); config::vit_input_len(shape)];
    let mut a = [0.0f32; ACTION_DIM];
    let (n, bytes) = measure("ViT-T 64 (tract)", 5, || vit.act(&obs, &mut a).unwrap());
    assert!(n <= 450 && bytes <= 8_000_000, "ViT-T call now makes {n} allocations, {bytes} bytes");
}

/// A pinhole camera looking straight down at the table from 1 m (z up world).
fn top_camera(shape: ImageShape) -> ltm_core::camera::Pinhole {
    let f = shape.width as f32;
    // camera x = world x, camera y (up) = world y, camera z (backwards) = world z
    let rot = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    ltm_core::camera::Pinhole::from_mujoco(
        shape.width,
        shape.height,
        f,
        f,
        shape.width as f32 / 2.0,
        shape.height as f32 / 2.0,
        [0.0, 0.45, 1.0],
        rot,
    )
    .unwrap()
}

#[test]
fn controller_loop_allocates_nothing_after_init() {
    use ltm_core::camera::Vec3;
    use ltm_core::control::{
        ActionMapper, Controller, ControllerBuffers, ControllerConfig, Observation, PrevMotion, Safety,
    };
    use ltm_core::flow::{DenseFlow, FlowConfig, scratch_len};
    use ltm_core::ltm_h::{LtmH, LtmHConfig};
    use ltm_core::ltm_planar::{LtmPlanar, PlanarConfig};

    fn run<M: ActionMapper>(shape: ImageShape, mapper: M) -> (u64, u64, u64) {
        let (n_in, n_out) = System2Buffers::lens(shape);
        let (mut a, mut b) = (vec![f16::ZERO; n_in], vec![f16::ZERO; n_out]);
        let den = ClosedFormDenoiser { shape, calls: 0, nan_at: None };
        let ddim = DdimConfig { steps: 4, ..Default::default() };
        let s2 = System2::new(den, ddim, System2Buffers::new(&mut a, &mut b)).unwrap();
        let mut scratch = vec![0.0f32; scratch_len(shape)];
        let flow = DenseFlow::new(shape, FlowConfig::FAST, &mut scratch).unwrap();
        let (nf, np, ns) = ControllerBuffers::lens(shape);
        let (mut fc, mut pv, mut st) = (vec![f16::ZERO; nf], vec![f16::ZERO; np], vec![0u8; ns]);
        let text = vec![f16::from_f32(0.01); TEXT_EMBED_DIM];
        let cfg = ControllerConfig {
            replan_every: 10,
            prev_motion: PrevMotion::Estimated,
            early_replan: true,
            min_replan_gap: 2,
            seed: 1,
            safety: Safety { workspace: [[-0.35, 0.35], [0.2, 0.72], [0.0, 0.45]], action_scale: 0.01 },
        };
        let bufs = ControllerBuffers::new(&mut fc, &mut pv, &mut st);
        let mut ctl = Controller::new(cfg, s2, mapper, Some(flow), &text, bufs).unwrap();
        let frames: Vec<Vec<u8>> = (0..4).map(|p| synthetic_frame(shape.height, shape.width, p)).collect();
        let depth = vec![1.0f32; shape.pixels()];
        // a "gripper" blob (id 5) in the middle, an object (id 7) beside it, table (id 1) elsewhere
        let seg: Vec<i32> = (0..shape.pixels())
            .map(|i| {
                let (r, c) = (i / shape.width, i % shape.width);
                if (r as f32 - shape.height as f32 / 2.0).abs() < 4.0
                    && (c as f32 - shape.width as f32 / 2.0).abs() < 4.0
                {
                    5
                } else if (r as f32 - shape.height as f32 / 2.0).abs() < 4.0 && c < 8 {
                    7
                } else {
                    1
                }
            })
            .collect();
        let (r, n, bytes) = count_allocs(|| {
            let mut forecasts = 0;
            for step in 0..40 {
                let obs = Observation {
                    rgb: &frames[step % frames.len()],
                    depth: Some(&depth),
                    seg: Some(&seg),
                    ee: [0.0, 0.45, 0.1],
                };
                let d = ctl.step(&obs, None);
                assert!(d.fault.is_none(), "step {step}: {:?}", d.fault);
                forecasts += u64::from(d.forecast.is_some());
            }
            forecasts
        });
        (r, n, bytes)
    }
    for shape in [PROFILE_64, PROFILE_128] {
        let mut vit_in = vec![f16::ZERO; config::vit_input_len(shape)];
        let s1 = LearnedSystem1::new(ConstHead(shape), &mut vit_in).unwrap();
        let (forecasts, n, bytes) = run(shape, s1);
        assert!(forecasts >= 4);
        assert_eq!((n, bytes), (0, 0), "{shape:?} LTM-S loop: {n} allocations ({bytes} bytes) in 40 steps");

        let mut hcfg = LtmHConfig::new(top_camera(shape));
        hcfg.gripper_ids.push(5).unwrap();
        hcfg.static_ids.push(1).unwrap();
        let (forecasts, n, bytes) = run(shape, LtmH::new(hcfg).unwrap());
        assert!(forecasts >= 4);
        assert_eq!((n, bytes), (0, 0), "{shape:?} LTM-H loop: {n} allocations ({bytes} bytes) in 40 steps");

        let pcfg = PlanarConfig::new(top_camera(shape), Vec3::ZERO, Vec3::Z);
        let (forecasts, n, bytes) = run(shape, LtmPlanar::new(pcfg).unwrap());
        assert!(forecasts >= 4);
        assert_eq!((n, bytes), (0, 0), "{shape:?} LTM-planar loop: {n} allocations ({bytes} bytes) in 40 steps");
    }
}
