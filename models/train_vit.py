"""Trains LTM-S's System 1, the ViT-T (issue 20), on System-1 shards (`shard_data.py --system1`).

Input, as the loop gives it (paper eq. 3): [y(i, i+k), x_i, x_(i+j)], y the simulator's exact
motion of the expert's next k steps from x_i (in a relabelled DAgger episode the shadow expert's
motion from the visited state), j a frame of the k-step window after i. Target: the action to
imitate at x_(i+j)'s step (the expert's; in a relabelled episode the shadow expert's).

Objective: a Huber loss (`--huber`) on dx, dy, dz after the tanh, and the grip as a class
(closed = grip > 0): binary cross-entropy on a logit z whose exported output is tanh(z / 2)
(`ltm_nets.VitT(grip_logit=True)`), so the ONNX contract `obs -> [dx, dy, dz, grip]` in [-1, 1]
is today's. AdamW, constant learning rate after a warm-up with a cosine cool-down over the last
`--cooldown` fraction of `--iters`; EMA weights are kept, validated and exported.

Data: every shard under `--shards` (comma-separated, each optionally `folder:weight`),
memory-mapped and rescanned every `--rescan-every` iterations, so memory stays bounded by the
page cache and shards recorded while training runs join it. Validation: `--val` pairs from
`--val-shards` (the expert's validation seeds), drawn once.

Run:  models/.venv/bin/python models/train_vit.py --shards models/data/s1/train \\
          --val-shards models/data/s1/val --out models/runs/vit --threads 1
`--seen-prob P` uses, in shards of a DAgger recording whose policy had a System 2 (`host sim record
--policy ltm-s --model motion`), the forecast its System 1 acted on as the motion of a share P of
their pairs: [forecast made at x_i, x_i, the recorded frame], the loop's input at that step.
`--relabelled-j0` draws the pairs of relabelled (DAgger) episodes at j = 0 only: there the motion
starts at the state the label is from, while at j > 0 the acting policy may have left that motion's
path in between (the expert's own pairs never do).
`--fine-weight W` weighs the pairs whose true translation is shorter than 0.5 (the hand near a
target, where the expert slows down and gates at 1 cm) W times the others in the translation loss;
the log's `val_fine_*` numbers are those pairs' translation MSE and predicted / true length.
`--distil CKPT` adds a second target, a trained ViT-T's own output on the same inputs (its EMA weights,
any shape): the Huber loss of the translations and the BCE of the grip against its grip probability,
weighed `--distil-weight` against the labels' loss, `--fine-weight` applied to it too (a narrower model learning from a wider one, whose
outputs are smoother in the state than the expert's gated actions); the log's `distil` is that loss.
`--no-motion` trains the sys1-only baseline (paper: System 1 alone): the motion channels are
zero in every input, as `host eval --policy sys1-only` feeds them.
Checkpoints atomically every `--ckpt-minutes` (out/ckpt.pt) and exits cleanly after
`--stop-after-minutes`; `--resume out/ckpt.pt` continues where it stopped.
"""
import argparse
import json
import math
import pathlib
import time

import numpy as np
import torch

import ltm_contract as C
import ltm_nets as N
import ltm_train as T


