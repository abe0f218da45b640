"""Plots a `train_vit.py` log (log.json, or a checkpoint's `log`): training losses, samples/s and
the held-out metrics against iterations, one PNG.

Run:  models/.venv/bin/python models/plot_vit_log.py models/runs/vit/log.json --out models/trained/system1_vit64_training.png
"""
import argparse

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from plot_motion_log import load  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("log")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    log = load(a.log)
    tr = [r for r in log if "trans" in r]
    va = [r for r in log if "val_mse" in r]
    fig, ax = plt.subplots(2, 2, figsize=(11, 7))
    ax[0, 0].plot([r["iter"] for r in tr], [r["trans"] for r in tr], lw=0.8, label="translation Huber")
    ax[0, 0].plot([r["iter"] for r in tr], [r["grip"] for r in tr], lw=0.8, label="grip BCE")
    ax[0, 0].set(title="training losses", xlabel="iteration", yscale="log")
    ax[0, 0].legend()
    ax[0, 1].plot([r["iter"] for r in va], [r["val_mse"] for r in va], marker="o", label="action MSE")
    ax[0, 1].plot([r["iter"] for r in va], [r["val_trans_mse"] for r in va], marker="o", label="translation MSE")
    fine = [r for r in va if "val_fine_trans_mse" in r]
    if fine:  # logs from session 26 on: the pairs whose true translation is under 0.5 (near a target)
        ax[0, 1].plot([r["iter"] for r in fine], [r["val_fine_trans_mse"] for r in fine], marker="^",
                      label="translation MSE, true |t| < 0.5")
    ax[0, 1].set(title="held-out action error (EMA weights)", xlabel="iteration")
    ax[0, 1].legend()
    ax[1, 0].plot([r["iter"] for r in va], [r["val_angle_median_deg"] for r in va], marker="o", color="C2",
                  label="median translation angle (°)")
    ax[1, 0].set(title="held-out direction and grip", xlabel="iteration")
    ax2 = ax[1, 0].twinx()
    ax2.plot([r["iter"] for r in va], [r["val_grip_acc"] for r in va], marker="s", color="C3", label="grip accuracy")
    ax2.set_ylim(0.5, 1.0)
    ax[1, 0].legend(loc="upper left")
    ax2.legend(loc="upper right")
    ax[1, 1].plot([r["iter"] for r in tr], [r["samples_per_s"] for r in tr], lw=0.8)
    ax[1, 1].set(title="training samples/s", xlabel="iteration")
    fig.tight_layout()
    fig.savefig(a.out, dpi=90)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
