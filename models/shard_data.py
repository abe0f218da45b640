"""Packs `host sim record` episodes into System-2 training shards (issue 19, item 3).

A recorded episode holds depth, segmentation, poses and more (2–4 MB at 64 px); System 2 needs
per pair only the frame, the previous motion, the target motion, the caption and (for the
gripper metrics) the gripper's pixels: ~45 kB. A shard is one folder of `.npy` arrays over the
pairs of a few hundred episodes, written under a temporary name and renamed when complete (so a
folder without `.partial` is always whole); `train_motion.py` memory-maps shards and picks up new
ones while it trains, so memory stays bounded by the page cache, not by the dataset.

Pairs kept, as `ltm_data.System2Pairs` keeps them: frames whose target motion is not zero, plus
the episode's last frames (zero motion when the instruction is done). The previous motion of a
frame before k (an episode's first forecast) is zero, as the controller gives it.

`--prev-source core` stores as previous motion the core's own estimate, what the controller conditions
System 2 on at run time, instead of the simulator's exact y(t, t-k): the dense optical flow
(`host flow --pairs --preset fast`, the controller's preset) of (x_t, x_(t-k)), encoded and clamped as
the core encodes it. `meta.json` says which (`prev_source`). The exact motion's mismatch matters most
in the picks: with the shipped fast System 2 and ViT-T, the picks of seeds 58-61 are solved 19 / 48
times with the exact previous motion, 12 with the core's and 3 with none (`results/val3/prev_motion_s39/`).

Run:  models/.venv/bin/python models/shard_data.py --data models/data/fresh64 --out models/data/shards/train
      (--delete-episodes removes each episode folder once its shard is written: the simulator
      regenerates it from its seed)

Shard layout (`<out>/shard_<first-episode-hash>/`):
  rgb.npy    uint8   [N, H, W, 3]
  target.npy float16 [N, 2, H, W]  y(t, t+k), model space [-1, 1]
  prev.npy   float16 [N, 2, H, W]  y(t, t-k), model space, 0 at an episode's first forecast
  grip.npy   uint8   [N, H, W]     1 on the gripper's pixels (hand, fingers)
  task.npy   int32   [N]           index into meta.json `tasks`
  meta.json  {size, k_frames, motion_range, tasks: [[caption, ...], ...], episodes: [...], seeds,
              pairs, grip_change_only}
`--grip-change-only` keeps only the pairs whose k-step motion window holds a change of the
gripper command (the fingers closing or opening: ~2 pairs a change at stride 5), a root for
train_motion.py to draw often, since a forecast that never shows the fingers open never lets
LTM-H release what it holds.

System 1's shards (`--system1`, for train_vit.py; issue 20): every frame of every episode, since
the ViT-T's x_(i+j) runs over the whole window, and the action of every control step:
  rgb.npy       uint8   [F, H, W, 3]   every frame
  flow.npy      float16 [F, 2, H, W]   y(t, t+k), model space (in a relabelled episode the expert's
                                       motion from the visited state)
  step.npy      int32   [F]            control step of the frame
  episode.npy   int32   [F]            episode of the frame (index into meta.json `episodes`)
  actions.npy   float32 [A, 4]         the action to imitate at every step (the expert's; in a
                                       relabelled episode the shadow expert's, expert_actions.npy)
  act_start.npy int64   [E]            first row of each episode's actions
  ep_start.npy  int64   [E]            first frame of each episode
  ep_task.npy   int32   [E]            task of each episode (index into meta.json `task_names`)
  seen_flow.npy float16 [F, 2, H, W]   only in a DAgger recording whose policy had a System 2
                                       (`seen: true`): the forecast its System 1 acted on at the
                                       frame, model space
  seen_rgb.npy  uint8   [F, H, W, 3]   the frame that forecast was made from (x_i)
  seen_j.npy    int32   [F]            control steps since that forecast (j)
  meta.json  {kind: system1, size, k_frames, frame_stride, motion_range, task_names, episodes,
              relabelled, seeds, frames, seen}
"""
import argparse
import hashlib
import json
import pathlib
import shutil
import subprocess
import tempfile

import numpy as np

import ltm_contract as C
import ltm_data


def grip_change_frames(meta, actions):
    """Frames whose k-step motion window holds a change of the gripper command (the hand starts
    open): the few pairs where the fingers close or open, which a forecast has to show for
    LTM-H's grip to follow it."""
    closed = np.concatenate([[False], actions[:, 3] > 0])
    changes = np.flatnonzero(closed[1:] != closed[:-1])  # the step whose command differs
    k_steps = meta["k_steps"]
    return {t for t, s in enumerate(meta["frame_steps"]) if ((changes >= s) & (changes < s + k_steps)).any()}