class FramePool:
    """(obs, action) pairs from memory-mapped System-1 shards; `rescan()` adds new shards."""

    KEYS = ("rgb", "flow", "step", "episode", "actions", "act_start", "ep_start")
    SEEN = ("seen_flow", "seen_rgb", "seen_j")

    # The press of each press task as (action axis, sign); None: a label that rises (push,
    # door-close, faucet-turn: the old teachers rose to their travel height to go over their start)
    PRESS = {"button-top": (2, -1), "button-front": (1, 1), "drawer-close": (1, 1), "push": (2, None),
             "door-close": (2, None), "faucet-turn": (2, None)}
    # the steps before success that kept_episodes reads, and the step limit of an episode
    PRESS_LAST, STEP_LIMIT = 6, 500

    def __init__(self, roots, seen_prob=0.0, relabelled_j0=False, drop_never_closed=(), drop_before_seed=None,
                 drop_pressed_back=(), pressed_back_before_seed=None):
        self.roots = T.shard_roots(roots)
        self.seen_prob = seen_prob
        self.relabelled_j0 = relabelled_j0
        self.drop_never_closed = frozenset(drop_never_closed)
        self.drop_before_seed = drop_before_seed
        unknown = set(drop_pressed_back) - set(self.PRESS)
        if unknown:
            raise SystemExit(f"--drop-pressed-back: {sorted(unknown)} are not press tasks ({sorted(self.PRESS)})")
        self.drop_pressed_back = frozenset(drop_pressed_back)
        self.pressed_back_before_seed = pressed_back_before_seed
        self.dropped = 0
        self.shards, self.names, self.weights = [], set(), []
        self.k_frames = None
        self.rescan()
        if not self.shards:
            raise SystemExit(f"no System-1 shards under {roots} (write some with models/shard_data.py --system1)")

    def rescan(self):
        added = 0
        for r, weight in self.roots:
            for d in sorted(r.glob("shard_*")):
                if d.name.endswith(".partial") or d.name in self.names or not (d / "meta.json").exists():
                    continue
                m = json.loads((d / "meta.json").read_text())
                if m.get("kind") != "system1":
                    raise SystemExit(f"{d}: not a System-1 shard (write it with shard_data.py --system1)")
                if abs(m["motion_range"] - C.MOTION_RANGE) > 1e-6:
                    raise SystemExit(f"{d}: motion_range {m['motion_range']} != contract {C.MOTION_RANGE}")
                if self.k_frames is not None and m["k_frames"] != self.k_frames:
                    raise SystemExit(f"{d}: k_frames {m['k_frames']} != {self.k_frames} of the other shards")
                self.k_frames = m["k_frames"]
                keys = self.KEYS + (self.SEEN if m.get("seen") else ())
                s = {k: T.load_random_access(d / f"{k}.npy") for k in keys}
                s["meta"], s["path"] = m, d
                # small per-frame arrays in memory: the sampler reads them every pair
                for k in ("step", "episode", "act_start", "ep_start"):
                    s[k] = np.asarray(s[k])
                n_act = np.diff(np.append(s["act_start"], len(s["actions"])))
                ep_end = np.append(s["ep_start"][1:], len(s["step"]))
                s["ep_end"], s["n_act"] = ep_end, n_act
                s["keep"] = self.kept_episodes(s, m)
                self.dropped += int((~s["keep"]).sum())
                s["n_kept"] = int((ep_end - s["ep_start"])[s["keep"]].sum())
                self.shards.append(s)
                self.weights.append(weight)
                self.names.add(d.name)
                added += 1
        self.sizes = np.array([s["n_kept"] for s in self.shards])
        return added

    def kept_episodes(self, s, m):
        """Per episode of shard s (meta m): False for a relabelled episode whose labels the
        DAgger teacher got wrong before it was fixed, told by the labels alone:

        - of a task in `drop_never_closed` (the picks), labels that never close the hand. The pick
          teacher's phases waited for its own waypoints (`Expert::teacher` before session 36):
          beside a policy that grasps without passing them it said "open, go above the block" to
          the end, even while the policy lifted the block (97 of 100 solved pick episodes of
          rounds 64, 66, 68). With `drop_before_seed`, only episodes of lower seeds.
        - of a task in `drop_pressed_back` (the presses, push, door-close, faucet-turn), an
          episode solved before the step limit whose labels in its last `PRESS_LAST` steps point
          against the press (push, door-close, faucet-turn: rise). These teachers waited the same
          way (before session 37): beside a policy that came to the button, handle, door or lever
          another way they said "back to the approach point" while it pressed (92 of 95 solved
          button-front, 109 of 115 door-close episodes of the fast-System-2 rounds 48-70).
          With `pressed_back_before_seed`, only episodes of lower seeds."""
        keep = np.ones(len(s["ep_start"]), dtype=bool)
        if not (self.drop_never_closed or self.drop_pressed_back) or not any(m["relabelled"]):
            return keep
        names = m["task_names"]
        task = np.load(s["path"] / "ep_task.npy")
        # an episode's seed is the last component of its recorded path (task/camera/SEED)
        seed = [int(pathlib.PurePath(p).name) for p in m["episodes"]]
        for e in range(len(keep)):
            if not m["relabelled"][e]:
                continue
            t = names[task[e]]
            a0, n = int(s["act_start"][e]), int(s["n_act"][e])
            if t in self.drop_never_closed and (self.drop_before_seed is None or seed[e] < self.drop_before_seed):
                keep[e] = bool((np.asarray(s["actions"][a0:a0 + n, 3]) > 0).any())
            elif (t in self.drop_pressed_back and n < self.STEP_LIMIT
                  and (self.pressed_back_before_seed is None or seed[e] < self.pressed_back_before_seed)):
                axis, sign = self.PRESS[t]
                last = np.asarray(s["actions"][a0 + max(0, n - self.PRESS_LAST):a0 + n, axis])
                keep[e] = not bool((last > 0.3).any() if sign is None else (last * sign < 0).any())
        return keep

    def describe(self):
        eps = sum(len(s["meta"]["episodes"]) for s in self.shards)
        relab = sum(sum(s["meta"]["relabelled"]) for s in self.shards)
        seeds = sorted({x for s in self.shards for x in s["meta"]["seeds"]})
        span = f"seeds {seeds[0]}..{seeds[-1]}" if seeds else "no seeds"
        seen = sum(s["n_kept"] for s in self.shards if "seen_flow" in s)
        drop = (f", {self.dropped} relabelled episodes of the old teachers left out"
                if self.drop_never_closed or self.drop_pressed_back else "")
        return (f"{len(self.shards)} shards, {eps} episodes ({relab} relabelled{drop}), {int(self.sizes.sum())} frames "
                f"({seen} with the forecast System 1 saw), {span}")

    def pair(self, s, rng):
        """(frame i, frame i+j, action row) of one random pair of shard s."""
        while True:
            i = int(rng.integers(len(s["step"])))
            e = int(s["episode"][i])
            if not s["keep"][e]:
                continue
            j = 0 if self.relabelled_j0 and s["meta"]["relabelled"][e] else int(rng.integers(self.k_frames))
            ij = i + j
            if ij < s["ep_end"][e] and s["step"][ij] < s["n_act"][e]:
                return i, ij, int(s["act_start"][e] + s["step"][ij])

    def seen_pair(self, s, rng):
        """(frame, action row) of one random frame of shard s that was acted on."""
        while True:
            t = int(rng.integers(len(s["step"])))
            e = int(s["episode"][t])
            if s["keep"][e] and s["step"][t] < s["n_act"][e]:
                return t, int(s["act_start"][e] + s["step"][t])

    def batch(self, n, rng):
        """obs [n, 8, H, W] ([y, x_i, x_(i+j)] in [-1, 1]) and actions [n, 4]."""
        p = self.sizes * np.array(self.weights)
        which = rng.choice(len(self.shards), size=n, p=p / p.sum())
        obs, act = [], []
        for si in which:
            s = self.shards[si]
            if "seen_flow" in s and rng.random() < self.seen_prob:
                # what the loop gave System 1 at this frame: the forecast, its frame x_i, and
                # this frame as x_(i+j)
                t, a = self.seen_pair(s, rng)
                y, x0 = s["seen_flow"][t], s["seen_rgb"][t]
                x1 = s["rgb"][t]
            else:
                i, ij, a = self.pair(s, rng)
                y, x0, x1 = s["flow"][i], s["rgb"][i], s["rgb"][ij]
            x0 = x0.transpose(2, 0, 1).astype(np.float32) / 127.5 - 1
            x1 = x1.transpose(2, 0, 1).astype(np.float32) / 127.5 - 1
            obs.append(np.concatenate([y.astype(np.float32), x0, x1], 0))
            act.append(s["actions"][a])
        return torch.from_numpy(np.stack(obs)), torch.from_numpy(np.stack(act).astype(np.float32))


