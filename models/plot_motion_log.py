"""Plots a `train_motion.py` log (log.json, or a checkpoint / resume file's `log`): training loss,
samples/s and the held-out metrics against iterations, one PNG.

Run:  models/.venv/bin/python models/plot_motion_log.py models/runs/motion/log.json --out models/trained/system2_motion64_training.png
"""
import argparse
import json
import pathlib

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402


def load(path):
    p = pathlib.Path(path)
    if p.suffix == ".json":
        return json.loads(p.read_text())
    import torch

    return torch.load(p, map_location="cpu")["log"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("log")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    log = load(a.log)
    zero = next((r["zero_motion"] for r in log if "zero_motion" in r), None)
    tr = [r for r in log if "loss_px" in r]
    va = [r for r in log if "epe_moving_px" in r]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    ax[0, 0].plot([r["iter"] for r in tr], [r["loss_px"] for r in tr], lw=0.8)
    ax[0, 0].set(title="training loss (weighted robust EPE, px)", xlabel="iteration")
    for key, label in (("epe_moving_px", "moving pixels"), ("epe_gripper_px", "gripper pixels")):
        ax[0, 1].plot([r["iter"] for r in va], [r[key] for r in va], marker="o", label=label)
        if zero:
            ax[0, 1].axhline(zero[key], ls=":", color="gray")
    ax[0, 1].axhline(1.5, ls="--", color="red", lw=0.8, label="target 1.5 px (moving)")
    ax[0, 1].set(title="held-out EPE (px; dotted: zero motion)", xlabel="iteration")
    ax[0, 1].legend()
    ax[1, 0].plot([r["iter"] for r in va], [r["grip_angle_median_deg"] for r in va], marker="o", label="median angle (°)")
    ax[1, 0].plot([r["iter"] for r in va], [r["grip_angle_mean_deg"] for r in va], marker="o", label="mean angle (°)")
    ax[1, 0].axhline(25, ls="--", color="red", lw=0.8)
    ax2 = ax[1, 0].twinx()
    ax2.plot([r["iter"] for r in va], [r["grip_len_ratio_median"] for r in va], marker="s", color="green",
             label="length ratio (median)")
    ax2.set_ylim(0, 1.5)
    ax[1, 0].set(title="gripper mean motion vs truth", xlabel="iteration")
    ax[1, 0].legend(loc="upper left")
    ax2.legend(loc="upper right")
    ax[1, 1].plot([r["iter"] for r in tr], [r["samples_per_s"] for r in tr], lw=0.8)
    ax[1, 1].set(title="training samples/s", xlabel="iteration")
    fig.tight_layout()
    fig.savefig(a.out, dpi=90)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
