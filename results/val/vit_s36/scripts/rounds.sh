#!/usr/bin/env bash
# session 36: task-focused DAgger rounds back to back, each acted by the training run's latest checkpoint (copied to
# iterN.pt; session 34's 67,000 until the run writes its first). Even rounds act with the fast System 2 on the tasks
# it fails most (the picks, push: 5 tasks x 3 cameras x 12 seeds), odd rounds with oracle motion on the tasks the
# oracle row fails most (6 tasks x 3 cameras x 9 seeds).
# usage: rounds.sh FIRST_ROUND LAST_ROUND FIRST_SEED; log: data/s36/rounds.log; stop: touch data/s36/STOP_ROUNDS
set -euo pipefail
cd "$(dirname "$0")/../.."
n=$1 last=$2 seed=$3 run=${RUN:-runs/vit_s36}
while (( n <= last )); do
  [ -f data/s36/STOP_ROUNDS ] && { echo "stopped before round $n" >> data/s36/rounds.log; exit 0; }
  if [ -f $run/ckpt.pt ]; then
    it=$(.venv/bin/python -c "import torch; print(torch.load('$run/ckpt.pt', map_location='cpu', weights_only=False)['iter'])")
    cp $run/ckpt.pt "$run/iter$it.pt"; ck=$run/iter$it.pt
  else
    it=67000 ck=runs/vit_s34/iter67000.pt
  fi
  if (( n % 2 == 0 )); then
    m=motion t=pick-blue,pick-red,pick-place-bowl,pick-place-tray,push ns=12
  else
    m=oracle t=push,door-close,button-top,drawer-open,pick-red,pick-blue ns=9
  fi
  line=$(TASKS=$t NSEEDS=$ns bash dagger_round.sh "$n" "$ck" "$seed" "$m" | tail -1)
  echo "$(date +%H:%M) round $n acted by $it seeds $seed..$((seed + ns)) $m $t: $line" >> data/s36/rounds.log
  rm -rf "data/dagger_r$n"
  n=$((n + 1)) seed=$((seed + ns))
done
