"""Pixel-motion end-point error of exported System-2 models against the simulator's exact
motion on held-out seeds (the validation split of ltm_data: seeds < 5 of every task x camera),
run through onnxruntime with the core's DDIM sampler (leading spacing, clip 1, η = 0).

Run:  models/.venv/bin/python models/eval_system2.py --data models/data/sim64 --pairs 96 \\
          --model teacher:25 --model teacher:4 --model student:4 --model student-quant:4
A model spec is NAME:STEPS or NAME:STEPS@OFFSET (every timestep + OFFSET, diffusers'
`steps_offset`; `student:1@750` is the 4-step student's first step alone) with NAME a
manifest variant (models/trained/manifest.json), a path
to an .onnx file (the manifest gives the prediction type), or a training checkpoint (.pt, run
with torch in bf16 as the training scripts validate; prediction and signal scale from the
checkpoint). Prints a Markdown table and writes
JSON next to the manifest (--json).
"""
import argparse
import json
import pathlib
import time

import numpy as np
import onnxruntime as ort
import torch

import ltm_contract as C
import ltm_data
from distill_system2 import ddim_step, epe, gripper_motion, leading
from distill_system2 import sample as torch_sample
import ltm_nets as N
import ltm_train as T

TRAINED = pathlib.Path(__file__).parent / "trained"


def session(path, threads):
    o = ort.SessionOptions()
    o.intra_op_num_threads = threads
    return ort.InferenceSession(str(path), o, providers=["CPUExecutionProvider"])


def sample(sess, cond, text, steps, prediction, seed, scale=1.0, offset=0):
    """DDIM from seeded noise, one sample at a time (the exported graphs have batch 1); `cond`
    carries the previous motion already multiplied by the signal scale; returns model space."""
    outs = []
    g = torch.Generator().manual_seed(seed)
    for b in range(cond.shape[0]):
        x = torch.randn(1, 2, cond.shape[2], cond.shape[3], generator=g)
        ts = leading(steps, offset)
        for i, t in enumerate(ts):
            tp = ts[i + 1] if i + 1 < len(ts) else -1
            feeds = {"sample": torch.cat([x, cond[b:b + 1]], 1).numpy(), "timestep": np.array([t], np.float32),
                     "text": text[b:b + 1].numpy()}
            out = torch.from_numpy(sess.run(None, feeds)[0])
            x = ddim_step(out, x, t, tp, prediction, scale)
        outs.append(x / scale)
    return torch.cat(outs)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--pairs", type=int, default=96)
    ap.add_argument("--model", action="append", required=True, help="NAME:STEPS[@OFFSET]")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--json", default=None)
    ap.add_argument("--signal-scale", type=float, default=1.0, help="for a model given as a path")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    data = ltm_data.System2Pairs(a.data, seed=0)
    side = data.size
    rgb, prev, tgt, text, grip = data.batch(a.pairs, np.random.default_rng(2024), train=False, corrupt=False,
                                            with_gripper=True)
    cond = torch.cat([rgb, prev], 1)
    manifest = json.loads((TRAINED / "manifest.json").read_text())
    def metrics(x):
        e_all, e_mov = epe(x, tgt, side)
        g_epe, g_cos, g_still = gripper_motion(x, tgt, grip, side)
        return {"epe_px": e_all, "epe_moving_px": e_mov, "epe_gripper_px": g_epe, "gripper_cos": g_cos,
                "gripper_still": g_still}

    rows = [{"model": "zero motion", "steps": 0, **metrics(torch.zeros_like(tgt)), "ms_per_step": 0.0}]
    for spec in a.model:
        name, steps = spec.rsplit(":", 1)
        steps, _, offset = steps.partition("@")
        steps, offset = int(steps), int(offset or 0)
        leading(steps, offset)  # a named error for an impossible schedule
        if name.endswith(".pt"):
            ck = torch.load(name, map_location="cpu")
            unet = N.make_unet(side)
            unet.load_state_dict(T.float_weights(ck))
            unet.eval()
            pred, scale = ck.get("prediction", "epsilon"), T.signal_scale(ck)
            extra = {"iter": ck.get("iter")}
            run = lambda c: torch_sample(unet, c, text, steps, pred, torch.Generator().manual_seed(11), scale=scale,
                                         offset=offset)
        else:
            entry = next((e for e in manifest["models"] if e["role"] == "system2" and e["variant"] == name), None)
            path = TRAINED / entry["file"] if entry else pathlib.Path(name)
            pred = entry["prediction"] if entry else ("v_prediction" if "student" in name else "epsilon")
            scale = float(entry.get("signal_scale", 1.0)) if entry else a.signal_scale
            sess = session(path, a.threads)
            extra = {"file": path.name, "bytes": path.stat().st_size}
            run = lambda c: sample(sess, c, text, steps, pred, seed=11, scale=scale, offset=offset)
        t0 = time.time()
        x = run(torch.cat([cond[:, :3], cond[:, 3:] * scale], 1))
        ms = (time.time() - t0) * 1e3 / (a.pairs * steps)
        rows.append({"model": name, "steps": steps, "steps_offset": offset, "prediction": pred, "signal_scale": scale,
                     **metrics(x), "ms_per_step": ms, **extra})
        print(rows[-1], flush=True)
    print(f"\n{a.pairs} held-out pairs (seeds 0-4, every task x camera), {side} px, {a.threads} thread(s) "
          "(onnxruntime; .pt checkpoints: torch bf16)\n")
    print("EPE: end-point error; gripper: its pixels (hand + fingers); cos: mean forecast vs true gripper motion, "
          "pairs where it moves > 0.5 px; still: share of those where the forecast gripper moves < 0.25 px\n")
    print("| model | DDIM steps | EPE all px | EPE moving px | EPE gripper px | gripper cos | gripper still | ms/step |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        st = f"{r['steps']} @{r['steps_offset']}" if r.get("steps_offset") else f"{r['steps']}"
        print(f"| {r['model']} | {st} | {r['epe_px']:.3f} | {r['epe_moving_px']:.3f} | {r['epe_gripper_px']:.3f} "
              f"| {r['gripper_cos']:.2f} | {r['gripper_still']:.2f} | {r['ms_per_step']:.1f} |")
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps({"pairs": a.pairs, "rows": rows}, indent=1) + "\n")


if __name__ == "__main__":
    main()
