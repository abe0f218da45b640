"""Reads the simulator's video-caption dataset (host/sim/DATASET.md) into training batches.

System 2 pairs: (x_t, y(t, t-k) or zero motion at the first forecast, caption) -> y(t, t+k),
all in model space ([-1, 1]). Captions are drawn from every phrasing of the episode's task
(augmentation), embedded once each with text_encoder.py.
"""
import json
import pathlib

import numpy as np
import torch

import ltm_contract as C

ZERO_MOTION_PX = 0.05  # mean |motion| below this (pixels) counts as "no motion"


def episodes(root):
    """Every complete episode directory (one with meta.json) under root; several roots may be
    given separated by commas (e.g. the expert's dataset and a relabelled one)."""
    out = []
    for r in str(root).split(","):
        r = pathlib.Path(r)
        out += sorted(p.parent for p in r.glob("*/*/*/meta.json") if not p.parent.name.startswith("."))
    return out


class Episode:
    def __init__(self, d):
        self.dir = pathlib.Path(d)
        self.meta = json.loads((self.dir / "meta.json").read_text())
        self.rgb = np.load(self.dir / "rgb.npy")  # [T,H,W,3] u8
        self.flow = np.load(self.dir / "flow.npy").astype(np.float16)  # [T,2,H,W] encoded
        self.flow_prev = np.load(self.dir / "flow_prev.npy").astype(np.float16)
        self.actions = np.load(self.dir / "actions.npy")  # [N,4]
        # `host sim record --policy P`: another policy acted and the expert relabelled it;
        # flow.npy is then the expert's motion from each visited state
        self.relabelled = self.meta.get("relabelled_from")
        # the action to imitate at every step: the expert's own, or in a relabelled episode the
        # shadow expert's action from the visited state (not the acting policy's)
        self.target_actions = np.load(self.dir / "expert_actions.npy") if self.relabelled else self.actions
        if self.target_actions.shape != self.actions.shape:
            raise ValueError(f"{d}: expert_actions {self.target_actions.shape} != actions {self.actions.shape}")
        if abs(self.meta["motion_range"] - C.MOTION_RANGE) > 1e-6:
            raise ValueError(f"{d}: motion_range {self.meta['motion_range']} != contract {C.MOTION_RANGE}")


def system2_condition(rgb, prev, frames, k_frames):
    """System 2's image and previous-motion inputs, as the controller gives them: `rgb` [B,H,W,3]
    u8 and `prev` [B,2,H,W] (encoded y(t, t-k), flow_prev.npy) of frames `frames` -> rgb
    [B,3,H,W] in [-1, 1] and previous motion [B,2,H,W] in model space, zero motion for a frame
    before k_frames (an episode's first forecast)."""
    prev = prev.astype(np.float32)
    prev[np.asarray(frames) < k_frames] = 0.5
    return torch.from_numpy(rgb).permute(0, 3, 1, 2).float() / 127.5 - 1.0, torch.from_numpy(prev) * 2 - 1


GRIPPER_BODIES = ("hand", "finger_left", "finger_right")  # host/sim/src/ltm_h.rs GRIPPER_BODIES


def gripper_mask(e, t):
    """[H,W] bool: pixels of the gripper in frame t of episode e."""
    ids = [i for i, n in enumerate(e.meta["body_names"]) if n in GRIPPER_BODIES]
    return np.isin(np.load(e.dir / "seg.npy", mmap_mode="r")[t], ids)


