#!/usr/bin/env python3
"""The 25-seed grid in one table, and the issue's targets checked on it.

Reads results/grid/NAME.json (written by `bash results/run_evals.sh grid/NAME`; `--dir results/val` for
the validation rows), prints Markdown:
every row that exists (success with a 95 % Wilson interval, mean steps, median latencies), each
learned row by task and camera, then each target, paired where two rows are compared (the same
task × camera × seed episodes: wins each way and an exact two-sided sign test on the episodes
one row solves and the other does not). The grid (tasks, cameras, seeds) is what the rows' JSON
says they were asked for; every row must have been asked for the same one, and a row with fewer
episodes than that is marked partial wherever it appears. Standard library only.

    python3 results/grid_summary.py                     # to stdout
    python3 results/grid_summary.py --readme --cards    # refresh README.md and the model cards

`--readme` refreshes README.md between its `<!-- grid_summary -->` and `<!-- /grid_summary -->` lines.
`--cards` writes models/trained/closed_loop.md (which models/export_trained.py embeds in the cards it
writes) and refreshes the "Closed loop" section of every models/trained/MODEL_CARD_*.md in place, as
export_trained.py would write it, so the cards follow the grid without a re-export and a re-export
keeps them.
"""
import argparse
import json
import math
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
GRID = HERE / "grid"
README = HERE.parent / "README.md"
TRAINED = HERE.parent / "models" / "trained"
CLOSED_LOOP = TRAINED / "closed_loop.md"
SECTION = "## Closed loop (all policies)"
GOLDEN = "Golden I/O ("
MARK_BEGIN, MARK_END = "<!-- grid_summary -->\n", "<!-- /grid_summary -->"

# the grid every row was asked for (`tasks`, `cameras`, `seeds` of the JSON), set by main() from the rows
TASKS, CAMERAS, SEEDS = [], [], []
FULL = 0

H1 = "hand-crafted (depth + segmentation lift, rigid fit), before the grasp rule"
H1G = "hand-crafted (depth + segmentation lift, rigid fit) + grasp rule (session 21)"
H1R = "hand-crafted (depth + segmentation lift, rigid fit) + grasp rule (session 21) + release rule (session 32)"
H1R7 = ("hand-crafted (depth + segmentation lift, rigid fit) + grasp rule (session 21) + release rule (session 32), "
        "grasp radius 7 cm, an open hand over a grasp point closes (session 33)")
S1 = ("wide ViT-T (`--system1 vit`: width 192, 6 layers; session 25's + DAgger rounds 13–16 at j = 0, near-target "
      "pairs ×4, session 26; the default until session 34)")
S1_S25 = "ViT-T of session 25 (DAgger rounds 10–12 at j = 0)"
S1_S24 = "ViT-T of session 24 (DAgger rounds 4–8 at j = 0)"
S1_S18 = "ViT-T of sessions 19–23 (DAgger round 2, session 18)"
S1_PREV = "previous ViT-T (shipped until session 18)"
S1_SMALL = ("narrower ViT-T (`vit-small`, the default since session 35: width 128, 4 layers; session 34's 67,000 + 8,500 "
            "iterations without the old pick teacher's never-closing labels and with pick rounds 70–75 relabelled by the "
            "fixed one, session 36)")
S1_SMALL_S38 = ("narrower ViT-T of session 38 (width 128, 4 layers; session 36's 75,500 + 11,500 iterations, "
                "the last 6,000 with all-task rounds 76–81 relabelled by the fixed press, push, door and faucet teachers)")
S1_SMALL_S34 = ("narrower ViT-T of session 34 (width 128, 4 layers; session 33's 46,500 + 20,500 iterations on fresh "
                "expert episodes and DAgger rounds 40–51 of its own; the default of session 35)")
S1_SMALL_S30 = ("narrower ViT-T of session 30 (width 128, 4 layers; session 28's + DAgger rounds 28–31 of its "
                "own)")
S1_NOMOTION = "ViT-T trained with zero motion (`vit-no-motion`, session 20)"
M40 = ("motion of session 40 (9,400 + 10,600 iterations on the core's flow as previous motion, `runs/motion_s39b` at 20,000), 1 U-Net "
       "call (timestep 999), prev motion from core flow")
