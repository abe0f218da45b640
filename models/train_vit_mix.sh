#!/usr/bin/env bash
# The ViT-T's training mix of sessions 37-40 (issue 20), tracked. Session 37 wrote it as the machine-local
# models/data/s37/train.sh; results/val/vit_s37/scripts/train.sh is that session's copy, kept as the record of
# what it ran (with MAXR <= 81 it builds the same command as this one). Call this one from now on.
#
#   [ENV...] bash models/train_vit_mix.sh
#   NOPRESS=1 W=4 WM=6 WF=6 WN=8 WA=6 WB=8 WC=16 MINR=62 MAXR=92 RESUME=runs/vit_s40/iter86000.pt OUT=runs/vit_s40b \
#     ITERS=100000 COOL=0.05 bash models/train_vit_mix.sh
#
# Roots (paths from models/): the expert shards data/s1/train (x1) and the DAgger rounds data/s1/daggerMINR..MAXR,
# each weighted by its age: W for the oldest, WM for rounds 44, 48 and the even rounds from 52 (fast System 2),
# WF from 65, WN for the pick rounds 70-75, WA for the all-task rounds 76-81 (fixed teachers), WB from 82 (session
# 39's fast System 2, the first on the core's flow), WC from 87 (session 40's), and WO (if given) for the rounds from 82
# played with oracle motion (their data/dagger_rN/.motion says so, read when this starts: start a round before the run
# for WO to reach it; session 41). The distillation (session 42): DW its weight (1 unless given; DW=0 trains on the
# labels alone), DT its teacher (session 26's wide ViT-T unless given), DFINE=1 only near targets. A missing round
# holds no shards and adds nothing, and train_vit.py's rescan every 250 iterations picks up a round packed while it
# runs.
# Left out: the old pick teacher's never-closing pick episodes below seed 1300 and, unless NOPRESS=1, the solved
# press, push, door-close and faucet episodes below seed 1396 whose last labels point against the press.
# env: NOPRESS OUT RESUME ITERS COOL W WM WF WN WA WB WC WO LR SEEN MINR MAXR DW DT DFINE (their defaults are session 37's: give them all)
set -euo pipefail
cd "$(dirname "$0")"
shards=data/s1/train
for ((r = ${MINR:-52}; r <= ${MAXR:-84}; r++)); do
  w=${W:-4}; { [ $r = 44 ] || [ $r = 48 ] || { (( r >= 52 )) && (( r % 2 == 0 )); }; } && w=${WM:-6}
  (( r >= 65 )) && w=${WF:-6}
  (( r >= 70 )) && w=${WN:-4}
  (( r >= 76 )) && w=${WA:-8}
  (( r >= 82 )) && w=${WB:-${WA:-8}}
  (( r >= 87 )) && w=${WC:-${WB:-${WA:-8}}}
  [ -n "${WO:-}" ] && (( r >= 82 )) && [ "$(cat "data/dagger_r$r/.motion" 2>/dev/null)" = oracle ] && w=$WO
  shards+=",data/s1/dagger$r:$w"
done
press=(--drop-pressed-back button-top,button-front,drawer-close,push,door-close,faucet-turn --pressed-back-before-seed 1396)
[ -n "${NOPRESS:-}" ] && press=()
distil=(--distil "${DT:-resume/system1_vit_p8d6_s26.resume.pt}" --distil-weight "${DW:-1}")
[ -n "${DFINE:-}" ] && distil+=(--distil-fine-only)
[ "${DW:-1}" = 0 ] && distil=()
exec .venv/bin/python train_vit.py --shards "$shards" --relabelled-j0 --drop-never-closed pick-blue,pick-red,pick-place-bowl,pick-place-tray --drop-before-seed 1300 \
  "${press[@]}" \
  --seen-prob "${SEEN:-0.5}" --val-shards data/s1/val \
  --patch 8 --dim 128 --depth 4 --heads 2 --batch 64 --lr "${LR:-1e-4}" --warmup 300 --ema 0.999 --fine-weight 4 \
  "${distil[@]}" --iters "${ITERS:-88000}" --cooldown "${COOL:-0.05}" \
  --resume "${RESUME:-runs/vit_s36/ckpt.pt}" --out "${OUT:-runs/vit_s37}" --threads 1 --bf16 --rescan-every 250
