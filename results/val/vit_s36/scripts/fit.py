# session 36: how well do checkpoints fit the fast-System-2 DAgger frames (what System 1 saw, expert labels), per task
import sys, json, pathlib, numpy as np, torch
sys.path.insert(0, '.')
import ltm_nets as N, ltm_train as T
torch.set_num_threads(1)
FLOW = __import__("os").environ.get("FLOW") == "1"
rounds = [int(x) for x in sys.argv[1].split(',')]
ckpts = sys.argv[2:]
rng = np.random.default_rng(0)
obs_by_task, act_by_task = {}, {}
for r in rounds:
    for d in sorted(pathlib.Path(f'data/s1/dagger{r}').glob('shard_*')):
        m = json.loads((d / 'meta.json').read_text())
        names = m['task_names']
        sf = np.load(d / ("flow.npy" if FLOW else "seen_flow.npy"), mmap_mode="r"); srgb = np.load(d / ("rgb.npy" if FLOW else "seen_rgb.npy"), mmap_mode="r")
        rgb = np.load(d / 'rgb.npy', mmap_mode='r'); acts = np.load(d / 'actions.npy')
        step = np.load(d / 'step.npy'); ep = np.load(d / 'episode.npy'); a0 = np.load(d / 'act_start.npy')
        et = np.load(d / 'ep_task.npy')
        n_act = np.diff(np.append(a0, len(acts)))
        ok = np.nonzero(step < n_act[ep])[0]
        pick = rng.choice(ok, size=min(len(ok), 1500), replace=False)
        for t in sorted(pick):
            task = names[et[ep[t]]]
            x0 = srgb[t].transpose(2, 0, 1).astype(np.float32) / 127.5 - 1
            x1 = rgb[t].transpose(2, 0, 1).astype(np.float32) / 127.5 - 1
            obs_by_task.setdefault(task, []).append(np.concatenate([sf[t].astype(np.float32), x0, x1], 0))
            act_by_task.setdefault(task, []).append(acts[a0[ep[t]] + step[t]])
print('frames', {k: len(v) for k, v in obs_by_task.items()})
for c in ckpts:
    ck = torch.load(c, map_location='cpu', weights_only=False)
    m = N.make_vit(ck.get('config')); m.load_state_dict(T.ema_weights(ck)); m.eval()
    print(c, ck['iter'])
    for task in sorted(obs_by_task):
        o = torch.from_numpy(np.stack(obs_by_task[task])); a = torch.from_numpy(np.stack(act_by_task[task]).astype(np.float32))
        with torch.no_grad():
            out = torch.cat([torch.tanh(m.raw(o[i:i+128]) * m.out_scale) for i in range(0, len(o), 128)])
        p, t = out[:, :3], a[:, :3]
        mv = t.norm(dim=1) > 0.05
        cos = ((p[mv] * t[mv]).sum(1) / (p[mv].norm(dim=1) * t[mv].norm(dim=1)).clamp_min(1e-8))
        g = ((out[:, 3] > 0) == (a[:, 3] > 0)).float().mean()
        close = a[:, 3] > 0
        gc = ((out[close, 3] > 0).float().mean()) if close.any() else float('nan')
        print(f'  {task:16s} n {len(o):5d} cos {cos.mean():.3f} len {p[mv].norm(dim=1).mean() / t[mv].norm(dim=1).mean():.2f} grip {g:.3f} grip|closed {gc:.3f} frac_closed {close.float().mean():.2f}')