M39 = ("motion of session 39 (9,400 + 3,000 iterations on the core's flow as previous motion), 1 U-Net call "
       "(timestep 999), prev motion from core flow")
M39_AS = "motion of session 39, as `ltm-h_motion_s2-12400`"
M13 = ("motion of sessions 13–38 (9,400 iterations, trained on the exact previous motion), 1 U-Net call (timestep 999), "
       "prev motion from core flow")
M13_AS = "motion of sessions 13–38, as `ltm-h_motion_s2-9400`"
# (grid row, policy, System 2 of that row, System 1 of that row, what the JSON's `policy` line must say)
ROWS = [
    ("expert", "expert", "— (simulator state)", "—", "expert"),
    ("ltm-h_student", "LTM-H", "student, 2 U-Net calls (timesteps 750, 250), prev motion from core flow", H1,
     "ltm-h model=student steps=2 steps-offset=250 prev-flow=core k=10"),
    ("ltm-h_motion", "LTM-H, fast System 2", M40, H1R7, "ltm-h model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-h_motion_s2-12400", "LTM-H, System 2 of session 39", M39, H1R7,
     "ltm-h model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-h_motion_s2-9400", "LTM-H, System 2 of sessions 13–38", M13, H1R7,
     "ltm-h model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-h_motion_radius4", "LTM-H, fast System 2, grasp radius 4 cm", M13_AS, H1R,
     "ltm-h model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-h_motion_no-release", "LTM-H, fast System 2, before the release rule", M13_AS, H1G,
     "ltm-h model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-s_student", "LTM-S", "student, as `ltm-h_student`", S1_PREV,
     "ltm-s model=student steps=2 steps-offset=250 prev-flow=core k=10"),
    ("ltm-s_motion", "LTM-S, fast System 2", "motion, as `ltm-h_motion`", S1_SMALL,
     "ltm-s model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-s_motion_s2-12400", "LTM-S, System 2 of session 39", M39_AS, S1_SMALL,
     "ltm-s model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-s_motion_s2-9400", "LTM-S, System 2 of sessions 13–38", M13_AS, S1_SMALL,
     "ltm-s model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-s_motion_vit-wide", "LTM-S, fast System 2, the wide ViT-T", M13_AS, S1,
     "ltm-s model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-s_motion_vit-s25", "LTM-S, fast System 2, session 25's ViT-T", M13_AS, S1_S25,
     "ltm-s model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-s_motion_vit-small-s38", "LTM-S, fast System 2, session 38's narrower ViT-T (not shipped)",
     M13_AS, S1_SMALL_S38, "ltm-s model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-s_motion_vit-small-s34", "LTM-S, fast System 2, session 34's narrower ViT-T", M13_AS,
     S1_SMALL_S34, "ltm-s model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-s_motion_vit-small-s30", "LTM-S, fast System 2, session 30's narrower ViT-T", M13_AS,
     S1_SMALL_S30, "ltm-s model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("ltm-s_motion_vit-s18", "LTM-S, fast System 2, session 18's ViT-T", M13_AS, S1_S18,
     "ltm-s model=motion steps=1 steps-offset=999 prev-flow=core k=10"),
    ("sys1-only", "only learned System 1", "none (zero motion)", S1_PREV, "sys1-only"),
    ("sys1-only_nomotion", "only learned System 1, trained without motion", "none (zero motion)", S1_NOMOTION,
     "sys1-only"),
    ("ltm-h_student_prev-zero", "LTM-H, prev motion zero", "student, 2 calls, previous motion always zero", H1,
     "ltm-h model=student steps=2 steps-offset=250 prev-flow=zero k=10"),
    ("ltm-h_student-quant", "LTM-H, int8 weights", "student-quant, 2 calls", H1,
     "ltm-h model=student-quant steps=2 steps-offset=250 prev-flow=core k=10"),
    ("ltm-h_teacher4", "LTM-H, teacher", "teacher, 4 DDIM steps (only the student was fine-tuned on recorded motion)", H1, "ltm-h model=teacher steps=4 prev-flow=core k=10"),
    ("ltm-h_oracle", "LTM-H, oracle motion", "exact motion of the expert's next k steps", H1R7,
     "ltm-h model=oracle steps=0 prev-flow=zero k=10"),
    ("ltm-h_oracle_radius4", "LTM-H, oracle motion, grasp radius 4 cm", "exact motion of the expert's next k steps",
     H1R, "ltm-h model=oracle steps=0 prev-flow=zero k=10"),
    ("ltm-h_oracle_no-release", "LTM-H, oracle motion, before the release rule",
     "exact motion of the expert's next k steps", H1G, "ltm-h model=oracle steps=0 prev-flow=zero k=10"),
    ("ltm-s_oracle", "LTM-S, oracle motion", "exact motion of the expert's next k steps", S1_SMALL,
     "ltm-s model=oracle steps=0 prev-flow=zero k=10"),
    ("ltm-s_oracle_vit-wide", "LTM-S, oracle motion, the wide ViT-T", "exact motion of the expert's next k steps",
     S1, "ltm-s model=oracle steps=0 prev-flow=zero k=10"),
    ("ltm-s_oracle_vit-small-s38", "LTM-S, oracle motion, session 38's narrower ViT-T (not shipped)",
     "exact motion of the expert's next k steps", S1_SMALL_S38, "ltm-s model=oracle steps=0 prev-flow=zero k=10"),
    ("ltm-s_oracle_vit-small-s34", "LTM-S, oracle motion, session 34's narrower ViT-T",
     "exact motion of the expert's next k steps", S1_SMALL_S34, "ltm-s model=oracle steps=0 prev-flow=zero k=10"),
    ("ltm-s_oracle_vit-small-s30", "LTM-S, oracle motion, session 30's narrower ViT-T",
     "exact motion of the expert's next k steps", S1_SMALL_S30, "ltm-s model=oracle steps=0 prev-flow=zero k=10"),
    ("ltm-s_oracle_vit-s25", "LTM-S, oracle motion, session 25's ViT-T", "exact motion of the expert's next k steps",
     S1_S25, "ltm-s model=oracle steps=0 prev-flow=zero k=10"),
    ("ltm-s_oracle_vit-s24", "LTM-S, oracle motion, session 24's ViT-T", "exact motion of the expert's next k steps",
     S1_S24, "ltm-s model=oracle steps=0 prev-flow=zero k=10"),
    ("ltm-s_oracle_vit-s18", "LTM-S, oracle motion, session 18's ViT-T", "exact motion of the expert's next k steps",
     S1_S18, "ltm-s model=oracle steps=0 prev-flow=zero k=10"),
    ("ltm-s_oracle_vit-prev", "LTM-S, oracle motion, previous ViT-T", "exact motion of the expert's next k steps",
     S1_PREV, "ltm-s model=oracle steps=0 prev-flow=zero k=10"),
]


