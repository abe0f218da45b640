//! tract runs the trained models in models/trained/ like onnxruntime does (models/export_trained.py
//! wrote the golden I/O), and refuses bad files and inputs by name.
//!
//! Tolerances: U-Net 5e-3 absolute, ViT-T 1e-3. Inputs go through the core's f16 buffers, so
//! tract sees f16-rounded inputs while onnxruntime saw f32, and the U-Net output is compared
//! after the runner's f16 store (|y| ≈ 2 ⇒ ≤ 1e-3 rounding). Measured error is printed.

use half::f16;
use ltm_core::config::{ACTION_DIM, PROFILE_64, TEXT_EMBED_DIM};
use ltm_core::ddim::DdimConfig;
use ltm_core::error::{Error, Slot, Stage};
use ltm_core::model::{ActionHead, Denoiser};
use ltm_core::system2::{ForecastInput, System2, System2Buffers};
use ltm_core::tract_rt::{RunnerOptions, TractUnet, TractVit};
use ltm_core::{ModelError, config};
use ltm_models::npy;
use ltm_tests::{max_abs_diff, repo, synthetic_frame, to_f16};

fn trained(name: &str) -> std::path::PathBuf {
    repo().join("models/trained").join(name)
}

fn arr(name: &str) -> Vec<f32> {
    npy::read::<f32>(trained(name)).unwrap().data
}

#[test]
fn unet_matches_onnxruntime() {
    let mut unet = TractUnet::load(trained("system2_teacher64.onnx"), PROFILE_64).unwrap();
    let sample = arr("system2_teacher64_golden_sample.npy");
    let t = arr("system2_teacher64_golden_timestep.npy");
    let text = arr("system2_teacher64_golden_text.npy");
    let want = arr("system2_teacher64_golden_out.npy");
    let mut out = vec![f16::ZERO; want.len()];
    unet.denoise(&to_f16(&sample), t[0] as u32, &to_f16(&text), &mut out).unwrap();
    let err = max_abs_diff(out.iter().map(|v| v.to_f32()), want.iter().copied());
    println!("teacher tract vs onnxruntime: max abs err {err:.2e}");
    // f16 input rounding (≤ 5e-4 relative) propagates; f16 output rounding adds ≤ 1e-3 at |y|≈2.
    assert!(err <= 5e-3, "max abs err {err}");
    // a second call with the same inputs gives the same bits (state reuse is clean)
    let mut again = vec![f16::ZERO; want.len()];
    unet.denoise(&to_f16(&sample), t[0] as u32, &to_f16(&text), &mut again).unwrap();
    assert_eq!(out, again);
}

#[test]
fn vit_matches_onnxruntime() {
    let mut vit = TractVit::load(trained("system1_vit64.onnx"), PROFILE_64).unwrap();
    let obs = arr("system1_vit64_golden_obs.npy");
    let want = arr("system1_vit64_golden_out.npy");
    let mut a = [0.0f32; ACTION_DIM];
    vit.act(&to_f16(&obs), &mut a).unwrap();
    let err = max_abs_diff(a.iter().copied(), want.iter().copied());
    println!("vit tract vs onnxruntime: max abs err {err:.2e}");
    assert!(err <= 1e-3, "max abs err {err}");
}