def core_prev(rgb, k, host, frames):
    """The core's previous motion y(t, t-k) at the given frames t of one episode (`rgb` [T, H, W, 3]),
    in model space [-1, 1] as the controller feeds it to System 2: `host flow --pairs` with the
    controller's preset on (x_t, x_(t-k)), pixels / (MOTION_RANGE * side), clamped. Frames before k
    get zero (the first forecast has no previous motion). Only the frames asked for are measured: a
    shard keeps a subset of an episode's frames (with --grip-change-only, a few)."""
    frames = np.asarray(frames, np.int64)
    side = rgb.shape[1]
    out = np.zeros((len(frames), 2, side, side), np.float32)
    late = np.flatnonzero(frames >= k)
    if not len(late):
        return out
    t = frames[late]
    with tempfile.TemporaryDirectory(prefix="core_prev_") as tmp:
        pairs, flows = pathlib.Path(tmp) / "pairs.npy", pathlib.Path(tmp) / "flows.npy"
        np.save(pairs, np.stack([rgb[t], rgb[t - k]], 1))
        r = subprocess.run([str(host), "flow", "--pairs", str(pairs), "--save", str(flows), "--preset", "fast"],
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"host flow failed ({r.returncode}): {r.stderr.strip()[-400:]}")
        px = np.load(flows)
    if px.shape != (len(t), 2, side, side):
        raise RuntimeError(f"host flow wrote {px.shape}, expected {(len(t), 2, side, side)}")
    out[late] = np.clip(px / (C.MOTION_RANGE * side), -1.0, 1.0)
    return np.nan_to_num(out, nan=0.0)


def episode_pairs(d, k_frames_expected=None, grip_change_only=False, prev_host=None):
    """(rgb, target, prev, grip, meta) of the kept pairs of one episode folder (only those of
    `grip_change_frames` with `grip_change_only`); with `prev_host` (a `host` binary) the previous
    motion is the core's estimate (`core_prev`), else the simulator's exact motion."""
    meta = json.loads((d / "meta.json").read_text())
    if abs(meta["motion_range"] - C.MOTION_RANGE) > 1e-6:
        raise ValueError(f"{d}: motion_range {meta['motion_range']} != contract {C.MOTION_RANGE}")
    k = meta["k_frames"]
    if k_frames_expected is not None and k != k_frames_expected:
        raise ValueError(f"{d}: k_frames {k} != {k_frames_expected} of the other episodes")
    rgb = np.load(d / "rgb.npy")
    flow = np.load(d / "flow.npy")
    prev = np.load(d / "flow_prev.npy")
    seg = np.load(d / "seg.npy", mmap_mode="r")
    side = rgb.shape[1]
    tgt = (flow - 0.5) * 2
    mag = np.sqrt(((tgt * C.MOTION_RANGE * side) ** 2).sum(1)).mean((1, 2))
    t_max = rgb.shape[0]
    keep = [t for t in range(t_max) if mag[t] >= ltm_data.ZERO_MOTION_PX or t + k >= t_max - 1]
    if grip_change_only:
        labels = d / ("expert_actions.npy" if meta.get("relabelled_from") else "actions.npy")
        changing = grip_change_frames(meta, np.load(labels))
        keep = [t for t in keep if t in changing]
    if prev_host is not None:
        prv = core_prev(rgb, k, prev_host, keep)
    else:
        prv = (prev[keep] - 0.5) * 2
        prv[np.asarray(keep, np.int64) < k] = 0.0
    ids = [i for i, n in enumerate(meta["body_names"]) if n in ltm_data.GRIPPER_BODIES]
    grip = np.isin(seg[keep], ids).astype(np.uint8)
    return rgb[keep], tgt[keep].astype(np.float16), prv.astype(np.float16), grip, meta


