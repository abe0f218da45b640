"""The model I/O contract of `core/src/config.rs`, mirrored for the Python side.

Keep in sync with config.rs: `tests/tests/contract_sync.rs` parses this file and fails when a
value here differs from the Rust constant of the same name.
"""
PROFILE_64 = 64
PROFILE_128 = 128
FLOW_CHANNELS = 2
RGB_CHANNELS = 3
UNET_IN_CHANNELS = 7  # [noisy_flow(2), rgb(3), prev_flow(2)]
UNET_NOISY_FLOW_AT = 0
UNET_RGB_AT = 2
UNET_PREV_FLOW_AT = 5
UNET_OUT_CHANNELS = 2
TEXT_EMBED_DIM = 384
TEXT_TOKENS = 1
VIT_IN_CHANNELS = 8  # [flow(2), x_i(3), x_{i+j}(3)]
VIT_FLOW_AT = 0
VIT_START_RGB_AT = 2
VIT_CURRENT_RGB_AT = 5
ACTION_DIM = 4  # [dx, dy, dz, grip]
MOTION_RANGE = 0.25
TRAIN_TIMESTEPS = 1000
BETA_START = 0.0001
BETA_END = 0.02
TEACHER_DDIM_STEPS = 25

UNET_INPUTS = ("sample", "timestep", "text")
UNET_OUTPUT = "out"
VIT_INPUT = "obs"
VIT_OUTPUT = "action"


class NoiseRng:
    """xoshiro256** seeded by SplitMix64, Box-Muller normals: `core/src/rng.rs`, bit for bit
    (checked with to_bits equality by tests/tests/ddim_golden.rs)."""

    M = (1 << 64) - 1

    def __init__(self, seed: int):
        sm = seed & self.M
        s = []
        for _ in range(4):
            sm = (sm + 0x9E3779B97F4A7C15) & self.M
            z = sm
            z = ((z ^ (z >> 30)) * 0xBF58476D1CE4E5B9) & self.M
            z = ((z ^ (z >> 27)) * 0x94D049BB133111EB) & self.M
            s.append(z ^ (z >> 31))
        self.s = s
        self.spare = None

    @staticmethod
    def _rotl(x, k):
        return ((x << k) | (x >> (64 - k))) & NoiseRng.M

    def next_u64(self):
        s = self.s
        result = (self._rotl((s[1] * 5) & self.M, 7) * 9) & self.M
        t = (s[1] << 17) & self.M
        s[2] ^= s[0]
        s[3] ^= s[1]
        s[1] ^= s[2]
        s[0] ^= s[3]
        s[2] ^= t
        s[3] = self._rotl(s[3], 45)
        return result

    def next_uniform(self):
        return ((self.next_u64() >> 11) + 1) * (1.0 / (1 << 53))

    def next_normal(self):
        import math

        if self.spare is not None:
            z, self.spare = self.spare, None
            return z
        u1, u2 = self.next_uniform(), self.next_uniform()
        r = math.sqrt(-2.0 * math.log(u1))
        theta = 2.0 * math.pi * u2
        self.spare = r * math.sin(theta)
        return r * math.cos(theta)

    def normals(self, n):
        import numpy as np

        return np.array([self.next_normal() for _ in range(n)], dtype=np.float64).astype(np.float32)
