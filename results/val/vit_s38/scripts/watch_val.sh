#!/usr/bin/env bash
# session 38: wait until RUN/ckpt.pt holds iteration TARGET, keep it as RUN/iterTARGET.pt, then validate it with
# oracle motion and with the fast System 2 (vval.sh, val/ and val2/ side by side).
# VAL=3 validates on val3/ instead (vval3.sh: the two modes side by side, 1 thread each).
# usage: [VAL=3] watch_val.sh RUN TARGET TAG; from models/
set -euo pipefail
cd "$(dirname "$0")/../.."
run=$1 target=$2 tag=$3
last=
while :; do
  m=$(stat -c %Y "$run/ckpt.pt" 2>/dev/null || echo 0)
  [ "$m" = "$last" ] && { sleep 20; continue; }
  last=$m
  it=$(.venv/bin/python -c "import torch; print(torch.load('$run/ckpt.pt', map_location='cpu', weights_only=False)['iter'])" 2>/dev/null || echo 0)
  if [ "$it" = "$target" ]; then cp "$run/ckpt.pt" "$run/iter$target.pt"; break; fi
  (( it > target )) && { echo "missed $target: ckpt is at $it" >&2; exit 1; }
  sleep 20
done
if [ "${VAL:-}" = 3 ]; then
  bash export_vit_copy.sh "$run/iter$target.pt" "data/s38/exp_$tag" "data/s38/exp_$tag.export.log"  # once, first
  bash data/s38/vval3.sh "$run/iter$target.pt" "$tag" 1 &
  MODE=motion bash data/s38/vval3.sh "$run/iter$target.pt" "$tag" 1
  wait
else
  bash data/s38/vval.sh "$run/iter$target.pt" "$tag"
  MODE=motion bash data/s38/vval.sh "$run/iter$target.pt" "$tag"
fi
