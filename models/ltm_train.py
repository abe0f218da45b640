"""The training-loop pieces the training and distillation scripts share."""
import json
import math
import mmap
import pathlib
import sys

import numpy as np
import torch


def cosine_lr(base, it, iters, warmup):
    """Linear warm-up over `warmup` iterations, then cosine decay to 0 at `iters`."""
    return base * min(1.0, (it + 1) / warmup) * 0.5 * (1 + math.cos(math.pi * it / iters))


def load_random_access(path):
    """`np.load(path, mmap_mode="r")` for a sampler that reads a few frames at random: the mapping
    is advised MADV_RANDOM, so a page fault reads the pages it needs and not the kernel's readahead
    window around them. Without it, shards larger than the page cache are read from disk tens of
    times over (measured in session 35: 344 MB/s of disk reads for ~7 MB/s of frames, training at
    less than half its speed)."""
    a = np.load(path, mmap_mode="r")
    m = getattr(a, "_mmap", None)
    if m is not None and hasattr(mmap, "MADV_RANDOM"):
        m.madvise(mmap.MADV_RANDOM)
    return a


def shard_roots(roots):
    """`folder[:weight],...` -> [(Path, weight)]: a pair under a root of weight w is drawn w times
    as often as one under a root of weight 1 (train_motion.py and train_vit.py)."""
    out = []
    for r in str(roots).split(","):
        if not r:
            continue
        path, _, w = r.partition(":")
        try:
            weight = float(w) if w else 1.0
        except ValueError:
            raise SystemExit(f"shard root {r!r}: weight {w!r} is not a number") from None
        if not weight > 0:
            raise SystemExit(f"shard root {r!r}: weight must be > 0")
        out.append((pathlib.Path(path), weight))
    return out


@torch.no_grad()
def ema_update(ema, model, it, decay):
    """EMA of `model`'s weights into `ema` (decay warmed up as (1 + it) / (10 + it)); buffers copied."""
    d = min(decay, (1 + it) / (10 + it))
    for pe, pm in zip(ema.parameters(), model.parameters()):
        pe.mul_(d).add_(pm.detach(), alpha=1 - d)
    for be, bm in zip(ema.buffers(), model.buffers()):
        be.copy_(bm)


def set_lr(opt, lr):
    for g in opt.param_groups:
        g["lr"] = lr


def signal_scale(ck):
    """The signal scale a System-2 checkpoint was trained at: the student records it, the
    teacher's is its `--signal-scale` argument; runs from before the option used 1."""
    return float(ck.get("signal_scale", ck.get("args", {}).get("signal_scale", 1.0)))


def float_weights(ck):
    """A checkpoint's model weights as f32 (checkpoints may store them in fp16)."""
    return {k: v.float() for k, v in ck["model"].items()}


def ema_weights(ck):
    """A checkpoint's EMA weights as f32 (its model weights where it kept no EMA, e.g. a resume file)."""
    return {k: v.float() for k, v in ck.get("ema", ck["model"]).items()}


def save_checkpoint(out, ck, log):
    """Writes out/ckpt.pt and out/log.json, each atomically: a crash never leaves a half-written one.

    A write that fails (a full disk, say) keeps that file's previous version whole, removes the partial
    file, says so on stderr and returns False: the run goes on, and the next checkpoint tries again (the
    checkpoint holds its own log, so a resume loses nothing). Session 41's full disk ended a ViT-T run
    at a checkpoint. True when both were written."""
    out = pathlib.Path(out)
    for name, write in (("ckpt.pt", lambda f: torch.save(ck, f)),
                        ("log.json", lambda f: f.write_text(json.dumps(log, indent=1)))):
        tmp = out / f"{name}.partial"
        try:
            write(tmp)
            tmp.replace(out / name)
        except OSError as e:
            tmp.unlink(missing_ok=True)
            print(f"checkpoint not written: {out / name}: {e}; the previous one is kept", file=sys.stderr,
                  flush=True)
            return False
    return True


class Dist:
    """Data-parallel training through PyTorch's own launcher: under `torchrun` (WORLD_SIZE set)
    each process joins the group (gloo on CPU, nccl on GPUs), wraps the model in
    DistributedDataParallel and draws its own batches (seed + rank); only rank 0 validates and
    writes checkpoints. Without torchrun everything is a no-op: single-process CPU is the default.

        torchrun --nproc_per_node 4 models/train_system2.py --data ... --iters 3000
    """

    def __init__(self):
        import os
        self.world = int(os.environ.get("WORLD_SIZE", "1"))
        self.rank = int(os.environ.get("RANK", "0"))
        self.local = int(os.environ.get("LOCAL_RANK", "0"))
        self.device = torch.device("cpu")
        if self.world > 1:
            import torch.distributed as dist
            backend = "nccl" if torch.cuda.is_available() else "gloo"
            dist.init_process_group(backend)
            if torch.cuda.is_available():
                self.device = torch.device("cuda", self.local)
                torch.cuda.set_device(self.device)

    @property
    def main(self):
        return self.rank == 0

    def wrap(self, model):
        """The model to train (DDP-wrapped when distributed) and the plain module to save."""
        model = model.to(self.device)
        if self.world > 1:
            from torch.nn.parallel import DistributedDataParallel as DDP
            ids = [self.device.index] if self.device.type == "cuda" else None
            return DDP(model, device_ids=ids), model
        return model, model

    def seed(self, seed):
        return seed + 1000 * self.rank

    def barrier(self):
        if self.world > 1:
            import torch.distributed as dist
            dist.barrier()

    def close(self):
        if self.world > 1:
            import torch.distributed as dist
            dist.destroy_process_group()
