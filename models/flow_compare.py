"""Synthetic optical-flow benchmark with exact ground truth: the core's estimator
(`host flow --pairs`) against OpenCV's DIS ("medium", "fast") and Farnebäck.

Frame pairs are rendered from continuous scenes whose motion is known in closed form:
  translate  whole frame moves by a sub-pixel translation;
  rotate     whole frame rotates (2–8°) about a random point, plus a small translation;
  affine     whole frame under a random affine map (scale, shear, rotation, translation);
  object     static textured background, one or two textured objects translate and rotate
             over it (occlusions at their borders);
  lowtex     a simulator-like scene: flat, gently shaded table and flat-coloured blocks, two
             of which move (large textureless regions, occlusions).
For each reference pixel p the ground truth is where p's scene point is in the target
(`y(reference, target)`, the convention of core/src/motion.rs); pixels whose point is
covered or leaves the frame in the target are marked occluded and left out of the EPE.
"all" = every non-occluded pixel, "moving" = non-occluded pixels with |gt| > 0.5 px.

`--sim DIR` instead evaluates on the simulator's exact ground truth (host/sim/DATASET.md):
every held-out episode (`--seeds`, default 0..5, which training does not use) of every task
and camera under DIR, frame pairs (x_t, x_{t+k}) against `flow.npy` = y(t, t+k) on
`flow_visible` pixels ("fwd"), and (x_t, x_{t−k}) against `flow_prev.npy` = y(t, t−k), the
controller's previous motion ("bwd"), whose visibility is re-derived from depth, segmentation
and body poses with the recorder's rule. Only full-horizon pairs are used; pixels whose
encoded ground truth saturates (|d| ≥ MOTION_RANGE · side) are left out. EPE is pixel-weighted
over each task × camera cell and summarised per task, per camera and overall.

Timings are single-thread (cv2.setNumThreads(1)), median over `--repeat` runs per pair;
OpenCV is timed on ready-made grey images, the core from RGB bytes (its luma conversion
included), in the `host` process.

    models/.venv/bin/pip install -r models/requirements-flow.txt
    cargo build --release -p ltm-host
    models/.venv/bin/python models/flow_compare.py            # synthetic table on stdout
    models/.venv/bin/python models/flow_compare.py --json out.json --repeat 50
    models/.venv/bin/python models/flow_compare.py --sim models/data/sim64 --repeat 3
    target/release/host sim record --out models/data/sim128 --size 128 --seeds 0..5
    models/.venv/bin/python models/flow_compare.py --sim models/data/sim128 --repeat 3
Each core preset of `--presets` is one row (`core_<preset>`); extra arguments after `--` go
to every `host flow` call (e.g. `-- --refine-outer 0`).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

REPO = Path(__file__).resolve().parent.parent
CATEGORIES = ("translate", "rotate", "affine", "object", "lowtex")


# ----------------------------------------------------------------------------------------
# scenes


def rich_texture(rng: np.random.Generator, side: int) -> np.ndarray:
    """Multi-scale coloured noise plus anti-aliased shapes, float32 HxWx3 in 0..255."""
    img = np.zeros((side, side, 3), np.float32)
    for sigma, weight in ((0.8, 0.4), (2.0, 1.0), (5.0, 1.4), (12.0, 2.0)):
        n = cv2.GaussianBlur(rng.standard_normal((side, side, 3)).astype(np.float32), (0, 0), sigma)
        img += weight * n / (n.std() + 1e-6)
    img = 128 + 45 * img / img.std()
    canvas = np.clip(img, 0, 255).astype(np.uint8)
    for _ in range(side // 6):
        colour = tuple(int(c) for c in rng.integers(0, 256, 3))
        c = tuple(int(v) for v in rng.integers(0, side * 16, 2))
        r = int(rng.integers(side // 40 + 2, side // 10 + 3)) * 16
        if rng.random() < 0.5:
            cv2.circle(canvas, c, r, colour, -1, cv2.LINE_AA, shift=4)
        else:
            cv2.rectangle(canvas, c, (c[0] + r, c[1] + r // 2), colour, -1, cv2.LINE_AA, shift=4)
    return cv2.GaussianBlur(canvas.astype(np.float32), (0, 0), 0.6)


def flat_texture(rng: np.random.Generator, side: int, colour) -> np.ndarray:
    """A flat colour with a gentle shading gradient and sensor-like noise."""
    y, x = np.mgrid[0:side, 0:side].astype(np.float32) / side
    g = rng.uniform(-25, 25, 2)
    shade = (g[0] * (x - 0.5) + g[1] * (y - 0.5))[..., None]
    img = np.asarray(colour, np.float32)[None, None] + shade
    img += cv2.GaussianBlur(rng.standard_normal((side, side, 3)).astype(np.float32), (0, 0), 1.0) * 1.5
    return np.clip(img, 0, 255)


def rot(theta: float, scale: float = 1.0) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return scale * np.array([[c, -s], [s, c]], np.float64)


class Layer:
    """A textured object: canvas, shape (signed distance in object coordinates), and its
    placements o -> A o + b in the reference and in the target."""

    def __init__(self, tex, half, ellipse, a_ref, b_ref, a_tgt, b_tgt):
        self.tex, self.half, self.ellipse = tex, np.asarray(half, np.float64), ellipse
        self.a_ref, self.b_ref, self.a_tgt, self.b_tgt = a_ref, b_ref, a_tgt, b_tgt

    def alpha(self, o: np.ndarray) -> np.ndarray:
        """Anti-aliased coverage at object coordinates `o` (..., 2)."""
        if self.ellipse:
            r = np.sqrt(((o / self.half) ** 2).sum(-1))
            sdf = (r - 1.0) * self.half.min()
        else:
            q = np.abs(o) - self.half
            sdf = np.maximum(q[..., 0], q[..., 1])
        return np.clip(0.5 - sdf, 0.0, 1.0)

    def colour(self, o: np.ndarray) -> np.ndarray:
        c = self.tex.shape[0] / 2
        return remap(self.tex, o[..., 0] + c, o[..., 1] + c)

    def to_object(self, p: np.ndarray, target: bool) -> np.ndarray:
        a, b = (self.a_tgt, self.b_tgt) if target else (self.a_ref, self.b_ref)
        return (p - b) @ np.linalg.inv(a).T


def remap(tex: np.ndarray, mx: np.ndarray, my: np.ndarray) -> np.ndarray:
    return cv2.remap(tex, mx.astype(np.float32), my.astype(np.float32), cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT)


def render(side, bg, bg_map, layers, target):
    """Frame as float HxWx3 and the index of the top layer per pixel (-1 = background)."""
    yy, xx = np.mgrid[0:side, 0:side].astype(np.float64)
    p = np.stack([xx, yy], -1)
    w = bg_map(p, target)
    img = remap(bg, w[..., 0], w[..., 1])
    top = np.full((side, side), -1)
    for k, layer in enumerate(layers):
        o = layer.to_object(p, target)
        al = layer.alpha(o)[..., None]
        img = al * layer.colour(o) + (1 - al) * img
        top[al[..., 0] > 0.5] = k
    return img, top


def make_pair(rng: np.random.Generator, side: int, cat: str):
    """(reference u8, target u8, gt float32 HxWx2, valid bool HxW)."""
    pad = side // 2
    big = side + 2 * pad
    layers = []
    m_ref = np.eye(2)
    if cat in ("translate", "rotate", "affine"):
        bg = rich_texture(rng, big)
        mag = rng.uniform(0.5, 0.1 * side)
        ang = rng.uniform(0, 2 * np.pi)
        t = mag * np.array([np.cos(ang), np.sin(ang)])
        if cat == "translate":
            a = np.eye(2)
        elif cat == "rotate":
            a = rot(np.deg2rad(rng.uniform(2, 8)) * rng.choice([-1, 1]))
            t = t * 0.3
        else:
            a = rot(rng.uniform(-0.08, 0.08), rng.uniform(0.92, 1.08)) @ np.array(
                [[1, rng.uniform(-0.08, 0.08)], [rng.uniform(-0.08, 0.08), 1]]
            )
            t = t * 0.5
        centre = rng.uniform(0.3, 0.7, 2) * side
        # Scene point at reference pixel p sits at target pixel q = a (p − c) + c + t.
        fwd = lambda p: (p - centre) @ a.T + centre + t  # noqa: E731
        inv = np.linalg.inv(a)
        bg_static = False
    else:
        if cat == "object":
            bg = rich_texture(rng, big)
        else:
            bg = flat_texture(rng, big, rng.uniform(90, 200, 3))
        fwd = lambda p: p  # noqa: E731
        inv = np.eye(2)
        centre = np.zeros(2)
        t = np.zeros(2)
        bg_static = True
        n_obj = int(rng.integers(1, 3)) if cat == "object" else 3
        for k in range(n_obj):
            half = rng.uniform(0.08, 0.2, 2) * side
            size = int(2 * half.max() + 8)
            tex = rich_texture(rng, size) if cat == "object" else flat_texture(rng, size, rng.uniform(0, 255, 3))
            b_ref = rng.uniform(0.25, 0.75, 2) * side
            moving = cat == "object" or k < 2
            mag = rng.uniform(1.0, 0.1 * side) if moving else 0.0
            ang = rng.uniform(0, 2 * np.pi)
            b_tgt = b_ref + mag * np.array([np.cos(ang), np.sin(ang)])
            a_tgt = rot(np.deg2rad(rng.uniform(-10, 10))) if moving else np.eye(2)
            layers.append(Layer(tex, half, bool(rng.random() < 0.4), np.eye(2), b_ref, a_tgt, b_tgt))

    def bg_map(p, target):
        """Pixel -> background canvas coordinates."""
        w = p
        if target and not bg_static:
            w = (p - centre - t) @ inv.T + centre  # q -> p
        return w + pad

    ref, top_ref = render(side, bg, bg_map, layers, False)
    tgt, top_tgt = render(side, bg, bg_map, layers, True)

    yy, xx = np.mgrid[0:side, 0:side].astype(np.float64)
    p = np.stack([xx, yy], -1)
    q = np.array(fwd(p), copy=True)
    owner = np.full((side, side), -1)
    for k, layer in enumerate(layers):
        sel = top_ref == k
        o = layer.to_object(p[sel], False)
        q[sel] = o @ layer.a_tgt.T + layer.b_tgt
        owner[sel] = k
    gt = (q - p).astype(np.float32)
    inside = (q[..., 0] >= 0) & (q[..., 0] <= side - 1) & (q[..., 1] >= 0) & (q[..., 1] <= side - 1)
    qi = np.clip(np.rint(q).astype(int), 0, side - 1)
    top_at_q = top_tgt[qi[..., 1], qi[..., 0]]
    # Visible in the target iff the same layer is on top where the point lands.
    valid = inside & (top_at_q == owner)
    u8 = lambda f: np.clip(np.rint(f), 0, 255).astype(np.uint8)  # noqa: E731
    return u8(ref), u8(tgt), gt, valid


def dataset(side: int, per_cat: int, seed: int):
    rng = np.random.default_rng(seed + side)
    items = []
    for cat in CATEGORIES:
        for _ in range(per_cat):
            items.append((cat, *make_pair(rng, side, cat)))
    return items


# ----------------------------------------------------------------------------------------
# estimators


def grey(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)


def opencv_methods():
    dis_m = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)
    dis_f = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_FAST)
    return {
        "dis_medium": lambda a, b: dis_m.calc(a, b, None),
        "dis_fast": lambda a, b: dis_f.calc(a, b, None),
        # OpenCV's sample parameters (samples/python/opt_flow.py).
        "farneback": lambda a, b: cv2.calcOpticalFlowFarneback(a, b, None, 0.5, 3, 15, 3, 5, 1.2, 0),
    }


def run_opencv(fn, items, repeat):
    flows, times = [], []
    for _, ref, tgt, _, _ in items:
        a, b = grey(ref), grey(tgt)
        f = fn(a, b)
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            fn(a, b)
            ts.append(time.perf_counter() - t0)
        times.append((np.median(ts), np.min(ts)))
        flows.append(f)
    t = np.array(times) * 1e6
    return flows, (float(np.median(t[:, 0])), float(np.median(t[:, 1])))


def run_core(items, repeat, host, extra):
    side = items[0][1].shape[0]
    pairs = np.stack([np.stack([ref, tgt]) for _, ref, tgt, _, _ in items])
    with tempfile.TemporaryDirectory() as d:
        pin, pout = Path(d) / "pairs.npy", Path(d) / "flows.npy"
        np.save(pin, pairs)
        cmd = [str(host), "flow", "--pairs", str(pin), "--save", str(pout), "--repeat", str(repeat), *extra]
        out = subprocess.run(cmd, check=True, capture_output=True, text=True).stdout
        flows = np.load(pout)  # [N, 2, H, W]
    median = float(out.split("median_us")[1].split()[0])
    fastest = float(out.split("min_us")[1].split()[0])
    assert flows.shape[2:] == (side, side)
    return [f.transpose(1, 2, 0) for f in flows], (median, fastest)


def run_all(items, args, extra, reduce):
    """{method: (reduce(flows, items), (median_us, min_us))} for the core presets and OpenCV's
    methods (each method's flows are reduced, then dropped)."""
    out = {}
    for preset in args.presets:
        flows, us = run_core(items, args.repeat, args.host, ["--preset", preset, *extra])
        out[f"core_{preset}"] = (reduce(flows, items), us)
    if not args.only_core:
        for name, fn in opencv_methods().items():
            flows, us = run_opencv(fn, items, args.repeat)
            out[name] = (reduce(flows, items), us)
    return out


def epe_sums(flows, items):
    """{group: [sum_all, n_all, sum_moving, n_moving]} per item group (category / cell)."""
    acc = {}
    for f, (group, _, _, gt, valid) in zip(flows, items):
        e = np.linalg.norm(f - gt, axis=-1)
        moving = valid & (np.linalg.norm(gt, axis=-1) > 0.5)
        a = acc.setdefault(group, [0.0, 0, 0.0, 0])
        a[0] += float(e[valid].sum())
        a[1] += int(valid.sum())
        a[2] += float(e[moving].sum())
        a[3] += int(moving.sum())
    return acc


def pool(acc, keep=lambda g: True):
    """Pixel-weighted {"all", "moving"} EPE over the groups `keep` selects."""
    s = np.zeros(4)
    for g, a in acc.items():
        if keep(g):
            s += np.array(a, np.float64)
    div = lambda x, n: float(x / n) if n else float("nan")  # noqa: E731
    return {"all": div(s[0], s[1]), "moving": div(s[2], s[3]), "pixels": int(s[1]), "moving_pixels": int(s[3])}


def epe_stats(flows, items):
    acc = epe_sums(flows, items)
    out = {g: pool(acc, lambda x, g=g: x == g) for g in acc}
    out["overall"] = pool(acc)
    return out


def print_ratio(methods, ref="dis_medium"):
    if ref not in methods:
        return
    r_st, r_us = methods[ref]
    for name, (st, us) in methods.items():
        if name.startswith("core_"):
            ratios = [st["overall"][k] / r_st["overall"][k] for k in ("all", "moving")]
            print(
                f"{name} vs {ref}: EPE ratio {ratios[0]:.3f} (all) {ratios[1]:.3f} (moving), "
                f"speed-up {r_us[0] / us[0]:.2f}x (median) {r_us[1] / us[1]:.2f}x (min)"
            )


def synthetic(args, extra):
    results = {}
    for side in args.sizes:
        items = dataset(side, args.per_category, args.seed)
        if args.save_pairs:
            args.save_pairs.mkdir(parents=True, exist_ok=True)
            np.savez_compressed(
                args.save_pairs / f"flow_pairs_{side}.npz",
                categories=np.array([i[0] for i in items]),
                pairs=np.stack([np.stack([i[1], i[2]]) for i in items]),
                gt=np.stack([i[3] for i in items]),
                valid=np.stack([i[4] for i in items]),
            )
        methods = run_all(items, args, extra, epe_stats)
        results[side] = methods

        print(f"\n## {side}x{side}: {len(items)} pairs, EPE px (all non-occluded / moving), us per pair (median / min over repeats, median over pairs)")
        cats = (*CATEGORIES, "overall")
        print("| method | " + " | ".join(cats) + " | us |")
        print("|---" * (len(cats) + 2) + "|")
        for name, (st, us) in methods.items():
            cells = " | ".join(f"{st[c]['all']:.3f} / {st[c]['moving']:.3f}" for c in cats)
            print(f"| {name} | {cells} | {us[0]:.0f} / {us[1]:.0f} |")
        print_ratio(methods)
    return {str(k): {m: {"epe": st, "median_us": us[0], "min_us": us[1]} for m, (st, us) in v.items()} for k, v in results.items()}


# ----------------------------------------------------------------------------------------
# simulator ground truth (host/sim/DATASET.md)


def quat_to_mat(q):
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


DEPTH_TOL_ABS, DEPTH_TOL_REL = 0.01, 0.01


def sim_motion(meta, depth, seg, pose, i, j):
    """y(i, j) in pixels `[H, W, 2]` and its visibility, as host/sim/src/gtflow.rs computes
    them: rigid body motion of each pixel's back-projected point, visible iff it projects in
    front of the camera, inside the image, within 1 cm + 1 % of frame j's depth there."""
    cam = meta["camera_params"]
    k, m = np.array(cam["k"]), np.array(cam["world_to_cv"])
    r, t = m[:3, :3], m[:3, 3]
    h, w = meta["height"], meta["width"]
    v, u = np.mgrid[0:h, 0:w] + 0.5
    d = depth[i].astype(np.float64)
    pc = np.stack([(u - k[0, 2]) / k[0, 0] * d, (v - k[1, 2]) / k[1, 1] * d, d], -1)
    pw = (pc - t) @ r
    s = seg[i]
    out = pw.copy()
    for b in np.unique(s[s >= 0]):
        pi, pj = pose[i, b].astype(np.float64), pose[j, b].astype(np.float64)
        sel = s == b
        out[sel] = ((pw[sel] - pi[:3]) @ quat_to_mat(pi[3:])) @ quat_to_mat(pj[3:]).T + pj[:3]
    qc = out @ r.T + t
    z2 = qc[..., 2]
    u2 = k[0, 0] * qc[..., 0] / z2 + k[0, 2]
    v2 = k[1, 1] * qc[..., 1] / z2 + k[1, 2]
    flow = np.stack([u2 - u, v2 - v], -1)
    inside = (z2 > 0) & (u2 >= 0) & (v2 >= 0) & (u2 < w) & (v2 < h)
    ui = np.clip(np.where(inside, u2, 0), 0, w - 1).astype(int)
    vi = np.clip(np.where(inside, v2, 0), 0, h - 1).astype(int)
    visible = inside & (np.abs(depth[j][vi, ui] - z2) <= DEPTH_TOL_ABS + DEPTH_TOL_REL * z2)
    bg = s < 0
    flow[bg] = 0
    visible[bg] = seg[j][bg] < 0
    return flow, visible


def sim_items(root: Path, seeds, direction):
    """[((task, camera), ref u8, tgt u8, gt [H, W, 2] px, valid)] for held-out episodes."""
    items, checked = [], [0, 0]
    for meta_path in sorted(root.glob("*/*/*/meta.json")):
        ep = meta_path.parent
        if ep.name.startswith("."):
            continue
        meta = json.loads(meta_path.read_text())
        if meta["seed"] not in seeds:
            continue
        kf, side, rng = meta["k_frames"], meta["width"], meta["motion_range"]
        rgb = np.load(ep / "rgb.npy")
        enc = np.load(ep / ("flow.npy" if direction == "fwd" else "flow_prev.npy"))
        need_geo = direction == "bwd" or checked[1] < 5
        if need_geo:
            depth, seg, pose = (np.load(ep / f"{n}.npy") for n in ("depth", "seg", "body_pose"))
        vis_fwd = np.load(ep / "flow_visible.npy")
        n = len(rgb)
        frames = range(n - kf) if direction == "fwd" else range(kf, n)
        for t in frames:
            j = t + kf if direction == "fwd" else t - kf
            gt = ((enc[t] - 0.5) * 2 * rng * side).transpose(1, 2, 0)
            unsaturated = ((enc[t] > 0) & (enc[t] < 1)).all(0)
            if direction == "fwd":
                valid = vis_fwd[t] == 1
                if need_geo:
                    # Spot check that sim_motion is the recorder's rule (forward has a stored mask).
                    _, vis = sim_motion(meta, depth, seg, pose, t, j)
                    checked[0] += int((vis != valid).sum())
            else:
                geo, valid = sim_motion(meta, depth, seg, pose, t, j)
                ok = valid & unsaturated
                checked[0] += int((np.abs(geo[ok] - gt[ok]) > 0.01).any(-1).sum())
            items.append(((meta["task"], meta["camera"]), rgb[t], rgb[j], gt.astype(np.float32), valid & unsaturated))
        checked[1] += 1
    if not items:
        raise SystemExit(f"no episodes with seeds {seeds.start}..{seeds.stop} under {root}")
    if checked[0]:
        print(f"warning: {checked[0]} pixels where the re-derived {direction} motion/visibility disagrees with the stored one", file=sys.stderr)
    return items


def sim(args, extra):
    lo, hi = (int(x) for x in args.seeds.split(".."))
    seeds = range(lo, hi)
    results = {}
    for direction in args.directions:
        items = sim_items(args.sim, seeds, direction)
        accs = run_all(items, args, extra, epe_sums)
        tasks = sorted({g[0] for g in accs[next(iter(accs))][0]})
        cams = sorted({g[1] for g in accs[next(iter(accs))][0]})
        side = items[0][1].shape[0]
        label = "y(t, t+k) vs flow.npy" if direction == "fwd" else "y(t, t-k) vs flow_prev.npy"
        print(f"\n## sim {args.sim.name} {side}x{side} {direction}: {label}, {len(items)} pairs from seeds {lo}..{hi}; "
              "EPE px (visible / moving visible), pixel-weighted")
        names = list(accs)
        print("| | " + " | ".join(names) + " |")
        print("|---" * (len(names) + 1) + "|")
        rows = [(t, lambda g, t=t: g[0] == t) for t in tasks] + [(f"camera {c}", lambda g, c=c: g[1] == c) for c in cams]
        rows.append(("**overall**", lambda g: True))
        table = {}
        for label_r, keep in rows:
            cells = {n: pool(a, keep) for n, (a, _) in accs.items()}
            table[label_r] = cells
            print(f"| {label_r} | " + " | ".join(f"{c['all']:.3f} / {c['moving']:.3f}" for c in cells.values()) + " |")
        print("| us/pair (median / min) | " + " | ".join(f"{us[0]:.0f} / {us[1]:.0f}" for _, us in accs.values()) + " |")
        ov = table["**overall**"]
        print(f"pixels: {ov[names[0]]['pixels']} visible, {ov[names[0]]['moving_pixels']} moving")
        print_ratio({n: ({"overall": table["**overall**"][n]}, us) for n, (_, us) in accs.items()})
        cells = {f"{g[0]}/{g[1]}": {n: pool(a, lambda x, g=g: x == g) for n, (a, _) in accs.items()} for g in accs[names[0]][0]}
        results[direction] = {
            "pairs": len(items),
            "summary": table,
            "cells": cells,
            "us": {n: {"median_us": us[0], "min_us": us[1]} for n, (_, us) in accs.items()},
        }
    return results


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[64, 128])
    ap.add_argument("--per-category", type=int, default=8)
    ap.add_argument("--seed", type=int, default=6)
    ap.add_argument("--repeat", type=int, default=20, help="timed runs per pair")
    ap.add_argument("--presets", nargs="+", default=["default", "fast", "ultrafast"], help="core presets, one row each")
    ap.add_argument("--host", type=Path, default=REPO / "target/release/host")
    ap.add_argument("--json", type=Path, help="also write the numbers here")
    ap.add_argument("--only-core", action="store_true", help="skip OpenCV (for tuning the core)")
    ap.add_argument("--save-pairs", type=Path, help="write the frame pairs/gt of each size as .npz here")
    ap.add_argument("--sim", type=Path, help="evaluate on a recorded sim dataset instead (host/sim/DATASET.md)")
    ap.add_argument("--seeds", default="0..5", help="sim: episode seeds LO..HI (held out from training)")
    ap.add_argument("--directions", nargs="+", default=["fwd", "bwd"], choices=["fwd", "bwd"], help="sim: which motion")
    args, extra = ap.parse_known_args()
    extra = [e for e in extra if e != "--"]
    cv2.setNumThreads(1)
    results = sim(args, extra) if args.sim else synthetic(args, extra)
    if args.json:
        args.json.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
