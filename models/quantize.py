"""Weight-compressed forms of an exported fp32 ONNX model that tract runs at fp32 speed.

Measured on this project (issue 4): tract 0.23 runs activation-quantised int8 (QDQ / QOperator)
1.5-2x *slower* than f32 on x86 and f16 compute 15-300x slower, so the shipped forms only
compress the *weights* and keep f32 compute: tract folds the constant dequantisation at load.

  --form int8w   per-output-channel symmetric int8 weights + DequantizeLinear (opset 13+ axis)
  --form fp16w   fp16 weights + Cast to float

Only initialisers that feed Conv / MatMul / Gemm weights (>= 2-D, >= 256 values) are
compressed; biases, norms and embeddings stay f32.

Run:  models/.venv/bin/python models/quantize.py IN.onnx OUT.onnx --form int8w
"""
import argparse
import pathlib

import numpy as np
import onnx
from onnx import helper, numpy_helper

# What each form is, in a model card's words.
FORMS = {
    "int8w": "per-output-channel symmetric int8 weights of every Conv / MatMul / Gemm, f32 compute (tract folds "
             "the dequantisation at load)",
    "fp16w": "fp16 weights of every Conv / MatMul / Gemm, f32 compute",
}


def weight_axes(model):
    """initialiser name -> output-channel axis, for the weights of Conv / MatMul / Gemm."""
    axes = {}
    for n in model.graph.node:
        if n.op_type == "Conv" and len(n.input) > 1:
            axes[n.input[1]] = 0
        elif n.op_type == "MatMul":
            axes[n.input[1]] = 1  # [in, out]
        elif n.op_type == "Gemm":
            trans_b = next((a.i for a in n.attribute if a.name == "transB"), 0)
            axes[n.input[1]] = 0 if trans_b else 1
    return axes


def compress(model, form):
    axes = weight_axes(model)
    keep, extra, nodes, done = [], [], [], 0
    for init in model.graph.initializer:
        w = numpy_helper.to_array(init)
        axis = axes.get(init.name)
        if axis is None or w.ndim < 2 or w.size < 256 or w.dtype != np.float32:
            keep.append(init)
            continue
        done += 1
        if form == "fp16w":
            extra.append(numpy_helper.from_array(w.astype(np.float16), init.name + "_f16"))
            nodes.append(helper.make_node("Cast", [init.name + "_f16"], [init.name], to=onnx.TensorProto.FLOAT,
                                          name=init.name + "_cast"))
        else:
            red = tuple(i for i in range(w.ndim) if i != axis)
            scale = np.abs(w).max(axis=red) / 127.0
            scale = np.where(scale > 0, scale, 1.0).astype(np.float32)
            shape = [1] * w.ndim
            shape[axis] = -1
            q = np.clip(np.round(w / scale.reshape(shape)), -127, 127).astype(np.int8)
            extra += [numpy_helper.from_array(q, init.name + "_q"),
                      numpy_helper.from_array(scale, init.name + "_scale"),
                      numpy_helper.from_array(np.zeros_like(scale, dtype=np.int8), init.name + "_zp")]
            nodes.append(helper.make_node("DequantizeLinear", [init.name + "_q", init.name + "_scale", init.name + "_zp"],
                                          [init.name], axis=axis, name=init.name + "_dq"))
    g = model.graph
    del g.initializer[:]
    g.initializer.extend(keep + extra)
    old = list(g.node)
    del g.node[:]
    g.node.extend(nodes + old)
    return done


def compress_file(src, dst, form):
    m = onnx.load(str(src))
    n = compress(m, form)
    onnx.checker.check_model(m)
    onnx.save(m, str(dst))
    return n


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("src")
    ap.add_argument("dst")
    ap.add_argument("--form", choices=["int8w", "fp16w"], default="int8w")
    a = ap.parse_args()
    m = onnx.load(a.src)
    n = compress(m, a.form)
    onnx.checker.check_model(m)
    onnx.save(m, a.dst)
    print(f"{a.form}: {n} weight tensors compressed; {pathlib.Path(a.src).stat().st_size / 1e6:.1f} MB -> "
          f"{pathlib.Path(a.dst).stat().st_size / 1e6:.1f} MB ({a.dst})")


if __name__ == "__main__":
    main()
