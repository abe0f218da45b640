//! Latency of the System-2 / System-1 workloads on the trained models in models/trained/
//! (the System-2 timings are per U-Net call, so they hold for teacher and student alike).

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group, criterion_main};
use half::f16;
use ltm_benches::{frame, repo};
use ltm_core::config::{self, ACTION_DIM, PROFILE_64, TEXT_EMBED_DIM};
use ltm_core::ddim::{Ddim, DdimConfig};
use ltm_core::model::{ActionHead, Denoiser};
use ltm_core::system2::{ForecastInput, System2, System2Buffers};
use ltm_core::tract_rt::{RunnerOptions, TractUnet, TractVit};

fn ddim_schedule(c: &mut Criterion) {
    let mut g = c.benchmark_group("ddim_schedule");
    for steps in [4usize, 25] {
        g.throughput(Throughput::Elements(steps as u64));
        g.bench_with_input(BenchmarkId::from_parameter(steps), &steps, |b, &steps| {
            b.iter(|| Ddim::new(black_box(DdimConfig { steps, ..Default::default() })))
        });
    }
    g.finish();
}

fn unet_denoise_step_64(c: &mut Criterion) {
    let shape = PROFILE_64;
    let input = vec![f16::from_f32(0.1); config::unet_input_len(shape)];
    let text = vec![f16::ZERO; TEXT_EMBED_DIM];
    let mut out = vec![f16::ZERO; config::flow_len(shape)];
    let mut g = c.benchmark_group("unet_denoise_step_64");
    g.throughput(Throughput::Elements(shape.pixels() as u64));
    g.sample_size(20).measurement_time(Duration::from_secs(4));
    // the diffusers U-Net (teacher and student share it) and the fast motion U-Net, each form
    for (name, file) in [
        ("diffusers", "system2_teacher64.onnx"),
        ("motion", "system2_motion64.onnx"),
        ("motion_int8w", "system2_motion64_int8w.onnx"),
    ] {
        for threads in [1usize, 2] {
            let path = repo().join("models/trained").join(file);
            if !path.exists() {
                println!("{file}: not exported, skipped");
                continue;
            }
            let mut unet = match TractUnet::load_with(path, shape, &RunnerOptions { threads }) {
                Ok(u) => u,
                Err(e) => panic!("{file}: {e}"),
            };
            g.bench_function(BenchmarkId::new(format!("{name}_tract_f32_threads"), threads), |b| {
                b.iter(|| unet.denoise(black_box(&input), 500, &text, &mut out))
            });
        }
    }
    g.finish();
}

fn system2_forecast_64(c: &mut Criterion) {
    let shape = PROFILE_64;
    let f = frame(shape.height, shape.width);
    let text = vec![f16::ZERO; TEXT_EMBED_DIM];
    let mut g = c.benchmark_group("system2_forecast_64");
    g.sample_size(10).measurement_time(Duration::from_secs(8));
    // 2@250: the shipped student's schedule (750 → 250); the offset changes no cost, only the timesteps
    for (steps, offset) in [(1usize, 0u32), (2, 250), (4, 0), (25, 0)] {
        let unet = match TractUnet::load(repo().join("models/trained/system2_teacher64.onnx"), shape) {
            Ok(u) => u,
            Err(e) => panic!("{e}"),
        };
        let (n_in, n_out) = System2Buffers::lens(shape);
        let (mut a, mut bb) = (vec![f16::ZERO; n_in], vec![f16::ZERO; n_out]);
        let cfg = DdimConfig { steps, steps_offset: offset, ..Default::default() };
        let Ok(mut s2) = System2::new(unet, cfg, System2Buffers::new(&mut a, &mut bb)) else { panic!("system2 init") };
        let mut flow = vec![f16::ZERO; n_out];
        // one forecast = one flow field of H·W pixels
        g.throughput(Throughput::Elements(shape.pixels() as u64));
        let id = if offset == 0 { steps.to_string() } else { format!("{steps}@{offset}") };
        g.bench_with_input(BenchmarkId::new("steps", id), &steps, |b, _| {
            b.iter(|| s2.forecast(&ForecastInput { frame: black_box(&f), prev: None, text: &text, seed: 0 }, &mut flow))
        });
    }
    g.finish();
}

/// The ViT-T in its two shipped forms: fp32 weights and int8 weights (f32 compute: tract folds
/// the dequantisation at load), each on one and on two threads (tract's multithreaded matrix
/// products, ltm-core's `tract-threads` feature). The one-thread ids are the ones earlier
/// sessions measured (`tract_f32`, `tract_int8w`). The narrower ViT-T (`small_*`: width 128, 4
/// layers, manifest variant `vit-small`) is timed too where its file is in `models/trained`
/// (it is optional: a run without it says so and goes on).
fn vit_t_action_64(c: &mut Criterion) {
    let shape = PROFILE_64;
    let obs = vec![f16::from_f32(0.1); config::vit_input_len(shape)];
    let mut a = [0.0f32; ACTION_DIM];
    let mut g = c.benchmark_group("vit_t_action_64");
    g.throughput(Throughput::Elements(1));
    let files = [
        ("tract_f32", "system1_vit64.onnx", true),
        ("tract_int8w", "system1_vit64_int8w.onnx", true),
        ("small_tract_f32", "system1_vit64_small.onnx", false),
        ("small_tract_int8w", "system1_vit64_small_int8w.onnx", false),
    ];
    for (label, file, required) in files {
        let path = repo().join("models/trained").join(file);
        if !required && !path.exists() {
            eprintln!("vit_t_action_64/{label}: no models/trained/{file}, not timed");
            continue;
        }
        for threads in [1usize, 2] {
            let opts = RunnerOptions { threads };
            let mut vit = match TractVit::load_with(&path, shape, &opts) {
                Ok(v) => v,
                Err(e) => panic!("{file}: {e}"),
            };
            let id = if threads == 1 { label.to_string() } else { format!("{label}_threads_{threads}") };
            g.bench_function(id, |b| b.iter(|| vit.act(black_box(&obs), &mut a)));
        }
    }
    g.finish();
}

criterion_group!(benches, ddim_schedule, unet_denoise_step_64, system2_forecast_64, vit_t_action_64);
criterion_main!(benches);
