#!/usr/bin/env python3
"""The 25-seed grid in one table, and the issue's targets checked on it.

Reads results/grid/NAME.json (written by `bash results/run_evals.sh grid/NAME`), prints Markdown:
every row that exists (success with a 95 % Wilson interval, mean steps, median latencies), then
each target, paired where two rows are compared (the same task × camera × seed episodes: wins
each way and an exact two-sided sign test on the discordant episodes). Standard library only.

    python3 results/grid_summary.py                      # to stdout
    python3 results/grid_summary.py --out models/trained/closed_loop.md --cards

`--readme` refreshes README.md between its `<!-- grid_summary -->` and `<!-- /grid_summary -->` lines.
`--cards` also refreshes the "Closed loop" section of every models/trained/MODEL_CARD_*.md in place,
as models/export_trained.py writes it from closed_loop.md (so the cards follow the grid without
a re-export, and a re-export keeps them).
"""
import argparse
import json
import math
import sys
from pathlib import Path

GRID = Path(__file__).resolve().parent / "grid"
TRAINED = Path(__file__).resolve().parent.parent / "models" / "trained"
SECTION = "## Closed loop (all policies)"
GOLDEN = "Golden I/O ("

# (grid row, policy, System 2 of that row)
ROWS = [
    ("expert", "expert", "— (simulator state)"),
    ("ltm-h_student", "LTM-H", "student, 2 U-Net calls (timesteps 750, 250), prev motion from core flow"),
    ("ltm-s_student", "LTM-S", "the same"),
    ("sys1-only", "only learned System 1", "none (ViT-T fed zero motion)"),
    ("ltm-h_student_prev-zero", "LTM-H, prev motion zero", "student, 2 calls, previous motion always zero"),
    ("ltm-h_student-quant", "LTM-H, int8 weights", "student-quant, 2 calls"),
    ("ltm-h_teacher4", "LTM-H, teacher", "teacher, 4 DDIM steps"),
    ("ltm-h_oracle", "LTM-H, oracle motion", "exact motion of the expert's next k steps"),
    ("ltm-s_oracle", "LTM-S, oracle motion", "exact motion of the expert's next k steps"),
]


def wilson(k, n, z=1.96):
    """95 % Wilson score interval of k successes in n, as fractions."""
    if n == 0:
        return 0.0, 1.0
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def sign_test(a, b):
    """Exact two-sided binomial test of a vs b discordant pairs (p = 1/2)."""
    n = a + b
    if n == 0:
        return 1.0
    k = min(a, b)
    tail = sum(math.comb(n, i) for i in range(k + 1)) / 2**n
    return min(1.0, 2 * tail)


def load(name):
    p = GRID / f"{name}.json"
    if not p.exists():
        return None
    d = json.loads(p.read_text())
    if d.get("format") != "ltm-sim-eval/1":
        raise SystemExit(f"{p}: not an eval result (format {d.get('format')!r})")
    eps = {(e["task"], e["camera"], e["seed"]): bool(e["success"]) for e in d["episodes"]}
    if len(eps) != len(d["episodes"]):
        raise SystemExit(f"{p}: an episode appears twice")
    return d, eps


def pct(x):
    return f"{100 * x:.0f}%"


def paired(ea, eb):
    keys = ea.keys() & eb.keys()
    a_only = sum(ea[k] and not eb[k] for k in keys)
    b_only = sum(eb[k] and not ea[k] for k in keys)
    return keys, a_only, b_only


