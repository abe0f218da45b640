#!/usr/bin/env python3
"""Traces of one seed's episodes (every task × camera), summarised: how each ended, how many
forecasts, early replans (stalled / converged), idle forecasts (after which the hand moved less
than 1 cm before the next forecast), and LTM-H's forecast finger-gap change (now − then, cm;
`–` where the fingers were not seen) of the first --first forecasts. The hand position at each forecast is in the trace's `ee`.

    cargo build --release -p ltm-host
    python3 results/trace_stats.py --seed 2 --first 12 > results/traces/ltm-h_student_seed2.md

Each episode is `target/release/host run --sim … --trace FILE` (one core, ~15 s a failing
episode); the traces and GIFs stay in --out. Standard library only.
"""
import argparse
import json
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def suite(host):
    """The tasks and cameras of the sim, as `host sim tasks` lists them."""
    r = subprocess.run([str(host), "sim", "tasks"], capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{host} sim tasks failed (rc {r.returncode}): {r.stderr.strip()[-300:]}")
    lines = r.stdout.splitlines()
    tasks = [ln.split("|")[1].strip() for ln in lines if ln.startswith("| ") and not ln.startswith("| task |")]
    cams = [ln.split(":", 1)[1] for ln in lines if ln.startswith("cameras:")]
    if not tasks or len(cams) != 1:
        raise SystemExit(f"{host} sim tasks: no task table or no `cameras:` line in its output")
    return tasks, [c.strip() for c in cams[0].split(",")]


def dist(p, q):
    return sum((x - y) ** 2 for x, y in zip(p, q)) ** 0.5


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, required=True)
    ap.add_argument("--policy", default="ltm-h", choices=["ltm-h", "ltm-s"])
    ap.add_argument("--model", default="student")
    ap.add_argument("--out", type=Path, default=Path("/tmp/ltm-traces"))
    ap.add_argument("--tasks", default="all", help="comma-separated, or all (`host sim tasks`)")
    ap.add_argument("--cameras", default="all", help="comma-separated, or all")
    ap.add_argument("--first", type=int, default=3, help="finger-gap changes of this many first forecasts")
    a = ap.parse_args()
    host = ROOT / "target" / "release" / "host"
    if not host.exists():
        raise SystemExit(f"{host}: build it first (cargo build --release -p ltm-host)")
    a.out.mkdir(parents=True, exist_ok=True)
    all_tasks, all_cams = suite(host)
    tasks = all_tasks if a.tasks == "all" else a.tasks.split(",")
    cams = all_cams if a.cameras == "all" else a.cameras.split(",")
    for what, got, known in (("task", tasks, all_tasks), ("camera", cams, all_cams)):
        bad = [x for x in got if x not in known]
        if bad:
            raise SystemExit(f"unknown {what} {', '.join(bad)}; the sim has: {', '.join(known)}")

    print(f"`python3 results/trace_stats.py --seed {a.seed} --policy {a.policy} --model {a.model} --first {a.first}`"
          + ("" if tasks == all_tasks else f" `--tasks {','.join(tasks)}`")
          + ("" if cams == all_cams else f" `--cameras {','.join(cams)}`") + "\n")
    print("| task | camera | outcome | steps | forecasts | stalled replans | converged replans "
          "| idle forecasts | finger gap change of the first forecasts (cm) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for t in tasks:
        for c in cams:
            stem = a.out / f"{t}_{c}_s{a.seed}"
            trace = stem.with_suffix(".jsonl")
            r = subprocess.run([str(host), "run", "--sim", "--task", t, "--camera", c, "--seed", str(a.seed),
                                "--policy", a.policy, "--model", a.model, "--trace", str(trace),
                                "--out", str(stem.with_suffix(".gif"))], capture_output=True, text=True)
            m = re.search(r"→ (\w+)(?::.*?)? after (\d+) steps", r.stdout + r.stderr)
            if r.returncode != 0 or not m:
                print(f"{t} {c}: host run failed (rc {r.returncode}): {(r.stderr or r.stdout).strip()[-300:]}",
                      file=sys.stderr)
                continue
            ev = [json.loads(line) for line in trace.read_text().splitlines() if line.strip()]
            forecasts = [e for e in ev if e.get("event") == "forecast"]
            replans = [e.get("reason") for e in ev if e.get("event") == "replan"]
            # forecasts after which the hand moved less than 1 cm before the next one
            idle = sum(1 for f, g in zip(forecasts, forecasts[1:]) if dist(f["ee"], g["ee"]) < 0.01)
            gaps = []
            for f in forecasts[:a.first]:
                g = (f.get("plan") or {}).get("finger_gap")
                gaps.append("–" if not g else f"{100 * (g[0] - g[1]):.1f}")
            print(f"| {t} | {c} | {m.group(1)} | {m.group(2)} | {len(forecasts)} | {replans.count('Stalled')} "
                  f"| {replans.count('Converged')} | {idle} | {', '.join(gaps)} |", flush=True)


if __name__ == "__main__":
    main()
