#!/usr/bin/env bash
# A ViT-T checkpoint exported over a copy of models/trained, as the manifest's `vit` entry (so the host plays it with
# `--system1 vit`), and / or a fast System-2 checkpoint as its `motion` entry, once: DIR/.exported names the
# checkpoints, a second call with them does nothing and a call with others is refused. The export's output goes to LOG.
#
#   bash models/export_vit_copy.sh CHECKPOINT DIR LOG [MOTION_CHECKPOINT]
#
# CHECKPOINT may be empty ("") with a MOTION_CHECKPOINT: the ViT-Ts stay the shipped ones.
# Used by dagger_round.sh, val_loop.sh and the validation scripts of results/val/*/scripts.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
[ $# -eq 3 ] || [ $# -eq 4 ] || { echo "usage: $0 CHECKPOINT DIR LOG [MOTION_CHECKPOINT]" >&2; exit 2; }
ckpt=$1 dir=$2 log=$3 motion=${4:-}
[ -n "$ckpt$motion" ] || { echo "$0: give a ViT-T CHECKPOINT, a MOTION_CHECKPOINT or both" >&2; exit 2; }
want=$ckpt${motion:+ motion=$motion}  # a ViT-T alone is named as before, so earlier exports still match
if [ -f "$dir/.exported" ]; then
  [ "$(cat "$dir/.exported")" = "$want" ] && exit 0
  echo "$dir was exported from $(cat "$dir/.exported"), not $want (remove it to start over)" >&2; exit 1
fi
rm -rf "$dir"
cp -r "$here/trained" "$dir"
{ [ -z "$ckpt" ] || "$here/.venv/bin/python" "$here/export_trained.py" --system1 "$ckpt" --out "$dir"
  [ -z "$motion" ] || "$here/.venv/bin/python" "$here/export_motion.py" --ckpt "$motion" --out "$dir"; } > "$log" 2>&1
echo "$want" > "$dir/.exported"
