# session 36: per DAgger round, the pick episodes solved (shorter than the 500-step limit) and whether their teacher
# labels ever close the hand, split by seed (< 1300: the teacher before session 36's fix; >= 1300: after)
# usage (from models/): .venv/bin/python data/s36/labels.py 64 66 68 70 71 72
import sys, json, pathlib, collections, numpy as np
for r in sys.argv[1:]:
    c = collections.Counter()
    for d in sorted(pathlib.Path(f'data/s1/dagger{r}').glob('shard_*')):
        m = json.loads((d / 'meta.json').read_text())
        a0 = np.load(d / 'act_start.npy'); a = np.load(d / 'actions.npy', mmap_mode='r'); et = np.load(d / 'ep_task.npy')
        n = np.diff(np.append(a0, len(a)))
        for e in range(len(a0)):
            if not m['task_names'][et[e]].startswith('pick'):
                continue
            fixed = int(pathlib.PurePath(m['episodes'][e]).name) >= 1300
            closes = bool((np.asarray(a[a0[e]:a0[e] + n[e], 3]) > 0).any())
            c[('fixed' if fixed else 'old', 'solved' if n[e] < 500 else 'timeout', 'closes' if closes else 'never closes')] += 1
    for k in sorted(c):
        print(f'round {r}: {" ".join(k)}: {c[k]}')
