"""Exports a `train_motion.py` checkpoint (the fast System 2, `ltm_nets.MotionUNet`) to ONNX with
golden I/O, a model card and its manifest entries (variant `motion`, and `motion-quant` for the
int8-weight form), plus optionally the fp16 EMA weights to resume training from.

Run:  models/.venv/bin/python models/export_motion.py --ckpt models/runs/motion/ckpt.pt --quant int8w --resume-copy
The exported weights are the checkpoint's EMA weights (what train_motion.py validates).
"""
import argparse
import json
import pathlib

import numpy as np
import torch

import ltm_contract as C
import ltm_nets as N
import quantize
from distill_system2 import leading
from export_probe import export, golden
from export_trained import OUT, card, closed_loop_lines, flops, register, unet_entry


def model_of(ck, weights="ema"):
    cfg = {k: (tuple(v) if k == "widths" else v) for k, v in ck["config"].items() if k != "arch"}
    m = N.MotionUNet(**cfg)
    m.load_state_dict({k: v.float() for k, v in ck[weights if weights in ck else "model"].items()})
    return m.eval()


def save_resume(ck, m, path):
    """fp16 EMA weights with the run's log and settings (no optimiser state): `train_motion.py --resume`."""
    keep = {k: ck[k] for k in ("iter", "log", "args", "config", "prediction", "steps", "steps_offset", "signal_scale")}
    torch.save({"model": {k: v.half() for k, v in m.state_dict().items()}, **keep}, path)


