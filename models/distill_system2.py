"""Distils the System-2 teacher into a few-step student (default: 4 DDIM steps).

Trajectory distillation in the spirit of progressive distillation (Salimans & Ho 2022), in one
round: for a student step t -> t' of the student's DDIM schedule (leading spacing, as the core's
sampler), the teacher runs `--teacher-substeps` deterministic DDIM steps from x_t to t', and the
student learns the one-step prediction that lands exactly there. The student is initialised
from the teacher and predicts v (well conditioned at the high-noise first step, where
ε-prediction amplifies errors by 1/sqrt(ᾱ_750) ≈ 17); the core samples it with
`Prediction::VPrediction` and the same step count.

Run:  models/.venv/bin/python models/distill_system2.py --data models/data/sim64 \\
          --teacher models/runs/system2/ckpt.pt --iters 600
Resumable (--resume runs/student/ckpt.pt); checkpoints every --ckpt-every iterations with the
student's 4-step and the teacher's 25-step pixel-motion end-point error (px) on held-out seeds.

`--objective data` fine-tunes a student (`--init` a student checkpoint) on the recorded motion
itself at its own timesteps instead of on the teacher's trajectory: for a student step at t
(the first one from pure noise, as at inference) the target is the v that makes the step's x₀
estimate the true motion, and the loss is the x₀ error. `--moving-weight W` weighs pixels whose
true motion exceeds `--moving-threshold-px` (0.5) by 1 + W (both objectives): ~95 % of pixels are static, and the arm's
and objects' motion is what System 1 acts on. No teacher calls, so an iteration costs what a
teacher iteration does.
"""
import argparse
import pathlib
import time

import numpy as np
import torch
from diffusers import DDIMScheduler

import ltm_contract as C
import ltm_data
import ltm_nets as N
import ltm_train as T

ALPHAS = DDIMScheduler().alphas_cumprod.to(torch.float32)  # the core's schedule (diffusers' defaults)
PX_PER_UNIT = C.MOTION_RANGE  # model-space flow · MOTION_RANGE · side = pixels


def leading(steps, offset=0):
    """The DDIM timesteps of `steps` steps, leading spacing, each + `offset` (diffusers'
    `steps_offset`; core `Ddim`)."""
    if steps < 1 or offset < 0:
        raise ValueError(f"DDIM schedule needs steps >= 1 and offset >= 0, got {steps} steps at offset {offset}")
    ratio = C.TRAIN_TIMESTEPS // steps
    ts = [i * ratio + offset for i in range(steps)][::-1]
    if ts[0] >= C.TRAIN_TIMESTEPS:
        raise ValueError(f"{steps} steps at offset {offset} reach timestep {ts[0]} >= {C.TRAIN_TIMESTEPS}")
    if offset >= ratio:
        # the core (and diffusers) would step the last timestep to t - ratio, not to alpha = 1
        raise ValueError(f"{steps} steps at offset {offset}: an offset of {ratio} or more is not supported here")
    return ts


def trained_timesteps(ck):
    """The timesteps a student checkpoint was trained at (its `steps` and `steps_offset`); empty
    for a checkpoint that records no step count (a teacher, trained at every timestep)."""
    return leading(ck["steps"], ck.get("steps_offset", 0)) if ck.get("steps") else []


def a_of(t):
    """ᾱ_t as a [B,1,1,1] tensor; t = -1 is the final ᾱ = 1 (set_alpha_to_one)."""
    t = torch.as_tensor(t)
    a = torch.where(t >= 0, ALPHAS[t.clamp(min=0)], torch.ones(()))
    return a.view(-1, 1, 1, 1)


def x0_eps(out, x, a, prediction, scale=1.0):
    if prediction == "epsilon":
        x0 = (x - (1 - a).sqrt() * out) / a.sqrt()
        eps = out
    else:
        x0 = a.sqrt() * x - (1 - a).sqrt() * out
        eps = a.sqrt() * out + (1 - a).sqrt() * x
    return x0.clamp(-scale, scale), eps


