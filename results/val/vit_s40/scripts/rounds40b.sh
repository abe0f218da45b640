#!/usr/bin/env bash
# session 40, after the grid: ViT-T rounds with the shipped fast System 2 (20,000), acted by runs/vit_s40 at 86,000
set -uo pipefail
cd /work/main/models
c=runs/vit_s40/iter86000.pt
bash dagger_round.sh 87 $c 1444 motion
bash dagger_round.sh 88 $c 1450 motion
