"""Trains the learned System 1 (LTM-S): a ViT-T mapping [y(i, i+k), x_i, x_{i+j}] to the
action taken at i+j (paper eq. 3), supervised by the scripted experts' actions.

The motion input is the simulator's exact y(i, i+k) during training (System 2's forecast at
run time), in model space. j runs over the frames recorded between two System-2 calls.

DAgger: relabelled episodes (`host sim record --policy ltm-s ...`, host/sim/DATASET.md) are used
whatever their outcome, with the states the acting policy visited as input, the expert's motion
from x_i as the motion, and the expert's action at i+j (`expert_actions.npy`) as the target.
Validation stays on the expert's held-out seeds.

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


class ActionPairs:
    def __init__(self, root, hold_out=5):
        self.train, self.val = [], []
        for d in ltm_data.episodes(root):
            e = ltm_data.Episode(d)
            if e.relabelled:
                if e.meta["seed"] < hold_out:
                    raise SystemExit(f"{d}: a relabelled episode on held-out seed {e.meta['seed']}")
                self.train.append(e)  # its labels are the expert's, solved or not
            elif e.meta.get("success", False):
                (self.val if e.meta["seed"] < hold_out else self.train).append(e)
        if not self.train:
            raise SystemExit(f"no successful episodes under {root}")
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

    def batch(self, n, rng, split="train"):
        eps, idx = (self.train, self.idx["train"]) if split == "train" else (self.val, self.idx["val"])
        obs, act = [], []
        for q in rng.integers(len(idx), size=n):
            ei, i, ij, s = idx[q]
            e = eps[ei]
            flow = e.flow[i].astype(np.float32) * 2 - 1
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
    ap.add_argument("--init", default=None, help="start from this checkpoint's weights (fresh optimiser, iteration 0)")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    dist = T.Dist()
    torch.manual_seed(0)
    rng = np.random.default_rng(dist.seed(0))
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    data = ActionPairs(a.data)
    print(f"{len(data.train)} train / {len(data.val)} val episodes, {len(data.idx['train'])} pairs", flush=True)
    model = N.VitT(data.train[0].rgb.shape[1])
    start, log = 0, []
    if a.resume:
        ck = torch.load(a.resume, map_location="cpu")
        model.load_state_dict({k: v.float() for k, v in ck["model"].items()})
        start, log = ck.get("iter", 0), ck.get("log", [])
    elif a.init:
        ck = torch.load(a.init, map_location="cpu")
        model.load_state_dict({k: v.float() for k, v in ck["model"].items()})
        log = [{"init": a.init}]
    train_model, model = dist.wrap(model)
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=0.05)
    dev = dist.device
    t0 = time.time()
    for it in range(start, a.iters):
        lr = T.cosine_lr(a.lr, it, a.iters, warmup=100)
        T.set_lr(opt, lr)
        obs, act = data.batch(a.batch, rng)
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
            model.train()
            log.append({"iter": it + 1, "val_mse": vl})
            T.save_checkpoint(out, {"model": model.state_dict(), "iter": it + 1, "log": log, "args": vars(a)}, log)
            print(f"checkpoint {it + 1}: val mse {vl:.4f}", flush=True)
    dist.close()


if __name__ == "__main__":
    main()
