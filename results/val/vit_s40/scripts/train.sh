#!/usr/bin/env bash
# session 37: vit-small from session 36's 75,500 (runs/vit_s36/ckpt.pt, with its optimiser) on session 36's mix
# (expert shards 600-739, rounds MINR..69 without the old pick teacher's never-closing episodes, pick rounds 70-75)
# with the pick rounds 70-75 weighted less (xWN) and this session's all-12-task rounds 76..MAXR (fixed teacher,
# oracle and fast-System-2 alternating) at xWA, listed up front (the 250-iteration rescan picks each up once packed).
# The solved press, push, door-close and faucet episodes of seeds below 1396 (those teachers before this session's
# fix) whose last labels point against the press (or rise) are left out, as are the old pick teacher's never-closing ones.
# NOPRESS=1 keeps those press episodes (the control of session 37's runs/vit_s37c).
# WB (default WA) weighs rounds 82 on, the first played with session 39's fast System 2 (the core-flow one);
# WC (default WB) rounds 87 on, played with session 40's (20,000 iterations).
# env: NOPRESS OUT RESUME ITERS COOL W WM WF WN WA WB WC LR SEEN MINR MAXR (rounds 40-51 were deleted for disk space)
set -euo pipefail
cd "$(dirname "$0")/../.."
shards=data/s1/train
for ((r = ${MINR:-52}; r <= ${MAXR:-84}; r++)); do
  w=${W:-4}; { [ $r = 44 ] || [ $r = 48 ] || { (( r >= 52 )) && (( r % 2 == 0 )); }; } && w=${WM:-6}
  (( r >= 65 )) && w=${WF:-6}
  (( r >= 70 )) && w=${WN:-4}
  (( r >= 76 )) && w=${WA:-8}
  (( r >= 82 )) && w=${WB:-${WA:-8}}
  (( r >= 87 )) && w=${WC:-${WB:-${WA:-8}}}
  shards+=",data/s1/dagger$r:$w"
done
press=(--drop-pressed-back button-top,button-front,drawer-close,push,door-close,faucet-turn --pressed-back-before-seed 1396)
[ -n "${NOPRESS:-}" ] && press=()
exec .venv/bin/python train_vit.py --shards "$shards" --relabelled-j0 --drop-never-closed pick-blue,pick-red,pick-place-bowl,pick-place-tray --drop-before-seed 1300 \
  "${press[@]}" \
  --seen-prob "${SEEN:-0.5}" --val-shards data/s1/val \
  --patch 8 --dim 128 --depth 4 --heads 2 --batch 64 --lr "${LR:-1e-4}" --warmup 300 --ema 0.999 --fine-weight 4 \
  --distil resume/system1_vit_p8d6_s26.resume.pt --distil-weight 1 --iters "${ITERS:-88000}" --cooldown "${COOL:-0.05}" \
  --resume "${RESUME:-runs/vit_s36/ckpt.pt}" --out "${OUT:-runs/vit_s37}" --threads 1 --bf16 --rescan-every 250
