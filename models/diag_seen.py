"""Why LTM-S fails with the fast System 2, read offline from DAgger rounds it acted in.

A round recorded with `--model motion` (`dagger_round.sh N CKPT SEED motion`) keeps, at every frame, the
forecast System 1 acted on (`seen_flow`, made at frame `seen_rgb`, `seen_j` frames before) beside the
teacher's exact motion from that frame (`flow`) and the teacher's action (`actions`). Per task group
(picks, the rest) and outcome (solved before the step limit, or not) this prints:

- **forecast vs exact motion**: at the frames where a forecast was just made (j = 0), the cosine between
  the forecast and the teacher's exact motion over the exact motion's 5 % most-moving pixels, by plan
  index (the first forecast of an episode, the second, ...). The first plans start from the expert's
  states; later ones from the states the policy reached.
- **System 1 vs the teacher** (`--ckpt`, a train_vit.py checkpoint): the median cosine between the
  ViT-T's translation and the teacher's where the teacher moves the hand (in a pick: before it closes),
  the ratio of their mean lengths, and grip agreement, with three motion inputs on the same states:
  `seen` (what the loop gave it), `exact` (the teacher's exact motion from the current frame, j = 0) and
  `zero`. If `exact` agrees and `seen` does not, the forecast, not System 1's reading of it, is what fails.

Run:  models/.venv/bin/python models/diag_seen.py --rounds 79,81 [--ckpt models/runs/vit_s36/ckpt.pt]
"""
import argparse
import json
import pathlib

import numpy as np
import torch

import train_vit as V

STEP_LIMIT = 500  # an episode that ran this many steps timed out
PLANS = 12


def episodes(root):
    """(task, solved, frame arrays) of every episode in the System-1 shards under `root` that stored the
    forecast it acted on."""
    for d in sorted(pathlib.Path(root).glob("shard_*")):
        meta = json.loads((d / "meta.json").read_text())
        if not meta.get("seen"):
            continue
        L = {k: np.load(d / f"{k}.npy", mmap_mode="r") for k in
             ("step", "act_start", "ep_start", "actions", "ep_task", "rgb", "flow", "seen_flow", "seen_rgb", "seen_j")}
        ep_start = np.asarray(L["ep_start"])
        ep_end = np.append(ep_start[1:], len(L["step"]))
        act_start = np.asarray(L["act_start"])
        n_act = np.diff(np.append(act_start, len(L["actions"])))
        for e in range(len(ep_start)):
            fr = np.arange(ep_start[e], ep_end[e])
            steps = np.asarray(L["step"][fr])
            acted = steps < n_act[e]
            yield (meta["task_names"][L["ep_task"][e]], bool(n_act[e] < STEP_LIMIT), L, fr[acted],
                   act_start[e] + steps[acted])


def forecast_cosines(L, fr):
    """Per plan (frames with seen_j == 0, in order): cosine of forecast and exact motion over the exact
    motion's most-moving 5 % of pixels."""
    fr = fr[np.asarray(L["seen_j"][fr]) == 0]
    out = []
    for t in fr:
        s, f = np.asarray(L["seen_flow"][t], np.float32), np.asarray(L["flow"][t], np.float32)
        mag = np.linalg.norm(f, axis=0)
        mask = (mag >= np.percentile(mag, 95)) & (mag > 1e-3)
        if mask.sum() < 5:
            out.append(np.nan)
            continue
        a, b = s[:, mask], f[:, mask]
        out.append(float((a * b).sum() / (np.linalg.norm(a) * np.linalg.norm(b) + 1e-8)))
    return out


def rgb(x):
    return torch.from_numpy(np.asarray(x).transpose(0, 3, 1, 2).astype(np.float32) / 127.5 - 1)