#[test]
fn bad_model_files_are_named_errors() {
    let missing = TractUnet::load(trained("does_not_exist.onnx"), PROFILE_64).unwrap_err();
    assert!(missing.to_string().contains("does_not_exist.onnx"), "{missing}");

    let dir = std::env::temp_dir().join(format!("ltm-bad-model-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let garbage = dir.join("garbage.onnx");
    std::fs::write(&garbage, b"this is not protobuf \x00\x01\x02").unwrap();
    let e = TractUnet::load(&garbage, PROFILE_64).unwrap_err();
    assert!(e.to_string().contains("garbage.onnx"), "{e}");

    // The ViT file is a valid ONNX model that does not fit the U-Net contract.
    let e = TractUnet::load(trained("system1_vit64.onnx"), PROFILE_64).unwrap_err().to_string();
    assert!(e.contains("inputs") && e.contains("sample"), "{e}");
    let e = TractVit::load(trained("system2_teacher64.onnx"), PROFILE_64).unwrap_err().to_string();
    assert!(e.contains("inputs"), "{e}");
    // The 64-px ViT pinned to 128 px: its position embedding holds 8×8 + 1 tokens.
    assert!(TractVit::load(trained("system1_vit64.onnx"), config::PROFILE_128).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn wrong_shapes_and_nan_inputs_are_named_errors() {
    let mut unet = TractUnet::load(trained("system2_teacher64.onnx"), PROFILE_64).unwrap();
    let mut out = vec![f16::ZERO; config::flow_len(PROFILE_64)];
    let text = vec![f16::ZERO; TEXT_EMBED_DIM];
    let short = vec![f16::ZERO; 10];
    assert!(matches!(unet.denoise(&short, 10, &text, &mut out), Err(ModelError::Shape { got: 10, .. })));
    let mut short_out = vec![f16::ZERO; 3];
    let input = vec![f16::ZERO; config::unet_input_len(PROFILE_64)];
    assert!(matches!(unet.denoise(&input, 10, &text, &mut short_out), Err(ModelError::Shape { got: 3, .. })));

    let (n_in, n_out) = System2Buffers::lens(PROFILE_64);
    let (mut a, mut b) = (vec![f16::ZERO; n_in], vec![f16::ZERO; n_out]);
    let mut s2 =
        System2::new(unet, DdimConfig { steps: 2, ..Default::default() }, System2Buffers::new(&mut a, &mut b)).unwrap();
    let frame = synthetic_frame(64, 64, 0);
    let mut flow = vec![f16::ZERO; n_out];
    let mut prev = vec![f16::from_f32(0.5); n_out];
    prev[17] = f16::NAN;
    assert_eq!(
        s2.forecast(&ForecastInput { frame: &frame, prev: Some(&prev), text: &text, seed: 0 }, &mut flow),
        Err(Error::NonFinite(Stage::Input))
    );
    let mut bad_text = text.clone();
    bad_text[3] = f16::INFINITY;
    assert_eq!(
        s2.forecast(&ForecastInput { frame: &frame, prev: None, text: &bad_text, seed: 0 }, &mut flow),
        Err(Error::NonFinite(Stage::Input))
    );
    let slot_of = |r: Result<(), Error>| match r {
        Err(Error::Length { slot, .. }) => Some(slot),
        _ => None,
    };
    assert_eq!(
        slot_of(s2.forecast(&ForecastInput { frame: &frame[1..], prev: None, text: &text, seed: 0 }, &mut flow)),
        Some(Slot::Frame)
    );
    assert_eq!(
        slot_of(s2.forecast(&ForecastInput { frame: &frame, prev: None, text: &text[1..], seed: 0 }, &mut flow)),
        Some(Slot::Text)
    );
    let good_prev = vec![f16::from_f32(0.5); n_out];
    assert_eq!(
        slot_of(
            s2.forecast(&ForecastInput { frame: &frame, prev: Some(&good_prev[1..]), text: &text, seed: 0 }, &mut flow)
        ),
        Some(Slot::PrevMotion)
    );
    assert_eq!(
        slot_of(s2.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 0 }, &mut flow[1..])),
        Some(Slot::Forecast)
    );
    s2.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 0 }, &mut flow).unwrap();
    assert!(flow.iter().all(|v| v.to_f32().is_finite() && (0.0..=1.0).contains(&v.to_f32())));
}

#[test]
fn same_seed_gives_bit_identical_forecast_through_tract() {
    let unet = TractUnet::load(trained("system2_teacher64.onnx"), PROFILE_64).unwrap();
    let (n_in, n_out) = System2Buffers::lens(PROFILE_64);
    let (mut a, mut b) = (vec![f16::ZERO; n_in], vec![f16::ZERO; n_out]);
    let mut s2 =
        System2::new(unet, DdimConfig { steps: 4, ..Default::default() }, System2Buffers::new(&mut a, &mut b)).unwrap();
    let frame = synthetic_frame(64, 64, 3);
    let text: Vec<f16> = (0..TEXT_EMBED_DIM).map(|i| f16::from_f32((i as f32 * 0.37).sin() * 0.1)).collect();
    let (mut f1, mut f2, mut f3) = (vec![f16::ZERO; n_out], vec![f16::ZERO; n_out], vec![f16::ZERO; n_out]);
    s2.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 11 }, &mut f1).unwrap();
    s2.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 11 }, &mut f2).unwrap();
    s2.forecast(&ForecastInput { frame: &frame, prev: None, text: &text, seed: 12 }, &mut f3).unwrap();
    assert_eq!(f1, f2);
    assert_ne!(f1, f3);
}

#[test]
fn nan_from_the_model_is_caught() {
    // A denoiser whose third call emits NaN: the forecast stops with a named error.
    let shape = PROFILE_64;
    let den = ltm_tests::ClosedFormDenoiser { shape, calls: 0, nan_at: Some(2) };
    let (n_in, n_out) = System2Buffers::lens(shape);
    let (mut a, mut b) = (vec![f16::ZERO; n_in], vec![f16::ZERO; n_out]);
    let mut s2 = System2::new(den, DdimConfig::default(), System2Buffers::new(&mut a, &mut b)).unwrap();
    let mut flow = vec![f16::ZERO; n_out];
    let r = s2.forecast(
        &ForecastInput {
            frame: &synthetic_frame(64, 64, 0),
            prev: None,
            text: &vec![f16::ZERO; TEXT_EMBED_DIM],
            seed: 0,
        },
        &mut flow,
    );
    assert_eq!(r, Err(Error::NonFinite(Stage::Denoiser)));
    assert_eq!(s2.denoiser().calls, 3);
}

#[test]
fn two_threads_give_the_same_bits_as_one() {
    let sample = to_f16(&arr("system2_teacher64_golden_sample.npy"));
    let text = to_f16(&arr("system2_teacher64_golden_text.npy"));
    let mut outs = Vec::new();
    for threads in [1, 2] {
        let mut unet =
            TractUnet::load_with(trained("system2_teacher64.onnx"), PROFILE_64, &RunnerOptions { threads }).unwrap();
        let mut out = vec![f16::ZERO; config::flow_len(PROFILE_64)];
        unet.denoise(&sample, 500, &text, &mut out).unwrap();
        outs.push(out);
    }
    assert_eq!(outs[0], outs[1]);
    let e =
        TractUnet::load_with(trained("system2_teacher64.onnx"), PROFILE_64, &RunnerOptions { threads: 0 }).unwrap_err();
    assert!(e.to_string().contains("threads"), "{e}");
}
