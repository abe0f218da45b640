"""Trains the System-2 teacher: a conditional U-Net that forecasts pixel motion
y(i, i+k) from (x_i, y(i, i-k), sentence), with the DDPM epsilon objective
(paper §3.2 and appendix "Diffusion Model Details").

- 1000 training steps, linear betas 1e-4..0.02 (diffusers DDPMScheduler defaults: the same
  schedule the core's DDIM sampler uses);
- targets and conditions in model space (ltm_contract; flow / (MOTION_RANGE * side)), times
  --signal-scale: model-space motion has std ~0.065 (most pixels are static), so at scale 1 the
  signal drowns in unit noise for almost every timestep (SNR < 0.01 above t ~ 150) and the
  sampler must create the whole forecast in its last step; scale 8 brings the data std to ~0.5
  (Chen 2023, "On the importance of noise scheduling"; EDM's sigma_data). The core divides the
  sample by the same scale (manifest `signal_scale`);
- previous motion is corrupted with 50 % chance (a random amount of Gaussian noise), and is
  zero motion at the first forecast of an episode;
- frame pairs without motion are filtered out, except the episode ends, which are kept with a
  zero-motion target so that finished tasks map to no motion;
- bf16 autocast on CPU, Adam, checkpoints every --ckpt-every iterations (resumable).

Run:  models/.venv/bin/python models/train_system2.py --data DATA_DIR --iters 4000
      (data-parallel: models/.venv/bin/torchrun --nproc_per_node N models/train_system2.py ...)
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


def ddpm_alphas():
    betas = torch.linspace(C.BETA_START, C.BETA_END, C.TRAIN_TIMESTEPS, dtype=torch.float32)
    return torch.cumprod(1.0 - betas, dim=0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", default=str(pathlib.Path(__file__).parent / "runs" / "system2"))
    ap.add_argument("--iters", type=int, default=4000)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--lr", type=float, default=2e-4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--ckpt-every", type=int, default=200)
    ap.add_argument("--resume", default=None, help="checkpoint .pt to resume from")
    ap.add_argument("--init", default=None, help="checkpoint .pt whose weights start a new run (fresh optimiser, iteration 0)")
    ap.add_argument("--signal-scale", type=float, default=8.0, help="model-space motion is multiplied by this in the diffusion")
    ap.add_argument("--fp32", action="store_true", help="disable bf16 autocast")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--hold-out", type=int, default=5, help="episodes per (task) held out for validation")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    dist = T.Dist()
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(dist.seed(a.seed))
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    data = ltm_data.System2Pairs(a.data, hold_out=a.hold_out, seed=a.seed)
    print(f"data: {data.describe()}", flush=True)

    model = N.make_unet(data.size)
    start = 0
    log = []
    ck = torch.load(a.resume, map_location="cpu") if a.resume else None
    if ck and abs(T.signal_scale(ck) - a.signal_scale) > 1e-9:
        raise SystemExit(f"--signal-scale {a.signal_scale} != the resumed run's {T.signal_scale(ck)}")
    if a.init:
        model.load_state_dict(T.float_weights(torch.load(a.init, map_location="cpu")))
        print(f"weights from {a.init}", flush=True)
    if ck:
        model.load_state_dict(T.float_weights(ck))
    train_model, model = dist.wrap(model)
    dev = dist.device
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=1e-4)
    if ck:
        if "opt" in ck:
            opt.load_state_dict(ck["opt"])
        start = ck.get("iter", 0)
        log = ck.get("log", [])
        print(f"resumed from {a.resume} at iteration {start}", flush=True)
    ac = ddpm_alphas()
    model.train()
    t0 = time.time()
    for it in range(start, a.iters):
        lr = T.cosine_lr(a.lr, it, a.iters, warmup=200)
        T.set_lr(opt, lr)
        rgb, prev, target, text = (v.to(dev) for v in data.batch(a.batch, rng, train=True))
        prev, target = prev * a.signal_scale, target * a.signal_scale
        noise = torch.randn_like(target)
        t = torch.randint(0, C.TRAIN_TIMESTEPS, (target.shape[0],), device=dev)
        at = ac.to(dev)[t].view(-1, 1, 1, 1)
        noisy = at.sqrt() * target + (1 - at).sqrt() * noise
        x = torch.cat([noisy, rgb, prev], dim=1)
        with torch.autocast(dev.type, dtype=torch.bfloat16, enabled=not a.fp32):
            pred = train_model(x, t, encoder_hidden_states=text, return_dict=False)[0]
        loss = torch.nn.functional.mse_loss(pred.float(), noise)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        if it % 20 == 0:
            el = time.time() - t0
            print(f"it {it} loss {loss.item():.4f} lr {lr:.2e} {el / max(1, it - start + 1):.2f}s/it", flush=True)
            log.append({"iter": it, "loss": float(loss.item()), "elapsed_s": el})
        if ((it + 1) % a.ckpt_every == 0 or it + 1 == a.iters) and dist.main:
            val = data.val_loss(model.cpu(), ac, rng, scale=a.signal_scale)
            model.to(dev)
            log.append({"iter": it + 1, "val_loss": val})
            ck = {"model": model.state_dict(), "opt": opt.state_dict(), "iter": it + 1, "log": log, "args": vars(a)}
            T.save_checkpoint(out, ck, log)
            print(f"checkpoint at {it + 1}: val loss {val:.4f}", flush=True)
    dist.close()


if __name__ == "__main__":
    main()
