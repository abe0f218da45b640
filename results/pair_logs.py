"""Paired comparison of two `host eval --log` episode logs (or `--json` reports) over the episodes both played:
solved by each, solved only by one, and the exact sign test of those (grid_summary.sign_test).

Run:  python3 results/pair_logs.py results/val/motion10600/ltm-h_motion.jsonl results/val/ltm-h_motion.jsonl
Each side may be a comma-separated list of logs, merged (e.g. the two validation sets val/ and val2/):
      python3 results/pair_logs.py results/val/X/ltm-h_motion.jsonl,results/val2/X/ltm-h_motion.jsonl \
          results/val/ltm-h_motion.jsonl,results/val2/ltm-h_motion.jsonl
`--by-task` adds one line per task: solved by each of its shared episodes.
"""
import argparse
import json
import pathlib
import sys

from grid_summary import sign_test


def episodes(paths):
    out = {}
    for path in paths.split(","):
        log = log_episodes(path)
        if out.keys() & log.keys():
            sys.exit(f"{path}: repeats episodes of an earlier log on the same side")
        out.update(log)
    return out


def log_episodes(path):
    """A `host eval --log` episode log, or a `host eval --json` report (its `episodes`)."""
    try:
        text = pathlib.Path(path).read_text()
    except OSError as e:
        sys.exit(f"{path}: {e.strerror}")
    if path.endswith(".json"):
        try:
            report = json.loads(text)
        except json.JSONDecodeError as e:
            sys.exit(f"{path}: not JSON ({e})")
        if report.get("format") != "ltm-sim-eval/1":
            sys.exit(f"{path}: not a `host eval --json` report")
        rows = report["episodes"]
    else:
        try:
            lines = [json.loads(line) for line in text.splitlines() if line.strip()]
        except json.JSONDecodeError as e:
            sys.exit(f"{path}: not a `host eval --log` episode log (a line is not JSON: {e})")
        if not lines or lines[0].get("format") != "ltm-sim-eval-log/1":
            sys.exit(f"{path}: not a `host eval --log` episode log")
        rows = lines[1:]
    return {(e["task"], e["camera"], e["seed"]): bool(e["success"]) for e in rows}


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("a", help="A.jsonl[,A2.jsonl...]")
    ap.add_argument("b", help="B.jsonl[,B2.jsonl...]")
    ap.add_argument("--by-task", action="store_true", help="also one line per task")
    args = ap.parse_args()
    a, b = episodes(args.a), episodes(args.b)
    both = sorted(a.keys() & b.keys())
    if not both:
        sys.exit("the two logs share no episode")
    only_a = sum(a[k] and not b[k] for k in both)
    only_b = sum(b[k] and not a[k] for k in both)
    print(f"{len(both)} shared episodes: A {sum(a[k] for k in both)}, B {sum(b[k] for k in both)}; "
          f"only A {only_a}, only B {only_b}; exact sign test p = {sign_test(only_a, only_b):.2f}")
    if args.by_task:
        for task in sorted({k[0] for k in both}):
            ks = [k for k in both if k[0] == task]
            print(f"  {task}: A {sum(a[k] for k in ks)}, B {sum(b[k] for k in ks)} of {len(ks)}")


if __name__ == "__main__":
    main()
