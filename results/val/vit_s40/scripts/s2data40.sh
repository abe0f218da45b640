#!/usr/bin/env bash
# session 40: more core-flow data for System 2 (fresh expert seeds 1590-1619, a DAgger round of LTM-S with the
# shipped fast System 2 on seeds 1620-1625), then training from 20,000 (runs/motion_s40)
set -euo pipefail
cd /work/main/models
bash record_shards.sh --prev-core 1590 1620 15 data/shards_core/train
bash record_shards.sh --prev-core --policy ltm-s 1620 1626 3 data/shards_core/dagger
exec .venv/bin/python train_motion.py --shards data/shards_core/train,data/shards_core/dagger:2 --val-shards data/shards_core/val \
  --out runs/motion_s40 --widths 96,160,256 --unshuffle 4 --signal-scale 4 --iters 30000 --cooldown 0.1 \
  --batch 32 --lr 3e-4 --threads 1 --val 700 --resume runs/motion_s39b/ckpt.pt
