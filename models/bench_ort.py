"""Median latency of the probe/trained ONNX files under onnxruntime, for comparison with
the criterion benches (same files, same machine).

Run:  models/.venv/bin/python models/bench_ort.py [--threads 1]
"""
import argparse
import pathlib
import time

import numpy as np
import onnxruntime as ort

import ltm_contract as C

ROOT = pathlib.Path(__file__).parent


def median_ms(sess, feeds, reps):
    sess.run(None, feeds)
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        sess.run(None, feeds)
        ts.append((time.perf_counter() - t) * 1e3)
    return float(np.median(ts))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--reps", type=int, default=20)
    ap.add_argument("--unet", default=str(ROOT / "trained/system2_teacher64.onnx"))
    ap.add_argument("--vit", default=str(ROOT / "trained/system1_vit64.onnx"))
    ap.add_argument("--size", type=int, default=C.PROFILE_64)
    a = ap.parse_args()
    so = ort.SessionOptions()
    so.intra_op_num_threads = a.threads
    so.inter_op_num_threads = 1
    rng = np.random.default_rng(0)
    s = a.size
    unet = ort.InferenceSession(a.unet, so, providers=["CPUExecutionProvider"])
    feeds = {
        "sample": rng.uniform(-1, 1, (1, C.UNET_IN_CHANNELS, s, s)).astype(np.float32),
        "timestep": np.array([500.0], np.float32),
        "text": rng.normal(0, 0.1, (1, C.TEXT_TOKENS, C.TEXT_EMBED_DIM)).astype(np.float32),
    }
    u = median_ms(unet, feeds, a.reps)
    vit = ort.InferenceSession(a.vit, so, providers=["CPUExecutionProvider"])
    v = median_ms(vit, {"obs": rng.uniform(-1, 1, (1, C.VIT_IN_CHANNELS, s, s)).astype(np.float32)}, a.reps * 5)
    print(f"onnxruntime {ort.__version__}, {a.threads} thread(s)")
    print(f"unet_denoise_step_{s}: {u:.2f} ms  (system2_forecast_{s} at 25 steps ~ {25 * u:.0f} ms)")
    print(f"vit_t_action_{s}: {v:.2f} ms")


if __name__ == "__main__":
    main()