def pack_system2(group, grip_change_only=False, prev_host=None):
    """System 2's arrays and meta of one shard (layout above), or None if no episode is kept;
    `prev_host`: the previous motion from the core's flow (`episode_pairs`)."""
    rgbs, tgts, prvs, grips, tasks = [], [], [], [], []
    task_names, captions, names, seeds, k_frames = [], [], [], [], None
    for d in group:
        meta = json.loads((d / "meta.json").read_text())
        if not (meta.get("success", False) or meta.get("relabelled_from")):
            continue  # a failed expert episode (a relabelled one carries the expert's labels either way)
        rgb, tgt, prv, grip, meta = episode_pairs(d, k_frames, grip_change_only, prev_host)
        k_frames = meta["k_frames"]
        if not len(rgb):
            continue
        if meta["task"] not in task_names:
            task_names.append(meta["task"])
            captions.append(list(meta["instructions"]))
        ti = task_names.index(meta["task"])
        rgbs.append(rgb), tgts.append(tgt), prvs.append(prv), grips.append(grip)
        tasks.append(np.full(len(rgb), ti, np.int32))
        names.append(str(d)), seeds.append(int(meta["seed"]))
    if not rgbs:
        return None
    arrays = {"rgb": np.concatenate(rgbs), "target": np.concatenate(tgts), "prev": np.concatenate(prvs),
              "grip": np.concatenate(grips), "task": np.concatenate(tasks)}
    meta = {"size": int(rgbs[0].shape[1]), "k_frames": k_frames, "motion_range": C.MOTION_RANGE,
            "tasks": captions, "task_names": task_names, "episodes": names, "seeds": sorted(set(seeds)),
            "pairs": int(sum(len(r) for r in rgbs)), "grip_change_only": bool(grip_change_only),
            "prev_source": "exact" if prev_host is None else "core"}
    return arrays, meta


def pack_system1(group):
    """System 1's arrays and meta of one shard (`--system1`, layout in the module docstring), or
    None if no episode is kept. Every frame is kept (x_(i+j) runs over the whole window)."""
    rgbs, flows, steps, eps, acts, act_start, ep_frames, tasks = [], [], [], [], [], [], [], []
    seen = {"seen_flow": [], "seen_rgb": [], "seen_j": []}
    with_seen = None
    names, seeds, task_names, relabelled, k_frames, stride, n_act, n_frames = [], [], [], [], None, None, 0, 0
    for d in group:
        meta = json.loads((d / "meta.json").read_text())
        if not (meta.get("success", False) or meta.get("relabelled_from")):
            continue
        if abs(meta["motion_range"] - C.MOTION_RANGE) > 1e-6:
            raise ValueError(f"{d}: motion_range {meta['motion_range']} != contract {C.MOTION_RANGE}")
        if k_frames is not None and (meta["k_frames"], meta["frame_stride"]) != (k_frames, stride):
            raise ValueError(f"{d}: k_frames/frame_stride {meta['k_frames']}/{meta['frame_stride']} != {k_frames}/{stride} of the other episodes")
        k_frames, stride = meta["k_frames"], meta["frame_stride"]
        rgb = np.load(d / "rgb.npy")
        flow = np.load(d / "flow.npy")
        act = np.load(d / ("expert_actions.npy" if meta.get("relabelled_from") else "actions.npy")).astype(np.float32)
        fs = np.asarray(meta["frame_steps"], np.int32)
        if len(fs) != len(rgb) or flow.shape[0] != len(rgb):
            raise ValueError(f"{d}: {len(rgb)} frames, {flow.shape[0]} motions, {len(fs)} frame steps")
        has = (d / "seen_flow.npy").exists()
        if with_seen is not None and has != with_seen:
            raise ValueError(f"{d}: {'has' if has else 'lacks'} seen_flow.npy, unlike the episodes before it in this shard "
                             "(shard a DAgger root that kept what System 1 saw apart from the others)")
        with_seen = has
        if has:
            sf, sr, sj = (np.load(d / f"seen_{k}.npy") for k in ("flow", "rgb", "j"))
            if sf.shape != flow.shape or sr.shape != rgb.shape or sj.shape != (len(rgb),):
                raise ValueError(f"{d}: seen_flow {sf.shape}, seen_rgb {sr.shape}, seen_j {sj.shape} do not match {len(rgb)} frames")
            seen["seen_flow"].append(((sf - 0.5) * 2).astype(np.float16))
            seen["seen_rgb"].append(sr)
            seen["seen_j"].append(sj.astype(np.int32))
        if meta["task"] not in task_names:
            task_names.append(meta["task"])
        e = len(names)
        rgbs.append(rgb), flows.append(((flow - 0.5) * 2).astype(np.float16)), steps.append(fs)
        eps.append(np.full(len(rgb), e, np.int32)), acts.append(act)
        act_start.append(n_act), ep_frames.append(n_frames), tasks.append(task_names.index(meta["task"]))
        n_act += len(act)
        n_frames += len(rgb)
        names.append(str(d)), seeds.append(int(meta["seed"]))
        relabelled.append(bool(meta.get("relabelled_from")))
    if not rgbs:
        return None
    arrays = {"rgb": np.concatenate(rgbs), "flow": np.concatenate(flows), "step": np.concatenate(steps),
              "episode": np.concatenate(eps), "actions": np.concatenate(acts),
              "act_start": np.asarray(act_start, np.int64), "ep_start": np.asarray(ep_frames, np.int64),
              "ep_task": np.asarray(tasks, np.int32)}
    if with_seen:
        arrays.update({k: np.concatenate(v) for k, v in seen.items()})
    meta = {"kind": "system1", "size": int(rgbs[0].shape[1]), "k_frames": k_frames, "frame_stride": stride,
            "motion_range": C.MOTION_RANGE, "task_names": task_names, "episodes": names,
            "relabelled": relabelled, "seeds": sorted(set(seeds)), "frames": n_frames, "seen": bool(with_seen)}
    return arrays, meta


