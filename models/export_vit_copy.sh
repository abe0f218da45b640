#!/usr/bin/env bash
# A ViT-T checkpoint exported over a copy of models/trained, as the manifest's `vit` entry (so the host plays it with
# `--system1 vit`), once: DIR/.exported names the checkpoint, a second call with it does nothing and a call with
# another checkpoint is refused. The export's output goes to LOG.
#
#   bash models/export_vit_copy.sh CHECKPOINT DIR LOG
#
# Used by dagger_round.sh and the validation scripts of results/val/*/scripts.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
[ $# -eq 3 ] || { echo "usage: $0 CHECKPOINT DIR LOG" >&2; exit 2; }
ckpt=$1 dir=$2 log=$3
if [ -f "$dir/.exported" ]; then
  [ "$(cat "$dir/.exported")" = "$ckpt" ] && exit 0
  echo "$dir was exported from $(cat "$dir/.exported"), not $ckpt (remove it to start over)" >&2; exit 1
fi
rm -rf "$dir"
cp -r "$here/trained" "$dir"
"$here/.venv/bin/python" "$here/export_trained.py" --system1 "$ckpt" --out "$dir" > "$log" 2>&1
echo "$ckpt" > "$dir/.exported"
