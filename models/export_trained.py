"""Exports trained checkpoints to ONNX with golden I/O (onnxruntime) and a model card.

Run:  models/.venv/bin/python models/export_trained.py --system2 models/runs/system2/ckpt.pt
      models/.venv/bin/python models/export_trained.py --system1 models/runs/system1/ckpt.pt
Writes models/trained/{system2_teacher64,vit64}.onnx, *_golden_*.npy, MODEL_CARD_*.md and a small
fp16 weights checkpoint (*.resume.pt) that the next training session resumes from.
"""
import argparse
import hashlib
import json
import pathlib

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

import ltm_contract as C
import ltm_nets as N
from export_probe import export, golden

OUT = pathlib.Path(__file__).parent / "trained"


def flops(model, args):
    with FlopCounterMode(display=False) as fc:
        with torch.no_grad():
            model(*args)
    return fc.get_total_flops()


MANIFEST_FORMAT = "ltm-models/1"  # host/src/manifest.rs


def sha256(path):
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def register(out, entry):
    """Adds or replaces `entry` (by name) in out/manifest.json, which the host reads."""
    mp = pathlib.Path(out) / "manifest.json"
    m = json.loads(mp.read_text()) if mp.exists() else {"format": MANIFEST_FORMAT, "models": []}
    m["models"] = [e for e in m["models"] if e["name"] != entry["name"]] + [entry]
    m["models"].sort(key=lambda e: (e["role"], e["variant"], e["size"]))
    entry["sha256"] = sha256(pathlib.Path(out) / entry["file"])
    mp.write_text(json.dumps(m, indent=1) + "\n")


def unet_entry(name, variant, size, steps, prediction, **extra):
    return {"name": name, "role": "system2", "variant": variant, "file": f"{name}.onnx", "size": size,
            "steps": steps, "prediction": prediction,
            "contract": {"in_channels": C.UNET_IN_CHANNELS, "out_channels": C.UNET_OUT_CHANNELS,
                         "text_dim": C.TEXT_EMBED_DIM}, **extra}


def vit_entry(name, size, **extra):
    return {"name": name, "role": "system1", "variant": "vit", "file": f"{name}.onnx", "size": size,
            "contract": {"in_channels": C.VIT_IN_CHANNELS, "out_channels": C.ACTION_DIM}, **extra}


def card(path, title, lines):
    path.write_text(f"# {title}\n\n" + "\n".join(lines) + "\n")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--system2")
    ap.add_argument("--system1")
    ap.add_argument("--name2", default="system2_teacher64")
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args()
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    s = C.PROFILE_64
    if a.system2:
        ck = torch.load(a.system2, map_location="cpu")
        unet = N.make_unet(s)
        unet.load_state_dict({k: v.float() for k, v in ck["model"].items()})
        m = N.UnetContract(unet).eval()
        sample = rng.uniform(-1, 1, (1, C.UNET_IN_CHANNELS, s, s)).astype(np.float32)
        t = np.array([480.0], np.float32)
        text = rng.normal(0, 0.05, (1, C.TEXT_TOKENS, C.TEXT_EMBED_DIM)).astype(np.float32)
        args = (torch.from_numpy(sample), torch.from_numpy(t), torch.from_numpy(text))
        p = out / f"{a.name2}.onnx"
        export(m, args, C.UNET_INPUTS, C.UNET_OUTPUT, p)
        golden(p, {"sample": sample, "timestep": t, "text": text}, a.name2, out)
        f = flops(m, args)
        torch.save({"model": {k: v.half() for k, v in unet.state_dict().items()}, "iter": ck["iter"], "log": ck["log"]},
                   out / f"{a.name2}.resume.pt")
        log = ck["log"]
        vals = [r for r in log if "val_loss" in r]
        el = max((r.get("elapsed_s", 0) for r in log), default=0)
        card(out / f"MODEL_CARD_{a.name2}.md", f"System 2 teacher U-Net ({s}x{s})", [
            f"- parameters: {N.n_params(unet):,}; FLOPs per U-Net call: {f / 1e9:.2f} GFLOP (torch FlopCounterMode)",
            f"- training iterations: {ck['iter']}, batch {ck['args']['batch']}, lr {ck['args']['lr']}, "
            f"bf16 autocast: {not ck['args']['fp32']}; wall time of the last session ~{el / 60:.0f} min on 2 CPU cores",
            f"- data: `{ck['args']['data']}` (simulator episodes, host/sim/DATASET.md)",
            f"- final validation ε-MSE: {vals[-1]['val_loss'] if vals else float('nan'):.4f} (held-out seeds)",
            "- objective: DDPM ε, 1000 steps, linear betas 1e-4..0.02; sample with DDIM (25 steps)",
            "- command: see models/train_system2.py docstring; exported by models/export_trained.py",
        ])
        print("exported", p)
    if a.system1:
        ck = torch.load(a.system1, map_location="cpu")
        vit = N.VitT(s)
        vit.load_state_dict({k: v.float() for k, v in ck["model"].items()})
        vit.eval()
        obs = rng.uniform(-1, 1, (1, C.VIT_IN_CHANNELS, s, s)).astype(np.float32)
        p = out / "vit64.onnx"
        export(vit, (torch.from_numpy(obs),), (C.VIT_INPUT,), C.VIT_OUTPUT, p)
        golden(p, {"obs": obs}, "vit64", out)
        f = flops(vit, (torch.from_numpy(obs),))
        vals = [r for r in ck["log"] if "val_mse" in r]
        card(out / "MODEL_CARD_vit64.md", f"System 1 ViT-T ({s}x{s})", [
            f"- parameters: {N.n_params(vit):,}; FLOPs per call: {f / 1e9:.3f} GFLOP",
            f"- training iterations: {ck['iter']}; data `{ck['args']['data']}`",
            f"- final validation action MSE: {vals[-1]['val_mse'] if vals else float('nan'):.4f}",
        ])
        print("exported", p)


if __name__ == "__main__":
    main()
