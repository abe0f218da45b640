//! fp16 compute: every model of the manifest translated by tract from f32 to f16 (weights,
//! activations, arithmetic: tract's `f32_to_f16` transform) still gives onnxruntime's fp32
//! answer on its golden input, within a stated tolerance. On x86 tract emulates f16; under
//! qemu-aarch64 with `TRACT_CPU_AARCH64_KIND=a55` it runs its armv8.2 f16 kernels (`.ci/run`),
//! which proves them correct there, not fast. The shipped runners stay f32: on this x86 CPU f16
//! is far slower.

use half::f16;
use ltm_core::config::{self, unet_io, vit_io};
use ltm_models::{Manifest, npy};
use ltm_tests::{max_abs_diff, repo};
use tract_onnx::prelude::*;

fn arr(dir: &std::path::Path, name: &str) -> (Vec<usize>, Vec<f32>) {
    let a = npy::read::<f32>(dir.join(name)).unwrap_or_else(|e| panic!("{name}: {e:#}"));
    (a.shape.clone(), a.data)
}

/// Golden inputs by input name: (name, shape, values).
type Feeds = Vec<(&'static str, Vec<usize>, Vec<f32>)>;

/// Runs `path` in f16 on the golden inputs `feeds` and returns its output.
fn run_f16(path: &std::path::Path, feeds: &Feeds) -> Vec<f32> {
    let mut model = tract_onnx::onnx().model_for_path(path).unwrap();
    let names: Vec<String> = model.input_outlets().unwrap().iter().map(|o| model.node(o.node).name.clone()).collect();
    let mut inputs: TVec<TValue> = tvec![];
    for (ix, name) in names.iter().enumerate() {
        let (_, shape, data) = feeds.iter().find(|f| f.0 == name).unwrap_or_else(|| panic!("no golden for {name}"));
        model.set_input_fact(ix, f32::fact(shape).into()).unwrap();
        let h: Vec<f16> = data.iter().map(|&v| f16::from_f32(v)).collect();
        inputs.push(Tensor::from_shape(shape, &h).unwrap().into_tvalue());
    }
    let typed = model.into_typed().unwrap().into_decluttered().unwrap();
    let half =
        tract_onnx::tract_core::transform::get_transform("f32_to_f16").unwrap().unwrap().transform_into(typed).unwrap();
    let plan = half.into_optimized().unwrap().into_runnable().unwrap();
    let out = plan.run(inputs).unwrap();
    let t = out[0].cast_to::<f32>().unwrap().into_owned();
    t.try_as_plain_ram().unwrap().as_slice::<f32>().unwrap().to_vec()
}

#[test]
fn every_manifest_model_in_f16_stays_near_fp32() {
    let dir = repo().join("models/trained");
    let m = Manifest::read(&dir).unwrap();
    let kind = std::env::var("TRACT_CPU_AARCH64_KIND").unwrap_or_default();
    // `LTM_F16_ONLY=stem,stem`: a subset (qemu is slow)
    let only = std::env::var("LTM_F16_ONLY").ok();
    for e in &m.models {
        let stem = e.file.trim_end_matches(".onnx");
        if only.as_deref().is_some_and(|o| !o.split(',').any(|s| s == stem)) {
            continue;
        }
        let (feeds, tol): (Feeds, f32) = match e.role.as_str() {
            "system2" => {
                let f = |n: &str| arr(&dir, &format!("{stem}_golden_{n}.npy"));
                let ((ss, s), (ts, t), (xs, x)) = (f("sample"), f("timestep"), f("text"));
                assert_eq!(ss, [1, config::UNET_IN_CHANNELS, 64, 64]);
                (vec![(unet_io::SAMPLE, ss, s), (unet_io::TIMESTEP, ts, t), (unet_io::TEXT, xs, x)], 3e-2)
            }
            "system1" => {
                let (os, o) = arr(&dir, &format!("{stem}_golden_obs.npy"));
                (vec![(vit_io::INPUT, os, o)], 2e-2)
            }
            r => panic!("{}: unknown role {r:?}", e.name),
        };
        let (_, want) = arr(&dir, &format!("{stem}_golden_out.npy"));
        let got = run_f16(&e.path, &feeds);
        let err = max_abs_diff(got.iter().copied(), want.iter().copied());
        let mean = got.iter().zip(&want).map(|(a, b)| (a - b).abs()).sum::<f32>() / want.len() as f32;
        println!("{stem} f16 (cpu kind {kind:?}) vs onnxruntime fp32: max abs err {err:.2e}, mean {mean:.2e}");
        assert!(err <= tol, "{stem}: f16 max abs err {err} > {tol}");
    }
}