def ddim_step(out, x, t, t_prev, prediction, scale=1.0):
    """One DDIM step; `scale` is the signal scale (x₀ is clipped to ±scale, i.e. ±1 in model space)."""
    a, ap = a_of(t), a_of(t_prev)
    x0, eps = x0_eps(out, x, a, prediction, scale)
    return ap.sqrt() * x0 + (1 - ap).sqrt() * eps


def call(model, x, cond, t, text):
    tt = torch.as_tensor(t).expand(x.shape[0]) if torch.as_tensor(t).dim() == 0 else torch.as_tensor(t)
    return model(torch.cat([x, cond], 1), tt, encoder_hidden_states=text, return_dict=False)[0].float()


@torch.no_grad()
def sample(model, cond, text, steps, prediction, gen, autocast=True, scale=1.0, offset=0):
    """DDIM from noise; `cond` carries the previous motion already scaled; returns model space."""
    x = torch.randn(cond.shape[0], 2, cond.shape[2], cond.shape[3], generator=gen)
    ts = leading(steps, offset)
    for i, t in enumerate(ts):
        tp = ts[i + 1] if i + 1 < len(ts) else -1
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=autocast):
            out = call(model, x, cond, t, text)
        x = ddim_step(out, x, t, tp, prediction, scale)
    return x / scale


def moving_weights(x0, side, weight, threshold_px=0.5):
    """Per-pixel loss weights [B,1,H,W]: 1 + weight where the true motion `x0` (model space,
    not signal-scaled) exceeds `threshold_px` pixels."""
    moving = (x0 * PX_PER_UNIT * side).pow(2).sum(1, keepdim=True).sqrt() > threshold_px
    return 1.0 + weight * moving.float()


def epe(pred, tgt, side):
    """(all-pixel, moving-pixel) end-point error in pixels; moving = |target| > 0.5 px."""
    d = ((pred - tgt) * PX_PER_UNIT * side).pow(2).sum(1).sqrt()
    moving = (tgt * PX_PER_UNIT * side).pow(2).sum(1).sqrt() > 0.5
    return float(d.mean()), float(d[moving].mean()) if moving.any() else float("nan")


def gripper_means(pred, tgt, grip, px):
    """(forecast, true) mean motion of the gripper's pixels in pixels, per pair whose gripper is
    seen and truly moves more than 0.5 px."""
    for b in range(pred.shape[0]):
        m = grip[b]
        if m.sum() == 0:
            continue
        mt = (tgt[b][:, m] * px).mean(1)
        if mt.norm() <= 0.5:
            continue
        yield (pred[b][:, m] * px).mean(1), mt


def gripper_motion(pred, tgt, grip, side):
    """What LTM-H acts on: (EPE over the gripper's pixels, mean cosine between the forecast and
    the true mean gripper motion over pairs where the gripper moves > 0.5 px, fraction of those
    pairs whose forecast mean gripper motion is under 0.25 px), in pixels."""
    px = PX_PER_UNIT * side
    d = ((pred - tgt) * px).pow(2).sum(1).sqrt()
    e = float(d[grip].mean()) if grip.any() else float("nan")
    cos, still = [], []
    for mp, mt in gripper_means(pred, tgt, grip, px):
        cos.append(float(torch.dot(mp, mt) / (mp.norm() * mt.norm() + 1e-9)))
        still.append(float(mp.norm() < 0.25))
    nan = float("nan")
    return e, (sum(cos) / len(cos) if cos else nan), (sum(still) / len(still) if still else nan)


