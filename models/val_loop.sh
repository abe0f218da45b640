#!/usr/bin/env bash
# The closed loop on the validation seeds for candidate networks: the one script behind the per-session copies in
# results/val*/*/scripts (vval.sh, vval3.sh, watch_val.sh of sessions 35-38).
#
#   [VIT=CKPT] [MOTION=CKPT] [POLICY=ltm-s|ltm-h] [MODE=oracle|motion] [SETS="val val2"] [OUT=NAME] [THREADS=1] [AT=ITER] bash models/val_loop.sh TAG
#
# - VIT: a train_vit.py checkpoint, played as System 1 (LTM-S); MOTION: a train_motion.py checkpoint, played as the fast
#   System 2. Each is exported once over a copy of models/trained (export_vit_copy.sh, into models/data/val_exports/TAG;
#   a second call with the same checkpoints reuses it, one with others is refused); what is not given is the shipped model.
# - POLICY: ltm-s (the default) or ltm-h. MODE: oracle (the simulator's exact motion, prev motion zero) or motion (the
#   fast System 2); the default is oracle for a ViT-T alone, motion otherwise.
# - SETS: any of val (seeds 50-53), val2 (54-57), val3 (58-61), side by side, THREADS each.
# - Logs: results/SET/OUT/POLICY_MODE.{jsonl,json,md} (OUT defaults to TAG). A rerun resumes from the logs
#   (`host eval --log`), so an interrupted validation loses no episode.
# - AT=ITER: the one checkpoint given is a training run's ckpt.pt; wait until it holds iteration ITER, keep that as
#   iterITER.pt beside it (the run goes on overwriting ckpt.pt) and validate the copy.
# - Prints one line: solved per set of its 144 episodes, and in all.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
[ $# -eq 1 ] || { echo "usage:$(grep -m1 'bash models/val_loop.sh' "$0" | cut -c2-)" >&2; exit 2; }
tag=$1 vit=${VIT:-} motion=${MOTION:-} policy=${POLICY:-ltm-s} out=${OUT:-$1} th=${THREADS:-1}
[ -n "$vit$motion" ] || { echo "give VIT=CKPT, MOTION=CKPT or both" >&2; exit 2; }
mode=${MODE:-$([ -z "$motion" ] && echo oracle || echo motion)}
case $mode in
  oracle) flags=(--model oracle --prev-flow zero) ;;
  motion) flags=(--model motion) ;;
  *) echo "MODE must be oracle or motion, got '$mode'" >&2; exit 2 ;;
esac
case $policy in
  ltm-s) [ -n "$vit" ] && flags+=(--system1 vit) ;;
  ltm-h) [ -z "$vit" ] || { echo "POLICY=ltm-h has no ViT-T: drop VIT" >&2; exit 2; } ;;
  *) echo "POLICY must be ltm-s or ltm-h, got '$policy'" >&2; exit 2 ;;
esac
[ "$mode" = motion ] || [ -z "$motion" ] || { echo "MOTION=CKPT is played only with MODE=motion" >&2; exit 2; }
declare -A seeds=([val]=50..54 [val2]=54..58 [val3]=58..62)  # host's --seeds end is exclusive
sets=(${SETS:-val val2})
for s in "${sets[@]}"; do
  [ -n "${seeds[$s]:-}" ] || { echo "unknown validation set '$s' (known: val val2 val3)" >&2; exit 2; }
done
[[ $tag =~ ^[A-Za-z0-9._-]+$ ]] || { echo "TAG '$tag' may hold only letters, digits, '.', '_' and '-'" >&2; exit 2; }
[[ $out =~ ^[A-Za-z0-9._/-]+$ ]] || { echo "OUT '$out' may hold only letters, digits, '.', '_', '-' and '/'" >&2; exit 2; }
[[ $th =~ ^[1-9][0-9]*$ ]] || { echo "THREADS must be a positive integer, got '$th'" >&2; exit 2; }
host="$here/../target/release/host" py="$here/.venv/bin/python"
[ -x "$host" ] || { echo "$host not built (cargo build --release -p ltm-host)" >&2; exit 1; }

if [ -n "${AT:-}" ]; then
  [[ $AT =~ ^[0-9]+$ ]] || { echo "AT must be an iteration number, got '$AT'" >&2; exit 2; }
  [ -n "$vit" ] && [ -n "$motion" ] && { echo "AT waits for one checkpoint: give VIT or MOTION, not both" >&2; exit 2; }
  ckpt=${vit:-$motion} kept="$(dirname "${vit:-$motion}")/iter$AT.pt" last=
  until [ -f "$kept" ]; do
    m=$(stat -c %Y "$ckpt" 2>/dev/null || echo 0)
    if [ "$m" != "$last" ]; then  # torch loads the checkpoint only when it changed: cheap beside training
      last=$m
      it=$("$py" -c "import torch; print(torch.load('$ckpt', map_location='cpu', weights_only=False)['iter'])" 2>/dev/null || echo 0)
      if [ "$it" = "$AT" ]; then cp "$ckpt" "$kept.partial" && mv "$kept.partial" "$kept"; break; fi
      (( it > AT )) && { echo "missed $AT: $ckpt is at $it" >&2; exit 1; }
    fi
    sleep 20
  done
  if [ -n "$vit" ]; then vit=$kept; else motion=$kept; fi
fi
for c in $vit $motion; do [ -f "$c" ] || { echo "no checkpoint $c" >&2; exit 1; }; done

dir="$here/data/val_exports/$tag"
mkdir -p "$here/data/val_exports"
bash "$here/export_vit_copy.sh" "${vit:+$(realpath "$vit")}" "$dir" "$dir.export.log" "${motion:+$(realpath "$motion")}" \
  || { echo "export of $tag failed or differs (log: $dir.export.log; remove $dir or pick another TAG)" >&2; exit 1; }
res="$here/../results" name=${policy}_$mode
for s in "${sets[@]}"; do
  mkdir -p "$res/$s/$out"
  "$host" eval --threads "$th" --policy "$policy" "${flags[@]}" --models "$dir" --tasks all --cameras all \
    --seeds "${seeds[$s]}" --log "$res/$s/$out/$name.jsonl" --json "$res/$s/$out/$name.json" \
    --markdown "$res/$s/$out/$name.md" > /dev/null &
done
fail=0
for _ in "${sets[@]}"; do wait -n || fail=1; done
(( fail == 0 )) || { echo "$tag $name: an evaluation failed; rerun to resume it from its log" >&2; exit 1; }
line="$tag $name:" total=0
for s in "${sets[@]}"; do
  n=$(grep -c '"success":true' "$res/$s/$out/$name.jsonl" || true)
  line+=" $s $n" total=$((total + n))
done
echo "$line of 144 each; $total of $((144 * ${#sets[@]})) in all"
