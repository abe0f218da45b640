//! The seeded noise source for DDIM. Same seed ⇒ same numbers on every target.
//!
//! Definition (reproduced in `models/ltm_contract.py`, `NoiseRng`):
//! - state: xoshiro256** (Blackman & Vigna), seeded by four successive outputs of
//!   SplitMix64 started at `seed`;
//! - uniform: `u = ((next >> 11) + 1) · 2⁻⁵³`, in (0, 1];
//! - normal: Box–Muller on two uniforms in f64 with `libm` (pure-Rust, identical results on
//!   every target), `z0 = √(−2 ln u1) · cos(2π u2)`, `z1 = √(−2 ln u1) · sin(2π u2)`,
//!   emitted in the order z0, z1 and rounded to f32.

/// xoshiro256** with a Box–Muller normal sampler.
#[derive(Debug, Clone)]
pub struct NoiseRng {
    s: [u64; 4],
    spare: Option<f32>,
}

fn splitmix64(state: &mut u64) -> u64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

impl NoiseRng {
    /// A generator seeded with `seed`.
    pub fn new(seed: u64) -> Self {
        let mut sm = seed;
        let s = [splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm), splitmix64(&mut sm)];
        NoiseRng { s, spare: None }
    }

    /// Next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[1].wrapping_mul(5).rotate_left(7).wrapping_mul(9);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform in (0, 1].
    pub fn next_uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Standard normal.
    pub fn next_normal(&mut self) -> f32 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let u1 = self.next_uniform();
        let u2 = self.next_uniform();
        let r = libm::sqrt(-2.0 * libm::log(u1));
        let theta = 2.0 * core::f64::consts::PI * u2;
        self.spare = Some((r * libm::sin(theta)) as f32);
        (r * libm::cos(theta)) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_seed_same_stream_and_sane_moments() {
        let mut a = NoiseRng::new(7);
        let mut b = NoiseRng::new(7);
        let mut c = NoiseRng::new(8);
        let (mut sum, mut sq, mut differs) = (0.0f64, 0.0f64, false);
        let n = 20_000;
        for _ in 0..n {
            let (x, y) = (a.next_normal(), b.next_normal());
            assert_eq!(x.to_bits(), y.to_bits());
            differs |= x != c.next_normal();
            sum += f64::from(x);
            sq += f64::from(x) * f64::from(x);
        }
        let mean = sum / n as f64;
        let var = sq / n as f64 - mean * mean;
        assert!(differs);
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "var {var}");
    }
}
