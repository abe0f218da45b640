"""Training throughput of System-2 candidates on this CPU (issue 19, item 1).

For each candidate: parameters, forward GFLOP per sample (torch's FLOP counter), and training
samples/s (forward + backward + AdamW step, batch --batch, --threads threads) in fp32 and, with
--bf16, under bf16 autocast. Prints a Markdown table; --out also writes it with the CPU's name
and flags so a table from another machine is never mistaken for this one's.

Run:  models/.venv/bin/python models/bench_system2.py --threads 2 --out models/bench_system2.md
"""
import argparse
import pathlib
import platform
import time

import torch

import ltm_contract as C
import ltm_nets as N

CANDIDATES = {
    "diffusers U-Net 32/64/96 (today)": lambda: N.make_system2(None),
    "motion U-Net u2 64/96/160 + attn": lambda: N.MotionUNet((64, 96, 160), unshuffle=2),
    "motion U-Net u2 48/96/144 + attn": lambda: N.MotionUNet((48, 96, 144), unshuffle=2),
    "motion U-Net u2 64/96/160, no attn": lambda: N.MotionUNet((64, 96, 160), unshuffle=2, attention=False),
    "motion U-Net u4 96/160/256 + attn": lambda: N.MotionUNet((96, 160, 256), unshuffle=4),
    "motion U-Net u2 64/128/192 depth 2": lambda: N.MotionUNet((64, 128, 192), unshuffle=2, depth=2),
}


def cpu_line():
    try:
        txt = pathlib.Path("/proc/cpuinfo").read_text()
        name = next(l.split(":", 1)[1].strip() for l in txt.splitlines() if l.startswith("model name"))
        flags = next(l.split(":", 1)[1].split() for l in txt.splitlines() if l.startswith("flags"))
        isa = [f for f in ("avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16") if f in flags]
        return f"{name}, {' '.join(isa)}"
    except (OSError, StopIteration):
        return platform.processor()


def gflop(model, side):
    from torch.utils.flop_counter import FlopCounterMode

    x = torch.randn(1, C.UNET_IN_CHANNELS, side, side)
    with FlopCounterMode(display=False) as fc, torch.no_grad():
        model(x, torch.tensor([999]), torch.randn(1, 1, C.TEXT_EMBED_DIM))
    return fc.get_total_flops() / 1e9


def train_rate(model, batch, side, iters, bf16, channels_last=False, compile_=False):
    m = model
    if channels_last:
        m = m.to(memory_format=torch.channels_last)
    if compile_:
        m = torch.compile(m)
    opt = torch.optim.AdamW(model.parameters(), lr=1e-4)
    x = torch.randn(batch, C.UNET_IN_CHANNELS, side, side)
    if channels_last:
        x = x.contiguous(memory_format=torch.channels_last)
    t = torch.full((batch,), 999)
    text = torch.randn(batch, 1, C.TEXT_EMBED_DIM)
    tgt = torch.randn(batch, 2, side, side)

    def step():
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=bf16):
            out = m(x, t, text).float()
        loss = (out - tgt).pow(2).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        opt.step()

    for _ in range(2):  # warm-up (and compilation)
        step()
    t0 = time.perf_counter()
    for _ in range(iters):
        step()
    return batch * iters / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--iters", type=int, default=4)
    ap.add_argument("--side", type=int, default=C.PROFILE_64)
    ap.add_argument("--bf16", action="store_true", help="also measure bf16 autocast")
    ap.add_argument("--extras", action="store_true", help="also channels_last and torch.compile of the fastest candidate")
    ap.add_argument("--only", default=None, help="substring: measure only matching candidates")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    rows = []
    base = None
    for name, make in CANDIDATES.items():
        if a.only and a.only not in name and "today" not in name:
            continue
        m = make()
        p = N.n_params(m)
        g = gflop(m, a.side)
        r32 = train_rate(m, a.batch, a.side, a.iters, bf16=False)
        r16 = train_rate(m, a.batch, a.side, a.iters, bf16=True) if a.bf16 else float("nan")
        base = base or r32
        rows.append((name, p, g, r32, r16))
        print(f"{name}: {p:,} params, {g:.2f} GFLOP, {r32:.1f} samples/s fp32, {r16:.1f} bf16", flush=True)
    if a.extras and len(rows) > 1:
        best = max(rows[1:], key=lambda r: r[3])
        make = CANDIDATES[best[0]]
        for label, kw in (("channels_last", {"channels_last": True}), ("torch.compile", {"compile_": True})):
            try:
                r = train_rate(make(), a.batch, a.side, a.iters, bf16=False, **kw)
            except Exception as e:  # a compile failure is a result too
                print(f"{label}: failed: {e}", flush=True)
                r = float("nan")
            rows.append((f"{best[0]}, {label}", best[1], best[2], r, float("nan")))
            print(f"{best[0]} {label}: {r:.1f} samples/s fp32", flush=True)
    lines = [
        f"System-2 training throughput: batch {a.batch}, {a.side} px, {a.threads} threads, "
        f"forward + backward + AdamW; {cpu_line()}; torch {torch.__version__}.",
        "",
        "| candidate | params | GFLOP / sample (fwd) | samples/s fp32 | samples/s bf16 autocast | × today (fp32) |",
        "|---|---|---|---|---|---|",
    ]
    for name, p, g, r32, r16 in rows:
        lines.append(f"| {name} | {p:,} | {g:.2f} | {r32:.1f} | {r16:.1f} | {r32 / base:.1f} |")
    txt = "\n".join(lines) + "\n"
    print(txt)
    if a.out:
        pathlib.Path(a.out).write_text(f"`{' '.join(['models/.venv/bin/python', 'models/bench_system2.py'] + [])}` "
                                       f"(arguments: threads {a.threads}, batch {a.batch}, iters {a.iters})\n\n" + txt)


if __name__ == "__main__":
    main()
