"""The training-loop pieces the training and distillation scripts share."""
import json
import math
import pathlib

import torch


def cosine_lr(base, it, iters, warmup):
    """Linear warm-up over `warmup` iterations, then cosine decay to 0 at `iters`."""
    return base * min(1.0, (it + 1) / warmup) * 0.5 * (1 + math.cos(math.pi * it / iters))


def set_lr(opt, lr):
    for g in opt.param_groups:
        g["lr"] = lr


def save_checkpoint(out, ck, log):
    """Writes out/ckpt.pt atomically (a crash never leaves a half-written checkpoint) and
    out/log.json."""
    out = pathlib.Path(out)
    tmp = out / "ckpt.pt.partial"
    torch.save(ck, tmp)
    tmp.replace(out / "ckpt.pt")
    (out / "log.json").write_text(json.dumps(log, indent=1))
