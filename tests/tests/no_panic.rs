//! The core refuses bad data with an error, never a panic: random buffer lengths, random
//! f16 bit patterns (NaN, ±Inf, subnormals), random configs, fed to every entry point.

use half::f16;
use ltm_core::config::{self, ACTION_DIM, ImageShape, TEXT_EMBED_DIM};
use ltm_core::ddim::{Ddim, DdimConfig, Prediction};
use ltm_core::model::ActionHead;
use ltm_core::rng::NoiseRng;
use ltm_core::system1::LearnedSystem1;
use ltm_core::system2::{ForecastInput, System2, System2Buffers};
use ltm_core::{Error, ModelError, motion};
use ltm_tests::ClosedFormDenoiser;

struct EchoHead(ImageShape);
impl ActionHead for EchoHead {
    fn shape(&self) -> ImageShape {
        self.0
    }
    fn act(&mut self, input: &[f16], out: &mut [f32; ACTION_DIM]) -> Result<(), ModelError> {
        for (o, v) in out.iter_mut().zip(input) {
            *o = v.to_f32() * 1e6;
        }
        Ok(())
    }
}

fn len_near(r: &mut NoiseRng, n: usize) -> usize {
    match r.next_u64() % 8 {
        0..=4 => n,
        5 => n.saturating_sub(1 + (r.next_u64() % 5) as usize),
        6 => n + 1 + (r.next_u64() % 5) as usize,
        _ => (r.next_u64() % (2 * n as u64 + 1)) as usize,
    }
}

/// Half the time clean values, half the time with random bit patterns sprinkled in.
fn wild_f16(r: &mut NoiseRng, n: usize) -> Vec<f16> {
    let wild = r.next_u64().is_multiple_of(2);
    (0..n)
        .map(|_| {
            if wild && r.next_u64().is_multiple_of(8) {
                f16::from_bits(r.next_u64() as u16)
            } else {
                f16::from_f32(0.5)
            }
        })
        .collect()
}

#[test]
fn random_bad_inputs_never_panic() {
    let mut r = NoiseRng::new(1234);
    let shape = ImageShape { height: 16, width: 16 };
    let (n_in, n_out) = System2Buffers::lens(shape);
    let (mut oks, mut errs) = (0, 0);
    for case in 0..300 {
        // sampler configs
        let cfg = DdimConfig {
            steps: (r.next_u64() % 80) as usize,
            beta_start: (r.next_uniform() as f32) * 0.05,
            beta_end: (r.next_uniform() as f32) * 0.05,
            prediction: if case % 2 == 0 { Prediction::Epsilon } else { Prediction::VPrediction },
            clip_sample: if case % 3 == 0 { None } else { Some(r.next_normal()) },
            steps_offset: if case % 4 == 0 { r.next_u64() as u32 } else { (r.next_u64() % 3) as u32 },
            train_timesteps: if case % 7 == 0 { r.next_u64() as u32 } else { 1000 },
            set_alpha_to_one: case % 2 == 1,
            signal_scale: [1.0, 8.0, 0.0, -3.0, f32::NAN][case % 5],
        };
        if let Ok(d) = Ddim::new(cfg) {
            let n = 1 + (r.next_u64() % 40) as usize;
            let mut s = wild_f16(&mut r, n);
            let ml = len_near(&mut r, n);
            let m = wild_f16(&mut r, ml);
            let _ = d.step((r.next_u64() % 70) as usize, &m, &mut s);
        }

        // System 2 with wrong-sized arenas and inputs
        let (la, lb) = (len_near(&mut r, n_in), len_near(&mut r, n_out));
        let (mut a, mut b) = (vec![f16::ZERO; la], vec![f16::ZERO; lb]);
        let den = ClosedFormDenoiser { shape, calls: 0, nan_at: if case % 5 == 0 { Some(1) } else { None } };
        let steps = 1 + (r.next_u64() % 4) as usize;
        match System2::new(den, DdimConfig { steps, ..Default::default() }, System2Buffers::new(&mut a, &mut b)) {
            Err(Error::Length { .. }) => errs += 1,
            Err(e) => panic!("unexpected init error {e}"),
            Ok(mut s2) => {
                let lf = len_near(&mut r, config::frame_len(shape));
                let frame: Vec<u8> = (0..lf).map(|i| i as u8).collect();
                let lp = len_near(&mut r, n_out);
                let prev = wild_f16(&mut r, lp);
                let lt = len_near(&mut r, TEXT_EMBED_DIM);
                let text = wild_f16(&mut r, lt);
                let mut out = vec![f16::ZERO; len_near(&mut r, n_out)];
                let with_prev = r.next_u64().is_multiple_of(2);
                match s2.forecast(
                    &ForecastInput {
                        frame: &frame,
                        prev: with_prev.then_some(&prev[..]),
                        text: &text,
                        seed: r.next_u64(),
                    },
                    &mut out,
                ) {
                    Ok(()) => {
                        oks += 1;
                        assert!(out.iter().all(|v| (0.0..=1.0).contains(&v.to_f32())), "encoded output out of range");
                    }
                    Err(_) => errs += 1,
                }
            }
        }

        // System 1
        let mut vit_in = vec![f16::ZERO; len_near(&mut r, config::vit_input_len(shape))];
        if let Ok(mut s1) = LearnedSystem1::new(EchoHead(shape), &mut vit_in) {
            let lfl = len_near(&mut r, n_out);
            let flow = wild_f16(&mut r, lfl);
            let f0: Vec<u8> = vec![7; len_near(&mut r, config::frame_len(shape))];
            let f1: Vec<u8> = vec![9; len_near(&mut r, config::frame_len(shape))];
            if let Ok(a) = s1.act(&flow, &f0, &f1) {
                assert!(a.iter().all(|v| v.is_finite() && (-1.0..=1.0).contains(v)));
            }
        }

        // motion encoding of any float
        let x = f32::from_bits(r.next_u64() as u32);
        let e = motion::encode(x, 64);
        assert!((0.0..=1.0).contains(&e), "encode({x}) = {e}");
    }
    // the generator exercises both outcomes
    assert!(oks > 10 && errs > 10, "oks {oks} errs {errs}");
}
