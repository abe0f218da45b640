"""Reads an ltm-sim episode with numpy only and re-derives its ground-truth pixel motion.

Usage: python read_episode.py DATASET_ROOT [EPISODE_REL_PATH]

Checks the on-disk format of host/sim/DATASET.md: shapes and dtypes, the camera matrices
(every pixel back-projects with depth and K / world_to_cv), and flow.npy against a numpy
re-implementation of the motion from depth + segmentation + body poses (visible pixels).
Prints a short report; exits non-zero when something disagrees.
"""
import json
import sys
from pathlib import Path

import numpy as np


def quat_to_mat(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def load(ep):
    meta = json.loads((ep / "meta.json").read_text())
    arrays = {p.stem: np.load(p) for p in ep.glob("*.npy")}
    return meta, arrays


def motion(meta, a, i, j):
    """y(i, j) in pixels (dx, dy), as the Rust side computes it."""
    cam = meta["camera_params"]
    k, m = np.array(cam["k"]), np.array(cam["world_to_cv"])
    r, t = m[:3, :3], m[:3, 3]
    h, w = meta["height"], meta["width"]
    v, u = np.mgrid[0:h, 0:w] + 0.5
    d = a["depth"][i].astype(np.float64)
    # back-project: OpenCV camera coordinates, then world
    pc = np.stack([(u - k[0, 2]) / k[0, 0] * d, (v - k[1, 2]) / k[1, 1] * d, d], -1)
    pw = (pc - t) @ r  # R^T (pc - t)
    seg = a["seg"][i]
    out = np.zeros((h, w, 3))
    for b in np.unique(seg):
        if b < 0:
            continue
        pi, pj = a["body_pose"][i, b].astype(np.float64), a["body_pose"][j, b].astype(np.float64)
        ri, rj = quat_to_mat(pi[3:]), quat_to_mat(pj[3:])
        sel = seg == b
        local = (pw[sel] - pi[:3]) @ ri
        out[sel] = local @ rj.T + pj[:3]
    out[seg < 0] = pw[seg < 0]
    qc = out @ r.T + t
    u2 = k[0, 0] * qc[..., 0] / qc[..., 2] + k[0, 2]
    v2 = k[1, 1] * qc[..., 1] / qc[..., 2] + k[1, 2]
    dx, dy = u2 - u, v2 - v
    dx[seg < 0] = 0
    dy[seg < 0] = 0
    return dx, dy


def main():
    root = Path(sys.argv[1])
    index = json.loads((root / "dataset.json").read_text())
    rel = sys.argv[2] if len(sys.argv) > 2 else index["episodes"][0]["path"]
    meta, a = load(root / rel)
    t, h, w = meta["num_frames"], meta["height"], meta["width"]
    want = {
        "rgb": ((t, h, w, 3), np.uint8), "depth": ((t, h, w), np.float32), "seg": ((t, h, w), np.int32),
        "flow": ((t, 2, h, w), np.float32), "flow_prev": ((t, 2, h, w), np.float32),
        "flow_visible": ((t, h, w), np.uint8), "actions": ((meta["steps"], 4), np.float32),
        "body_pose": ((t, len(meta["body_names"]), 7), np.float32), "ee": ((t, 3), np.float32),
    }
    bad = 0
    for name, (shape, dtype) in want.items():
        ok = a[name].shape == shape and a[name].dtype == dtype
        bad += not ok
        print(f"{name:13s} {str(a[name].shape):22s} {a[name].dtype}  {'ok' if ok else f'expected {shape} {dtype}'}")
    # the table top back-projects to z = 0
    table = meta["body_names"].index("table")
    m = np.array(meta["camera_params"]["world_to_cv"])
    k = np.array(meta["camera_params"]["k"])
    v, u = np.mgrid[0:h, 0:w] + 0.5
    d = a["depth"][0]
    pc = np.stack([(u - k[0, 2]) / k[0, 0] * d, (v - k[1, 2]) / k[1, 1] * d, d], -1)
    z = ((pc - m[:3, 3]) @ m[:3, :3])[..., 2][a["seg"][0] == table]
    print(f"table pixels: {z.size}, |z| max {np.abs(z).max():.4f} m")
    bad += np.abs(z).max() > 3e-3
    # flow.npy = encode(y(t, t + k_frames)) on every frame
    kf, rng = meta["k_frames"], meta["motion_range"]
    worst = 0.0
    for i in range(t):
        j = min(i + kf, t - 1)
        dx, dy = motion(meta, a, i, j)
        enc = np.clip(0.5 + np.stack([dx / (2 * rng * w), dy / (2 * rng * h)]), 0, 1)
        vis = a["flow_visible"][i] == 1
        worst = max(worst, np.abs(enc - a["flow"][i])[:, vis].max(initial=0.0))
    px = worst * 2 * rng * w
    print(f"flow.npy vs numpy re-derivation: max |Δ| {worst:.2e} encoded ({px:.3f} px) on visible pixels")
    bad += px > 0.05
    print(f'{rel}: "{meta["instruction"]}", {meta["status"]}, {t} frames, k = {meta["k_steps"]} steps')
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
