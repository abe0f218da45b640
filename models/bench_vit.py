"""Training throughput of ViT-T candidates for LTM-S's System 1 on this CPU (issue 20).

For each: parameters, forward GFLOP per sample (torch's FLOP counter) and training samples/s
(forward + backward + AdamW step, fp32, batch --batch, --threads threads; with --bf16 also under
bf16 autocast, as `train_vit.py --bf16` trains). Prints a Markdown table; --out also writes it with
the CPU's name and flags.

Run:  models/.venv/bin/python models/bench_vit.py --threads 1 --out models/bench_vit.md
      models/.venv/bin/python models/bench_vit.py --threads 1 --bf16 --only vit-small   # fp32 against bf16
"""
import argparse
import pathlib
import time

import torch

import ltm_contract as C
import ltm_nets as N
from bench_system2 import cpu_line

CANDIDATES = {
    "patch 8, 6 layers, width 192 (today)": dict(patch=8, depth=6, dim=192, heads=3),
    "patch 16, 12 layers, width 192 (the paper's)": dict(patch=16, depth=12, dim=192, heads=3),
    "patch 16, 6 layers, width 192": dict(patch=16, depth=6, dim=192, heads=3),
    "patch 8, 4 layers, width 192": dict(patch=8, depth=4, dim=192, heads=3),
    "patch 8, 6 layers, width 128": dict(patch=8, depth=6, dim=128, heads=2),
    "vit-small: patch 8, 4 layers, width 128": dict(patch=8, depth=4, dim=128, heads=2),
}


def gflop(model, side):
    from torch.utils.flop_counter import FlopCounterMode

    with FlopCounterMode(display=False) as fc, torch.no_grad():
        model(torch.randn(1, C.VIT_IN_CHANNELS, side, side))
    return fc.get_total_flops() / 1e9


def train_rate(model, batch, side, iters, bf16=False):
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    x = torch.randn(batch, C.VIT_IN_CHANNELS, side, side)
    tgt = torch.rand(batch, C.ACTION_DIM) * 2 - 1

    def step():
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            out = model(x)
        loss = (out.float() - tgt).pow(2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    for _ in range(2):
        step()
    t0 = time.perf_counter()
    for _ in range(iters):
        step()
    return batch * iters / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--iters", type=int, default=5)
    ap.add_argument("--side", type=int, default=C.PROFILE_64)
    ap.add_argument("--out", default=None)
    ap.add_argument("--bf16", action="store_true", help="also measure bf16 autocast")
    ap.add_argument("--only", default=None, help="only the candidates whose name contains this")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    rows, base = [], None
    for name, cfg in CANDIDATES.items():
        if a.only and a.only not in name:
            continue
        m = N.VitT(a.side, grip_logit=True, **cfg)
        p, g = N.n_params(m), gflop(m, a.side)
        r = train_rate(m, a.batch, a.side, a.iters)
        r16 = train_rate(m, a.batch, a.side, a.iters, bf16=True) if a.bf16 else float("nan")
        base = base or r
        rows.append((name, p, g, r, r16))
        print(f"{name}: {p:,} params, {g:.3f} GFLOP, {r:.1f} samples/s fp32, {r16:.1f} bf16", flush=True)
    if not rows:
        raise SystemExit(f"no candidate's name contains {a.only!r}: {', '.join(CANDIDATES)}")
    lines = [f"ViT-T training throughput: batch {a.batch}, {a.side} px, {a.threads} threads, forward + backward + "
             f"AdamW; {cpu_line()}; torch {torch.__version__}.", "",
             "| candidate | params | GFLOP / sample (fwd) | samples/s fp32 | samples/s bf16 autocast | x first (fp32) |",
             "|---|---|---|---|---|---|"]
    lines += [f"| {n} | {p:,} | {g:.3f} | {r:.1f} | {r16:.1f} | {r / base:.2f} |" for n, p, g, r, r16 in rows]
    print("\n".join(lines))
    if a.out:
        pathlib.Path(a.out).write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
