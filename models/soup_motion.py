"""Interpolates the EMA weights of two `train_motion.py` checkpoints of one architecture (a "model
soup", WiSE-FT style: a fine-tuned model averaged with the one it started from), writing a
checkpoint `export_motion.py` takes.

Run:  models/.venv/bin/python models/soup_motion.py models/trained/system2_motion64.resume.pt \\
          models/runs/motion_s29/iter11400.pt --alpha 0.5 --out models/runs/motion_s29/soup50.pt
The result is (1 - alpha) * A + alpha * B; its settings, log and iteration are B's.
"""
import argparse
import pathlib

import torch

import ltm_train as T


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--alpha", type=float, default=0.5, help="weight of B")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    if not 0.0 <= a.alpha <= 1.0:
        raise SystemExit(f"--alpha must be in [0, 1], got {a.alpha}")
    ca, cb = (torch.load(p, map_location="cpu", weights_only=False) for p in (a.a, a.b))
    if ca.get("config") != cb.get("config"):
        raise SystemExit(f"{a.a} and {a.b} are different networks: {ca.get('config')} vs {cb.get('config')}")
    wa, wb = T.ema_weights(ca), T.ema_weights(cb)
    if wa.keys() != wb.keys():
        raise SystemExit(f"{a.a} and {a.b} hold different tensors")
    soup = {k: (1 - a.alpha) * wa[k] + a.alpha * wb[k] for k in wb}
    out = {k: v for k, v in cb.items() if k not in ("opt", "ema", "model")}
    out.update(model=soup, ema=soup, soup={"a": a.a, "b": a.b, "alpha": a.alpha})
    tmp = pathlib.Path(a.out + ".partial")
    torch.save(out, tmp)
    tmp.replace(a.out)
    print(f"wrote {a.out}: (1 - {a.alpha}) * {a.a} + {a.alpha} * {a.b}")


if __name__ == "__main__":
    main()
