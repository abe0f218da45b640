"""A gymnasium-style loop driven by `host serve` (LTM-S: RGB + end-effector position only).

    cargo run --release -p ltm-host -- serve --policy ltm-s --model motion &
    python3 clients/python/example_gym.py --url ws://127.0.0.1:8000 --steps 30

Any environment with gymnasium's `reset() -> (obs, info)` / `step(action) -> (obs, reward,
terminated, truncated, info)` works; `ToyArm` below stands in for one so the example runs
without gymnasium or a simulator: a point "end effector" that moves by the action, seen by a
64x64 camera as a white square on grey.
"""
import argparse
import time

import numpy as np

from langtomo_client import Client


class ToyArm:
    """A gymnasium-style environment: obs = {"rgb": HxWx3 uint8, "ee": xyz}; action = [dx, dy, dz, grip]."""

    def __init__(self, size=64, scale=0.02):
        self.size, self.scale = size, scale

    def _obs(self):
        img = np.full((self.size, self.size, 3), 96, np.uint8)
        u = int(np.clip((self.ee[0] + 0.3) / 0.6 * self.size, 2, self.size - 3))
        v = int(np.clip((0.7 - self.ee[1]) / 0.6 * self.size, 2, self.size - 3))
        img[v - 2:v + 3, u - 2:u + 3] = 255
        return {"rgb": img, "ee": self.ee.astype(np.float32)}

    def reset(self, seed=None):
        self.ee = np.array([0.0, 0.4, 0.2])
        return self._obs(), {}

    def step(self, action):
        self.ee = self.ee + self.scale * np.asarray(action[:3], dtype=np.float64)
        return self._obs(), 0.0, False, False, {}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--url", default="ws://127.0.0.1:8000")
    ap.add_argument("--prompt", default="push the block to the left")
    ap.add_argument("--steps", type=int, default=30)
    a = ap.parse_args()
    env = ToyArm()
    with Client(a.url) as policy:
        m = policy.metadata
        print(f"server: {m['server']}, policy {m['policy']}, profile {m['profile']} px, k = {m['k']}")
        print(f"needs per episode {m['observation_keys']['episode']}, per step {m['observation_keys']['step']}")
        obs, _ = env.reset(seed=0)
        for t in range(a.steps):
            msg = {"image": obs["rgb"], "ee_pos": obs["ee"], "prompt": a.prompt}
            if t == 0:
                msg.update(reset=True, seed=0)
            t0 = time.perf_counter()
            r = policy.infer(msg)
            ms = (time.perf_counter() - t0) * 1e3
            action = r["actions"][0]
            obs, _, terminated, truncated, _ = env.step(action)
            mark = "S2" if r["forecast"] else "  "
            print(f"step {t:3d} {mark} action {np.round(action, 3)} round trip {ms:6.1f} ms, "
                  f"server {r['server_timing']['infer_ms']:6.1f} ms" + (f", fault {r['fault']}" if r["fault"] else ""))
            if terminated or truncated:
                break


if __name__ == "__main__":
    main()
