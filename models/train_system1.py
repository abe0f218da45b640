"""Trains the learned System 1 (LTM-S): a ViT-T mapping [y(i, i+k), x_i, x_{i+j}] to the
action taken at i+j (paper eq. 3), supervised by the scripted experts' actions.

The motion input is the simulator's exact y(i, i+k) during training (System 2's forecast at
run time), in model space. j runs over the frames recorded between two System-2 calls.

DAgger: relabelled episodes (`host sim record --policy ltm-s ...`, host/sim/DATASET.md) are used
whatever their outcome, with the states the acting policy visited as input, the expert's motion
from x_i as the motion, and the expert's action at i+j (`expert_actions.npy`) as the target.
Validation stays on the expert's held-out seeds.

System 2's own forecasts (`--forecasts DIR` from forecast_cache.py): with probability
`--forecast-prob` a pair whose x_i has one takes the forecast instead of the exact motion, so
the ViT-T learns from what it is given at run time; validation then also reports the action MSE
with forecasts as input (`val_mse_forecast`).

Run:  models/.venv/bin/python models/train_system1.py --data DATA_DIR --iters 3000
      (data-parallel: models/.venv/bin/torchrun --nproc_per_node N models/train_system1.py ...)
"""
import argparse
import pathlib
import time

import numpy as np
import torch

import ltm_contract as C
import ltm_data
import ltm_nets as N
import ltm_train as T
from forecast_cache import episode_identity, episode_key


