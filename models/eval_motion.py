"""Held-out pixel-motion metrics of exported System-2 models on shards (validation seeds 50-53),
the numbers `train_motion.py` logs, so that any exported model (the diffusion student too) is
measured on the same pairs: EPE all / moving / gripper, and the gripper's mean motion against
the truth (angle, length ratio, forecast still).

Run:  models/.venv/bin/python models/eval_motion.py --val-shards models/data/shards/val \\
          --model student --model motion [--pairs 700] [--out models/trained/metrics_motion.md]
Each model runs through onnxruntime with its manifest schedule (steps, offset, prediction,
signal scale) and the core's sampler arithmetic from seeded noise.
"""
import argparse
import json
import pathlib

import numpy as np
import onnxruntime as ort
import torch

import ltm_contract as C
from distill_system2 import ddim_step, leading
from train_motion import ShardPool, motion_metrics

TRAINED = pathlib.Path(__file__).parent / "trained"


def onnx_forecast(entry, rgb, prev, text, seed=7):
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    sess = ort.InferenceSession(str(TRAINED / entry["file"]), so, providers=["CPUExecutionProvider"])
    steps, offset, scale = entry["steps"], entry.get("steps_offset", 0), float(entry["signal_scale"])
    g = torch.Generator().manual_seed(seed)
    ts = leading(steps, offset)
    outs = []
    for i in range(rgb.shape[0]):
        x = torch.randn(1, 2, rgb.shape[2], rgb.shape[3], generator=g)
        cond = torch.cat([rgb[i:i + 1], prev[i:i + 1] * scale], 1)
        for j, t in enumerate(ts):
            tp = ts[j + 1] if j + 1 < len(ts) else -1
            feed = {"sample": torch.cat([x, cond], 1).numpy(), "timestep": np.array([float(t)], np.float32),
                    "text": text[i:i + 1].numpy()}
            out = torch.from_numpy(sess.run(None, feed)[0])
            x = ddim_step(out, x, t, tp, entry["prediction"], scale)
        outs.append(x / scale)
    return torch.cat(outs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--val-shards", required=True)
    ap.add_argument("--model", action="append", required=True, help="manifest variant (repeatable)")
    ap.add_argument("--pairs", type=int, default=700)
    ap.add_argument("--out", default=None, help="also write the table here (Markdown)")
    a = ap.parse_args()
    torch.set_num_threads(1)
    import text_encoder

    manifest = json.loads((TRAINED / "manifest.json").read_text())
    val = ShardPool(a.val_shards)
    caps = val.captions()
    text_of = dict(zip(caps, text_encoder.embed(caps)))
    rgb, prev, tgt, text, grip = val.batch(a.pairs, np.random.default_rng(123), text_of)
    rows = [("zero motion", motion_metrics(torch.zeros_like(tgt), tgt, grip, val.side))]
    for v in a.model:
        e = next((m for m in manifest["models"] if m["role"] == "system2" and m["variant"] == v), None)
        if e is None:
            raise SystemExit(f"no System-2 variant {v!r} in {TRAINED / 'manifest.json'}")
        pred = onnx_forecast(e, rgb, prev, text)
        rows.append((f"{v} ({e['file']}, {e['steps']} call{'s' if e['steps'] > 1 else ''})",
                     motion_metrics(pred, tgt, grip, val.side)))
        print(rows[-1], flush=True)
    lines = [f"{a.pairs} held-out pairs of the validation seeds ({val.describe()}); "
             f"`models/.venv/bin/python models/eval_motion.py --val-shards {a.val_shards} "
             + " ".join(f"--model {v}" for v in a.model) + f" --pairs {a.pairs}`", "",
             "| model | EPE all px | EPE moving px | EPE gripper px | gripper angle median ° | mean ° | length ratio median | forecast still |",
             "|---|---|---|---|---|---|---|---|"]
    for name, m in rows:
        lines.append(f"| {name} | {m['epe_px']:.3f} | {m['epe_moving_px']:.3f} | {m['epe_gripper_px']:.3f} | "
                     f"{m['grip_angle_median_deg']:.1f} | {m['grip_angle_mean_deg']:.1f} | "
                     f"{m['grip_len_ratio_median']:.2f} | {m['grip_still_frac']:.2f} |")
    txt = "\n".join(lines) + "\n"
    print(txt)
    if a.out:
        pathlib.Path(a.out).write_text(txt)


if __name__ == "__main__":
    main()
