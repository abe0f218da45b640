#!/usr/bin/env bash
# session 35: LTM-S with the fast System 2 on the two pick tasks of the validation seeds 50..57 (48 episodes) for
# checkpoints of runs/vit_s35, to see where between 67,000 and 80,500 the pick tasks fell; usage: picks.sh IT...
set -euo pipefail
cd "$(dirname "$0")/../.."
for it in "$@"; do
  ck=runs/vit_s35/iter$it.pt dir=data/s35/exp_iter$it
  if [ ! -f "$dir/.exported" ]; then
    rm -rf "$dir"; cp -r trained "$dir"
    .venv/bin/python export_trained.py --system1 "$ck" --out "$dir" > "$dir.export.log" 2>&1
    echo "$ck" > "$dir/.exported"
  fi
  mkdir -p ../results/val/vit_s35/picks
  ../target/release/host eval --threads 1 --policy ltm-s --system1 vit --model motion --models "$dir" \
    --tasks pick-blue,pick-red --cameras all --seeds 50..58 --log ../results/val/vit_s35/picks/iter$it.jsonl \
    --json ../results/val/vit_s35/picks/iter$it.json > /dev/null
  echo "iter$it: $(grep -c '"success":true' ../results/val/vit_s35/picks/iter$it.jsonl) of 48"
done