def wilson(k, n, z=1.96):
    """95 % Wilson score interval of k successes in n, as fractions."""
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
    tail = sum(math.comb(n, i) for i in range(min(a, b) + 1)) / 2**n
    return min(1.0, 2 * tail)


def pct(k, n):
    return f"{100 * k / n:.1f}%"


def load(name, want):
    p = GRID / f"{name}.json"  # GRID: set by main() from --dir
    if not p.exists():
        return None
    d = json.loads(p.read_text())
    if d.get("format") != "ltm-sim-eval/1":
        raise SystemExit(f"{p}: not an eval result (format {d.get('format')!r})")
    if d.get("policy") != want:
        raise SystemExit(f"{p}: policy {d.get('policy')!r}, but row {name} is {want!r}")
    eps = {(e["task"], e["camera"], e["seed"]): bool(e["success"]) for e in d["episodes"]}
    if len(eps) != len(d["episodes"]):
        raise SystemExit(f"{p}: an episode appears twice")
    if not eps:
        raise SystemExit(f"{p}: no episodes")
    asked = (d["tasks"], d["cameras"], d["seeds"])
    if not all(asked) or any(len(set(x)) != len(x) for x in asked):
        raise SystemExit(f"{p}: the tasks, cameras and seeds asked for must be non-empty and distinct")
    if not {(t, c, s) for t, c, s in eps} <= {(t, c, s) for t in asked[0] for c in asked[1] for s in asked[2]}:
        raise SystemExit(f"{p}: an episode outside the tasks × cameras × seeds it was asked for")
    return d, eps


