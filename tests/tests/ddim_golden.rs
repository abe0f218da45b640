//! The core's DDIM sampler against diffusers' DDIMScheduler (models/ddim_golden.py).
//!
//! Tolerances: ᾱ and the PRNG bit-exact; f32 storage 2e-5 absolute per step and 1e-4 over a
//! free-running trajectory (f32 rounding differences between torch's and our evaluation
//! order); f16 storage 2e-2 absolute (f16 keeps ~3 significant digits per step).

use half::f16;
use ltm_core::ddim::{Ddim, DdimConfig, Prediction};
use ltm_core::rng::NoiseRng;
use ltm_models::npy;
use ltm_tests::{max_abs_diff, repo};

fn golden(name: &str) -> npy::Array<f32> {
    npy::read(repo().join("models/golden/ddim").join(name)).expect("golden file; regenerate with models/ddim_golden.py")
}

fn known_denoiser(x: &[f32], t: u32) -> Vec<f32> {
    x.iter().enumerate().map(|(j, &v)| 0.3 * v + 0.05 * (0.01 * t as f32 + 0.1 * j as f32).cos()).collect()
}

fn cfg(steps: usize, prediction: Prediction, clip: bool) -> DdimConfig {
    DdimConfig { steps, prediction, clip_sample: clip.then_some(1.0), ..Default::default() }
}

/// (golden case, seed of its initial noise, sampler config)
fn cases() -> Vec<(&'static str, u64, DdimConfig)> {
    vec![
        ("eps25_clip", 42, cfg(25, Prediction::Epsilon, true)),
        ("v25_noclip", 7, cfg(25, Prediction::VPrediction, false)),
        ("eps4_clip", 3, cfg(4, Prediction::Epsilon, true)),
        // 1000 / 64 leaves a remainder (ratio 15)
        ("eps64_clip", 5, cfg(64, Prediction::Epsilon, true)),
        // Stable Diffusion's offsets
        (
            "eps10_offset1_noalpha1",
            9,
            DdimConfig { steps_offset: 1, set_alpha_to_one: false, ..cfg(10, Prediction::Epsilon, true) },
        ),
    ]
}

#[test]
fn alphas_cumprod_match_diffusers_bit_for_bit() {
    let ac = golden("alphas_cumprod.npy");
    assert_eq!(ac.shape, vec![1000]);
    for steps in [1, 4, 10, 25, 50, 64] {
        let d = Ddim::new(DdimConfig { steps, ..Default::default() }).unwrap();
        for s in d.steps() {
            let want = ac.data[s.timestep as usize];
            assert_eq!(
                s.alpha_prod.to_bits(),
                want.to_bits(),
                "steps {steps} t {}: {} vs {want}",
                s.timestep,
                s.alpha_prod
            );
        }
    }
}

#[test]
fn noise_matches_python_reimplementation_bit_for_bit() {
    let want = golden("noise_seed42_first64.npy");
    let mut rng = NoiseRng::new(42);
    let got: Vec<u32> = (0..64).map(|_| rng.next_normal().to_bits()).collect();
    assert_eq!(got, want.data.iter().map(|v| v.to_bits()).collect::<Vec<_>>());
}

#[test]
fn golden_initial_noise_is_our_prng() {
    // The trajectories start from NoiseRng(seed) noise: the sampler and the PRNG are one contract.
    for (name, seed, _) in cases() {
        let traj = golden(&format!("{name}_trajectory.npy"));
        let mut rng = NoiseRng::new(seed);
        let n = traj.shape[1];
        let got: Vec<u32> = (0..n).map(|_| rng.next_normal().to_bits()).collect();
        assert_eq!(got, traj.data[..n].iter().map(|v| v.to_bits()).collect::<Vec<_>>(), "{name}");
    }
}

#[test]
fn trajectories_match_diffusers() {
    for (name, _, cfg) in cases() {
        let steps = cfg.steps;
        let ts = golden(&format!("{name}_timesteps.npy"));
        let traj = golden(&format!("{name}_trajectory.npy"));
        let d = Ddim::new(cfg).unwrap();
        let got_ts: Vec<f32> = d.steps().iter().map(|s| s.timestep as f32).collect();
        assert_eq!(got_ts, ts.data, "{name}: timestep list");
        assert_eq!(traj.shape[0], steps + 1, "{name}");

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
}

/// The whole System-2 loop (noise fill, step order, in-place sample, encoding) on an 8×8
/// "image" whose noisy-flow channels hold the golden 128-element sample, with the same
/// closed-form denoiser: the forecast must be diffusers' final sample, clipped and encoded.
#[test]
fn system2_forecast_is_the_diffusers_trajectory() {
    use ltm_core::config::{ImageShape, TEXT_EMBED_DIM};
    use ltm_core::system2::{ForecastInput, System2, System2Buffers};
    let shape = ImageShape { height: 8, width: 8 };
    for (name, seed, c) in cases() {
        let traj = golden(&format!("{name}_trajectory.npy"));
        let n = traj.shape[1];
        assert_eq!(n, 2 * shape.pixels());
        let last = &traj.data[c.steps * n..(c.steps + 1) * n];
        let (n_in, n_out) = System2Buffers::lens(shape);
        let (mut a, mut b) = (vec![f16::ZERO; n_in], vec![f16::ZERO; n_out]);
        let den = ltm_tests::ClosedFormDenoiser { shape, calls: 0, nan_at: None };
        let mut s2 = System2::new(den, c, System2Buffers::new(&mut a, &mut b)).unwrap();
        let mut out = vec![f16::ZERO; n_out];
        let frame = vec![128u8; 3 * shape.pixels()];
        s2.forecast(
            &ForecastInput { frame: &frame, prev: None, text: &vec![f16::ZERO; TEXT_EMBED_DIM], seed },
            &mut out,
        )
        .unwrap();
        assert_eq!(s2.denoiser().calls, c.steps);
        let got = out.iter().map(|v| 2.0 * v.to_f32() - 1.0);
        let err = max_abs_diff(got, last.iter().map(|v| v.clamp(-1.0, 1.0)));
        // f16 storage through every step (2e-2) plus the f16 encoding of the result
        assert!(err <= 2.5e-2, "{name}: max err {err}");
    }
}
