#!/usr/bin/env bash
# session 40's ViT-T rounds, one after another, acted by runs/vit_s39b at 77,500
set -uo pipefail
cd /work/main/models
c=runs/vit_s39b/iter77500.pt
bash dagger_round.sh 83 $c 1420 motion
bash dagger_round.sh 84 $c 1426 motion
TASKS=push,drawer-open,door-close,door-open bash dagger_round.sh 85 $c 1432 oracle
bash dagger_round.sh 86 $c 1438 motion
