#!/usr/bin/env bash
# session 35: LTM-S with the fast System 2 on the two pick tasks of the validation seeds 50..57 (48 episodes) for
# checkpoints of a run (RUN, default runs/vit_s35; logs named TAGIT, TAG default iter) to see where the picks fell
# usage: [RUN=runs/vit_s35b TAG=b_iter] picks.sh IT...
set -euo pipefail
cd "$(dirname "$0")/../.."
for it in "$@"; do
  run=${RUN:-runs/vit_s35} tag=${TAG:-iter}$it
  ck=$run/iter$it.pt dir=data/s35/exp_$tag
  bash export_vit_copy.sh "$ck" "$dir" "$dir.export.log"
  mkdir -p ../results/val/vit_s35/picks
  ../target/release/host eval --threads 1 --policy ltm-s --system1 vit --model motion --models "$dir" \
    --tasks pick-blue,pick-red --cameras all --seeds 50..58 --log ../results/val/vit_s35/picks/$tag.jsonl \
    --json ../results/val/vit_s35/picks/$tag.json > /dev/null
  echo "$tag: $(grep -c '"success":true' ../results/val/vit_s35/picks/$tag.jsonl) of 48"
done
