//! The int8-activation (QDQ) form of the fast System 2 (`models/quantize_int8act.py`) loads in
//! tract and gives onnxruntime's answer on its golden input, within a few activation
//! quantisation steps (tract and onnxruntime round requantisation differently). Under
//! qemu-aarch64 this checks tract's arm64 int8 kernels for correctness, not speed. Its distance
//! from the fp32 model is printed: that is the quantisation's own cost.

use half::f16;
use ltm_core::config::PROFILE_64;
use ltm_core::model::Denoiser;
use ltm_core::tract_rt::TractUnet;
use ltm_models::npy;
use ltm_tests::{max_abs_diff, repo, to_f16};

fn arr(name: &str) -> Vec<f32> {
    let p = repo().join("models/trained").join(name);
    npy::read::<f32>(&p).unwrap_or_else(|e| panic!("{}: {e:#}", p.display())).data
}

#[test]
fn int8_activation_motion_unet_matches_onnxruntime() {
    let stem = "system2_motion64_int8a";
    let mut unet = TractUnet::load(repo().join(format!("models/trained/{stem}.onnx")), PROFILE_64).unwrap();
    let (sample, t, text) = (
        arr(&format!("{stem}_golden_sample.npy")),
        arr(&format!("{stem}_golden_timestep.npy")),
        arr(&format!("{stem}_golden_text.npy")),
    );
    let want = arr(&format!("{stem}_golden_out.npy"));
    let mut out = vec![f16::ZERO; want.len()];
    unet.denoise(&to_f16(&sample), t[0] as u32, &to_f16(&text), &mut out).unwrap();
    let got: Vec<f32> = out.iter().map(|v| v.to_f32()).collect();
    let fp32 = arr(&format!("{stem}_golden_fp32out.npy"));
    let mean = |a: &[f32], b: &[f32]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).sum::<f32>() / a.len() as f32;
    let spread = (fp32.iter().map(|v| v * v).sum::<f32>() / fp32.len() as f32).sqrt();
    let (tract_ort, ort_cost, tract_cost) = (mean(&got, &want), mean(&want, &fp32), mean(&got, &fp32));
    println!(
        "{stem}: mean |tract − onnxruntime| {tract_ort:.2e} (max {:.2e}); quantisation cost, mean |int8 − fp32|: \
         onnxruntime {ort_cost:.2e}, tract {tract_cost:.2e}; fp32 output rms {spread:.2e}",
        max_abs_diff(got.iter().copied(), want.iter().copied())
    );
    // the two runtimes round requantisation differently; each must stay as close to the fp32
    // model as the other
    assert!(
        tract_cost <= 1.25 * ort_cost + 1e-3,
        "tract's int8 answer is farther from fp32 ({tract_cost}) than onnxruntime's ({ort_cost})"
    );
    assert!(tract_ort <= 0.25 * spread, "tract vs onnxruntime {tract_ort} against an output rms {spread}");
}
