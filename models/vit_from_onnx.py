"""Recovers a `train_vit.py` checkpoint from an exported ViT-T (`system1_vit64.onnx`), so a model
whose PyTorch checkpoint is gone (the shipped one: `train_system1.py`, session 5) can be trained on
with `train_vit.py --init`.

The ONNX initializers carry the PyTorch names except the linear weights, which the exporter
stores transposed under `onnx::MatMul_*`; those are named from the scope of the MatMul that reads
them (`/blocks/blocks.0/mlp/mlp.0/MatMul` -> `blocks.0.mlp.0.weight`). With `--grip-logit` the
grip row of the head is doubled, so tanh(z'/2) of the class-trained form (`VitT(grip_logit=True)`)
equals the regression form's tanh(z) on every input. The recovered model is checked against
onnxruntime on the file's golden input before it is written.

Run:  models/.venv/bin/python models/vit_from_onnx.py models/trained/system1_vit64.onnx \\
          --patch 8 --depth 6 --grip-logit --out models/runs/vit_p8_shipped/init.pt
"""
import argparse
import pathlib

import numpy as np
import onnx
import onnxruntime as ort
import torch
from onnx import numpy_helper

import ltm_nets as N


def module_key(scope):
    """State-dict prefix of a MatMul's scope: drop a component the next one spells out."""
    comps = [c for c in scope.strip("/").split("/")[:-1] if c]
    return ".".join(c for i, c in enumerate(comps) if not (i + 1 < len(comps) and comps[i + 1].startswith(c + ".")))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("onnx")
    ap.add_argument("--patch", type=int, required=True)
    ap.add_argument("--depth", type=int, required=True)
    ap.add_argument("--dim", type=int, default=192)
    ap.add_argument("--heads", type=int, default=3)
    ap.add_argument("--grip-logit", action="store_true", help="write the class-trained form (train_vit.py's)")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    m = onnx.load(a.onnx)
    inits = {i.name: numpy_helper.to_array(i) for i in m.graph.initializer}
    config = {"image": 64, "patch": a.patch, "dim": a.dim, "depth": a.depth, "heads": a.heads,
              "grip_logit": a.grip_logit}
    vit = N.make_vit(config)
    sd = vit.state_dict()
    new = {k: torch.from_numpy(inits[k].copy()) for k in sd if k in inits}
    for n in m.graph.node:
        if n.op_type == "MatMul":
            w = [x for x in n.input if x in inits]
            if w:
                key = module_key(n.output[0]) + ".weight"
                if key not in sd:
                    raise SystemExit(f"{a.onnx}: MatMul {n.output[0]} maps to {key}, not a ViT-T weight")
                new[key] = torch.from_numpy(inits[w[0]].T.copy())
    missing = [k for k in sd if k not in new and k != "out_scale"]
    if missing:
        raise SystemExit(f"{a.onnx}: no initializer for {missing} (is it a ViT-T of patch {a.patch}, depth {a.depth}?)")
    for k, v in new.items():
        if tuple(v.shape) != tuple(sd[k].shape):
            raise SystemExit(f"{a.onnx}: {k} has shape {tuple(v.shape)}, the ViT-T {tuple(sd[k].shape)}")
    if a.grip_logit:
        new["head.weight"][3] *= 2
        new["head.bias"][3] *= 2
    vit.load_state_dict(new, strict=False)
    vit.eval()

    golden = pathlib.Path(a.onnx).with_name(pathlib.Path(a.onnx).stem + "_golden_obs.npy")
    obs = np.load(golden) if golden.exists() else np.random.default_rng(0).uniform(-1, 1, (1, 8, 64, 64))
    obs = obs.astype(np.float32)
    s = ort.InferenceSession(a.onnx)
    ref = np.concatenate([s.run(None, {s.get_inputs()[0].name: obs[i:i + 1]})[0] for i in range(len(obs))])
    with torch.no_grad():
        got = vit(torch.from_numpy(obs)).numpy()
    err = float(np.abs(got - ref).max())
    if err > 1e-4:
        raise SystemExit(f"recovered ViT-T differs from {a.onnx} by {err:.2e} on {golden.name}")
    out = pathlib.Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    torch.save({"model": vit.state_dict(), "ema": vit.state_dict(), "iter": 0, "log": [], "config": vit.config,
                "args": {"recovered_from": a.onnx}}, out)
    print(f"wrote {out}: {N.n_params(vit):,} params, {config}, max |torch - onnxruntime| {err:.1e} on {len(obs)} inputs")


if __name__ == "__main__":
    main()
