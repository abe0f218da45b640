#!/usr/bin/env bash
# session 37: all-12-task DAgger rounds back to back (3 cameras x 6 seeds = 216 episodes), relabelled by the fixed
# teacher, alternating oracle motion (even rounds) and the fast System 2 (odd rounds), each acted by the training
# run's latest checkpoint (copied to iterN.pt).
# usage: rounds3.sh FIRST_ROUND LAST_ROUND FIRST_SEED; log: data/s37/rounds.log; stop: touch data/s37/STOP_ROUNDS
set -euo pipefail
cd "$(dirname "$0")/../.."
n=$1 last=$2 seed=$3 run=${RUN:-runs/vit_s37} ns=6
while (( n <= last )); do
  [ -f data/s37/STOP_ROUNDS ] && { echo "stopped before round $n" >> data/s37/rounds.log; exit 0; }
  # a round needs ~2.5 GB of episodes before they are packed and ~1.5 GB of shards after
  free=$(df -k --output=avail . | tail -1)
  (( free > 5000000 )) || { echo "stopped before round $n: $((free / 1000000)) GB free" >> data/s37/rounds.log; exit 0; }
  src=$run/ckpt.pt; [ -f "$src" ] || src=runs/vit_s36/ckpt.pt  # before the run's first checkpoint: its start, 75,500
  it=$(.venv/bin/python -c "import torch; print(torch.load('$src', map_location='cpu', weights_only=False)['iter'])")
  cp "$src" "$run/iter$it.pt"
  m=oracle; (( n % 2 )) && m=motion
  line=$(NSEEDS=$ns bash dagger_round.sh "$n" "$run/iter$it.pt" "$seed" $m | tail -1)
  echo "$(date +%H:%M) round $n acted by $it seeds $seed..$((seed + ns)) $m all tasks (fixed teacher): $line" >> data/s37/rounds.log
  rm -rf "data/dagger_r$n"
  n=$((n + 1)) seed=$((seed + ns))
done
