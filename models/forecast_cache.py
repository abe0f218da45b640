"""System-2 forecasts for System-1 training: runs a System-2 checkpoint over recorded episodes,
the way the controller calls it (every `--every` frames, i.e. every k control steps; zero
previous motion at the first call, afterwards the recorded y(i, i-k); the episode's own
instruction; DDIM from seeded noise), and stores each episode's forecasts so `train_system1.py
--forecasts DIR` can show the ViT-T what System 2 really gives it instead of the exact motion.

Run:  models/.venv/bin/python models/forecast_cache.py --data models/data/sim64,models/data/dagger64_s \\
          --model models/runs/student_dagger/ckpt.pt --out models/data/forecasts/student_dagger
Writes OUT/<root name>/<task>/<camera>/<seed>.npz with `frames` [F] (frame indices) and `flow`
[F,2,H,W] (f16, the dataset's [0,1] encoding, like flow.npy) plus OUT/cache.json (model, steps,
settings). Resumable: an episode whose file exists (and was made from the same recording) is
skipped; files are written atomically.
Each file also holds `episode`, the identity of the episode it was made from (episode_identity:
sha256 of its meta.json and frame count), which train_system1.py checks, so forecasts of an
episode that was since recorded again are refused instead of silently paired with new frames.
"""
import argparse
import hashlib
import json
import pathlib
import time

import numpy as np
import torch

import ltm_data
import ltm_nets as N
import ltm_train as T
from distill_system2 import sample


def episode_key(d):
    d = pathlib.Path(d)
    return pathlib.Path(d.parents[2].name) / d.parents[1].name / d.parent.name / f"{d.name}.npz"


def episode_identity(d, n_frames):
    """sha256 of an episode's meta.json bytes and its frame count: changes when it is recorded again."""
    h = hashlib.sha256((pathlib.Path(d) / "meta.json").read_bytes())
    h.update(str(int(n_frames)).encode())
    return h.hexdigest()


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True, help="dataset roots, comma-separated")
    ap.add_argument("--model", required=True, help="System-2 checkpoint (.pt)")
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--steps-offset", type=int, default=0, help="added to every DDIM timestep (the shipped student: --steps 2 --steps-offset 250)")
    ap.add_argument("--every", type=int, default=None, help="frames between forecasts (default: k_frames)")
    ap.add_argument("--out", required=True)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--seeds", default=None, help="only episodes with seed in A..B (half-open)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    import text_encoder

    ck = torch.load(a.model, map_location="cpu")
    pred, scale = ck.get("prediction", "epsilon"), T.signal_scale(ck)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    settings = {"model": a.model, "iter": ck.get("iter"), "steps": a.steps, "steps_offset": a.steps_offset,
                "prediction": pred, "signal_scale": scale}
    cj = out / "cache.json"
    stored = json.loads(cj.read_text()) if cj.exists() else None
    if stored is not None and {k: stored.get(k, 0 if k == "steps_offset" else None) for k in settings} != settings:
        raise SystemExit(f"{out} holds forecasts of another model or setting ({cj}); use a new --out")
    cj.write_text(json.dumps(settings, indent=1) + "\n")
    lo, hi = (int(x) for x in a.seeds.split("..")) if a.seeds else (0, 1 << 30)
    def cached(d):
        """Forecasts of this very recording exist (files from before identities were stored count)."""
        p = out / episode_key(d)
        if not p.exists():
            return False
        z = np.load(p)
        n = np.load(pathlib.Path(d) / "rgb.npy", mmap_mode="r").shape[0]
        return "episode" not in z.files or str(z["episode"]) == episode_identity(d, n)

    eps = [d for d in ltm_data.episodes(a.data)
           if lo <= json.loads((d / "meta.json").read_text())["seed"] < hi and not cached(d)]
    unet = None
    t0, n_done = time.time(), 0
    for d in eps:
        e = ltm_data.Episode(d)
        if unet is None:
            unet = N.make_unet(e.rgb.shape[1])
            unet.load_state_dict(T.float_weights(ck))
            unet.eval()
        k = e.meta["k_frames"]
        frames = np.arange(0, e.rgb.shape[0], a.every or k)
        text = torch.from_numpy(text_encoder.embed([e.meta["instruction"]])[0]).view(1, 1, -1)
        flows = []
        for b in range(0, len(frames), a.batch):
            fr = frames[b:b + a.batch]
            rgb, prev = ltm_data.system2_condition(e.rgb[fr], e.flow_prev[fr], fr, k)
            cond = torch.cat([rgb, prev * scale], 1)
            gen = torch.Generator().manual_seed(int(e.meta["seed"]) * 1000 + b)
            with torch.no_grad():
                x = sample(unet, cond, text.expand(len(fr), -1, -1), a.steps, pred, gen, scale=scale,
                           offset=a.steps_offset)
            flows.append(((x.clamp(-1, 1) + 1) / 2).numpy().astype(np.float16))
        p = out / episode_key(d)
        p.parent.mkdir(parents=True, exist_ok=True)
        tmp = p.with_suffix(".partial.npz")
        np.savez(tmp, frames=frames, flow=np.concatenate(flows), episode=episode_identity(d, e.rgb.shape[0]))
        tmp.replace(p)
        n_done += len(frames)
        print(f"{episode_key(d)}: {len(frames)} forecasts, {(time.time() - t0) / n_done * 1e3:.0f} ms each", flush=True)


if __name__ == "__main__":
    main()
