#!/usr/bin/env bash
# session 35: DAgger rounds back to back, each acted by the training run's latest checkpoint (copied to iterN.pt).
# even rounds act with the fast System 2 (motion), odd ones with oracle motion.
# usage: [RUN=runs/vit_s35b] rounds.sh FIRST_ROUND LAST_ROUND FIRST_SEED   (seeds advance by 6 a round); log: data/s35/rounds.log
# stop after the current round: touch data/s35/STOP_ROUNDS
set -euo pipefail
cd "$(dirname "$0")/../.."
n=$1 last=$2 seed=$3 run=${RUN:-runs/vit_s35}
while (( n <= last )); do
  [ -f data/s35/STOP_ROUNDS ] && { echo "stopped before round $n" >> data/s35/rounds.log; exit 0; }
  it=$(.venv/bin/python -c "import torch; print(torch.load('$run/ckpt.pt', map_location='cpu', weights_only=False)['iter'])")
  cp $run/ckpt.pt "$run/iter$it.pt"
  m=oracle; (( n % 2 == 0 )) && m=motion
  line=$(bash dagger_round.sh "$n" "$run/iter$it.pt" "$seed" "$m" | tail -1)
  echo "$(date +%H:%M) round $n acted by $it seeds $seed..$((seed + 6)) $m: $line" >> data/s35/rounds.log
  rm -rf "data/dagger_r$n"
  n=$((n + 1)) seed=$((seed + 6))
done
