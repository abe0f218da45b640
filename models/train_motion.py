"""Trains the fast System 2 (`ltm_nets.MotionUNet`) on shards from `shard_data.py` (issue 19).

Objective: the network is a few-step v-prediction model sampled by the core's DDIM at fixed
timesteps (default one call at t = 999, where the input is pure noise and the x0 estimate is
the forecast). Each training sample takes one of those steps, its input noised as the sampler
sees it (pure noise at the first step), and the loss is a robust end-point error in pixels of
the step's x0 estimate, sqrt(|x0_hat - x0|^2 + 0.01), with pixels whose true motion exceeds
`--moving-threshold-px` weighted 1 + `--moving-weight`. The motion is multiplied by
`--signal-scale` (the manifest records it; the core's sampler applies it) so that moving
motion has about unit spread. Learning rate: constant after a short warm-up, cosine cool-down
over the last `--cooldown` fraction of `--iters`. EMA weights are kept, validated and exported.

Data: every shard under `--shards` (comma-separated folders, each optionally `folder:weight` to
draw its pairs more often, as DAgger shards are), memory-mapped; the folder list is rescanned every `--rescan-every` iterations, so shards recorded while training runs join it.
The previous motion is corrupted as in the paper (50 %: Gaussian noise of random amount) and,
with `--prev-short` probability, shortened to a random fraction (an early replan gives the
controller 2..k steps of previous motion, not k; the recorded prev motion spans k, so a shorter
one is approximated by scaling it).

Run:  models/.venv/bin/python models/train_motion.py --shards models/data/shards/train \\
          --val-shards models/data/shards/val --out models/runs/motion --threads 1
Checkpoints atomically every `--ckpt-minutes`; `--resume runs/motion/ckpt.pt` continues (also
from a committed fp16 resume file, without optimiser state).
"""
import argparse
import json
import math
import pathlib
import time

import numpy as np
import torch

import ltm_contract as C
import ltm_nets as N
import ltm_train as T
from distill_system2 import a_of, ddim_step, gripper_means, leading


class ShardPool:
    """Random pairs from memory-mapped shards; `rescan()` adds shards that appeared since.

    `roots` is a comma-separated list of folders, each optionally `folder:weight`: a pair under a
    root of weight w is drawn w times as often as one under a root of weight 1 (e.g. DAgger shards,
    few but from the states the loop visits)."""

    def __init__(self, roots, first_weight=1.0):
        self.first_weight = float(first_weight)
        if not self.first_weight > 0:
            raise SystemExit(f"--first-weight must be > 0, got {first_weight}")
        self.roots = T.shard_roots(roots)
        self.shards, self.names, self.weights = [], set(), []
        self.rescan()
        if not self.shards:
            raise SystemExit(f"no shards under {roots} (write some with models/shard_data.py)")

    def rescan(self):
        added = 0
        for r, weight in self.roots:
            for d in sorted(r.glob("shard_*")):
                if d.name.endswith(".partial") or d.name in self.names or not (d / "meta.json").exists():
                    continue
                m = json.loads((d / "meta.json").read_text())
                if abs(m["motion_range"] - C.MOTION_RANGE) > 1e-6:
                    raise SystemExit(f"{d}: motion_range {m['motion_range']} != contract {C.MOTION_RANGE}")
                s = {k: T.load_random_access(d / f"{k}.npy") for k in ("rgb", "target", "prev", "grip", "task")}
                s["meta"] = m
                # an episode's first forecast: no previous motion (zero), the least-informed state
                n = len(s["task"])
                s["first"] = np.concatenate([np.flatnonzero(~np.asarray(s["prev"][i:i + 1024]).reshape(min(1024, n - i), -1).any(1)) + i
                                             for i in range(0, n, 1024)]) if n else np.zeros(0, np.int64)
                self.shards.append(s)
                self.weights.append(weight)
                self.names.add(d.name)
                added += 1
        self.sizes = np.array([len(s["task"]) for s in self.shards])
        self.firsts = np.array([len(s["first"]) for s in self.shards])
        self.side = self.shards[0]["meta"]["size"] if self.shards else None
        return added

    def captions(self):
        return sorted({c for s in self.shards for caps in s["meta"]["tasks"] for c in caps})

    def __len__(self):
        return int(self.sizes.sum())

    def describe(self):
        seeds = sorted({x for s in self.shards for x in s["meta"]["seeds"]})
        eps = sum(len(s["meta"]["episodes"]) for s in self.shards)
        span = f"seeds {seeds[0]}..{seeds[-1]}" if seeds else "no seeds"
        heavy = sum(int(s) for s, w in zip(self.sizes, self.weights) if w != 1.0)
        extra = f" ({heavy} of them weighted)" if heavy else ""
        extra += f", {int(self.firsts.sum())} first forecasts (x{self.first_weight:g})"
        return f"{len(self.shards)} shards, {eps} episodes, {len(self)} pairs{extra}, {span}"

    def batch(self, n, rng, text_of):
        """(rgb [n,3,H,W] in [-1,1], prev [n,2,H,W], target [n,2,H,W], text [n,1,384], grip [n,H,W])."""
        fw = self.first_weight
        mass = self.sizes + (fw - 1.0) * self.firsts  # a first pair counts fw times
        p = mass * np.array(self.weights)
        p = p / p.sum()
        which = rng.choice(len(self.shards), size=n, p=p)
        rgb, tgt, prev, grip, text = [], [], [], [], []
        for si in which:
            s = self.shards[si]
            nf = len(s["first"])
            if nf and rng.random() < fw * nf / mass[si]:
                i = int(s["first"][int(rng.integers(nf))])
            else:  # any other pair (rejecting the first ones, few)
                while True:
                    i = int(rng.integers(len(s["task"])))
                    k = int(np.searchsorted(s["first"], i))
                    if nf == len(s["task"]) or k == nf or s["first"][k] != i:
                        break
            rgb.append(s["rgb"][i]), tgt.append(s["target"][i]), prev.append(s["prev"][i]), grip.append(s["grip"][i])
            caps = s["meta"]["tasks"][int(s["task"][i])]
            text.append(text_of[caps[int(rng.integers(len(caps)))]])
        rgb = torch.from_numpy(np.stack(rgb)).permute(0, 3, 1, 2).float() / 127.5 - 1.0
        tgt = torch.from_numpy(np.stack(tgt).astype(np.float32))
        prev = torch.from_numpy(np.stack(prev).astype(np.float32))
        text = torch.from_numpy(np.stack(text)).unsqueeze(1)
        return rgb, prev, tgt, text, torch.from_numpy(np.stack(grip).astype(bool))