@torch.no_grad()
def system1_agreement(model, L, fr, rows, motion, pick):
    """(cosines, predicted lengths, label lengths where the teacher moves the hand (a pick's: before it
    closes), grip agreements) of one episode."""
    if motion == "seen":
        y, x0 = torch.from_numpy(np.asarray(L["seen_flow"][fr], np.float32)), rgb(L["seen_rgb"][fr])
    else:
        x0 = rgb(L["rgb"][fr])
        y = (torch.from_numpy(np.asarray(L["flow"][fr], np.float32)) if motion == "exact"
             else torch.zeros(len(fr), 2, *x0.shape[2:]))
    out = torch.tanh(model.raw(torch.cat([y, x0, rgb(L["rgb"][fr])], 1)) * model.out_scale).numpy()
    lab = np.asarray(L["actions"][rows], np.float32)
    approach = (np.linalg.norm(lab[:, :3], axis=1) > 0.05) & ((lab[:, 3] <= 0) | (not pick))
    p, t = out[approach, :3], lab[approach, :3]
    cos = (p * t).sum(1) / (np.linalg.norm(p, axis=1) * np.linalg.norm(t, axis=1) + 1e-8)
    return cos, np.linalg.norm(p, axis=1), np.linalg.norm(t, axis=1), (out[:, 3] > 0) == (lab[:, 3] > 0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", required=True, help="comma-separated DAgger round numbers (fast-System-2 rounds)")
    ap.add_argument("--data", default=str(pathlib.Path(__file__).parent / "data" / "s1"))
    ap.add_argument("--ckpt", help="a train_vit.py checkpoint: System 1's agreement with the teacher")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    model = None
    if a.ckpt:
        model = V.load_teacher(a.ckpt)
    groups = {}
    for r in a.rounds.split(","):
        root = pathlib.Path(a.data) / f"dagger{int(r)}"
        if not root.is_dir():
            raise SystemExit(f"no round {r}: {root} is not a folder")
        for task, solved, L, fr, rows in episodes(root):
            if not len(fr):
                continue
            g = groups.setdefault(("picks" if task.startswith("pick") else "the rest", solved),
                                  {"n": 0, "plans": [[] for _ in range(PLANS)], **{m: [] for m in ("seen", "exact", "zero")}})
            g["n"] += 1
            for i, c in enumerate(forecast_cosines(L, fr)[:PLANS]):
                g["plans"][i].append(c)
            if model is not None:
                for m in ("seen", "exact", "zero"):
                    g[m].append(system1_agreement(model, L, fr, rows, m, task.startswith("pick")))
    if not groups:
        raise SystemExit(f"rounds {a.rounds}: no episode stored the forecast it acted on (record them with motion)")
    print(f"rounds {a.rounds}" + (f", System 1 {a.ckpt}" if model else ""))
    print("\n| tasks | solved | episodes | forecast vs exact motion, cosine by plan 1..%d |" % PLANS)
    print("|---|---|---|---|")
    for (tasks, solved), g in sorted(groups.items()):
        cells = " ".join(f"{np.nanmean(p):.2f}" if np.isfinite(p).any() else "—" for p in map(np.array, g["plans"]))
        print(f"| {tasks} | {'yes' if solved else 'no'} | {g['n']} | {cells} |")
    if model is None:
        return
    print("\n| tasks | solved | motion input | cosine where the teacher moves (median) | length ratio | grip agreement |")
    print("|---|---|---|---|---|---|")
    for (tasks, solved), g in sorted(groups.items()):
        for m in ("seen", "exact", "zero"):
            cos, lp, lt, grip = (np.concatenate([x[i] for x in g[m]]) for i in range(4))
            ratio = lp.mean() / max(lt.mean(), 1e-8) if len(lt) else np.nan
            print(f"| {tasks} | {'yes' if solved else 'no'} | {m} | {np.median(cos) if len(cos) else np.nan:.2f} "
                  f"| {ratio:.2f} | {grip.mean():.3f} |")


if __name__ == "__main__":
    main()
