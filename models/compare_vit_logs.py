"""Held-out numbers of two `train_vit.py` logs branched from one iteration, at equal wall time since it.

Two runs that started from the same checkpoint but cost different time per iteration (e.g. one with
`--distil`, which runs a second network forward) compare fairly only at equal wall time: for each
held-out checkpoint of run B this prints B's numbers and those of A's checkpoint nearest in minutes
since the branch (where one lies within 5 minutes), and with `--out` plots held-out action MSE
and median angle against those minutes.

Run:  models/.venv/bin/python models/compare_vit_logs.py A_log.json B_log.json --since 19500 [--out ab.png]
"""
import argparse

from plot_motion_log import load


def checkpoints(path):
    """The held-out records of a log (log.json, or a checkpoint's `log`)."""
    return [r for r in load(path) if "val_mse" in r]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--since", type=int, required=True, help="the iteration both runs branched from")
    ap.add_argument("--out", default=None, help="also plot both against minutes since the branch")
    a = ap.parse_args()
    A, B = checkpoints(a.a), checkpoints(a.b)
    w0 = {}
    for name, run in (("A", A), ("B", B)):
        at = [r for r in run if r["iter"] == a.since]
        if not at:
            raise SystemExit(f"run {name} has no held-out checkpoint at iteration {a.since}")
        w0[name] = at[0]["wall_s"]
    A = [r for r in A if r["iter"] >= a.since]
    B = [r for r in B if r["iter"] >= a.since]

    def row(r):
        return (f"{r['iter']:>6} {r['val_mse']:.4f} {r['val_angle_median_deg']:5.1f} "
                f"{r['val_fine_trans_mse']:.4f} {r['val_fine_len_ratio']:5.2f}")

    head = f"{'iter':>6} {'mse':>6} {'angle':>5} {'fine':>6} {'len':>5}"
    print(f"{'B min':>5} | A: {head} {'A min':>5} | B: {head}")
    for rb in B:
        t = rb["wall_s"] - w0["B"]
        ra = min(A, key=lambda r: abs(r["wall_s"] - w0["A"] - t))
        ta = (ra["wall_s"] - w0["A"]) / 60
        left = f"{row(ra)} {ta:5.1f}" if abs(ta - t / 60) <= 5 else f"{'(A had stopped)':<38}"
        print(f"{t / 60:5.1f} | A: {left} | B: {row(rb)}")
    if a.out:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(1, 2, figsize=(10, 4))
        for name, run, label in (("A", A, a.a), ("B", B, a.b)):
            m = [(r["wall_s"] - w0[name]) / 60 for r in run]
            ax[0].plot(m, [r["val_mse"] for r in run], marker=".", label=label)
            ax[1].plot(m, [r["val_angle_median_deg"] for r in run], marker=".", label=label)
        ax[0].set_ylabel("held-out action MSE")
        ax[1].set_ylabel("held-out median angle (deg)")
        for x in ax:
            x.set_xlabel(f"minutes since iteration {a.since}")
            x.grid(alpha=0.3)
        ax[0].legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(a.out, dpi=110)
        print("wrote", a.out)


if __name__ == "__main__":
    main()