def corrupt_prev(prev, rng, short_p):
    n = prev.shape[0]
    if short_p > 0:
        s = torch.from_numpy(np.where(rng.random(n) < short_p, rng.uniform(0.2, 1.0, n), 1.0).astype(np.float32))
        prev = prev * s.view(-1, 1, 1, 1)
    m = torch.from_numpy(rng.random(n) < 0.5).view(-1, 1, 1, 1)
    amount = torch.from_numpy(rng.random(n).astype(np.float32)).view(-1, 1, 1, 1)
    return torch.where(m, prev + amount * torch.randn_like(prev), prev)


def robust_epe(x0_hat, x0, w, px):
    """Weighted mean of sqrt(|d|^2 + 0.01), d in pixels."""
    d2 = ((x0_hat - x0) * px).pow(2).sum(1, keepdim=True)
    return (w * (d2 + 0.01).sqrt()).sum() / w.sum()


@torch.no_grad()
def forecast(model, rgb, prev, text, steps, offset, scale, seed=7, chunk=64):
    """The core's sampler: DDIM v-prediction from seeded noise; returns model-space motion."""
    outs = []
    g = torch.Generator().manual_seed(seed)
    ts = leading(steps, offset)
    for i in range(0, rgb.shape[0], chunk):
        r, p, tx = rgb[i:i + chunk], prev[i:i + chunk] * scale, text[i:i + chunk]
        x = torch.randn(r.shape[0], 2, r.shape[2], r.shape[3], generator=g)
        for j, t in enumerate(ts):
            tp = ts[j + 1] if j + 1 < len(ts) else -1
            out = model(torch.cat([x, r, p], 1), torch.full((r.shape[0],), t), tx).float()
            x = ddim_step(out, x, t, tp, "v_prediction", scale)
        outs.append(x / scale)
    return torch.cat(outs)


