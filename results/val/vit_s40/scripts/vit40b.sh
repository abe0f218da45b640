#!/usr/bin/env bash
# session 40, after its rounds 87-88: the ViT-T from runs/vit_s40 at 86,000 on rounds up to 92, those of the
# shipped System 2 (87 on) at x16; runs on past the session (machine-local)
# (data/s37/train.sh was the machine-local script that models/train_vit_mix.sh now tracks: the same command)
cd /work/main/models
while pgrep -f rounds40b.sh > /dev/null; do sleep 30; done
mkdir -p runs/vit_s40b
NOPRESS=1 W=4 WM=6 WF=6 WN=8 WA=6 WB=8 WC=16 MINR=62 MAXR=92 RESUME=runs/vit_s40/iter86000.pt OUT=runs/vit_s40b \
  ITERS=100000 COOL=0.05 exec bash data/s37/train.sh
