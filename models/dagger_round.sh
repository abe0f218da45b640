#!/usr/bin/env bash
# One DAgger round of the ViT-T (issue 20): a checkpoint acts as LTM-S's System 1 on 6 fresh
# seeds (216 episodes, in two chunks of 3 seeds), fed the simulator's exact motion (`oracle`, the
# default) or the shipped System 2's forecasts (`motion`: the shards then also keep the forecast
# System 1 acted on, for `train_vit.py --seen-prob`), every
# state is relabelled by the DAgger teacher (`Expert::teacher`), and each chunk is packed into
# System-1 shards under models/data/s1/daggerN as soon as it is recorded, so a running
# `train_vit.py` with that root in --shards picks it up at its next rescan.
#
#   bash models/dagger_round.sh N CHECKPOINT FIRST_SEED [oracle|motion]
#   bash models/dagger_round.sh 10 models/resume/system1_vit_p8d6_s24.resume.pt 816
#
# Env: TASKS and CAMERAS (comma-separated, default all) focus a round on some tasks or cameras;
# NSEEDS (a multiple of 3, default 6) sets how many seeds it plays. They are written to the round's
# directory, and a second call with other values is refused, like the motion.
#
# Resumable: a chunk already packed is skipped; the export is kept in models/data/dagger_rN (a
# second call for round N with another checkpoint is refused). Prints the round's solved count.
# Never give it the validation seeds 50-57 or the grid seeds 100-124. The checkpoint is exported
# over a copy of models/trained as the manifest's `vit` entry (export_vit_copy.sh), so the episodes
# name `--system1 vit`.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
[ $# -eq 3 ] || [ $# -eq 4 ] || { echo "usage: $0 N CHECKPOINT FIRST_SEED [oracle|motion]" >&2; exit 2; }
n=$1 ckpt=$2 first=$3 motion=${4:-oracle}
tasks=${TASKS:-all} cameras=${CAMERAS:-all} nseeds=${NSEEDS:-6}
[[ "$nseeds" =~ ^[0-9]+$ ]] && (( nseeds > 0 && nseeds % 3 == 0 )) || { echo "NSEEDS must be a positive multiple of 3, got '$nseeds'" >&2; exit 2; }
case "$motion" in oracle|motion) ;; *) echo "motion must be oracle or motion, got '$motion'" >&2; exit 2;; esac
[ -f "$ckpt" ] || { echo "no checkpoint $ckpt" >&2; exit 1; }
if (( first < 125 && first + nseeds > 50 )); then
  echo "seeds $first..$((first + nseeds)) overlap seeds 50-124, kept out of training (validation 50-57, grid 100-124)" >&2; exit 1
fi
host="$here/../target/release/host" py="$here/.venv/bin/python"
[ -x "$host" ] || { echo "build the host first: cargo build --release -p ltm-host --bin host" >&2; exit 1; }
dir="$here/data/dagger_r$n" models="$here/data/dagger_r$n/model"
mkdir -p "$dir"
bash "$here/export_vit_copy.sh" "$ckpt" "$models" "$dir/export.log" || { echo "round $n: remove $dir to start it over" >&2; exit 1; }
if [ -f "$dir/.motion" ] && [ "$(cat "$dir/.motion")" != "$motion" ]; then
  echo "round $n was recorded with $(cat "$dir/.motion") motion, not $motion (remove $dir to start it over)" >&2; exit 1
fi
echo "$motion" > "$dir/.motion"
focus="tasks=$tasks cameras=$cameras seeds=$first+$nseeds"
if [ -f "$dir/.focus" ] && [ "$(cat "$dir/.focus")" != "$focus" ]; then
  echo "round $n was recorded with $(cat "$dir/.focus"), not $focus (remove $dir to start it over)" >&2; exit 1
fi
echo "$focus" > "$dir/.focus"
for ((c = 0; c < nseeds; c += 3)); do
  s=$((first + c)) e=$((first + c + 3))
  [ -f "$dir/eps_$s.packed" ] && continue
  rm -rf "$dir/eps_$s"
  "$host" sim record --policy ltm-s --system1 vit --model "$motion" --models "$models" --tasks "$tasks" --cameras "$cameras" --seeds "$s..$e" --frame-stride 2 \
    --out "$dir/eps_$s" > "$dir/eps_$s.log" 2>&1
  "$py" "$here/shard_data.py" --system1 --data "$dir/eps_$s" --out "$here/data/s1/dagger$n" --delete-episodes \
    >> "$dir/eps_$s.log" 2>&1
  touch "$dir/eps_$s.packed"
done
written=$(cat "$dir"/eps_*.log | tr '\r' '\n' | grep 'written (' || true)
echo "round $n: $(grep -c 'written (success' <<< "$written") of $(grep -c 'written (' <<< "$written") solved"
