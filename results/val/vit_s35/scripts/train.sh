#!/usr/bin/env bash
# session 35: the narrower ViT-T from session 34's 67,000 (runs/vit_s34/ckpt.pt, with its optimiser) on session 34's
# mix (expert shards 600-739 + DAgger rounds 40-51) plus rounds 52..75 of this session, listed up front (empty roots
# fill as rounds are packed; the 250-iteration rescan picks them up). Oracle rounds xW, fast-System-2 rounds xWM.
# env: OUT RESUME ITERS COOL W WM LR MAXR (the last round listed, 75)
set -euo pipefail
cd "$(dirname "$0")/../.."
shards=data/s1/train
for ((r = 40; r <= ${MAXR:-75}; r++)); do
  w=${W:-4}; { [ $r = 44 ] || [ $r = 48 ] || { (( r >= 52 )) && (( r % 2 == 0 )); }; } && w=${WM:-6}
  shards+=",data/s1/dagger$r:$w"
done
exec .venv/bin/python train_vit.py --shards "$shards" --relabelled-j0 --seen-prob 0.5 --val-shards data/s1/val \
  --patch 8 --dim 128 --depth 4 --heads 2 --batch 64 --lr "${LR:-2e-4}" --warmup 300 --ema 0.999 --fine-weight 4 \
  --distil resume/system1_vit_p8d6_s26.resume.pt --distil-weight 1 --iters "${ITERS:-120000}" --cooldown "${COOL:-0.001}" \
  --resume "${RESUME:-runs/vit_s34/ckpt.pt}" --out "${OUT:-runs/vit_s35}" --threads 1 --bf16 --rescan-every 250