class ActionPairs:
    def __init__(self, root, hold_out=5, forecasts=None):
        self.train, self.val = [], []
        n_fc = 0
        for d in ltm_data.episodes(root):
            e = ltm_data.Episode(d)
            # System 2's forecasts from x_i (forecast_cache.py), by frame
            e.forecast = {}
            if forecasts:
                fp = pathlib.Path(forecasts) / episode_key(d)
                if fp.exists():
                    z = np.load(fp)
                    # caches written before the identity was stored have none
                    if "episode" in z.files and str(z["episode"]) != episode_identity(d, e.rgb.shape[0]):
                        raise SystemExit(f"{fp}: forecasts of another recording of {d} (re-run forecast_cache.py with the same --out: it redoes the episodes recorded again)")
                    e.forecast = dict(zip(z["frames"].tolist(), z["flow"]))
                    n_fc += 1
            if e.relabelled:
                if e.meta["seed"] < hold_out:
                    raise SystemExit(f"{d}: a relabelled episode on held-out seed {e.meta['seed']}")
                self.train.append(e)  # its labels are the expert's, solved or not
            elif e.meta.get("success", False):
                (self.val if e.meta["seed"] < hold_out else self.train).append(e)
        if not self.train:
            raise SystemExit(f"no successful episodes under {root}")
        if forecasts and not n_fc:
            raise SystemExit(f"no forecasts for these episodes under {forecasts} (run forecast_cache.py)")
        self.with_forecasts = n_fc
        self.k = self.train[0].meta["k_frames"]
        self.idx = {n: self._index(es) for n, es in (("train", self.train), ("val", self.val))}

    def _index(self, eps):
        out = []
        for ei, e in enumerate(eps):
            steps = e.meta["frame_steps"]
            n_act = e.actions.shape[0]
            for i in range(e.rgb.shape[0]):
                for j in range(self.k):
                    if i + j < e.rgb.shape[0] and steps[i + j] < n_act:
                        out.append((ei, i, i + j, steps[i + j]))
        return out

    def batch(self, n, rng, split="train", forecast_prob=0.0, only_forecast=False):
        """n (obs, action) pairs; with probability `forecast_prob` a pair whose x_i has a cached
        System-2 forecast takes it as the motion input instead of the exact motion
        (`only_forecast`: only such pairs, always with the forecast)."""
        eps, idx = (self.train, self.idx["train"]) if split == "train" else (self.val, self.idx["val"])
        if only_forecast:
            idx = [q for q in idx if q[1] in eps[q[0]].forecast]
            forecast_prob = 1.0
        obs, act = [], []
        for q in rng.integers(len(idx), size=n):
            ei, i, ij, s = idx[q]
            e = eps[ei]
            fc = e.forecast.get(i)
            flow = (fc if fc is not None and rng.random() < forecast_prob else e.flow[i]).astype(np.float32) * 2 - 1
            x0 = e.rgb[i].transpose(2, 0, 1).astype(np.float32) / 127.5 - 1
            x1 = e.rgb[ij].transpose(2, 0, 1).astype(np.float32) / 127.5 - 1
            obs.append(np.concatenate([flow, x0, x1], 0))
            act.append(e.target_actions[s])
        return torch.from_numpy(np.stack(obs)), torch.from_numpy(np.stack(act).astype(np.float32))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", default=str(pathlib.Path(__file__).parent / "runs" / "system1"))
    ap.add_argument("--iters", type=int, default=3000)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=3e-4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--ckpt-every", type=int, default=250)
    ap.add_argument("--resume", default=None)
    ap.add_argument("--forecasts", default=None, help="forecast_cache.py output: System 2's forecasts as motion input")
    ap.add_argument("--forecast-prob", type=float, default=0.5,
                    help="share of the pairs with a cached forecast that take it instead of the exact motion")
    ap.add_argument("--init", default=None, help="start from this checkpoint's weights (fresh optimiser, iteration 0)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    dist = T.Dist()
    torch.manual_seed(0)
    rng = np.random.default_rng(dist.seed(0))
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    data = ActionPairs(a.data, forecasts=a.forecasts)
    print(f"{len(data.train)} train / {len(data.val)} val episodes, {len(data.idx['train'])} pairs"
          + (f", forecasts for {data.with_forecasts} episodes" if a.forecasts else ""), flush=True)
    fc_val = a.forecasts and any(e.forecast for e in data.val)
    model = N.VitT(data.train[0].rgb.shape[1])
    start, log = 0, []
    if a.resume or a.init:
        ck = torch.load(a.resume or a.init, map_location="cpu")
        model.load_state_dict(T.float_weights(ck))
        start, log = (ck.get("iter", 0), ck.get("log", [])) if a.resume else (0, [{"init": a.init}])
    train_model, model = dist.wrap(model)
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=0.05)
    dev = dist.device
    t0 = time.time()
    for it in range(start, a.iters):
        lr = T.cosine_lr(a.lr, it, a.iters, warmup=100)
        T.set_lr(opt, lr)
        obs, act = data.batch(a.batch, rng, forecast_prob=a.forecast_prob if a.forecasts else 0.0)
        obs, act = obs.to(dev), act.to(dev)
        with torch.autocast(dev.type, dtype=torch.bfloat16):
            pred = train_model(obs)
        loss = torch.nn.functional.mse_loss(pred.float(), act)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()
        if it % 25 == 0:
            print(f"it {it} loss {loss.item():.4f} {(time.time() - t0) / max(1, it - start + 1):.2f}s/it", flush=True)
            log.append({"iter": it, "loss": float(loss.item())})
        if ((it + 1) % a.ckpt_every == 0 or it + 1 == a.iters) and dist.main:
            model.eval()
            with torch.no_grad():
                vo, va = data.batch(256, np.random.default_rng(1), split="val") if data.val else data.batch(256, rng)
                vl = float(torch.nn.functional.mse_loss(model(vo.to(dev)).float().cpu(), va))
                rec = {"iter": it + 1, "val_mse": vl}
                if fc_val:  # the same kind of held-out pairs, motion input = System 2's forecast
                    vo, va = data.batch(256, np.random.default_rng(1), split="val", only_forecast=True)
                    rec["val_mse_forecast"] = float(torch.nn.functional.mse_loss(model(vo.to(dev)).float().cpu(), va))
            model.train()
            log.append(rec)
            T.save_checkpoint(out, {"model": model.state_dict(), "iter": it + 1, "log": log, "args": vars(a)}, log)
            print(f"checkpoint {it + 1}: " + ", ".join(f"{k} {v:.4f}" for k, v in rec.items() if k != "iter"), flush=True)
    dist.close()


if __name__ == "__main__":
    main()
