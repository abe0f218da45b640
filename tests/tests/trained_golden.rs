//! Every model in models/trained/manifest.json (exported by models/export_trained.py) runs in
//! tract as it does in onnxruntime, on the golden I/O written next to it, and matches its
//! manifest entry (hash, contract, step count). Tolerances as for the probes (tract_golden.rs):
//! 5e-3 absolute for U-Nets (f16 inputs and output store), 1e-3 for the ViT-T.

use half::f16;
use ltm_core::config::{ACTION_DIM, PROFILE_64};
use ltm_core::model::{ActionHead, Denoiser};
use ltm_core::tract_rt::{TractUnet, TractVit};
use ltm_models::Manifest;
use ltm_models::npy;
use ltm_tests::{max_abs_diff, repo, to_f16};

fn arr(dir: &std::path::Path, name: &str) -> Vec<f32> {
    npy::read::<f32>(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e:#}")).data
}

#[test]
fn every_manifest_model_matches_onnxruntime() {
    let dir = repo().join("models/trained");
    let m = Manifest::read(&dir).unwrap();
    assert!(m.models.iter().any(|e| e.role == "system2"), "no System-2 model in the manifest");
    for e in &m.models {
        let stem = e.file.trim_end_matches(".onnx");
        match e.role.as_str() {
            "system2" => {
                // checks hash, contract, steps
                m.system2(&e.variant, e.size).unwrap();
                let mut unet = TractUnet::load(&e.path, PROFILE_64).unwrap();
                let sample = arr(&dir, &format!("{stem}_golden_sample.npy"));
                let t = arr(&dir, &format!("{stem}_golden_timestep.npy"));
                let text = arr(&dir, &format!("{stem}_golden_text.npy"));
                let want = arr(&dir, &format!("{stem}_golden_out.npy"));
                let mut out = vec![f16::ZERO; want.len()];
                unet.denoise(&to_f16(&sample), t[0] as u32, &to_f16(&text), &mut out).unwrap();
                let err = max_abs_diff(out.iter().map(|v| v.to_f32()), want.iter().copied());
                println!("{stem} tract vs onnxruntime: max abs err {err:.2e}");
                assert!(err <= 5e-3, "{stem}: max abs err {err}");
            }
            "system1" => {
                m.system1(&e.variant, e.size).unwrap();
                let mut vit = TractVit::load(&e.path, PROFILE_64).unwrap();
                let obs = arr(&dir, &format!("{stem}_golden_obs.npy"));
                let want = arr(&dir, &format!("{stem}_golden_out.npy"));
                let mut a = [0.0f32; ACTION_DIM];
                vit.act(&to_f16(&obs), &mut a).unwrap();
                let err = max_abs_diff(a.iter().copied(), want.iter().copied());
                println!("{stem} tract vs onnxruntime: max abs err {err:.2e}");
                assert!(err <= 1e-3, "{stem}: max abs err {err}");
            }
            r => panic!("{}: unknown role {r:?}", e.name),
        }
    }
}
