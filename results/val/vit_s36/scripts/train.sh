#!/usr/bin/env bash
# session 36: vit-small from session 34's 67,000 (runs/vit_s34/ckpt.pt, with its optimiser) on sessions 34-35's mix
# (expert shards 600-739 + DAgger rounds 40-64; oracle rounds xW, fast-System-2 rounds xWM) plus this session's
# task-focused rounds 65..MAXR (xWF), listed up front (the 250-iteration rescan picks each up once packed).
# rounds 70.. (seeds from 1300) are relabelled by the fixed pick teacher (xWN); DROP: tasks whose never-closed
# relabelled episodes of seeds below 1300 are left out.
# env: DROP OUT RESUME ITERS COOL W WM WF LR SEEN MINR MAXR (rounds below MINR were deleted for disk space: MINR=44 from 69,000-odd)
set -euo pipefail
cd "$(dirname "$0")/../.."
shards=data/s1/train
for ((r = ${MINR:-40}; r <= ${MAXR:-80}; r++)); do
  w=${W:-4}; { [ $r = 44 ] || [ $r = 48 ] || { (( r >= 52 )) && (( r % 2 == 0 )); }; } && w=${WM:-6}
  (( r >= 65 )) && w=${WF:-8}
  (( r >= 70 )) && w=${WN:-8}
  shards+=",data/s1/dagger$r:$w"
done
exec .venv/bin/python train_vit.py --shards "$shards" --relabelled-j0 ${DROP:+--drop-never-closed "$DROP" --drop-before-seed 1300} --seen-prob "${SEEN:-0.8}" --val-shards data/s1/val \
  --patch 8 --dim 128 --depth 4 --heads 2 --batch 64 --lr "${LR:-1e-4}" --warmup 300 --ema 0.999 --fine-weight 4 \
  --distil resume/system1_vit_p8d6_s26.resume.pt --distil-weight 1 --iters "${ITERS:-85000}" --cooldown "${COOL:-0.06}" \
  --resume "${RESUME:-runs/vit_s34/ckpt.pt}" --out "${OUT:-runs/vit_s36}" --threads 1 --bf16 --rescan-every 250