def motion_metrics(pred, tgt, grip, side):
    """EPE all / moving (|true| > 0.5 px), gripper EPE, and on pairs where the gripper's mean
    true motion exceeds 0.5 px: mean and median angle (deg) between forecast and true mean
    gripper motion, median length ratio, and the fraction forecast as still (< 0.25 px)."""
    px = C.MOTION_RANGE * side
    d = ((pred - tgt) * px).pow(2).sum(1).sqrt()
    mov = (tgt * px).pow(2).sum(1).sqrt() > 0.5
    angles, ratios, still = [], [], []
    for mp, mt in gripper_means(pred, tgt, grip, px):
        c = float(torch.dot(mp, mt) / (mp.norm() * mt.norm() + 1e-9))
        angles.append(math.degrees(math.acos(max(-1.0, min(1.0, c)))))
        ratios.append(float(mp.norm() / mt.norm()))
        still.append(float(mp.norm() < 0.25))
    nan = float("nan")
    return {
        "epe_px": float(d.mean()),
        "epe_moving_px": float(d[mov].mean()) if mov.any() else nan,
        "epe_gripper_px": float(d[grip].mean()) if grip.any() else nan,
        "grip_angle_mean_deg": float(np.mean(angles)) if angles else nan,
        "grip_angle_median_deg": float(np.median(angles)) if angles else nan,
        "grip_len_ratio_median": float(np.median(ratios)) if ratios else nan,
        "grip_still_frac": float(np.mean(still)) if still else nan,
        "grip_pairs": len(angles),
    }


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shards", required=True)
    ap.add_argument("--val-shards", required=True)
    ap.add_argument("--out", default=str(pathlib.Path(__file__).parent / "runs" / "motion"))
    ap.add_argument("--widths", default="64,96,160")
    ap.add_argument("--unshuffle", type=int, default=2)
    ap.add_argument("--depth", type=int, default=1)
    ap.add_argument("--no-attention", action="store_true")
    ap.add_argument("--steps", type=int, default=1, help="DDIM calls per forecast (the manifest's steps)")
    ap.add_argument("--steps-offset", type=int, default=999, help="diffusers steps_offset: 1 step at 999 = pure noise in")
    ap.add_argument("--signal-scale", type=float, default=8.0)
    ap.add_argument("--iters", type=int, default=100000)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--cooldown", type=float, default=0.1, help="fraction of --iters of cosine decay at the end")
    ap.add_argument("--ema", type=float, default=0.999)
    ap.add_argument("--moving-weight", type=float, default=5.0)
    ap.add_argument("--moving-threshold-px", type=float, default=0.5)
    ap.add_argument("--first-weight", type=float, default=1.0,
                    help="draw an episode's first-forecast pairs (zero previous motion) this many times as often")
    ap.add_argument("--grip-weight", type=float, default=0.0,
                    help="extra loss weight on the gripper's pixels (hand and fingers): LTM-H's grip follows their forecast")
    ap.add_argument("--prev-short", type=float, default=0.25)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--ckpt-minutes", type=float, default=10.0)
    ap.add_argument("--rescan-every", type=int, default=500)
    ap.add_argument("--val", type=int, default=512, help="held-out pairs for the metrics")
    ap.add_argument("--resume", default=None)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stop-after-minutes", type=float, default=None, help="checkpoint and exit after this long")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    config = {"widths": [int(x) for x in a.widths.split(",")], "unshuffle": a.unshuffle, "depth": a.depth,
              "attention": not a.no_attention}
    start, log, ck = 0, [], None
    warm_from = 0  # the warm-up restarts where a run resumes without optimiser state (a resume file)
    if a.resume:
        ck = torch.load(a.resume, map_location="cpu")
        config = {k: v for k, v in ck["config"].items() if k != "arch"} if "config" in ck else config
    model = N.MotionUNet(**{k: (tuple(v) if k == "widths" else v) for k, v in config.items() if k in
                            ("widths", "unshuffle", "depth", "heads", "cond_dim", "attention")})
    ema = N.MotionUNet(**{k: (tuple(v) if k == "widths" else v) for k, v in config.items() if k in
                          ("widths", "unshuffle", "depth", "heads", "cond_dim", "attention")})
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=1e-4, betas=(0.9, 0.99))
    if ck is not None:
        model.load_state_dict(T.float_weights(ck))
        ema.load_state_dict({k: v.float() for k, v in ck.get("ema", ck["model"]).items()})
        start, log = ck.get("iter", 0), ck.get("log", [])
        if "opt" in ck:
            opt.load_state_dict(ck["opt"])
        else:
            warm_from = start
        for key in ("steps", "steps_offset", "signal_scale"):
            if key in ck and ck[key] != getattr(a, key):
                raise SystemExit(f"--resume {a.resume}: trained with {key} {ck[key]}, asked for {getattr(a, key)}")
        print(f"resumed at {start} from {a.resume}", flush=True)
    else:
        ema.load_state_dict(model.state_dict())
    ema.requires_grad_(False).eval()
    print(f"model: {N.n_params(model):,} params, {model.config}", flush=True)

    import text_encoder

    pool, val = ShardPool(a.shards, a.first_weight), ShardPool(a.val_shards)
    side = pool.side
    caps = sorted(set(pool.captions()) | set(val.captions()))
    text_of = dict(zip(caps, text_encoder.embed(caps)))
    print(f"train: {pool.describe()}\nval:   {val.describe()}", flush=True)
    vb = val.batch(a.val, np.random.default_rng(123), text_of)
    S, px = a.signal_scale, C.MOTION_RANGE * side
    ts = torch.tensor(leading(a.steps, a.steps_offset))
    rng = np.random.default_rng(a.seed + start)

    def validate(net):
        return motion_metrics(forecast(net, vb[0], vb[1], vb[3], a.steps, a.steps_offset, S), vb[2], vb[4], side)

    def checkpoint(it, metrics):
        log.append({"iter": it, "wall_s": time.time() - t_start + wall0, **metrics})
        state = {"model": model.state_dict(), "ema": ema.state_dict(), "opt": opt.state_dict(), "iter": it,
                 "log": log, "args": vars(a), "config": model.config, "prediction": "v_prediction",
                 "steps": a.steps, "steps_offset": a.steps_offset, "signal_scale": S}
        T.save_checkpoint(out, state, log)
        print(f"checkpoint at {it}: " + ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                                                   for k, v in metrics.items()), flush=True)

    if start == 0:
        m0 = motion_metrics(torch.zeros_like(vb[2]), vb[2], vb[4], side)
        log.append({"iter": 0, "zero_motion": m0})
        print(f"zero motion: {m0}", flush=True)
    wall0 = log[-1].get("wall_s", 0.0) if log else 0.0
    t_start = time.time()
    last_ck = time.time()
    seen = 0
    t_rate = time.time()
    model.train()
    it = start
    for it in range(start, a.iters):
        cool_at = int(a.iters * (1 - a.cooldown))
        lr = a.lr * min(1.0, (it - warm_from + 1) / a.warmup)
        if it >= cool_at:
            lr *= 0.5 * (1 + math.cos(math.pi * (it - cool_at) / max(1, a.iters - cool_at)))
        T.set_lr(opt, lr)
        rgb, prev, x0, text, grip = pool.batch(a.batch, rng, text_of)
        prev = corrupt_prev(prev, rng, a.prev_short)
        n = torch.from_numpy(rng.integers(len(ts), size=a.batch))
        t = ts[n]
        at = a_of(t)
        eps = torch.randn_like(x0)
        first = (n == 0).view(-1, 1, 1, 1)
        xt = torch.where(first, eps, at.sqrt() * x0 * S + (1 - at).sqrt() * eps)
        moving = (x0 * px).pow(2).sum(1, keepdim=True).sqrt() > a.moving_threshold_px
        w = 1.0 + a.moving_weight * moving.float()
        if a.grip_weight:
            w = w + a.grip_weight * grip.unsqueeze(1).float()
        v = model(torch.cat([xt, rgb, prev * S], 1), t, text)
        x0_hat = (at.sqrt() * xt - (1 - at).sqrt() * v) / S
        loss = robust_epe(x0_hat, x0, w, px)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        gn = torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        T.ema_update(ema, model, it, a.ema)
        seen += a.batch
        if it % 50 == 0:
            rate = seen / max(1e-9, time.time() - t_rate)
            seen, t_rate = 0, time.time()
            print(f"it {it} loss {loss.item():.3f} px gnorm {float(gn):.2f} lr {lr:.2e} {rate:.1f} samples/s", flush=True)
            log.append({"iter": it, "loss_px": float(loss.item()), "lr": lr, "samples_per_s": rate,
                        "wall_s": time.time() - t_start + wall0})
        if (it + 1) % a.rescan_every == 0:
            added = pool.rescan()
            if added:
                print(f"{added} new shards: {pool.describe()}", flush=True)
        stop = a.stop_after_minutes is not None and time.time() - t_start > 60 * a.stop_after_minutes
        if time.time() - last_ck > 60 * a.ckpt_minutes or it + 1 == a.iters or stop:
            checkpoint(it + 1, validate(ema))
            last_ck = time.time()
            if stop:
                break


if __name__ == "__main__":
    main()
