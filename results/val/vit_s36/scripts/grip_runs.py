# session 36: on the fast-System-2 DAgger frames of the pick tasks, runs of consecutive recorded frames where the
# checkpoint would close the hand while the teacher says open (what a debounce of N steps would filter)
import sys, json, pathlib, collections, numpy as np, torch
sys.path.insert(0, '.')
import ltm_nets as N, ltm_train as T
torch.set_num_threads(1)
rounds = [int(x) for x in sys.argv[1].split(',')]
ck = torch.load(sys.argv[2], map_location='cpu', weights_only=False)
m = N.make_vit(ck.get('config')); m.load_state_dict(T.ema_weights(ck)); m.eval()
runs = collections.Counter(); tot = collections.Counter(); eps_with = collections.Counter(); eps = collections.Counter()
for r in rounds:
    for d in sorted(pathlib.Path(f'data/s1/dagger{r}').glob('shard_*')):
        meta = json.loads((d / 'meta.json').read_text()); names = meta['task_names']
        sf = np.load(d / 'seen_flow.npy', mmap_mode='r'); srgb = np.load(d / 'seen_rgb.npy', mmap_mode='r')
        rgb = np.load(d / 'rgb.npy', mmap_mode='r'); acts = np.load(d / 'actions.npy')
        step = np.load(d / 'step.npy'); ep = np.load(d / 'episode.npy'); a0 = np.load(d / 'act_start.npy')
        es = np.load(d / 'ep_start.npy'); et = np.load(d / 'ep_task.npy')
        n_act = np.diff(np.append(a0, len(acts))); ee = np.append(es[1:], len(step))
        for e in range(len(es)):
            task = names[et[e]]
            if not task.startswith('pick'): continue
            ts = [t for t in range(es[e], ee[e]) if step[t] < n_act[e]]
            o = np.stack([np.concatenate([sf[t].astype(np.float32), srgb[t].transpose(2, 0, 1).astype(np.float32) / 127.5 - 1,
                                          rgb[t].transpose(2, 0, 1).astype(np.float32) / 127.5 - 1], 0) for t in ts])
            with torch.no_grad():
                g = torch.cat([m.raw(torch.from_numpy(o[i:i+128]))[:, 3] for i in range(0, len(o), 128)]).numpy() > 0
            lab = np.array([acts[a0[e] + step[t]][3] > 0 for t in ts])
            bad = g & ~lab
            eps[task] += 1; tot[task] += len(ts)
            if bad.any(): eps_with[task] += 1
            n = 0
            for b in list(bad) + [False]:
                if b: n += 1
                elif n: runs[min(n, 10)] += 1; n = 0
print('episodes', dict(eps), 'with a false close', dict(eps_with))
print('false-close run lengths (recorded frames, 2 control steps each; 10 = 10+):', sorted(runs.items()))