def metric_lines(log):
    vals = [r for r in log if "epe_moving_px" in r]
    if not vals:
        return []
    zero = next((r["zero_motion"] for r in log if "zero_motion" in r), None)
    lines = ["", "## Held-out metrics over training (validation seeds 50-53, EMA weights)", "",
             "| iteration | wall (h) | EPE all px | EPE moving px | EPE gripper px | gripper angle median ° | length ratio median | forecast still |",
             "|---|---|---|---|---|---|---|---|"]
    if zero:
        lines.append(f"| zero motion | — | {zero['epe_px']:.3f} | {zero['epe_moving_px']:.3f} | {zero['epe_gripper_px']:.3f} "
                     f"| {zero['grip_angle_median_deg']:.0f} | {zero['grip_len_ratio_median']:.2f} | {zero['grip_still_frac']:.2f} |")
    for r in vals:
        lines.append(f"| {r['iter']} | {r['wall_s'] / 3600:.2f} | {r['epe_px']:.3f} | {r['epe_moving_px']:.3f} | "
                     f"{r['epe_gripper_px']:.3f} | {r['grip_angle_median_deg']:.1f} | {r['grip_len_ratio_median']:.2f} | "
                     f"{r['grip_still_frac']:.2f} |")
    lines.append(f"\n({vals[-1]['grip_pairs']} of the held-out pairs have a gripper that truly moves > 0.5 px; "
                 "angle and length ratio are between the forecast and the true mean gripper motion.)")
    return lines


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--ckpt", required=True)
    ap.add_argument("--name", default="system2_motion64")
    ap.add_argument("--variant", default="motion")
    ap.add_argument("--form", default="fp16w", choices=["fp32", "fp16w", "int8w"],
                    help="weights of the main file (fp16w: half the size of fp32, f32 compute in tract)")
    ap.add_argument("--quant", default=None, choices=["int8w", "fp16w"], help="also export a <variant>-quant form")
    ap.add_argument("--resume-copy", action="store_true", help="also write fp16 EMA weights (<name>.resume.pt)")
    ap.add_argument("--resume-only", action="store_true",
                    help="write only <name>.resume.pt (e.g. a run that went on past the exported weights)")
    ap.add_argument("--lineage", action="append", default=[])
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args()
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    ck = torch.load(a.ckpt, map_location="cpu")
    m = model_of(ck)
    if a.resume_only:
        save_resume(ck, m, out / f"{a.name}.resume.pt")
        print("wrote", out / f"{a.name}.resume.pt", f"(iteration {ck['iter']})")
        return
    s = C.PROFILE_64
    steps, offset, scale = ck["steps"], ck["steps_offset"], float(ck["signal_scale"])
    rng = np.random.default_rng(0)
    sample = rng.uniform(-1, 1, (1, C.UNET_IN_CHANNELS, s, s)).astype(np.float32)
    t = np.array([float(leading(steps, offset)[0])], np.float32)
    text = rng.normal(0, 0.05, (1, C.TEXT_TOKENS, C.TEXT_EMBED_DIM)).astype(np.float32)
    args = (torch.from_numpy(sample), torch.from_numpy(t), torch.from_numpy(text))
    p = out / f"{a.name}.onnx"
    export(m, args, C.UNET_INPUTS, C.UNET_OUTPUT, p)
    ref = m(*args).detach().numpy()
    got = golden(p, {"sample": sample, "timestep": t, "text": text}, a.name, out)
    err = float(np.abs(ref - got).max())
    if err > 1e-3 * max(1.0, float(np.abs(ref).max())):
        raise SystemExit(f"{p}: onnxruntime differs from torch by {err:.2e}")
    fp32 = out / f"{a.name}.fp32.onnx.partial"
    if a.quant or a.form != "fp32":
        p.replace(fp32)  # the quantised forms are made from the fp32 export
        if a.form != "fp32":
            quantize.compress_file(fp32, p, a.form)
        else:
            fp32.replace(p)
        golden(p, {"sample": sample, "timestep": t, "text": text}, a.name, out)
    params = N.n_params(m)
    extra = {"form": a.form, "params": params, "arch": ck["config"]["arch"]}
    register(out, unet_entry(a.name, a.variant, s, steps, "v_prediction", scale, offset, **extra))
    files = [p.name]
    if a.quant:
        q = out / f"{a.name}_{a.quant}.onnx"
        quantize.compress_file(fp32 if fp32.exists() else p, q, a.quant)
        golden(q, {"sample": sample, "timestep": t, "text": text}, q.stem, out)
        register(out, unet_entry(q.stem, f"{a.variant}-quant", s, steps, "v_prediction", scale, offset,
                                 **{**extra, "form": a.quant}))
        files.append(q.name)
    fp32.unlink(missing_ok=True)
    if a.resume_copy:
        save_resume(ck, m, out / f"{a.name}.resume.pt")
        files.append(f"{a.name}.resume.pt")
    f = flops(m, args)
    ta = ck["args"]
    wall = max((r.get("wall_s", 0) for r in ck["log"]), default=0)
    rates = [r["samples_per_s"] for r in ck["log"] if "samples_per_s" in r][1:]
    cfg = ck["config"]
    lines = [
        f"- files: {', '.join(f'`{x}`' for x in files)} (manifest variant `{a.variant}`"
        + (f", `{a.variant}-quant`" if a.quant else "") + ")",
        f"- network: `ltm_nets.MotionUNet` {cfg}: pixel-unshuffle ×{cfg['unshuffle']} stem, FiLM residual blocks "
        f"(sentence + timestep → per-channel scale and shift), self-attention at the coarsest level, pixel-shuffle head; "
        f"{params:,} parameters, {f / 1e9:.2f} GFLOP per call (torch FlopCounterMode)",
        f"- sampling: {steps} DDIM call{'s' if steps > 1 else ''} per forecast at timestep"
        f"{'s' if steps > 1 else ''} {', '.join(str(x) for x in leading(steps, offset))} (v-prediction, seeded noise in, "
        f"clip 1 in model space, signal scale {scale:g}); at t = 999 the noisy input carries "
        f"{float(np.sqrt(0.0000404)):.4f} of the signal, so the one call is a direct forecast",
        f"- objective: robust end-point error sqrt(|x̂₀ − x₀|² + 0.01) in pixels of the step's x₀ estimate, "
        f"pixels moving more than {ta['moving_threshold_px']:g} px weighted {1 + ta['moving_weight']:g}×; previous motion "
        f"corrupted as in the paper (50 %: Gaussian noise of random amount) and shortened with probability "
        f"{ta['prev_short']:g} (a replan after 2..k steps); AdamW lr {ta['lr']:g} constant after {ta['warmup']} warm-up "
        f"iterations, cosine cool-down over the last {ta['cooldown']:.0%} of {ta['iters']} iterations; EMA {ta['ema']}",
        f"- training: {ck['iter']} iterations at batch {ta['batch']} ({ck['iter'] * ta['batch']:,} samples), "
        f"{wall / 3600:.1f} h wall time, fp32, {ta['threads']} thread(s)"
        + (f", median {np.median(rates):.1f} samples/s" if rates else "")
        + f"; data: shards `{ta['shards']}` (`models/record_shards.sh`: fresh expert episodes, never seeds 50-53 or 100-124)",
        f"- command of the last run (in `models/`, where its paths are): `(cd models && .venv/bin/python train_motion.py "
        f"--shards {ta['shards']} --val-shards {ta['val_shards']} "
        f"--out {ta['out']} --widths {ta['widths']} --unshuffle {ta['unshuffle']} --signal-scale {ta['signal_scale']:g} "
        f"--iters {ta['iters']} --cooldown {ta['cooldown']:g} --batch {ta['batch']} --lr {ta['lr']:g} --threads {ta['threads']}"
        + (f" --resume {ta['resume']}" if ta.get("resume") else "") + ")`",
        f"- export (in `models/`): `.venv/bin/python export_motion.py --ckpt {a.ckpt}"
        + (f" --quant {a.quant}" if a.quant else "") + (" --resume-copy" if a.resume_copy else "") + "`",
    ] + [f"- {x}" for x in a.lineage]
    lines += metric_lines(ck["log"])
    lines += closed_loop_lines()
    lines += ["", "Golden I/O (`*_golden_*.npy`, onnxruntime) is checked through tract by "
              "`cargo test -p ltm-tests --test trained_golden`."]
    card(out / f"MODEL_CARD_{a.name}.md", f"System 2 motion U-Net ({s}x{s}, {steps} DDIM call{'s' if steps > 1 else ''})", lines)
    print("exported", files, f"|ort - torch| max {err:.2e}")


if __name__ == "__main__":
    main()
