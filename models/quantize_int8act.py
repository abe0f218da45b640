"""An int8-activation (QDQ) form of the fast System 2, for tract's quantized kernels (issue 24).

onnxruntime's static quantization, per-channel int8 weights and int8 activations on the
convolutions and matrix products only (quantizing GroupNorm's reshapes too makes a graph tract
cannot declutter, and costs accuracy), calibrated on real inputs: validation-seed frames and
previous motion from `--val-shards`, the first DDIM call's pure-noise flow, the task
sentences. Writes the file, its golden I/O (onnxruntime, on the fp32 model's golden input) and
prints the int8-vs-fp32 error on held-out inputs, which is the quantization's own cost
(`cargo test -p ltm-tests --test int8_activation` checks tract against the golden, and that
tract's int8 answer is as close to the fp32 model's as onnxruntime's).

Not in the manifest: it has no closed-loop row yet, and on x86 it is no faster in tract.

Run: models/.venv/bin/python models/quantize_int8act.py [--calib 64]
"""
import argparse
import json
import pathlib
import tempfile

import numpy as np
import onnxruntime as ort
from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static
from onnxruntime.quantization.shape_inference import quant_pre_process

from export_probe import golden

ROOT = pathlib.Path(__file__).parent


def inputs(shards, n, seed, scale):
    """`n` model inputs as the first DDIM call sees them: [noise(2), rgb(3), prev·scale(2)]."""
    import text_encoder
    from train_motion import ShardPool

    pool = ShardPool(shards)
    caps = pool.captions()
    text_of = dict(zip(caps, text_encoder.embed(caps)))
    rng = np.random.default_rng(seed)
    rgb, prev, x0, text, _ = pool.batch(n, rng, text_of)
    noise = rng.normal(0, 1, x0.shape).astype(np.float32)
    sample = np.concatenate([noise, rgb.numpy(), prev.numpy() * scale], 1).astype(np.float32)
    return [{"sample": sample[i:i + 1], "timestep": np.array([999.0], np.float32),
             "text": text[i:i + 1].numpy().astype(np.float32)} for i in range(n)]


class Reader(CalibrationDataReader):
    def __init__(self, feeds):
        self.feeds = list(feeds)

    def get_next(self):
        return self.feeds.pop() if self.feeds else None


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--model", default=str(ROOT / "trained/system2_motion64.onnx"))
    ap.add_argument("--val-shards", default=str(ROOT / "data/shards/val"))
    ap.add_argument("--calib", type=int, default=64)
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    src = pathlib.Path(a.model)
    out = pathlib.Path(a.out) if a.out else src.with_name(src.stem + "_int8a.onnx")
    manifest = json.loads((src.parent / "manifest.json").read_text())
    scale = next(m["signal_scale"] for m in manifest["models"] if m["file"] == src.name)
    feeds = inputs(a.val_shards, a.calib + 32, 0, scale)
    calib, held = feeds[:a.calib], feeds[a.calib:]
    with tempfile.TemporaryDirectory() as d:
        pre = pathlib.Path(d) / "pre.onnx"
        quant_pre_process(str(src), str(pre))
        quantize_static(str(pre), str(out), Reader(calib), quant_format=QuantFormat.QDQ,
                        activation_type=QuantType.QInt8, weight_type=QuantType.QInt8, per_channel=True,
                        op_types_to_quantize=["Conv", "MatMul", "Gemm"])
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    f32 = ort.InferenceSession(str(src), so, providers=["CPUExecutionProvider"])
    i8 = ort.InferenceSession(str(out), so, providers=["CPUExecutionProvider"])
    errs, spread = [], []
    for f in held:
        r, q = f32.run(None, f)[0], i8.run(None, f)[0]
        errs.append(np.abs(q - r).mean())
        spread.append(r.std())
    # the golden input is a held-out real one (the fp32 model's golden is uniform noise, far from
    # what calibration saw); the fp32 answer to it goes beside the int8 one
    g = held[0]
    golden(out, g, out.stem, out.parent)
    np.save(out.parent / f"{out.stem}_golden_fp32out.npy", f32.run(None, g)[0])
    print(f"{out.name}: {out.stat().st_size / 1e6:.1f} MB; int8 vs fp32 on {len(held)} held-out inputs: "
          f"mean abs err {np.mean(errs):.4f} (output std {np.mean(spread):.4f}, ratio {np.mean(errs) / np.mean(spread):.3f})")


if __name__ == "__main__":
    main()
