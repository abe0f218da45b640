"""Session 41's gain test: a train_vit.py checkpoint with its translation head rows scaled, so the ViT-T's
action is tanh(G z) for translation (grip unchanged), in both the model and the EMA weights.

    models/.venv/bin/python results/val/s41/scripts/gain.py models/runs/vit_s36/iter75500.pt 1.5 models/data/s41/vit75500_gain15.pt
"""
import sys

import torch

src, g, dst = sys.argv[1], float(sys.argv[2]), sys.argv[3]
ck = torch.load(src, map_location="cpu", weights_only=False)
for key in ("model", "ema"):
    ck[key]["head.weight"][:3] *= g
    ck[key]["head.bias"][:3] *= g
torch.save(ck, dst)
print(f"{dst}: {src} at {ck['iter']} with the translation head x{g}")