def set_grid(rows):
    """The grid the rows were asked for; every loaded row must agree (a row run on other seeds or
    tasks would not compare)."""
    global TASKS, CAMERAS, SEEDS, FULL
    asked = {name: (r[0]["tasks"], r[0]["cameras"], r[0]["seeds"]) for name, r in rows.items() if r}
    first = next(iter(asked))
    for name, a in asked.items():
        if a != asked[first]:
            raise SystemExit(f"{GRID / (name + '.json')}: asked for another grid than {first}.json "
                             "(tasks, cameras or seeds differ)")
    TASKS, CAMERAS, SEEDS = (list(x) for x in asked[first])
    FULL = len(TASKS) * len(CAMERAS) * len(SEEDS)


def dir_flag():
    return "" if GRID == HERE / "grid" else f" --dir results/{GRID.name}"


def seed_span():
    s = sorted(SEEDS)
    return f"{s[0]}–{s[-1]}" if s == list(range(s[0], s[-1] + 1)) else ", ".join(map(str, s))


def partial(name, eps):
    return "" if len(eps) == FULL else f" (partial: `{name}` has {len(eps)} of {FULL} episodes)"


def summary(rows):
    out = [f"Closed loop on the {len(SEEDS)}-seed grid (seeds {seed_span()}, {len(TASKS)} tasks × {len(CAMERAS)} "
           f"cameras = {FULL} episodes a row; `python3 results/grid_summary.py{dir_flag()}`, each row from "
           f"`bash results/run_evals.sh {GRID.name}/NAME`):", "",
           f"| policy (`{GRID.name}/NAME`) | System 2 | System 1 | success | 95 % interval | mean steps | System 2 ms | System 1 ms |",
           "|---|---|---|---|---|---|---|---|"]
    for name, label, s2, s1, _ in ROWS:
        r = rows[name]
        if r is None:
            out.append(f"| {label} (`{name}`) | {s2} | {s1} | not run yet | | | | |")
            continue
        d, eps = r
        o = d["overall"]
        k, n = o["successes"], o["episodes"]
        lo, hi = wilson(k, n)
        notes = [] if n == FULL else [f"**partial: {n} of {FULL} episodes**"]
        if o.get("failed"):
            notes.append(f"{o['failed']} ended in a simulation or policy error (counted as failures)")
        note = f", {'; '.join(notes)}" if notes else ""
        s2ms = f"{o['system2_ms']:.0f}" if o.get("system2_ms") is not None else "—"
        s1ms = "—" if o.get("system1_ms") is None else (
            f"{o['system1_ms']:.1f}" if o["system1_ms"] >= 0.05 else "< 0.05")
        out.append(f"| {label} (`{name}`) | {s2} | {s1} | {pct(k, n)} ({k}/{n}){note} "
                   f"| {math.floor(1000 * lo) / 10:.1f}–{math.ceil(1000 * hi) / 10:.1f}% "
                   f"| {o['mean_steps']:.0f} | {s2ms} | {s1ms} |")

    out.append("")
    for name, label, *_ in ROWS:
        r = rows[name]
        if r is None or name == "expert":
            continue
        d, eps = r
        tasks = sorted(d["per_task"], key=lambda c: -c["success_rate"])
        some = ", ".join(f"{c['task']} {pct(c['successes'], c['episodes'])}" for c in tasks if c["successes"])
        zero = [c["task"] for c in tasks if not c["successes"]]
        by_task = (some + (f"; 0 % on {', '.join(zero)}" if zero else "")) if some else "0 % on every task"
        cams = " / ".join(pct(sum(s for (_, cam, _), s in eps.items() if cam == c),
                              sum(1 for (_, cam, _) in eps if cam == c)) for c in d["cameras"])
        out.append(f"- {label} (`{name}`) by task: {by_task}. By camera ({' / '.join(d['cameras'])}): {cams}."
                   + partial(name, eps))

    out += ["", "Latencies (ms): the median over the row's episodes of each episode's median per System-2 forecast "
            "(all its U-Net calls) and per System-1 step, with the row's two episode threads on the 2 cores. "
            "The System-1 column times the per-step action only: LTM-H's lift and fits run once per forecast "
            "and are not in it.",
            "", "Targets. A comparison of two rows is paired: it counts only the episodes (task, camera, seed) both "
            "rows played, how many each solves that the other does not, and the exact two-sided sign test p on "
            "those; p ≥ 0.05 means the difference is within chance.", ""]

    for name, label, goal in (("ltm-s_oracle", "LTM-S (oracle motion)", 85), ("ltm-s_motion", "LTM-S (fast System 2)", 60),
                              ("ltm-s_student", "LTM-S (student)", 60),
                              ("ltm-h_motion", "LTM-H (fast System 2)", 50),
                              ("ltm-h_student", "LTM-H (student)", 50)):
        r = rows[name]
        if r is None:
            out.append(f"- {label} ≥ {goal} %: `{name}` not run yet")
            continue
        k, n = r[0]["overall"]["successes"], r[0]["overall"]["episodes"]
        met = "met" if 100 * k >= goal * n else "**not met**"
        zero = [c["task"] for c in r[0]["per_task"] if not c["successes"]]
        zero = f"; no task at 0 %: {'**not met** (' + ', '.join(zero) + ')' if zero else 'met'}"
        out.append(f"- {label} ≥ {goal} %: {pct(k, n)} ({k}/{n}), {met}{zero}{partial(name, r[1])}")

    def compare(an, bn, what, verdict):
        ra, rb = rows[an], rows[bn]
        if ra is None or rb is None:
            missing = " and ".join(f"`{x}`" for x, r in ((an, ra), (bn, rb)) if r is None)
            out.append(f"- {what}: {missing} not run yet")
            return
        keys = ra[1].keys() & rb[1].keys()
        n = len(keys)
        if n == 0:
            out.append(f"- {what}: `{an}` and `{bn}` share no episodes")
            return
        ka, kb = (sum(r[1][x] for x in keys) for r in (ra, rb))
        a_only = sum(ra[1][x] and not rb[1][x] for x in keys)
        b_only = sum(rb[1][x] and not ra[1][x] for x in keys)
        p = sign_test(a_only, b_only)
        flags = "".join(partial(x, r[1]) for x, r in ((an, ra), (bn, rb)))
        out.append(f"- {what}: {pct(ka, n)} vs {pct(kb, n)} ({ka} vs {kb} of {n} shared episodes; only `{an}` "
                   f"solves {a_only}, only `{bn}` {b_only}; p = {p:.2g}), {verdict(ka, kb, n, p)}{flags}")

    def beats(ka, kb, n, p):
        return ("met" if ka > kb else "**not met**") + (", but within chance" if p >= 0.05 else "")

    def at_least(ka, kb, n, p):
        return ("met" if ka >= kb else "**not met**") + (", but within chance" if p >= 0.05 else "")

    def within5(ka, kb, n, p):
        return "met" if 100 * (kb - ka) <= 5 * n else "**not met**"

    def diff(ka, kb, n, p):
        return f"student-quant − student = {100 * (kb - ka) / n:+.1f} points"

    compare("ltm-s_motion", "ltm-h_motion", "LTM-S not below LTM-H with the same System 2 (fast)", at_least)
    compare("ltm-s_motion", "sys1-only_nomotion", "LTM-S (fast System 2) beats the System-1-only baseline "
            "trained without motion", beats)
    compare("ltm-s_student", "sys1-only", "LTM-S beats `sys1-only`", beats)
    compare("ltm-h_student", "sys1-only", "LTM-H beats `sys1-only`", beats)
    def gain(what):
        """A verdict: the first row's lead over the second, in points, named `what`."""
        return lambda ka, kb, n, p: (f"{what} = {100 * (ka - kb) / n:+.1f} points"
                                     + (", within chance" if p >= 0.05 else ""))

    compare("ltm-s_motion", "ltm-s_motion_s2-12400", "System 2 trained 10,600 iterations on the core's flow (session 40) "
            "against 3,000 (session 39) (LTM-S)", gain("new − previous"))
    compare("ltm-h_motion", "ltm-h_motion_s2-12400", "System 2 trained 10,600 iterations on the core's flow (session 40) "
            "against 3,000 (session 39) (LTM-H)", gain("new − previous"))
    compare("ltm-s_motion_s2-12400", "ltm-s_motion_s2-9400", "System 2 trained on the core's flow as previous motion (session 39) "
            "against the one of sessions 13–38 (LTM-S)", gain("new − previous"))
    compare("ltm-h_motion_s2-12400", "ltm-h_motion_s2-9400", "System 2 trained on the core's flow as previous motion (session 39) "
            "against the one of sessions 13–38 (LTM-H)", gain("new − previous"))
    compare("ltm-s_motion_s2-9400", "ltm-h_motion_s2-9400", "LTM-S not below LTM-H with the System 2 of sessions 13–38",
            at_least)
    compare("ltm-h_motion_s2-9400", "ltm-h_student", "the fast System 2 (sessions 13–38) against the student (LTM-H)",
            gain("motion − student"))
    compare("ltm-h_motion_radius4", "ltm-h_motion_no-release", "LTM-H's release rule (fast System 2)",
            gain("with − without"))
    compare("ltm-h_oracle_radius4", "ltm-h_oracle_no-release", "LTM-H's release rule (oracle motion)",
            gain("with − without"))
    compare("ltm-h_motion_s2-9400", "ltm-h_motion_radius4", "LTM-H's grasp changes of session 33 (radius 7 cm, the close "
            "over a grasp point) against session 32's (fast System 2)", gain("new − old"))
    compare("ltm-h_oracle", "ltm-h_oracle_radius4", "LTM-H's grasp changes of session 33 (radius 7 cm, the close "
            "over a grasp point) against session 32's (oracle motion)", gain("new − old"))
    compare("ltm-s_oracle", "ltm-s_oracle_vit-wide", "the narrower ViT-T (the default) against the wide one "
            "(LTM-S, oracle motion)", gain("narrower − wide"))
    compare("ltm-s_motion_s2-9400", "ltm-s_motion_vit-wide", "the narrower ViT-T (the default) against the wide one "
            "(LTM-S, fast System 2 of sessions 13–38)", gain("narrower − wide"))
    compare("ltm-s_oracle_vit-small-s38", "ltm-s_oracle", "session 38's narrower ViT-T (rounds of the fixed press "
            "teachers, not shipped) against the default, session 36's (LTM-S, oracle motion)", gain("candidate − default"))
    compare("ltm-s_motion_vit-small-s38", "ltm-s_motion_s2-9400", "session 38's narrower ViT-T (rounds of the fixed press "
            "teachers, not shipped) against the default, session 36's (LTM-S, fast System 2 of sessions 13–38)", gain("candidate − default"))
    compare("ltm-s_oracle", "ltm-s_oracle_vit-small-s34", "the narrower ViT-T of session 36 (the fixed pick "
            "teacher) against session 34's (LTM-S, oracle motion)", gain("new − previous"))
    compare("ltm-s_motion_s2-9400", "ltm-s_motion_vit-small-s34", "the narrower ViT-T of session 36 (the fixed pick "
            "teacher) against session 34's (LTM-S, fast System 2 of sessions 13–38)", gain("new − previous"))
    compare("ltm-s_oracle_vit-small-s34", "ltm-s_oracle_vit-small-s30", "the narrower ViT-T of session 34 against "
            "session 30's (LTM-S, oracle motion)", gain("new − previous"))
    compare("ltm-s_motion_vit-small-s34", "ltm-s_motion_vit-small-s30", "the narrower ViT-T of session 34 against "
            "session 30's (LTM-S, fast System 2)", gain("new − previous"))
    compare("ltm-s_oracle_vit-wide", "ltm-s_oracle_vit-s25", "the ViT-T of session 26 against session 25's "
            "(LTM-S, oracle motion)", gain("new − previous"))
    compare("ltm-s_motion_vit-wide", "ltm-s_motion_vit-s25", "the ViT-T of session 26 against session 25's "
            "(LTM-S, fast System 2)", gain("new − previous"))
    compare("ltm-s_oracle_vit-s25", "ltm-s_oracle_vit-s24", "the ViT-T of session 25 against session 24's "
            "(LTM-S, oracle motion)", gain("new − previous"))
    compare("ltm-s_oracle_vit-s24", "ltm-s_oracle_vit-s18", "the ViT-T of session 24 against session 18's "
            "(LTM-S, oracle motion)", gain("new − previous"))
    compare("ltm-s_oracle_vit-s18", "ltm-s_oracle_vit-prev", "the ViT-T of session 18 against the previous one "
            "(LTM-S, oracle motion)", gain("new − previous"))
    compare("ltm-s_motion", "ltm-s_oracle", "the ViT-T on the fast System 2's forecasts against on oracle motion",
            gain("forecast − oracle"))
    compare("ltm-s_motion_vit-s18", "ltm-s_oracle_vit-s18", "session 18's ViT-T on the fast System 2's forecasts "
            "against on oracle motion", gain("forecast − oracle"))
    compare("ltm-h_student", "ltm-h_student_prev-zero", "previous motion from the core's flow ≥ zero motion", at_least)
    compare("ltm-h_student", "ltm-h_teacher4", "student within 5 points of the teacher (or above it)", within5)
    compare("ltm-h_student", "ltm-h_student-quant", "int8 weights", diff)
    return "\n".join(out) + "\n"


