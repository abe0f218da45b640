"""Exports UNTRAINED, architecture-true probe models with golden I/O from onnxruntime.

These carry random weights. They exist so the Rust runtime, tests and benches exercise the
real graphs (ops, shapes, sizes) before trained models land. Their outputs mean nothing.

Run:  models/.venv/bin/python models/export_probe.py
Writes models/probe/{unet64,vit64}.onnx and *_golden_*.npy; checked by tests/tests/tract_golden.rs
"""
import pathlib

import numpy as np
import onnx
import onnxruntime as ort
import torch

import ltm_contract as C
import ltm_nets as N

OUT = pathlib.Path(__file__).parent / "probe"
SIZE = C.PROFILE_64


def export(model, args, names, out_name, path):
    model.eval()
    with torch.no_grad():
        torch.onnx.export(model, args, str(path), input_names=list(names), output_names=[out_name],
                          opset_version=17, dynamo=False, do_constant_folding=True)
    onnx.checker.check_model(onnx.load(str(path)))


def golden(path, feeds, prefix, out_dir=OUT, exact=False):
    """Runs `path` on `feeds` in onnxruntime and saves inputs and output as <prefix>_golden_*.npy.
    `exact`: basic graph optimisations only, so a weight-compressed file runs as written (the
    full level fuses DequantizeLinear + MatMul into an integer kernel that also rounds the
    activations: 2.7e-3 off on the int8-weight ViT-T, which tract runs in f32)."""
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    if exact:
        so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_BASIC
    sess = ort.InferenceSession(str(path), so, providers=["CPUExecutionProvider"])
    out = sess.run(None, feeds)[0]
    for k, v in feeds.items():
        np.save(out_dir / f"{prefix}_golden_{k}.npy", v)
    np.save(out_dir / f"{prefix}_golden_out.npy", out)
    return out


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)

    unet = N.UnetContract(N.make_unet(SIZE))
    sample = rng.uniform(-1, 1, (1, C.UNET_IN_CHANNELS, SIZE, SIZE)).astype(np.float32)
    t = np.array([500.0], dtype=np.float32)
    text = rng.normal(0, 0.1, (1, C.TEXT_TOKENS, C.TEXT_EMBED_DIM)).astype(np.float32)
    p = OUT / "unet64.onnx"
    export(unet, (torch.from_numpy(sample), torch.from_numpy(t), torch.from_numpy(text)), C.UNET_INPUTS, C.UNET_OUTPUT, p)
    out = golden(p, {"sample": sample, "timestep": t, "text": text}, "unet64")
    with torch.no_grad():
        ref = unet(torch.from_numpy(sample), torch.from_numpy(t), torch.from_numpy(text)).numpy()
    print(f"unet64: {N.n_params(unet)} params, out std {out.std():.4f}, |ort-torch| max {np.abs(out-ref).max():.2e}")

    vit = N.VitT(SIZE)
    obs = rng.uniform(-1, 1, (1, C.VIT_IN_CHANNELS, SIZE, SIZE)).astype(np.float32)
    p = OUT / "vit64.onnx"
    export(vit, (torch.from_numpy(obs),), (C.VIT_INPUT,), C.VIT_OUTPUT, p)
    out = golden(p, {"obs": obs}, "vit64")
    print(f"vit64: {N.n_params(vit)} params, action {out.ravel()}")


if __name__ == "__main__":
    main()
