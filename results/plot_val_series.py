"""Per-task closed-loop success against training iterations, from `host eval --log` episode logs
of one model at several checkpoints (issue 20: "per-task success vs training iterations on the
validation seeds").

Each log is named `<anything>iter<N>.jsonl` (N: the checkpoint's training iteration), e.g.
results/val/vit_p16_series/iter1500.jsonl. A log that stopped early counts only the episodes it has;
the labels of the right panel say how many. `--baseline LABEL=log.jsonl` draws another model's
total there as a dashed line (e.g. the shipped model beside a new line of checkpoints).

Run:  python3 results/plot_val_series.py results/val/vit_p8_series/iter*.jsonl \\
          --out results/val/vit_p8_series/success.png [--markdown TABLE.md]
"""
import argparse
import json
import pathlib
import re
import sys
from collections import defaultdict


def load(path):
    """(iteration, policy header, {task: [solved, episodes]}) of one episode log."""
    m = re.search(r"iter(\d+)\.jsonl$", str(path))
    if not m:
        sys.exit(f"{path}: name it ...iter<N>.jsonl (N: the checkpoint's training iteration)")
    header, per = read_log(path)
    return int(m.group(1)), header, per


def read_log(path):
    """(policy header, {task: [solved, episodes]}) of a `host eval --log` episode log."""
    lines = [json.loads(line) for line in pathlib.Path(path).read_text().splitlines() if line.strip()]
    if not lines or lines[0].get("format") != "ltm-sim-eval-log/1":
        sys.exit(f"{path}: not a `host eval --log` episode log")
    per = defaultdict(lambda: [0, 0])
    for e in lines[1:]:
        per[e["task"]][0] += bool(e["success"])
        per[e["task"]][1] += 1
    return lines[0]["policy"], dict(per)


def total(per):
    """(solved, episodes) over all tasks of a {task: [solved, episodes]}."""
    return sum(v[0] for v in per.values()), sum(v[1] for v in per.values())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("logs", nargs="+")
    ap.add_argument("--out", required=True, help="PNG to write")
    ap.add_argument("--markdown", help="also write the table as markdown here")
    ap.add_argument("--baseline", action="append", default=[], metavar="LABEL=LOG",
                    help="another model's episode log, drawn as a dashed total (repeatable)")
    a = ap.parse_args()
    runs = sorted(load(p) for p in a.logs)
    policies = {p for _, p, _ in runs}
    if len(policies) > 1:
        sys.exit(f"the logs come from different settings: {sorted(policies)}")
    tasks = sorted({t for _, _, per in runs for t in per})
    its = [it for it, _, _ in runs]

    rows = ["| iteration | " + " | ".join(tasks) + " | all |", "|---" * (len(tasks) + 2) + "|"]
    for it, _, per in runs:
        cells = [f"{per[t][0]}/{per[t][1]}" if t in per else "–" for t in tasks]
        s, n = total(per)
        rows.append(f"| {it} | " + " | ".join(cells) + f" | **{s}/{n}** ({100 * s / max(1, n):.1f} %) |")
    table = "\n".join(rows)
    print(f"{policies.pop()}\n{table}")
    if a.markdown:
        pathlib.Path(a.markdown).write_text(table + "\n")

    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(12, 4.5))
    for n, t in enumerate(tasks):
        ax[0].plot(its, [100 * per[t][0] / per[t][1] if t in per else float("nan") for _, _, per in runs],
                   marker="o", lw=1, label=t, color=plt.cm.tab20(n % 20))
    ax[0].set(title="per-task success (validation seeds)", xlabel="training iteration", ylabel="% solved",
              ylim=(-3, 103))
    ax[0].legend(fontsize=7, ncol=2)
    tot = [total(per) for _, _, per in runs]
    ax[1].plot(its, [100 * s / max(1, n) for s, n in tot], marker="o", color="k")
    for it, (s, n) in zip(its, tot):
        ax[1].annotate(f"{s}/{n}", (it, 100 * s / max(1, n)), textcoords="offset points", xytext=(0, 6),
                       ha="center", fontsize=8)
    for spec in a.baseline:
        label, _, path = spec.partition("=")
        if not path:
            sys.exit(f"--baseline {spec!r}: write LABEL=path/to/log.jsonl")
        s, n = total(read_log(path)[1])
        ax[1].axhline(100 * s / max(1, n), ls="--", color="C1", lw=1)
        ax[1].annotate(f"{label}: {s}/{n}", (its[0], 100 * s / max(1, n)), textcoords="offset points",
                       xytext=(0, 4), fontsize=8, color="C1")
    ax[1].set(title="all tasks", xlabel="training iteration", ylabel="% solved", ylim=(0, 100))
    fig.tight_layout()
    fig.savefig(a.out, dpi=90)
    print("wrote", a.out)


if __name__ == "__main__":
    main()