class System2Pairs:
    def __init__(self, root, hold_out=5, seed=0, max_episodes=None):
        import text_encoder

        eps = episodes(root)
        if not eps:
            raise SystemExit(f"no episodes under {root} (record some with `host sim record`)")
        if max_episodes:
            eps = eps[:max_episodes]
        self.train, self.val = [], []
        sentences = set()
        for d in eps:
            e = Episode(d)
            if not (e.meta.get("success", False) or e.relabelled):
                continue  # a failed expert episode; a relabelled one carries the expert's labels either way
            (self.val if e.meta["seed"] < hold_out else self.train).append(e)
            sentences.update(e.meta["instructions"])
        if not self.train:
            raise SystemExit("no successful training episodes")
        self.size = self.train[0].rgb.shape[1]
        self.k_frames = self.train[0].meta["k_frames"]
        sent = sorted(sentences)
        emb = text_encoder.embed(sent)
        self.text = {s: e for s, e in zip(sent, emb)}
        self.index = {"train": self._index(self.train), "val": self._index(self.val)}

    def _index(self, eps):
        """(episode, frame) pairs kept for training: moving pairs, plus the episode ends."""
        idx = []
        for ei, e in enumerate(eps):
            t_max = e.rgb.shape[0]
            side = self.size
            d = (e.flow.astype(np.float32) - 0.5) * 2 * C.MOTION_RANGE * side
            mag = np.sqrt((d ** 2).sum(1)).mean((1, 2))
            for t in range(t_max):
                at_end = t + self.k_frames >= t_max - 1
                if mag[t] >= ZERO_MOTION_PX or at_end:
                    idx.append((ei, t))
        return idx

    def describe(self):
        tr, va = self.index["train"], self.index["val"]
        return (f"{len(self.train)} train / {len(self.val)} val episodes, {len(tr)} / {len(va)} pairs, "
                f"{self.size}px, k={self.k_frames} frames, {len(self.text)} captions")

    def _gather(self, pairs, rng, eps):
        rgb, prev, tgt, text = [], [], [], []
        for ei, t in pairs:
            e = eps[ei]
            rgb.append(e.rgb[t])
            tgt.append(e.flow[t])
            prev.append(e.flow_prev[t])
            caps = e.meta["instructions"]
            text.append(self.text[caps[rng.integers(len(caps))]])
        rgb, prev = system2_condition(np.stack(rgb), np.stack(prev), [t for _, t in pairs], self.k_frames)
        tgt = torch.from_numpy(np.stack(tgt).astype(np.float32)) * 2 - 1
        text = torch.from_numpy(np.stack(text)).unsqueeze(1)
        return rgb, prev, tgt, text

    def batch(self, n, rng, train=True, corrupt=True, with_gripper=False):
        """(rgb, prev, target, text) of n random pairs; with_gripper adds a [n,H,W] bool mask of
        the gripper's pixels (hand and fingers, from the episode's segmentation)."""
        idx = self.index["train" if train else "val"]
        eps = self.train if train else self.val
        pairs = [idx[i] for i in rng.integers(len(idx), size=n)]
        rgb, prev, tgt, text = self._gather(pairs, rng, eps)
        if with_gripper:
            return rgb, prev, tgt, text, torch.from_numpy(np.stack([gripper_mask(eps[ei], t) for ei, t in pairs]))
        if corrupt:
            # previous motion corrupted with 50 % chance by a random amount of Gaussian noise
            m = torch.from_numpy(rng.random(n) < 0.5).view(-1, 1, 1, 1)
            amount = torch.from_numpy(rng.random(n).astype(np.float32)).view(-1, 1, 1, 1)
            prev = torch.where(m, prev + amount * torch.randn_like(prev), prev)
        return rgb, prev, tgt, text

    @torch.no_grad()
    def val_loss(self, model, alphas, rng, n=64, scale=1.0):
        if not self.index["val"]:
            return float("nan")
        model.eval()
        rgb, prev, tgt, text = self.batch(n, rng, train=False, corrupt=False)
        prev, tgt = prev * scale, tgt * scale
        noise = torch.randn_like(tgt)
        t = torch.randint(0, C.TRAIN_TIMESTEPS, (n,))
        at = alphas[t].view(-1, 1, 1, 1)
        x = torch.cat([at.sqrt() * tgt + (1 - at).sqrt() * noise, rgb, prev], 1)
        pred = model(x, t, encoder_hidden_states=text, return_dict=False)[0]
        model.train()
        return float(torch.nn.functional.mse_loss(pred, noise))