def write_shard(out, group, pack=pack_system2):
    """Writes one shard from a list of episode folders; returns its folder (or None if empty)."""
    packed = pack(group)
    if packed is None:
        return None
    arrays, meta = packed
    # the same episodes packed as grip-change pairs get another name: the loaders take a shard
    # name once across all their roots
    key = "\n".join(meta["episodes"]) + ("\ngrip-change-only" if meta.get("grip_change_only") else "")
    h = hashlib.sha1(key.encode()).hexdigest()[:12]
    final = out / f"shard_{h}"
    if final.exists():
        return final
    tmp = out / f"shard_{h}.partial"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    for k, v in arrays.items():
        np.save(tmp / f"{k}.npy", v)
    (tmp / "meta.json").write_text(json.dumps(meta))
    tmp.replace(final)
    return final


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True, help="episode root(s), comma-separated")
    ap.add_argument("--out", required=True)
    ap.add_argument("--episodes-per-shard", type=int, default=200)
    ap.add_argument("--delete-episodes", action="store_true", help="remove each episode folder once it is in a shard")
    ap.add_argument("--system1", action="store_true", help="System 1's shards (every frame and the actions) instead of System 2's")
    ap.add_argument("--grip-change-only", action="store_true",
                    help="System 2's pairs whose motion window holds a change of the gripper command, only (a root to draw more often)")
    ap.add_argument("--prev-source", choices=("exact", "core"), default="exact",
                    help="System 2's previous motion: the simulator's exact motion, or the core's flow as the controller measures it")
    ap.add_argument("--host", default=str(pathlib.Path(__file__).parent.parent / "target" / "release" / "host"),
                    help="the host binary that measures the core's flow (--prev-source core)")
    a = ap.parse_args()
    if a.system1 and a.grip_change_only:
        raise SystemExit("--grip-change-only is for System 2's shards, not --system1")
    if a.system1 and a.prev_source != "exact":
        raise SystemExit("--prev-source is for System 2's shards, not --system1")
    prev_host = None
    if a.prev_source == "core":
        prev_host = pathlib.Path(a.host)
        if not prev_host.is_file():
            raise SystemExit(f"--prev-source core: no host binary at {prev_host} (cargo build --release -p ltm-host)")
    pack = pack_system1 if a.system1 else (lambda g: pack_system2(g, a.grip_change_only, prev_host))
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    eps = ltm_data.episodes(a.data)
    if not eps:
        raise SystemExit(f"no episodes under {a.data} (record some with `host sim record`)")
    # shuffle deterministically so a shard mixes tasks and cameras
    order = np.random.default_rng(0).permutation(len(eps))
    eps = [eps[i] for i in order]
    n = 0
    for i in range(0, len(eps), a.episodes_per_shard):
        group = eps[i:i + a.episodes_per_shard]
        s = write_shard(out, group, pack)
        if s is not None:
            m = json.loads((s / "meta.json").read_text())
            count = m["frames"] if a.system1 else m["pairs"]
            n += count
            print(f"{s.name}: {len(group)} episodes, {count} {'frames' if a.system1 else 'pairs'}", flush=True)
        if a.delete_episodes:
            for d in group:
                shutil.rmtree(d, ignore_errors=True)
    print(f"{n} {'frames' if a.system1 else 'pairs'} in {out}", flush=True)


if __name__ == "__main__":
    main()