# A true translation shorter than this (action units, 1 = 1 cm a step) is "fine": the expert slows
# down as it nears a target (proportional control), and its gates (1 cm) are there.
FINE_BELOW = 0.5


def near_target(act):
    """The pairs [n] whose true translation (`act` [n, 4]) is shorter than `FINE_BELOW`: the hand near
    a target, where the expert slows down."""
    return act[:, :3].norm(dim=1) < FINE_BELOW


def fine_weighted_huber(pred, target, act, huber, fine_weight):
    """Huber loss of translations `pred` against `target` [n, 3], averaged per pair, the pairs whose
    true translation (`act` [n, 4]) is shorter than `FINE_BELOW` (the hand near a target, where the
    expert slows down) weighing `fine_weight` times the others."""
    per = torch.nn.functional.huber_loss(pred, target, delta=huber, reduction="none").mean(1)
    w = torch.where(near_target(act), fine_weight, 1.0)
    return (w * per).sum() / w.sum()


def distil_loss(raw, teacher_raw, act, huber, fine_weight=1.0, fine_only=False):
    """Translation Huber and grip BCE of pre-activations `raw` [n, 4] against a teacher's
    pre-activations [n, 4] on the same inputs (its translation after the tanh, its grip probability);
    the near-target pairs of the labels `act` weigh `fine_weight`, as in `losses`. `fine_only`: only
    those pairs (true translation shorter than `FINE_BELOW`) count, and a batch without one adds 0."""
    if fine_only:
        fine = near_target(act)
        if not bool(fine.any()):
            zero = raw.sum() * 0.0
            return zero, zero
        raw, teacher_raw, act = raw[fine], teacher_raw[fine], act[fine]
    trans = fine_weighted_huber(torch.tanh(raw[:, :3]), torch.tanh(teacher_raw[:, :3]), act, huber, fine_weight)
    grip = torch.nn.functional.binary_cross_entropy_with_logits(raw[:, 3], torch.sigmoid(teacher_raw[:, 3]))
    return trans, grip


