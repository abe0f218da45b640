"""Does a System 2's forecast open and close the fingers where the exact motion does? From `host eval-forecast
--json` reports (their states' `oracle_gap_m` / `forecast_gap_m`, the finger gap [now, then] LTM-H's grip follows).

Run:  python3 results/finger_gaps.py results/eval_forecast/motion_s31.json [more reports]

States are split by the exact motion's gap change: a release (opens by more than 2 cm, LTM-H's grip_change_m),
a close (narrows by more than 2 cm), or neither; for each, the forecast's mean gap change and how often it
crosses the same 2 cm (a release that opens, a close that closes, a still gap that opens).
"""
import json
import sys

CHANGE_M = 0.02


def main(paths):
    if not paths:
        sys.exit(__doc__)
    for path in paths:
        states = json.load(open(path))["states"]
        groups = {"release": [], "close": [], "neither": []}
        for s in states:
            o, f = s.get("oracle_gap_m"), s.get("forecast_gap_m")
            if not o or not f:
                continue
            do, df = o[1] - o[0], f[1] - f[0]
            groups["release" if do > CHANGE_M else "close" if do < -CHANGE_M else "neither"].append(df)
        if not any(groups.values()):
            sys.exit(f"{path}: no state with both finger gaps (a report from before session 31?)")
        parts = []
        for name, v in groups.items():
            crossed = sum(d < -CHANGE_M if name == "close" else d > CHANGE_M for d in v)
            what = "close" if name == "close" else "open"
            mean = 100 * sum(v) / len(v) if v else float("nan")
            parts.append(f"{name} {len(v)} states: forecast gap change {mean:+.2f} cm, {what} {crossed}")
        print(f"{path}: " + "; ".join(parts))


if __name__ == "__main__":
    main(sys.argv[1:])
