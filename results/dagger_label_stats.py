"""How often the scripted expert's action points up, per episode of a `host sim record` dataset.

In a DAgger recording (`--policy ltm-h|ltm-s ...`) the expert's actions are the relabels
(`expert_actions.npy`); in the expert's own recording they are `actions.npy`. A step counts as
"up" when the action's z component exceeds a fifth of its largest translation component.

Run:  models/.venv/bin/python results/dagger_label_stats.py models/data/val64 --tasks door-close,door-open,push --cameras corner_right
      models/.venv/bin/python results/dagger_label_stats.py DAGGER_DIR --tasks door-close,door-open,push
"""
import argparse
import json
import pathlib
import sys

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "models"))
from ltm_data import episodes  # noqa: E402  (the dataset reader's episode listing: skips partial episodes)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("root", help="dataset root written by `host sim record`")
    ap.add_argument("--tasks", default=None, help="comma-separated task names (default: all present)")
    ap.add_argument("--cameras", default=None, help="comma-separated camera names (default: all present)")
    a = ap.parse_args()
    root = pathlib.Path(a.root)
    if not root.is_dir():
        sys.exit(f"{root}: no such dataset root")
    tasks = a.tasks.split(",") if a.tasks else None
    cams = a.cameras.split(",") if a.cameras else None
    print("| episode | outcome | steps | labels | up (share of steps) | mean hand height (m) |")
    print("|---|---|---|---|---|---|")
    found = 0
    for ep in episodes(root):
        task, cam = ep.parent.parent.name, ep.parent.name
        if (tasks and task not in tasks) or (cams and cam not in cams):
            continue
        m = json.loads((ep / "meta.json").read_text())
        relabel = (ep / "expert_actions.npy").exists()
        act = np.load(ep / ("expert_actions.npy" if relabel else "actions.npy"))
        if act.ndim != 2 or act.shape[1] < 3 or len(act) == 0:
            sys.exit(f"{ep}: actions of shape {act.shape}, expected (steps, 4)")
        up = act[:, 2] > 0.2 * np.abs(act[:, :3]).max(1).clip(1e-6)
        ee = np.load(ep / "ee.npy")
        outcome = m.get("status", "success" if m.get("success") else "failure")
        print(f"| {task}/{cam}/{ep.name} | {outcome} | {len(act)} | {'relabel' if relabel else 'expert'} "
              f"| {up.mean():.2f} | {ee[:, 2].mean():.3f} |")
        found += 1
    if not found:
        sys.exit(f"{root}: no episode matches")


if __name__ == "__main__":
    main()
