//! The trained networks in models/trained/ (exported by models/export_trained.py) run in
//! tract as they do in onnxruntime. Tolerance as for the probes: 5e-3 absolute for the U-Net
//! (f16 inputs and output store), see tract_golden.rs.

use half::f16;
use ltm_core::config::PROFILE_64;
use ltm_core::model::Denoiser;
use ltm_core::tract_rt::TractUnet;
use ltm_host::npy;
use ltm_tests::{max_abs_diff, repo, to_f16};

fn trained(name: &str) -> std::path::PathBuf {
    repo().join("models/trained").join(name)
}

fn arr(name: &str) -> Vec<f32> {
    npy::read::<f32>(trained(name)).unwrap().data
}

#[test]
fn system2_teacher_matches_onnxruntime() {
    let p = "system2_teacher64";
    let mut unet = TractUnet::load(trained(&format!("{p}.onnx")), PROFILE_64).unwrap();
    let sample = arr(&format!("{p}_golden_sample.npy"));
    let t = arr(&format!("{p}_golden_timestep.npy"));
    let text = arr(&format!("{p}_golden_text.npy"));
    let want = arr(&format!("{p}_golden_out.npy"));
    let mut out = vec![f16::ZERO; want.len()];
    unet.denoise(&to_f16(&sample), t[0] as u32, &to_f16(&text), &mut out).unwrap();
    let err = max_abs_diff(out.iter().map(|v| v.to_f32()), want.iter().copied());
    println!("{p} tract vs onnxruntime: max abs err {err:.2e}");
    assert!(err <= 5e-3, "max abs err {err}");
}
