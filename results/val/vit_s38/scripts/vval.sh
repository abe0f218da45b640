#!/usr/bin/env bash
# session 38 (a copy of session 37's, logs under vit_s38): LTM-S on the validation seeds (val/ 50..54, val2/ 54..58) for a ViT-T checkpoint, with oracle motion
# (MODE=oracle, the default) or the fast System 2 (MODE=motion); the checkpoint is exported over a copy of
# models/trained as the manifest's `vit` entry, hence --system1 vit.
# usage: [MODE=motion] vval.sh CKPT TAG [THREADS]; logs in results/val{,2}/vit_s38/TAG[_motion].*
set -euo pipefail
cd "$(dirname "$0")/../.."
ckpt=$1 tag=$2 th=${3:-1} dir=data/s38/exp_$2 mode=${MODE:-oracle}
bash export_vit_copy.sh "$ckpt" "$dir" "$dir.export.log"
case $mode in
  oracle) flags=(--model oracle --prev-flow zero) out=$tag ;;
  motion) flags=(--model motion) out=${tag}_motion ;;
  *) echo "MODE must be oracle or motion, got $mode" >&2; exit 2 ;;
esac
for v in "val 50..54" "val2 54..58"; do  # the two sets side by side, THREADS each
  set -- $v; mkdir -p ../results/$1/vit_s38
  ../target/release/host eval --threads "$th" --policy ltm-s --system1 vit "${flags[@]}" --models "$dir" \
    --tasks all --cameras all --seeds "$2" --log ../results/$1/vit_s38/$out.jsonl \
    --json ../results/$1/vit_s38/$out.json --markdown ../results/$1/vit_s38/$out.md > /dev/null &
done
wait
echo "$out: val $(grep -c '"success":true' ../results/val/vit_s38/$out.jsonl) val2 $(grep -c '"success":true' ../results/val2/vit_s38/$out.jsonl) of 144 each"
