#!/usr/bin/env bash
# Records fresh expert episodes in chunks of seeds and packs each chunk into System-2 shards
# (models/shard_data.py), deleting the episode folders once packed: the disk holds one chunk of
# raw episodes at a time, and a running `train_motion.py` picks each new shard up by itself.
#
#   bash models/record_shards.sh [--system1] [--tasks LIST] [--grip-change-only] [--also-grip-change DIR] \
#        [--prev-core] [--policy ltm-s|ltm-h] FIRST_SEED END_SEED [CHUNK] [OUT]
#   bash models/record_shards.sh 200 340            # 140 seeds x 36 = 5,040 episodes, ~9 min of one core
#   bash models/record_shards.sh --system1 600 740  # the ViT-T's shards (every 2nd step), data/s1/train
#
# --tasks records only those tasks; --grip-change-only packs only System 2's pairs whose motion
# window holds a change of the gripper command (`shard_data.py --grip-change-only`);
# --also-grip-change DIR packs those pairs into DIR as well as every pair into OUT.
# --prev-core stores the core's flow as System 2's previous motion, as the controller measures it
# (`shard_data.py --prev-source core`), instead of the simulator's exact motion.
# --policy ltm-s|ltm-h records a DAgger round for System 2: that policy acts with the shipped fast System 2
# (`--model motion`) and the expert labels every visited state with its motion (`host sim record --policy`); OUT
# defaults to data/shards/dagger, a root of its own (the ViT-T's rounds: dagger_round.sh).
#
# Never record the validation seeds 50-53 or the grid seeds 100-124 into a training root.
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
record=() pack=() prev=() default_out=$here/data/shards/train also="" policy="" system1=""
while [ $# -gt 0 ]; do
  case "$1" in
    # System 1 sees x_(i+j) at every step of the window: frames every 2 steps, every frame kept
    --system1) system1=1 record+=(--frame-stride 2) pack+=(--system1) default_out=$here/data/s1/train; shift ;;
    --tasks) record+=(--tasks "$2"); shift 2 ;;
    --grip-change-only) pack+=(--grip-change-only); shift ;;
    --also-grip-change) also=$2; shift 2 ;;
    --prev-core) prev=(--prev-source core); shift ;;
    --policy)
      case "${2:-}" in ltm-s|ltm-h) ;; *) echo "--policy must be ltm-s or ltm-h, got '${2:-}'" >&2; exit 2 ;; esac
      policy=$2 record+=(--policy "$2" --model motion); shift 2 ;;
    *) break ;;
  esac
done
[ $# -ge 2 ] || { echo "usage: $0 [--system1] [--tasks LIST] [--grip-change-only] [--also-grip-change DIR] [--prev-core] [--policy ltm-s|ltm-h] FIRST_SEED END_SEED [CHUNK] [OUT]" >&2; exit 2; }
if [ -n "$policy" ]; then
  [ -z "$system1" ] || { echo "--policy records System 2's DAgger shards; the ViT-T's rounds are dagger_round.sh's" >&2; exit 2; }
  default_out=$here/data/shards/dagger
fi
first=$1 end=$2 chunk=${3:-30} out=${4:-$default_out}
host="$here/../target/release/host"
mkdir -p "$here/data"
[ -x "$host" ] || { echo "build the host first: cargo build --release -p ltm-host --bin host" >&2; exit 1; }
for ((s = first; s < end; s += chunk)); do
  e=$(( s + chunk < end ? s + chunk : end ))
  if (( s < 125 && e > 50 )); then echo "seeds $s..$e overlap seeds 50-124, kept out of training (validation 50-57, grid 100-124)" >&2; exit 1; fi
  raw="$here/data/raw_$s"
  "$host" sim record --out "$raw" --seeds "$s..$e" "${record[@]}" > "$raw.log" 2>&1
  if [ -n "$also" ]; then
    "$here/.venv/bin/python" "$here/shard_data.py" --data "$raw" --out "$also" --grip-change-only "${prev[@]}"
  fi
  "$here/.venv/bin/python" "$here/shard_data.py" --data "$raw" --out "$out" --delete-episodes "${pack[@]}" "${prev[@]}"
  rm -rf "$raw"
done