def refresh_card(path, body):
    """Put `body` under SECTION in a model card: replace the section, else insert it where
    export_trained.py does (before the golden-I/O line, else at the end)."""
    text = path.read_text()
    block = f"{SECTION}\n\n{body.strip()}\n"
    head = "\n" + SECTION + "\n"
    if head in text:
        a = text.index(head) + 1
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
    global GRID
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dir", type=Path, default=GRID,
                    help="the rows' folder (default results/grid; results/val for the validation rows)")
    ap.add_argument("--readme", action="store_true", help="refresh the marked block in README.md")
    ap.add_argument("--cards", action="store_true",
                    help="write models/trained/closed_loop.md and refresh the model cards' section")
    a = ap.parse_args()
    if a.dir.resolve() != GRID and (a.readme or a.cards):
        raise SystemExit("--readme and --cards report the grid (results/grid) only, not --dir " + str(a.dir))
    GRID = a.dir.resolve()

    rows = {name: load(name, want) for name, *_, want in ROWS}
    if all(r is None for r in rows.values()):
        raise SystemExit(f"no grid results in {GRID}")
    set_grid(rows)
    text = summary(rows)

    # every check before anything is written
    readme = None
    if a.readme:
        r = README.read_text()
        if r.count(MARK_BEGIN) != 1 or r.count(MARK_END) != 1 or r.index(MARK_BEGIN) > r.index(MARK_END):
            raise SystemExit(f"{README}: needs one `{MARK_BEGIN.strip()}` line, then one `{MARK_END}` line")
        readme = r[:r.index(MARK_BEGIN) + len(MARK_BEGIN)] + text + r[r.index(MARK_END):]
    cards = sorted(TRAINED.glob("MODEL_CARD_*.md")) if a.cards else []
    if a.cards and not cards:
        raise SystemExit(f"no model cards in {TRAINED}")

    if not (a.readme or a.cards):
        sys.stdout.write(text)
    if readme is not None and readme != README.read_text():
        README.write_text(readme)
        print("updated", README, file=sys.stderr)
    if a.cards:
        if not CLOSED_LOOP.exists() or CLOSED_LOOP.read_text() != text:
            CLOSED_LOOP.write_text(text)
            print("updated", CLOSED_LOOP, file=sys.stderr)
        for c in cards:
            refresh_card(c, text)


if __name__ == "__main__":
    main()
