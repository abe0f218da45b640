#!/usr/bin/env bash
# session 38: LTM-S on the third validation set (val3/, seeds 58..61: never used to choose a ViT-T, so it compares a
# candidate with the shipped 75,500 without the selection bias of val/ and val2/) for a ViT-T checkpoint, with oracle
# motion (MODE=oracle, the default) or the fast System 2 (MODE=motion); exported as in vval.sh.
# usage: [MODE=motion] vval3.sh CKPT TAG [THREADS]; logs in results/val3/vit_s38/TAG[_motion].*
set -euo pipefail
cd "$(dirname "$0")/../.."
ckpt=$1 tag=$2 th=${3:-2} dir=data/s38/exp_$2 mode=${MODE:-oracle}
bash export_vit_copy.sh "$ckpt" "$dir" "$dir.export.log"
case $mode in
  oracle) flags=(--model oracle --prev-flow zero) out=$tag ;;
  motion) flags=(--model motion) out=${tag}_motion ;;
  *) echo "MODE must be oracle or motion, got $mode" >&2; exit 2 ;;
esac
mkdir -p ../results/val3/vit_s38
../target/release/host eval --threads "$th" --policy ltm-s --system1 vit "${flags[@]}" --models "$dir" \
  --tasks all --cameras all --seeds 58..62 --log ../results/val3/vit_s38/$out.jsonl \
  --json ../results/val3/vit_s38/$out.json --markdown ../results/val3/vit_s38/$out.md > /dev/null
echo "$out: val3 $(grep -c '"success":true' ../results/val3/vit_s38/$out.jsonl) of 144"