@torch.no_grad()
def teacher_target(teacher, x, cond, text, t, tp, substeps, scale):
    """Teacher DDIM from x_t to t' in `substeps` steps (per-sample t, t')."""
    end = tp.clamp(min=0).float()
    for k in range(substeps):
        s = (t.float() + (end - t.float()) * k / substeps).round().long()
        s2 = tp if k + 1 == substeps else (t.float() + (end - t.float()) * (k + 1) / substeps).round().long()
        with torch.autocast("cpu", dtype=torch.bfloat16):
            out = call(teacher, x, cond, s, text)
        x = ddim_step(out, x, s, s2, "epsilon", scale)
    return x


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--teacher", required=True, help="teacher checkpoint (.pt with 'model')")
    ap.add_argument("--out", default=str(pathlib.Path(__file__).parent / "runs" / "student"))
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--steps-offset", type=int, default=0,
                    help="added to every student timestep; --steps 1 --steps-offset 750 trains a 4-step student's "
                         "first step alone (the one-call forecast)")
    ap.add_argument("--teacher-substeps", type=int, default=4)
    ap.add_argument("--iters", type=int, default=600)
    ap.add_argument("--batch", type=int, default=24)
    ap.add_argument("--lr", type=float, default=5e-5)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--ckpt-every", type=int, default=100)
    ap.add_argument("--resume", default=None)
    ap.add_argument("--init", default=None, help="student checkpoint whose weights start a new run (fresh optimiser)")
    ap.add_argument("--objective", default="teacher", choices=["teacher", "data"],
                    help="teacher: land where the teacher's sub-steps land; data: x0 = the recorded motion")
    ap.add_argument("--moving-weight", type=float, default=0.0, help="extra loss weight on moving pixels")
    ap.add_argument("--moving-threshold-px", type=float, default=0.5,
                    help="a pixel is moving above this true motion (px); the shipped student was trained with "
                         "0.0625 (the threshold was then applied to the x8 signal-scaled motion)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--val", type=int, default=48, help="held-out pairs for the EPE check")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    rng = np.random.default_rng(a.seed)
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    data = ltm_data.System2Pairs(a.data, seed=a.seed)
    side = data.size
    print(f"data: {data.describe()}", flush=True)

    teacher = N.make_unet(side)
    tk = torch.load(a.teacher, map_location="cpu")
    teacher.load_state_dict(T.float_weights(tk))
    teacher.eval().requires_grad_(False)
    S = T.signal_scale(tk)
    print(f"teacher signal scale {S}", flush=True)
    student = N.make_unet(side)
    student.load_state_dict(teacher.state_dict())
    if a.init:
        ik = torch.load(a.init, map_location="cpu")
        have = set(trained_timesteps(ik))
        want = leading(a.steps, a.steps_offset)
        if ik.get("prediction") != "v_prediction" or not set(want) <= have or abs(T.signal_scale(ik) - S) > 1e-9:
            raise SystemExit(f"--init {a.init}: need a v-prediction student at signal scale {S} trained at the "
                             f"timesteps {want}; it is {ik.get('prediction')} at scale {T.signal_scale(ik)}, "
                             f"timesteps {sorted(have, reverse=True)}")
        student.load_state_dict(T.float_weights(ik))
        print(f"student weights from {a.init}", flush=True)
    opt = torch.optim.AdamW(student.parameters(), lr=a.lr, weight_decay=1e-4)
    start, log = 0, []
    if a.resume:
        ck = torch.load(a.resume, map_location="cpu")
        student.load_state_dict(T.float_weights(ck))
        if "opt" in ck:
            opt.load_state_dict(ck["opt"])
        start, log = ck.get("iter", 0), ck.get("log", [])
        print(f"resumed at {start}", flush=True)

    ts = torch.tensor(leading(a.steps, a.steps_offset) + [-1])
    vrgb, vprev, vtgt, vtext = data.batch(a.val, np.random.default_rng(123), train=False, corrupt=False)
    vcond = torch.cat([vrgb, vprev * S], 1)

    def validate():
        g = torch.Generator().manual_seed(7)
        student.eval()
        e = epe(sample(student, vcond, vtext, a.steps, "v_prediction", g, scale=S, offset=a.steps_offset), vtgt, side)
        student.train()
        return e

    if start == 0:
        g = torch.Generator().manual_seed(7)
        base = {
            "teacher_25_epe_px": epe(sample(teacher, vcond, vtext, 25, "epsilon", g, scale=S), vtgt, side),
            f"teacher_{a.steps}_epe_px": epe(sample(teacher, vcond, vtext, a.steps, "epsilon",
                                                    torch.Generator().manual_seed(7), scale=S,
                                                    offset=a.steps_offset), vtgt, side),
            "zero_motion_epe_px": epe(torch.zeros_like(vtgt), vtgt, side),
        }
        print(f"baselines: {base}", flush=True)
        log.append({"iter": 0, **base})

    student.train()
    t0 = time.time()
    for it in range(start, a.iters):
        lr = T.cosine_lr(a.lr, it, a.iters, warmup=50)
        T.set_lr(opt, lr)
        rgb, prev, x0, text = data.batch(a.batch, rng, train=True)
        cond = torch.cat([rgb, prev * S], 1)
        x0 = x0 * S
        n = torch.from_numpy(rng.integers(a.steps, size=a.batch))
        t, tp = ts[n], ts[n + 1]
        at = a_of(t)
        eps = torch.randn_like(x0)
        # the first student step starts from pure noise at inference; train it on that
        first = (n == 0).view(-1, 1, 1, 1)
        xt = torch.where(first, eps, at.sqrt() * x0 + (1 - at).sqrt() * eps)
        w = moving_weights(x0 / S, side, a.moving_weight, a.moving_threshold_px)
        if a.objective == "teacher":
            xtp = teacher_target(teacher, xt, cond, text, t, tp, a.teacher_substeps, S)
            apv = a_of(tp)
            c = ((1 - apv) / (1 - at)).sqrt()
            x0_tgt = torch.where(tp.view(-1, 1, 1, 1) < 0, xtp, (xtp - c * xt) / (apv.sqrt() - c * at.sqrt()))
            eps_tgt = (xt - at.sqrt() * x0_tgt) / (1 - at).sqrt()
            v_tgt = at.sqrt() * eps_tgt - (1 - at).sqrt() * x0_tgt
            with torch.autocast("cpu", dtype=torch.bfloat16):
                v = call(student, xt, cond, t, text)
            loss = (w * (v - v_tgt).pow(2)).mean()
        else:
            with torch.autocast("cpu", dtype=torch.bfloat16):
                v = call(student, xt, cond, t, text)
            x0_hat = at.sqrt() * xt - (1 - at).sqrt() * v  # the step's x0 estimate (v-prediction)
            loss = (w * (x0_hat - x0).pow(2)).mean()
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(student.parameters(), 1.0)
        opt.step()
        if it % 10 == 0:
            el = time.time() - t0
            print(f"it {it} loss {loss.item():.4f} lr {lr:.2e} {el / max(1, it - start + 1):.2f}s/it", flush=True)
            log.append({"iter": it, "loss": float(loss.item()), "elapsed_s": el})
        if (it + 1) % a.ckpt_every == 0 or it + 1 == a.iters:
            e = validate()
            log.append({"iter": it + 1, "student_epe_px": e[0], "student_epe_moving_px": e[1]})
            ck = {"model": student.state_dict(), "opt": opt.state_dict(), "iter": it + 1, "log": log,
                  "args": vars(a), "prediction": "v_prediction", "steps": a.steps, "steps_offset": a.steps_offset,
                  "signal_scale": S}
            T.save_checkpoint(out, ck, log)
            print(f"checkpoint at {it + 1}: student {a.steps}-step EPE {e[0]:.3f} px, moving {e[1]:.3f} px", flush=True)


if __name__ == "__main__":
    main()