def refresh_card(path, body):
    """Put `body` under SECTION in a model card: replace the section, else insert it where
    export_trained.py does (before the golden-I/O line, else at the end)."""
    text = path.read_text()
    block = f"{SECTION}\n\n{body.strip()}\n"
    if SECTION in text:
        a = text.index(SECTION)
        rest = text[a + len(SECTION):]
        ends = [i for i in (rest.find("\n## "), rest.find("\n" + GOLDEN)) if i >= 0]
        b = a + len(SECTION) + (min(ends) + 1 if ends else len(rest))
        new = text[:a] + block + ("\n" + text[b:] if b < len(text) else "")
    elif "\n" + GOLDEN in text:
        g = text.index("\n" + GOLDEN) + 1
        new = text[:g] + block + "\n" + text[g:]
    else:
        new = text.rstrip("\n") + "\n\n" + block
    if new != text:
        path.write_text(new)
        print("updated", path, file=sys.stderr)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", type=Path, help="write the Markdown here instead of stdout")
    ap.add_argument("--readme", action="store_true", help="refresh the marked block in README.md")
    ap.add_argument("--cards", action="store_true", help="refresh the section in models/trained/MODEL_CARD_*.md")
    a = ap.parse_args()

    rows = {name: load(name) for name, _, _ in ROWS}
    have = {n: r for n, r in rows.items() if r is not None}
    if not have:
        raise SystemExit(f"no grid results in {GRID}")
    full = max(len(e) for _, e in have.values())
    seeds = sorted({k[2] for _, e in have.values() for k in e})

    out = [f"Closed loop on the 25-seed grid (seeds {seeds[0]}–{seeds[-1]}, 12 tasks × 3 cameras; "
           "`python3 results/grid_summary.py`, each row from `bash results/run_evals.sh grid/NAME`):", "",
           "| policy (`grid/NAME`) | System 2 | success | 95 % interval | mean steps | System 2 ms | System 1 ms |",
           "|---|---|---|---|---|---|---|"]
    for name, label, s2 in ROWS:
        r = rows[name]
        if r is None:
            out.append(f"| {label} (`{name}`) | {s2} | not run yet | | | | |")
            continue
        d, eps = r
        o = d["overall"]
        k, n = o["successes"], o["episodes"]
        lo, hi = wilson(k, n)
        part = "" if n == full else f", **{n} of {full} episodes**"
        s2ms = f"{o['system2_ms']:.0f}" if o.get("system2_ms") else "—"
        s1ms = f"{o['system1_ms']:.1f}" if o.get("system1_ms") and o["system1_ms"] >= 0.05 else (
            "< 0.05" if o.get("system1_ms") is not None else "—")
        out.append(f"| {label} (`{name}`) | {s2} | {pct(k / n)} ({k}/{n}){part} | {pct(lo)}–{pct(hi)} "
                   f"| {o['mean_steps']:.0f} | {s2ms} | {s1ms} |")

    out.append("")
    for name, label, _ in ROWS:
        r = rows[name]
        if r is None or name == "expert":
            continue
        d = r[0]
        tasks = sorted(d["per_task"], key=lambda c: -c["success_rate"])
        zero = [c["task"] for c in tasks if c["successes"] == 0]
        some = ", ".join(f"{c['task']} {pct(c['success_rate'])}" for c in tasks if c["successes"] > 0)
        cams = " / ".join(f"{pct(sum(e for (t, cam, sd), e in r[1].items() if cam == c) / max(1, sum(1 for k in r[1] if k[1] == c)))}"
                          for c in d["cameras"])
        out.append(f"- {label} (`{name}`) by task: {some or 'none'}"
                   + (f"; 0%: {', '.join(zero)}" if zero else "")
                   + f". By camera ({' / '.join(d['cameras'])}): {cams}.")

    out += ["", "Latencies (ms): the median over the row's episodes of each episode's median per System-2 forecast "
            "(all its U-Net calls) and per System-1 step, with two episodes sharing the 2 cores of the machine.",
            "", "Targets (paired rows compare the same episodes; *A only* / *B only*: episodes one solves and "
            "the other does not; p: exact two-sided sign test on those):", ""]

    def rate(name):
        r = rows[name]
        return None if r is None else (r[0]["overall"]["successes"], r[0]["overall"]["episodes"])

    for name, label, goal in (("ltm-s_student", "LTM-S", 0.60), ("ltm-h_student", "LTM-H", 0.50)):
        kn = rate(name)
        if kn is None:
            out.append(f"- {label} ≥ {pct(goal)}: not run yet")
        else:
            met = "met" if kn[0] / kn[1] >= goal else "**not met**"
            out.append(f"- {label} ≥ {pct(goal)}: {pct(kn[0] / kn[1])} ({kn[0]}/{kn[1]}), {met}")

    def compare(an, bn, what, ok):
        ra, rb = rows[an], rows[bn]
        if ra is None or rb is None:
            missing = " and ".join(f"`{n}`" for n, r in ((an, ra), (bn, rb)) if r is None)
            out.append(f"- {what}: {missing} not run yet")
            return
        keys, a_only, b_only = paired(ra[1], rb[1])
        ka = sum(ra[1][k] for k in keys)
        kb = sum(rb[1][k] for k in keys)
        n = len(keys)
        verdict = ok(ka / n, kb / n)
        out.append(f"- {what}: {pct(ka / n)} vs {pct(kb / n)} on {n} shared episodes ({ka} vs {kb}; "
                   f"`{an}` only {a_only}, `{bn}` only {b_only}, p = {sign_test(a_only, b_only):.2g}), {verdict}")

    beats = lambda x, y: "met" if x > y else "**not met**"  # noqa: E731
    compare("ltm-s_student", "sys1-only", "LTM-S beats `sys1-only`", beats)
    compare("ltm-h_student", "sys1-only", "LTM-H beats `sys1-only`", beats)
    compare("ltm-h_student", "ltm-h_student_prev-zero", "prev motion from the core's flow ≥ zero",
            lambda x, y: "met" if x >= y else "**not met**")
    compare("ltm-h_student", "ltm-h_teacher4", "student within 5 points of the teacher (or above it)",
            lambda x, y: "met" if x >= y - 0.05 else "**not met**")
    compare("ltm-h_student", "ltm-h_student-quant", "int8 weights (student vs student-quant)",
            lambda x, y: f"difference {100 * (y - x):+.1f} points")

    text = "\n".join(out) + "\n"
    if a.out:
        a.out.write_text(text)
        print("wrote", a.out, file=sys.stderr)
    else:
        sys.stdout.write(text)
    if a.readme:
        readme = TRAINED.parent.parent / "README.md"
        r = readme.read_text()
        begin, end = "<!-- grid_summary -->\n", "<!-- /grid_summary -->"
        if r.count(begin) != 1 or r.count(end) != 1 or r.index(begin) > r.index(end):
            raise SystemExit(f"{readme}: needs one `{begin.strip()}` line, then one `{end}` line")
        new = r[:r.index(begin) + len(begin)] + text + r[r.index(end):]
        if new != r:
            readme.write_text(new)
            print("updated", readme, file=sys.stderr)
    if a.cards:
        cards = sorted(TRAINED.glob("MODEL_CARD_*.md"))
        if not cards:
            raise SystemExit(f"no model cards in {TRAINED}")
        for c in cards:
            refresh_card(c, text)


if __name__ == "__main__":
    main()
