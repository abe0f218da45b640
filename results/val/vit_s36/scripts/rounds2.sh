#!/usr/bin/env bash
# session 36, after the pick teacher's fix: DAgger rounds back to back with the fast System 2 on the four pick tasks
# (3 cameras x 12 seeds = 144 episodes), each acted by the training run's latest checkpoint (copied to iterN.pt).
# usage: rounds2.sh FIRST_ROUND LAST_ROUND FIRST_SEED; log: data/s36/rounds.log; stop: touch data/s36/STOP_ROUNDS
set -euo pipefail
cd "$(dirname "$0")/../.."
n=$1 last=$2 seed=$3 run=${RUN:-runs/vit_s36}
while (( n <= last )); do
  [ -f data/s36/STOP_ROUNDS ] && { echo "stopped before round $n" >> data/s36/rounds.log; exit 0; }
  it=$(.venv/bin/python -c "import torch; print(torch.load('$run/ckpt.pt', map_location='cpu', weights_only=False)['iter'])")
  cp $run/ckpt.pt "$run/iter$it.pt"
  t=pick-blue,pick-red,pick-place-bowl,pick-place-tray ns=12
  line=$(TASKS=$t NSEEDS=$ns bash dagger_round.sh "$n" "$run/iter$it.pt" "$seed" motion | tail -1)
  echo "$(date +%H:%M) round $n acted by $it seeds $seed..$((seed + ns)) motion $t (fixed teacher): $line" >> data/s36/rounds.log
  rm -rf "data/dagger_r$n"
  n=$((n + 1)) seed=$((seed + ns))
done
