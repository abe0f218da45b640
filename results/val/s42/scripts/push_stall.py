# Where LTM-S with oracle motion fails push on the grid (session 42): in steps 300-500 of each failed episode, how much
# the ViT-T moves and how much the teacher asks, how far the puck moved and how far the hand is from it. Record the
# failed episodes of results/grid/ltm-s_oracle.jsonl first (from the repo root; about 2 minutes for 36):
#   python3 -c "import json; [print(r['camera'], r['seed']) for r in map(json.loads, list(open('results/grid/ltm-s_oracle.jsonl'))[1:]) if r['task'] == 'push' and not r['success']]" |
#     while read cam seed; do ./target/release/host sim record --out /tmp/pushrec/${cam}_$seed --tasks push --cameras $cam \
#       --seeds $seed..$((seed+1)) --policy ltm-s --model oracle --keep-failures; done
# then, from models/: .venv/bin/python ../results/val/s42/scripts/push_stall.py /tmp/pushrec
import json, pathlib, sys
import numpy as np
root = pathlib.Path(sys.argv[1])
rows = []
for d in sorted(root.iterdir()):
    ep = next(d.glob("push/*/*"))
    meta = json.loads((ep / "meta.json").read_text())
    a, t = np.load(ep / "actions.npy"), np.load(ep / "expert_actions.npy")
    bp, ee = np.load(ep / "body_pose.npy"), np.load(ep / "ee.npy")
    names = meta["body_names"]; puck = bp[:, names.index("puck"), :3]
    s = meta["success"]
    tail = slice(300, 500)
    va, ta = np.linalg.norm(a[tail, :3], axis=1).mean(), np.linalg.norm(t[tail, :3], axis=1).mean()
    cos = (a[tail, :3] * t[tail, :3]).sum(1) / (np.linalg.norm(a[tail, :3], axis=1) * np.linalg.norm(t[tail, :3], axis=1) + 1e-9)
    moved = np.linalg.norm(puck[-1, :2] - puck[60, :2])
    hand_puck = np.linalg.norm(ee[-1, :2] - puck[-1, :2])
    rows.append((d.name, s, va, ta, float(np.median(cos)), moved, hand_puck, ee[-1, 2]))
print("episode                 solved  |vit| |teacher| cos  puck moved since step 300 (m)  hand-puck xy (m)  hand z")
for r in rows:
    print(f"{r[0]:22s} {str(r[1]):6s} {r[2]:.3f} {r[3]:.3f} {r[4]:+.2f} {r[5]:.3f} {r[6]:.3f} {r[7]:.3f}")
v = np.array([r[2:] for r in rows])
print(f"median |vit| {np.median(v[:,0]):.3f}, |teacher| {np.median(v[:,1]):.3f}, cos {np.median(v[:,2]):+.2f}; "
      f"idle (|vit| < 0.1): {(v[:,0] < 0.1).sum()} of {len(v)}; hand on the table (z < 0.003): {(v[:,5] < 0.003).sum()}")
