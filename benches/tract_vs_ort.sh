#!/usr/bin/env bash
# tract vs onnxruntime on the same ONNX files, 1 thread, in one run (issue 24): tract's time is
# the median whole call of `--example tract_profile` (which also prints the per-op table),
# onnxruntime's the median of models/bench_ort.py. Usage:
#   bash benches/tract_vs_ort.sh [UNET.onnx] [VIT.onnx]     (default: the shipped motion U-Net and ViT-T)
set -euo pipefail
cd "$(dirname "$0")/.."
UNET="${1:-models/trained/system2_motion64.onnx}"
VIT="${2:-models/trained/system1_vit64.onnx}"
cargo build -q --release -p ltm-benches --example tract_profile
PROF=target/release/examples/tract_profile
for round in 1 2; do
  # alternate the two runtimes so a change in machine load hits both
  t_unet=$($PROF "$UNET" --reps 40 | sed -nE '1s/.*a call ([0-9.]+) ms.*/\1/p')
  t_vit=$($PROF "$VIT" --reps 100 | sed -nE '1s/.*a call ([0-9.]+) ms.*/\1/p')
  ort=$(models/.venv/bin/python models/bench_ort.py --threads 1 --unet "$UNET" --vit "$VIT" --reps 40)
  o_unet=$(echo "$ort" | sed -nE 's/^unet_denoise_step_[0-9]+: ([0-9.]+) ms.*/\1/p')
  o_vit=$(echo "$ort" | sed -nE 's/^vit_t_action_[0-9]+: ([0-9.]+) ms.*/\1/p')
  python3 - "$round" "$UNET" "$t_unet" "$o_unet" "$VIT" "$t_vit" "$o_vit" <<'PY'
import sys
r, u, tu, ou, v, tv, ov = sys.argv[1:]
for name, t, o in ((u, tu, ou), (v, tv, ov)):
    print(f"round {r}  {name}: tract {float(t):.2f} ms, onnxruntime {float(o):.2f} ms, ratio {float(t) / float(o):.2f}")
PY
done