def load_teacher(path):
    """The EMA weights of a `train_vit.py` checkpoint as a frozen ViT-T in eval mode."""
    ck = torch.load(path, map_location="cpu")
    t = N.make_vit(ck.get("config"))
    if not t.config.get("grip_logit"):
        raise SystemExit(f"{path}: not a ViT-T with a grip logit (config {t.config}); --distil and diag_seen.py need one")
    t.load_state_dict(T.ema_weights(ck))
    t.eval()
    for p in t.parameters():
        p.requires_grad_(False)
    return t


def losses(raw, act, huber, fine_weight=1.0):
    """(translation Huber, grip BCE) of pre-activations `raw` [n, 4] against actions [n, 4]; pairs
    whose true translation is shorter than `FINE_BELOW` (the hand near a target, where the expert
    slows down) weigh `fine_weight` times the others in the translation term."""
    trans = fine_weighted_huber(torch.tanh(raw[:, :3]), act[:, :3], act, huber, fine_weight)
    grip = torch.nn.functional.binary_cross_entropy_with_logits(raw[:, 3], (act[:, 3] > 0).float())
    return trans, grip


@torch.no_grad()
def metrics(model, obs, act, huber, chunk=128):
    """Held-out numbers: translation Huber and MSE, the angle between predicted and true (dx, dy,
    dz) where the true one moves, grip accuracy, and the action MSE of the exported output."""
    model.eval()
    raw = torch.cat([model.raw(obs[i:i + chunk]) for i in range(0, len(obs), chunk)])
    model.train()
    trans, grip = losses(raw, act, huber)
    return {"val_trans_huber": float(trans), "val_grip_bce": float(grip),
            **action_metrics(torch.tanh(raw * model.out_scale), act)}


