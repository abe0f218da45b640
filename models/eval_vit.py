"""Held-out numbers of exported ViT-T files (System 1), through onnxruntime, on the pairs
`train_vit.py` validates on: 1,024 pairs of the validation shards drawn with seed 12345, so the
numbers of an ONNX file and of a training checkpoint's log are comparable.

Reports per file: action MSE, translation MSE, median angle between predicted and true
(dx, dy, dz) where the true one moves, grip accuracy, and the mean length of the predicted and true
translation (a model that is unsure of the direction shortens its steps), and the median angle
again with each pair's motion swapped for another pair's (a model that acted from the frames
alone would keep its angle; one that follows the motion loses it).

Run:  models/.venv/bin/python models/eval_vit.py models/trained/system1_vit64.onnx [more.onnx ...] \\
          [--val-shards models/data/s1/val]
"""
import argparse
import pathlib

import numpy as np
import onnxruntime as ort
import torch

import train_vit as V


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("onnx", nargs="+")
    ap.add_argument("--val-shards", default=str(pathlib.Path(__file__).parent / "data" / "s1" / "val"))
    ap.add_argument("--val", type=int, default=1024)
    a = ap.parse_args()
    obs, act = V.FramePool(a.val_shards).batch(a.val, np.random.default_rng(12345))
    shuffled = obs.clone()
    shuffled[:, :2] = obs[torch.randperm(len(obs), generator=torch.Generator().manual_seed(0)), :2]
    print("| model | action MSE | translation MSE | median angle | grip accuracy | mean ‖pred‖ / ‖true‖ "
          "| median angle, shuffled motion |")
    print("|---|---|---|---|---|---|---|")
    for path in a.onnx:
        s = ort.InferenceSession(path)
        name, batch = s.get_inputs()[0].name, s.get_inputs()[0].shape[0]
        step = batch if isinstance(batch, int) and batch > 0 else len(obs)
        def run(o):
            return torch.from_numpy(np.concatenate([s.run(None, {name: o[i:i + step].numpy()})[0]
                                                    for i in range(0, len(o), step)]))

        out = run(obs)
        m = V.action_metrics(out, act)
        print(f"| {path} | {m['val_mse']:.3f} | {m['val_trans_mse']:.3f} | {m['val_angle_median_deg']:.1f}° | "
              f"{m['val_grip_acc']:.3f} | {float(out[:, :3].norm(dim=1).mean()):.2f} / "
              f"{float(act[:, :3].norm(dim=1).mean()):.2f} | "
              f"{V.median_angle(run(shuffled)[:, :3], act[:, :3]):.1f}° |", flush=True)


if __name__ == "__main__":
    main()
