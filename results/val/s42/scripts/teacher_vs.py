# Held-out metrics of the distillation teacher (session 26's wide ViT-T) against vit-small 75,500 (session 42).
# Run from models/: .venv/bin/python ../results/val/s42/scripts/teacher_vs.py
import sys, numpy as np, torch
sys.path.insert(0, '.')
import train_vit as V
torch.set_num_threads(1)
models = {"s26 teacher": V.load_teacher("resume/system1_vit_p8d6_s26.resume.pt"),
          "vit-small 75500": V.load_teacher("runs/vit_s36/iter75500.pt")}
for name, root in [("expert val", "data/s1/val"), ("dagger90 (oracle, acted)", "data/s1/dagger90"), ("dagger88 (forecast)", "data/s1/dagger88")]:
    pool = V.FramePool(root, 0.0, True)
    vo, va = pool.batch(1024, np.random.default_rng(12345))
    for m, net in models.items():
        r = V.metrics(net, vo, va, 0.1)
        print(f"{name:26s} {m:16s} mse {r['val_mse']:.4f} trans_mse {r['val_trans_mse']:.4f} angle {r['val_angle_median_deg']:.1f} grip_acc {r['val_grip_acc']:.3f} fine_len {r['val_fine_len_ratio']:.2f}", flush=True)
