"""Golden values for the core's DDIM sampler, from diffusers' DDIMScheduler.

Run:  models/.venv/bin/python models/ddim_golden.py   (writes models/golden/ddim/*.npy)
Checked by: tests/tests/ddim_golden.rs

The "known denoiser" is closed-form so Rust can evaluate it too:
    out[j] = 0.3 * x[j] + 0.05 * cos(0.01 * t + 0.1 * j)     (f32)
"""
import pathlib

import numpy as np
import torch
from diffusers import DDIMScheduler

from ltm_contract import NoiseRng

OUT = pathlib.Path(__file__).parent / "golden" / "ddim"
N = 128  # elements of the toy sample: [2, 8, 8]
CASES = {
    # name: (steps, prediction_type, clip_sample, seed, extra scheduler config)
    "eps25_clip": (25, "epsilon", True, 42, {}),
    "v25_noclip": (25, "v_prediction", False, 7, {}),
    "eps4_clip": (4, "epsilon", True, 3, {}),
    # a step count that does not divide 1000 (ratio 15), and Stable Diffusion's offsets
    "eps64_clip": (64, "epsilon", True, 5, {}),
    "eps10_offset1_noalpha1": (10, "epsilon", True, 9, {"steps_offset": 1, "set_alpha_to_one": False}),
}


def known_denoiser(x: torch.Tensor, t: int) -> torch.Tensor:
    j = torch.arange(x.numel(), dtype=torch.float32)
    return 0.3 * x + 0.05 * torch.cos(torch.tensor(0.01 * t, dtype=torch.float32) + 0.1 * j)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    base = DDIMScheduler()  # diffusers defaults: linear 1e-4..0.02, leading, set_alpha_to_one
    np.save(OUT / "alphas_cumprod.npy", base.alphas_cumprod.numpy().astype(np.float32))
    np.save(OUT / "noise_seed42_first64.npy", NoiseRng(42).normals(64))
    for name, (steps, pred, clip, seed, extra) in CASES.items():
        s = DDIMScheduler(prediction_type=pred, clip_sample=clip, **extra)
        s.set_timesteps(steps)
        x = torch.from_numpy(NoiseRng(seed).normals(N))
        traj = [x.clone()]
        for t in s.timesteps:
            eps = known_denoiser(x, int(t))
            x = s.step(eps, t, x, eta=0.0).prev_sample
            traj.append(x.clone())
        np.save(OUT / f"{name}_timesteps.npy", s.timesteps.numpy().astype(np.float32))
        np.save(OUT / f"{name}_trajectory.npy", torch.stack(traj).numpy().astype(np.float32))
        print(name, "timesteps", s.timesteps[:3].tolist(), "...", "final mean", float(x.mean()))


if __name__ == "__main__":
    main()
