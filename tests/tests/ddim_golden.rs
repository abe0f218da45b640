//! The core's DDIM sampler against diffusers' DDIMScheduler (models/ddim_golden.py).
//!
//! Tolerances: f32 storage 2e-5 absolute per step and 1e-4 over a free-running trajectory
//! (f32 rounding differences between torch's and our evaluation order); f16 storage 2e-2 absolute (f16 keeps ~3 significant digits per step).

use half::f16;
use ltm_core::ddim::{Ddim, DdimConfig, Prediction};
use ltm_core::rng::NoiseRng;
use ltm_host::npy;
use ltm_tests::{max_abs_diff, repo};

fn golden(name: &str) -> npy::Array<f32> {
    npy::read(repo().join("models/golden/ddim").join(name)).expect("golden file; regenerate with models/ddim_golden.py")
}

fn known_denoiser(x: &[f32], t: u32) -> Vec<f32> {
    x.iter().enumerate().map(|(j, &v)| 0.3 * v + 0.05 * (0.01 * t as f32 + 0.1 * j as f32).cos()).collect()
}

#[test]
fn alphas_cumprod_match_diffusers_at_every_used_timestep() {
    let ac = golden("alphas_cumprod.npy");
    assert_eq!(ac.shape, vec![1000]);
    for steps in [1, 4, 10, 25, 50] {
        let d = Ddim::new(DdimConfig { steps, ..Default::default() }).unwrap();
        for s in d.steps() {
            let want = ac.data[s.timestep as usize];
            assert!(
                (s.alpha_prod - want).abs() <= 1e-6 * want.max(1e-3),
                "steps {steps} t {}: {} vs {want}",
                s.timestep,
                s.alpha_prod
            );
        }
    }
}

#[test]
fn noise_matches_python_reimplementation() {
    let want = golden("noise_seed42_first64.npy");
    let mut rng = NoiseRng::new(42);
    let got: Vec<f32> = (0..64).map(|_| rng.next_normal()).collect();
    assert!(max_abs_diff(got.iter().copied(), want.data.iter().copied()) <= 1e-6);
}

fn check_case(name: &str, steps: usize, prediction: Prediction, clip: bool) {
    let ts = golden(&format!("{name}_timesteps.npy"));
    let traj = golden(&format!("{name}_trajectory.npy"));
    let cfg = DdimConfig { steps, prediction, clip_sample: clip.then_some(1.0), ..Default::default() };
    let d = Ddim::new(cfg).unwrap();
    let got_ts: Vec<f32> = d.steps().iter().map(|s| s.timestep as f32).collect();
    assert_eq!(got_ts, ts.data, "{name}: timestep list");

    let n = traj.shape[1];
    let row = |i: usize| &traj.data[i * n..(i + 1) * n];
    // f32 storage, each step from diffusers' previous state (no error carried over).
    for (i, s) in d.steps().iter().enumerate() {
        let mut x = row(i).to_vec();
        let eps = known_denoiser(&x, s.timestep);
        d.step(i, &eps, &mut x).unwrap();
        let err = max_abs_diff(x.iter().copied(), row(i + 1).iter().copied());
        assert!(err <= 2e-5, "{name} step {i} (t={}): f32 max err {err}", s.timestep);
    }
    // f32 storage, free-running over the whole trajectory.
    let mut x = row(0).to_vec();
    for (i, s) in d.steps().iter().enumerate() {
        let eps = known_denoiser(&x, s.timestep);
        d.step(i, &eps, &mut x).unwrap();
    }
    let err = max_abs_diff(x.iter().copied(), row(steps).iter().copied());
    assert!(err <= 1e-4, "{name}: f32 free-running final max err {err}");
    // f16 storage, as in the product.
    let mut xh: Vec<f16> = row(0).iter().map(|&v| f16::from_f32(v)).collect();
    for (i, s) in d.steps().iter().enumerate() {
        let xf: Vec<f32> = xh.iter().map(|v| v.to_f32()).collect();
        let eps: Vec<f16> = known_denoiser(&xf, s.timestep).into_iter().map(f16::from_f32).collect();
        d.step(i, &eps, &mut xh).unwrap();
    }
    let err = max_abs_diff(xh.iter().map(|v| v.to_f32()), row(steps).iter().copied());
    assert!(err <= 2e-2, "{name}: f16 final max err {err}");
}

#[test]
fn eps_25_steps_with_clipping() {
    check_case("eps25_clip", 25, Prediction::Epsilon, true);
}

#[test]
fn v_prediction_25_steps_no_clipping() {
    check_case("v25_noclip", 25, Prediction::VPrediction, false);
}

#[test]
fn eps_4_steps_student_schedule() {
    check_case("eps4_clip", 4, Prediction::Epsilon, true);
}

#[test]
fn golden_initial_noise_is_our_prng() {
    // The trajectories start from NoiseRng(seed) noise: the sampler and the PRNG are one contract.
    for (name, seed) in [("eps25_clip", 42u64), ("v25_noclip", 7), ("eps4_clip", 3)] {
        let traj = golden(&format!("{name}_trajectory.npy"));
        let mut rng = NoiseRng::new(seed);
        let n = traj.shape[1];
        let got: Vec<f32> = (0..n).map(|_| rng.next_normal()).collect();
        assert!(max_abs_diff(got.iter().copied(), traj.data[..n].iter().copied()) <= 1e-6, "{name}");
    }
}
