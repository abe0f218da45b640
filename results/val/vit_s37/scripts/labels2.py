# session 37: the other phase-gated teachers. Per DAgger round and task, the solved episodes (shorter than the
# 500-step limit) whose teacher labels in the last 6 steps (the steps just before success) point against
# the press: button-top's press is -z, button-front's and drawer-close's +y; a teacher still in its approach phase
# (phase 0: "go to the waypoint") says +z or -y there. push, door-close, faucet-turn: a label that rises (dz > 0.3)
# there (their old teachers rose to go over their start).
# Fast-System-2 rounds: 48, even rounds 52-70, odd rounds from 77 (session 37's).
# usage (from models/): .venv/bin/python data/s37/labels2.py 64 66 68 70
import sys, json, pathlib, collections, numpy as np
axis = {'button-top': (2, -1), 'button-front': (1, 1), 'drawer-close': (1, 1), 'push': (2, None),
        'door-close': (2, None), 'faucet-turn': (2, None)}
MOTION = {48} | set(range(52, 65, 2)) | {66, 68, 70} | set(range(77, 200, 2))
for r in sys.argv[1:]:
    r = int(r)
    c = collections.Counter()
    for d in sorted(pathlib.Path(f'data/s1/dagger{r}').glob('shard_*')):
        m = json.loads((d / 'meta.json').read_text())
        a0 = np.load(d / 'act_start.npy'); a = np.load(d / 'actions.npy', mmap_mode='r'); et = np.load(d / 'ep_task.npy')
        n = np.diff(np.append(a0, len(a)))
        for e in range(len(a0)):
            t = m['task_names'][et[e]]
            if t not in axis or n[e] >= 500:
                continue
            ax, sg = axis[t]
            last = np.asarray(a[a0[e] + n[e] - 6:a0[e] + n[e], ax])
            bad = (last > 0.3).any() if sg is None else (last * sg < 0).any()
            c[(t, 'motion' if r in MOTION else 'oracle', 'against' if bad else 'with')] += 1
    for k in sorted(c):
        print(f'round {r}: {" ".join(k)}: {c[k]}')