def median_angle(p, t):
    """Median angle (degrees) between predicted and true translations [n, 3] where the true one
    moves (NaN when none does)."""
    moving = t.norm(dim=1) > 0.05
    cos = (p[moving] * t[moving]).sum(1) / (p[moving].norm(dim=1) * t[moving].norm(dim=1)).clamp_min(1e-8)
    ang = torch.rad2deg(torch.acos(cos.clamp(-1, 1)))
    return float(ang.median()) if len(ang) else math.nan


def action_metrics(out, act):
    """Numbers of exported-form outputs `out` [n, 4] (in [-1, 1]) against actions [n, 4]: the
    translation MSE, its median angle, grip accuracy, the action MSE; and over the pairs whose true
    translation is shorter than `FINE_BELOW`, the translation MSE and mean predicted / true length
    (a model that cannot tell it is near its target overshoots there: ratio > 1)."""
    p, t = out[:, :3], act[:, :3]
    fine = near_target(act)
    pf, tf = p[fine], t[fine]
    return {"val_trans_mse": float(((p - t) ** 2).mean()), "val_angle_median_deg": median_angle(p, t),
            "val_grip_acc": float(((out[:, 3] > 0) == (act[:, 3] > 0)).float().mean()),
            "val_mse": float(((out - act) ** 2).mean()),
            "val_fine_trans_mse": float(((pf - tf) ** 2).mean()) if len(tf) else float("nan"),
            "val_fine_len_ratio": float(pf.norm(dim=1).mean() / tf.norm(dim=1).mean().clamp_min(1e-6))
            if len(tf) else float("nan")}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--shards", required=True)
    ap.add_argument("--val-shards", required=True)
    ap.add_argument("--out", default=str(pathlib.Path(__file__).parent / "runs" / "vit"))
    ap.add_argument("--patch", type=int, default=8)
    ap.add_argument("--dim", type=int, default=192)
    ap.add_argument("--depth", type=int, default=6)
    ap.add_argument("--stem", choices=("patch", "conv"), default="patch",
                    help="patch embedding: the paper's linear one, or stride-2 3x3 convolutions (ltm_nets.VitT)")
    ap.add_argument("--heads", type=int, default=3)
    ap.add_argument("--iters", type=int, default=100000)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--lr", type=float, default=5e-4)
    ap.add_argument("--warmup", type=int, default=200)
    ap.add_argument("--cooldown", type=float, default=0.1, help="fraction of --iters of cosine decay at the end")
    ap.add_argument("--ema", type=float, default=0.999)
    ap.add_argument("--huber", type=float, default=0.1, help="Huber delta of the translation loss (action units)")
    ap.add_argument("--fine-weight", type=float, default=1.0,
                    help="weight of the pairs whose true translation is shorter than FINE_BELOW (0.5) in the "
                         "translation loss, against 1 for the others")
    ap.add_argument("--grip-weight", type=float, default=0.5, help="weight of the grip BCE against the translation loss")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--bf16", action="store_true",
                    help="forward passes under bf16 autocast (fast where the CPU has avx512_bf16 or amx_bf16, "
                         "emulated and slow where it has not); weights, optimiser and EMA stay fp32")
    ap.add_argument("--ckpt-minutes", type=float, default=10.0)
    ap.add_argument("--rescan-every", type=int, default=500)
    ap.add_argument("--val", type=int, default=1024, help="held-out pairs for the metrics")
    ap.add_argument("--val-every", type=int, default=500)
    ap.add_argument("--resume", default=None)
    ap.add_argument("--init", default=None, help="start from this checkpoint's weights (fresh optimiser, iteration 0)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--stop-after-minutes", type=float, default=None, help="checkpoint and exit after this long")
    ap.add_argument("--no-motion", action="store_true",
                    help="zero the motion channels of every input: the sys1-only baseline, trained as it is run")
    ap.add_argument("--relabelled-j0", action="store_true",
                    help="pairs of relabelled (DAgger) episodes only at j = 0, where the motion starts at the labelled state")
    ap.add_argument("--seen-prob", type=float, default=0.0,
                    help="in shards that kept what System 1 saw (a DAgger recording of a policy with a System 2), "
                         "the share of pairs whose motion is that forecast instead of the expert's exact motion")
    ap.add_argument("--drop-never-closed", default="",
                    help="comma-separated tasks (e.g. the picks) whose relabelled episodes are left out where their "
                         "labels never close the hand (FramePool.kept_episodes)")
    ap.add_argument("--drop-before-seed", type=int, default=None,
                    help="--drop-never-closed only for episodes of seeds below this (relabelled before the fix)")
    ap.add_argument("--drop-pressed-back", default="",
                    help="comma-separated press tasks (button-top, button-front, drawer-close, push, door-close, faucet-turn) whose solved "
                         "relabelled episodes are left out where their last labels point against the press "
                         "(FramePool.kept_episodes)")
    ap.add_argument("--pressed-back-before-seed", type=int, default=None,
                    help="--drop-pressed-back only for episodes of seeds below this (relabelled before the fix)")
    ap.add_argument("--distil", default=None,
                    help="a train_vit.py checkpoint whose outputs on the same inputs are a second target")
    ap.add_argument("--distil-weight", type=float, default=1.0, help="weight of the --distil loss against the labels'")
    ap.add_argument("--distil-fine-only", action="store_true",
                    help="the --distil loss only on the pairs whose true translation is shorter than FINE_BELOW "
                         "(near a target), the labels alone elsewhere")
    a = ap.parse_args()
    if not 0.0 <= a.seen_prob <= 1.0:
        raise SystemExit(f"--seen-prob must be in [0, 1], got {a.seen_prob}")
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)

    pool = FramePool(a.shards, a.seen_prob, a.relabelled_j0, [t for t in a.drop_never_closed.split(",") if t],
                     a.drop_before_seed, [t for t in a.drop_pressed_back.split(",") if t], a.pressed_back_before_seed)
    val_pool = FramePool(a.val_shards)
    if val_pool.k_frames != pool.k_frames:
        raise SystemExit(f"--val-shards k_frames {val_pool.k_frames} != --shards {pool.k_frames}")
    print(f"train: {pool.describe()}\nval:   {val_pool.describe()}", flush=True)
    side = pool.shards[0]["meta"]["size"]
    config = {"image": side, "patch": a.patch, "dim": a.dim, "depth": a.depth, "heads": a.heads, "grip_logit": True}
    if a.stem != "patch":
        config["stem"] = a.stem
    model = N.make_vit(config)
    ema = N.make_vit(config)
    start, log, opt_state = 0, [], None
    if a.resume or a.init:
        ck = torch.load(a.resume or a.init, map_location="cpu")
        if ck.get("config", {}) and {k: v for k, v in ck["config"].items() if k != "arch"} != config:
            raise SystemExit(f"{a.resume or a.init}: a ViT-T of {ck['config']}, asked for {config}")
        model.load_state_dict(T.float_weights(ck))
        ema.load_state_dict(T.ema_weights(ck))
        if a.resume:
            if ck.get("args", {}).get("no_motion", False) != a.no_motion:
                raise SystemExit(f"{a.resume}: trained with no_motion={ck['args'].get('no_motion', False)}, "
                                 f"resumed with --no-motion {a.no_motion}")
            start, log, opt_state = ck.get("iter", 0), ck.get("log", []), ck.get("opt")
            print(f"resumed at {start} from {a.resume}", flush=True)
    for p in ema.parameters():
        p.requires_grad_(False)
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=0.05)
    warm_from = 0
    if opt_state:
        opt.load_state_dict(opt_state)
    elif start:
        warm_from = start  # resumed without optimiser state: warm up again
    print(f"model: {N.n_params(model):,} params, {config}", flush=True)
    teacher = None
    if a.distil:
        teacher = load_teacher(a.distil)
        if teacher.config["image"] != config["image"]:
            raise SystemExit(f"{a.distil}: a teacher of {teacher.config['image']} px, the shards are {config['image']} px")
        print(f"distil: {a.distil}, {N.n_params(teacher):,} params, {teacher.config}, weight {a.distil_weight}",
              flush=True)

    vo, va = val_pool.batch(a.val, np.random.default_rng(12345))
    if a.no_motion:
        vo[:, :2] = 0

    def checkpoint(it):
        rec = {"iter": it, "wall_s": wall0 + time.time() - t_start, **metrics(ema, vo, va, a.huber)}
        log.append(rec)
        T.save_checkpoint(out, {"model": model.state_dict(), "ema": ema.state_dict(), "opt": opt.state_dict(),
                                "iter": it, "log": log, "args": vars(a), "config": model.config}, log)
        print(f"checkpoint at {it}: " + ", ".join(f"{k} {v:.4f}" for k, v in rec.items() if k not in ("iter",)),
              flush=True)

    def bf16():  # the forward passes' autocast (a no-op without --bf16)
        return torch.autocast("cpu", dtype=torch.bfloat16, enabled=a.bf16)

    wall0 = next((r["wall_s"] for r in reversed(log) if "wall_s" in r), 0.0)
    t_start = last_ck = t_rate = time.time()
    seen, it = 0, start
    stop = False
    for it in range(start, a.iters):
        cool_at = int(a.iters * (1 - a.cooldown))
        lr = a.lr * min(1.0, (it - warm_from + 1) / a.warmup)
        if it >= cool_at:
            lr *= 0.5 * (1 + math.cos(math.pi * (it - cool_at) / max(1, a.iters - cool_at)))
        T.set_lr(opt, lr)
        obs, act = pool.batch(a.batch, rng)
        if a.no_motion:
            obs[:, :2] = 0
        with bf16():
            raw = model.raw(obs).float()
        trans, grip = losses(raw, act, a.huber, a.fine_weight)
        loss = trans + a.grip_weight * grip
        if teacher is not None:
            with torch.no_grad(), bf16():
                t_raw = teacher.raw(obs).float()
            d_trans, d_grip = distil_loss(raw, t_raw, act, a.huber, a.fine_weight, a.distil_fine_only)
            d = d_trans + a.grip_weight * d_grip
            loss = loss + a.distil_weight * d
        opt.zero_grad(set_to_none=True)
        loss.backward()
        gn = torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
        opt.step()
        T.ema_update(ema, model, it, a.ema)
        seen += a.batch
        if it % 50 == 0:
            rate = seen / max(1e-9, time.time() - t_rate)
            seen, t_rate = 0, time.time()
            rec = {"iter": it, "trans": trans.item(), "grip": grip.item(), "lr": lr, "samples_per_s": rate}
            if teacher is not None:
                rec["distil"] = d.item()
            log.append(rec)
            dist = f" distil {d.item():.4f}" if teacher is not None else ""
            print(f"it {it} trans {trans.item():.4f} grip {grip.item():.4f}{dist} gnorm {float(gn):.2f} lr {lr:.2e} "
                  f"{rate:.1f} samples/s", flush=True)
        if (it + 1) % a.rescan_every == 0 and pool.rescan():
            print(f"train: {pool.describe()}", flush=True)
        stop = a.stop_after_minutes is not None and time.time() - t_start > 60 * a.stop_after_minutes
        if (it + 1) % a.val_every == 0 or time.time() - last_ck > 60 * a.ckpt_minutes or it + 1 == a.iters or stop:
            checkpoint(it + 1)
            last_ck = time.time()
        if stop:
            print(f"stopped after {a.stop_after_minutes} minutes at {it + 1}", flush=True)
            break


if __name__ == "__main__":
    main()
