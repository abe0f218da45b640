"""Exports trained checkpoints to ONNX with golden I/O (onnxruntime) and a model card.

Run:  models/.venv/bin/python models/export_trained.py --system2 models/runs/system2/ckpt.pt \
          --variant teacher --steps 25 --form fp16w --resume-copy
      models/.venv/bin/python models/export_trained.py --system2 models/runs/student/ckpt.pt \
          --variant student --steps 2 --steps-offset 250 --prediction v_prediction --name system2_student64 \
          --quant int8w   (the shipped schedule: 2 of the 4 distilled steps, 750 -> 250)
      models/.venv/bin/python models/export_trained.py --system1 models/runs/system1/ckpt.pt [--quant int8w]
      models/.venv/bin/python models/export_trained.py --quant-of system1_vit64 --quant int8w
          (the int8-weight form of a model already exported, golden I/O on its golden inputs)
Writes models/trained/<name>.onnx, <name>_golden_*.npy, MODEL_CARD_<name>.md, registers each
file in manifest.json (which the host reads and checks), and optionally fp16 weights to resume
training from (<name>.resume.pt).
"""
import argparse
import hashlib
import json
import pathlib

import numpy as np
import torch
from torch.utils.flop_counter import FlopCounterMode

import ltm_contract as C
import ltm_nets as N
import ltm_train as T
import quantize
from distill_system2 import leading, trained_timesteps
from export_probe import export, golden

OUT = pathlib.Path(__file__).parent / "trained"


def flops(model, args):
    with FlopCounterMode(display=False) as fc:
        with torch.no_grad():
            model(*args)
    return fc.get_total_flops()


MANIFEST_FORMAT = "ltm-models/1"  # host/src/manifest.rs


def sha256(path):
    return hashlib.sha256(pathlib.Path(path).read_bytes()).hexdigest()


def register(out, entry):
    """Adds or replaces `entry` (by name) in out/manifest.json, which the host reads."""
    mp = pathlib.Path(out) / "manifest.json"
    m = json.loads(mp.read_text()) if mp.exists() else {"format": MANIFEST_FORMAT, "models": []}
    m["models"] = [e for e in m["models"] if e["name"] != entry["name"]] + [entry]
    m["models"].sort(key=lambda e: (e["role"], e["variant"], e["size"]))
    entry["sha256"] = sha256(pathlib.Path(out) / entry["file"])
    mp.write_text(json.dumps(m, indent=1) + "\n")


def unet_entry(name, variant, size, steps, prediction, signal_scale, steps_offset=0, **extra):
    return {"name": name, "role": "system2", "variant": variant, "file": f"{name}.onnx", "size": size,
            "steps": steps, **({"steps_offset": steps_offset} if steps_offset else {}), "prediction": prediction,
            "signal_scale": signal_scale,
            "contract": {"in_channels": C.UNET_IN_CHANNELS, "out_channels": C.UNET_OUT_CHANNELS,
                         "text_dim": C.TEXT_EMBED_DIM}, **extra}


def vit_entry(name, size, variant="vit", **extra):
    return {"name": name, "role": "system1", "variant": variant, "file": f"{name}.onnx", "size": size,
            "contract": {"in_channels": C.VIT_IN_CHANNELS, "out_channels": C.ACTION_DIM}, **extra}


def run_path(p):
    """A path as a training run named it (absolute, relative to the repository root as
    `models/data/...`, or to `models/` as `data/...`): the first of those that exists, else None."""
    here = pathlib.Path(__file__).parent
    return next((c for c in (pathlib.Path(p), here.parent / p, here / p) if c.exists()), None)


def data_lines(data):
    """One line per dataset root of a training run: how many episodes, and for an expert-relabelled
    (DAgger) root which policy acted and on which seeds (`host sim record --policy`)."""
    out = []
    for r in data.split(","):
        root = run_path(r)
        meta = root / "dataset.json" if root else None
        if not (meta and meta.exists()):
            continue
        eps = json.loads(meta.read_text())["episodes"]
        seeds = sorted({e["seed"] for e in eps})
        acted = {json.loads((root / e["path"] / "meta.json").read_text()).get("relabelled_from") for e in eps}
        acted.discard(None)
        solved = sum(e["success"] for e in eps)
        if acted:
            who = next(iter(acted)).split() if len(acted) == 1 else []
            # "POLICY MODEL [steps=N] [steps-offset=O]", as host sim record names the acting policy
            flags = [f"--{k} {v}" for k, _, v in (w.partition("=") for w in who[2:])]
            pm = (" ".join([f"--policy {who[0]} --model {who[1]}"] + flags) if len(who) >= 2
                  and all("=" in w for w in who[2:]) else "--policy P --model M")
            out.append(f"- data `{r}`: {len(eps)} expert-relabelled episodes (DAgger) of `{', '.join(sorted(acted))}` "
                       f"acting, seeds {seeds[0]}-{seeds[-1]}, {solved} solved by it; recorded with `host sim record "
                       f"--out models/{r.removeprefix('models/')} {pm} --seeds {seeds[0]}..{seeds[-1] + 1}` (host/sim/DATASET.md)")
        else:
            out.append(f"- data `{r}`: {len(eps)} scripted-expert episodes, seeds {seeds[0]}-{seeds[-1]} "
                       f"({solved} solved)")
    return out


def forecast_source(d):
    """', forecasts of MODEL (iteration N, S steps)' from a forecast_cache.py folder's cache.json."""
    c = run_path(d)
    if not (c and (c / "cache.json").exists()):
        return ""
    m = json.loads((c / "cache.json").read_text())
    at = f" at offset {m['steps_offset']}" if m.get("steps_offset") else ""
    return f": forecasts of `{m['model']}`, iteration {m['iter']}, {m['steps']} DDIM steps{at}"


def closed_loop_lines():
    """The closed-loop grid table (written by `python3 results/grid_summary.py --cards`)."""
    p = OUT / "closed_loop.md"
    return ["", "## Closed loop (all policies)", "", p.read_text().strip()] if p.exists() else []


def card(path, title, lines):
    path.write_text(f"# {title}\n\n" + "\n".join(lines) + "\n")


def moving_rule(ta):
    """Which pixels a student run weighted as moving."""
    if "moving_threshold_px" in ta:
        return f"above {ta['moving_threshold_px']:g} px of true motion"
    return ("above 0.0625 px of true motion: the run predates `--moving-threshold-px` and applied the 0.5 threshold "
            "to the x8 signal-scaled motion; `--moving-threshold-px 0.0625` reproduces it")


def system2_card(a, ck, unet, f, name, variant, steps, prediction, files):
    log = ck["log"]
    el = max((r.get("elapsed_s", 0) for r in log), default=0)
    vals = [r for r in log if "val_loss" in r]
    lines = [
        f"- files: {', '.join(f'`{x}`' for x in files)} (manifest variant `{variant}`)",
        f"- parameters: {N.n_params(unet):,}; FLOPs per U-Net call: {f / 1e9:.2f} GFLOP (torch FlopCounterMode); "
        f"{steps} call{'s' if steps > 1 else ''} per forecast ({prediction}, DDIM leading spacing"
        + (f", timesteps + {a.steps_offset} (diffusers `steps_offset`): "
           + ", ".join(str(t) for t in leading(steps, a.steps_offset)) if a.steps_offset else "")
        + f", clip 1 in model space, signal scale {T.signal_scale(ck):g})",
        f"- training: {ck['iter']} iterations"
        + (f" (stopped at {ck['iter']} of a {ck['args']['iters']}-iteration cosine schedule)"
           if ck['iter'] < ck['args'].get('iters', ck['iter']) else "")
        + (f", started from the weights of `{ck['args']['init']}`" if ck['args'].get('init') else "")
        + f", batch {ck['args']['batch']}, lr {ck['args']['lr']}, bf16 autocast, "
        f"~{el / 60:.0f} min wall time in the last run on 2 CPU cores; data `{ck['args']['data']}` "
        "(simulator episodes, host/sim/DATASET.md; held-out seeds 0-4 never trained on)",
    ]
    if variant == "teacher":
        lines.append(f"- objective: DDPM ε, 1000 steps, linear betas 1e-4..0.02; final validation ε-MSE "
                     f"{vals[-1]['val_loss'] if vals else float('nan'):.4f}")
        ta = ck["args"]
        init = f" --init {ta['init']}" if ta.get("init") else ""
        lines.append(f"- command (run in `models/`, where its paths are): `(cd models && .venv/bin/python train_system2.py --data {ta['data']} --out {ta['out']}"
                     f"{init} --signal-scale {ta.get('signal_scale', 1.0):g} --iters {ta['iters']} --batch {ta['batch']} "
                     f"--threads {ta['threads']})` (resumable: `--resume OUT/ckpt.pt`)")
    else:
        ta = ck["args"]
        if ta.get("objective", "teacher") == "data":
            lines.append(f"- a {ta['steps']}-step v-prediction student (distilled from the teacher by "
                         f"`models/distill_system2.py`), then fine-tuned on the recorded motion at its own "
                         f"{ta['steps']} timesteps (`--objective data`: x₀ error, the first step from pure noise; "
                         f"moving pixels weighted {1 + ta.get('moving_weight', 0):g}× {moving_rule(ta)}) from `{ta['init']}`")
        else:
            lines.append(f"- distilled from the teacher by `models/distill_system2.py` ({ta['steps']} student steps, "
                         f"{ta['teacher_substeps']} teacher DDIM steps per student step, v-prediction"
                         + (f", moving pixels weighted {1 + ta['moving_weight']:g}×" if ta.get("moving_weight") else "")
                         + ")")
        extra = "".join(f" --{k.replace('_', '-')} {ta[k]}" for k in ("init", "objective", "moving_weight",
                                                                      "moving_threshold_px", "batch", "lr")
                        if ta.get(k) is not None and (k != "objective" or ta[k] != "teacher"))
        if ta.get("moving_weight") and "moving_threshold_px" not in ta:
            extra += " --moving-threshold-px 0.0625"  # what that run did (see moving_rule)
        lines.append(f"- command (run in `models/`, where its paths are): `(cd models && .venv/bin/python distill_system2.py --data {ta['data']} "
                     f"--teacher {ta['teacher']} --out {ta['out']} --iters {ta['iters']}{extra})`")
    lines += data_lines(ck["args"]["data"]) + [f"- {x}" for x in a.lineage]
    metrics = OUT / "metrics_system2.md"
    if metrics.exists():
        lines += ["", "## Pixel-motion error (all System-2 models)", "", metrics.read_text().strip()]
    lines += closed_loop_lines()
    lines += ["", "Golden I/O (`*_golden_*.npy`, onnxruntime) is checked through tract by "
              "`cargo test -p ltm-tests --test trained_golden`."]
    return lines


def export_system2(a, out, rng, s):
    ck = torch.load(a.system2, map_location="cpu")
    want = leading(a.steps, a.steps_offset)  # a named error for an impossible schedule, before anything is written
    have = trained_timesteps(ck)
    if have and not set(want) <= set(have):
        raise SystemExit(f"{a.system2}: trained at timesteps {have}; --steps {a.steps} --steps-offset "
                         f"{a.steps_offset} would run it at {want}")
    unet = N.make_unet(s)
    unet.load_state_dict(T.float_weights(ck))
    m = N.UnetContract(unet).eval()
    sample = rng.uniform(-1, 1, (1, C.UNET_IN_CHANNELS, s, s)).astype(np.float32)
    t = np.array([480.0], np.float32)
    text = rng.normal(0, 0.05, (1, C.TEXT_TOKENS, C.TEXT_EMBED_DIM)).astype(np.float32)
    args = (torch.from_numpy(sample), torch.from_numpy(t), torch.from_numpy(text))
    name = a.name
    scale = T.signal_scale(ck)
    p = out / f"{name}.onnx"
    export(m, args, C.UNET_INPUTS, C.UNET_OUTPUT, p)
    files = [p.name]
    if a.form != "fp32":
        quantize.compress_file(p, p, a.form)
    feeds = {"sample": sample, "timestep": t, "text": text}
    golden(p, feeds, name, out)
    entry = unet_entry(name, a.variant, s, a.steps, a.prediction, scale, a.steps_offset, form=a.form,
                       params=N.n_params(unet))
    register(out, entry)
    if a.quant:
        files.append(quant_form(out, entry, feeds, a.quant).name)
    f = flops(m, args)
    if a.resume_copy:
        torch.save({"model": {k: v.half() for k, v in unet.state_dict().items()}, "iter": ck["iter"], "log": ck["log"]},
                   out / f"{name}.resume.pt")
        files.append(f"{name}.resume.pt")
    at = f" at timestep offset {a.steps_offset}" if a.steps_offset else ""
    title = f"System 2 {a.variant} U-Net ({s}x{s}, {a.steps} DDIM steps{at})"
    card(out / f"MODEL_CARD_{name}.md", title, system2_card(a, ck, unet, f, name, a.variant, a.steps, a.prediction, files))
    print("exported", files)


def vit_motion_input(ta):
    """What a train_vit.py run fed as the motion channels, from its arguments."""
    if ta.get("no_motion"):
        return "zero motion (--no-motion: the sys1-only baseline)"
    if ta.get("seen_prob"):
        return (f"exact y(i,i+k), or for {ta['seen_prob']:g} of the pairs of DAgger shards that kept it the forecast "
                "System 1 acted on there (--seen-prob; x_i then the frame it was forecast from)")
    return "exact y(i,i+k)"


def export_vit_files(vit, a, out, rng, s):
    """ONNX, golden I/O and manifest entry of a ViT-T (and its `--quant` form): (name, onnx
    path, FLOPs per call)."""
    vit.eval()
    obs = rng.uniform(-1, 1, (1, C.VIT_IN_CHANNELS, s, s)).astype(np.float32)
    name = a.name1
    p = out / f"{name}.onnx"
    export(vit, (torch.from_numpy(obs),), (C.VIT_INPUT,), C.VIT_OUTPUT, p)
    golden(p, {"obs": obs}, name, out)
    entry = vit_entry(name, s, a.variant1, params=N.n_params(vit))
    register(out, entry)
    if a.quant:
        quant_form(out, entry, {"obs": obs}, a.quant)
    return name, p, flops(vit, (torch.from_numpy(obs),))


def quant_form(out, entry, feeds, form):
    """`<name>_<form>.onnx`: the fp32 file of manifest `entry` with its weights compressed
    (quantize.py), golden I/O on `feeds` and a manifest entry of variant `<variant>-quant`."""
    src = out / entry["file"]
    if entry.get("form", "fp32") != "fp32":
        raise SystemExit(f"{src}: its weights are already {entry['form']}; a -quant form compresses an fp32 file")
    q = out / f"{src.stem}_{form}.onnx"
    n = quantize.compress_file(src, q, form)
    golden(q, feeds, q.stem, out, exact=True)
    keep = {k: v for k, v in entry.items() if k not in ("sha256", "name", "file", "variant", "form")}
    register(out, {"name": q.stem, "role": entry["role"], "variant": f"{entry['variant']}-quant", "file": q.name,
                   **keep, "form": form})
    print(f"{q.name}: {n} weight tensors {form}, {src.stat().st_size / 1e6:.1f} MB -> {q.stat().st_size / 1e6:.1f} MB")
    return q


def quant_of(a, out):
    """`--quant-of NAME`: the `--quant` form of a model already in out/manifest.json, with
    golden I/O on the golden inputs of NAME (so the two forms are compared on the same call)."""
    m = json.loads((out / "manifest.json").read_text())
    entry = next((e for e in m["models"] if e["name"] == a.quant_of), None)
    if entry is None:
        raise SystemExit(f"--quant-of {a.quant_of}: not in {out / 'manifest.json'} "
                         f"(it has {', '.join(e['name'] for e in m['models'])})")
    keys = (C.VIT_INPUT,) if entry["role"] == "system1" else C.UNET_INPUTS
    feeds = {}
    for k in keys:
        f = out / f"{a.quant_of}_golden_{k}.npy"
        if not f.exists():
            raise SystemExit(f"--quant-of {a.quant_of}: no golden input {f}")
        feeds[k] = np.load(f)
    q = quant_form(out, entry, feeds, a.quant)
    cp = out / f"MODEL_CARD_{a.quant_of}.md"
    flag = "--system1" if entry["role"] == "system1" else "--model"
    line = (f"- {a.quant} form: `{q.name}` (manifest variant `{entry['variant']}-quant`, `{flag} "
            f"{entry['variant']}-quant`), {q.stat().st_size / 1e6:.1f} MB: {quantize.FORMS[a.quant]}; golden I/O "
            f"`{q.stem}_golden_*.npy` (onnxruntime, basic graph optimisations); written by `models/export_trained.py "
            f"--quant-of {a.quant_of} --quant {a.quant}`")
    if cp.exists():
        lines = [x for x in cp.read_text().splitlines() if not x.startswith(f"- {a.quant} form: ")]
        at = next((i for i, x in enumerate(lines) if x.startswith("## ")), len(lines))
        while at > 0 and not lines[at - 1].strip():
            at -= 1
        cp.write_text("\n".join(lines[:at] + [line] + lines[at:]) + "\n")


def empty_roots_note(shards):
    """`train_vit.py --shards` roots (relative to models/, where it runs) that hold no shard here: a run
    lists rounds it has not recorded yet, and a card should not read as if it trained on them."""
    empty = [r for r, _ in T.shard_roots(shards) if not any((pathlib.Path(__file__).parent / r).glob("shard_*"))]
    return f" ({', '.join(f'`{r}`' for r in empty)} empty when exported)" if empty else ""


def export_vit(a, out, rng, s, ck):
    """A `train_vit.py` checkpoint: its EMA weights, its architecture, its own card."""
    vit = N.make_vit(ck["config"], s)
    vit.load_state_dict(T.ema_weights(ck))
    name, p, f = export_vit_files(vit, a, out, rng, s)
    c, ta = ck["config"], ck["args"]
    val = [r for r in ck["log"] if "val_mse" in r]
    last = val[-1] if val else {}
    skip = {"out", "resume", "init", "threads", "stop_after_minutes", "ckpt_minutes", "rescan_every", "val_every"}
    lines = [
        f"- file: `{p.name}` (manifest role `system1`)",
        f"- parameters: {N.n_params(vit):,}; FLOPs per call: {f / 1e9:.3f} GFLOP; patch {c['patch']}, width {c['dim']}, "
        f"{c['depth']} layers, {c['heads']} heads; output tanh of [dx, dy, dz] and tanh(z/2) of the grip logit z",
        f"- training (`models/train_vit.py`): {ck['iter']} iterations, batch {ta['batch']}, lr {ta['lr']} (cosine cool-down "
        f"over the last {ta['cooldown']:g} of {ta['iters']}), {'bf16 autocast' if ta.get('bf16') else 'fp32'}, EMA {ta['ema']} (exported); Huber (delta "
        f"{ta['huber']}) on dx, dy, dz and {ta['grip_weight']} x BCE on the grip class; input "
        f"[{vit_motion_input(ta)}, x_i, x_(i+j)], j a frame of the k-step window; target the expert's action at x_(i+j) (in a relabelled episode "
        "the shadow expert's, with its motion from the visited x_i)",
        f"- data: System-1 shards `{ta['shards']}`{empty_roots_note(ta['shards'])}, validation `{ta['val_shards']}` "
        "(models/shard_data.py --system1)",
        f"- validation ({ta['val']} held-out pairs, EMA weights): action MSE {last.get('val_mse', float('nan')):.4f}, "
        f"median translation angle {last.get('val_angle_median_deg', float('nan')):.1f} deg, grip accuracy "
        f"{last.get('val_grip_acc', float('nan')):.3f}",
        "- command: `models/.venv/bin/python models/train_vit.py "
        + " ".join(f"--{k.replace('_', '-')}" + ("" if v is True else f" {v}")
                   for k, v in ta.items() if v is not None and v is not False and k not in skip) + "`",
        f"- training log: `{name}_training_log.json` (models/plot_vit_log.py draws it)",
    ] + [f"- {x}" for x in a.lineage]
    (out / f"{name}_training_log.json").write_text(json.dumps(ck["log"], indent=1))
    if a.resume_copy:  # fp16 EMA weights, no optimiser: `train_vit.py --resume` warms up again from them
        torch.save({"model": {k: v.half() for k, v in vit.state_dict().items()},
                    **{k: ck[k] for k in ("iter", "log", "args", "config")}}, out / f"{name}.resume.pt")
        lines.append(f"- resume file: `{name}.resume.pt` (fp16 EMA weights, `models/train_vit.py --resume`)")
    lines += closed_loop_lines()
    card(out / f"MODEL_CARD_{name}.md", f"System 1 ViT-T ({s}x{s})", lines)
    print("exported", p)


def export_system1(a, out, rng, s):
    ck = torch.load(a.system1, map_location="cpu")
    if "ema" in ck:
        return export_vit(a, out, rng, s, ck)
    if "config" in ck:  # a `train_vit.py` resume file (`--resume-copy`): its weights are the EMA's
        return export_vit(a, out, rng, s, {**ck, "ema": ck["model"]})
    vit = N.VitT(s)
    vit.load_state_dict(T.float_weights(ck))
    name, p, f = export_vit_files(vit, a, out, rng, s)
    vals = [r for r in ck["log"] if "val_mse" in r]
    ta = ck["args"]
    lines = [
        f"- file: `{p.name}` (manifest role `system1`)",
        f"- parameters: {N.n_params(vit):,}; FLOPs per call: {f / 1e9:.3f} GFLOP; patch 8, width 192, 6 layers, "
        "3 heads, tanh head",
        f"- training: {ck['iter']} iterations, batch {ck['args']['batch']}, lr {ck['args']['lr']}, bf16 autocast with "
        f"the patch embedding in fp32"
        + (f", started from the weights of `{ta['init']}`" if ta.get("init") else "")
        + f"; data `{ta['data']}`: input [exact y(i,i+k), x_i, x_(i+j)] for j in the k-step window, target the "
        "expert's action (in a relabelled episode: the expert's motion from the visited x_i and its action at the "
        "visited x_(i+j))"
        + (f"; with probability {ta['forecast_prob']:g} the motion input of a pair whose x_i has one is System 2's "
           f"forecast (`{ta['forecasts']}`, models/forecast_cache.py{forecast_source(ta['forecasts'])}) instead of "
           "the exact motion"
           if ta.get("forecasts") else ""),
        f"- final validation action MSE (held-out seeds 0-4): {vals[-1]['val_mse'] if vals else float('nan'):.4f} "
        "with the exact motion as input"
        + (f", {vals[-1]['val_mse_forecast']:.4f} with System 2's forecasts" if vals and "val_mse_forecast" in vals[-1]
           else ""),
        "- command: `models/.venv/bin/python models/train_system1.py "
        + " ".join(f"--{k.replace('_', '-')} {ta[k]}" for k in ("data", "forecasts", "forecast_prob", "init", "iters", "batch", "lr")
                 if ta.get(k) is not None and (k != "forecast_prob" or ta.get("forecasts")))
        + "`",
    ] + data_lines(ta["data"]) + [f"- {x}" for x in a.lineage]
    metrics = OUT / "metrics_system1.md"
    if metrics.exists():
        lines += ["", metrics.read_text().strip()]
    lines += closed_loop_lines()
    card(out / f"MODEL_CARD_{name}.md", f"System 1 ViT-T ({s}x{s})", lines)
    print("exported", p)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--system2", help="System-2 checkpoint (.pt)")
    ap.add_argument("--variant", default="teacher", choices=["teacher", "student"])
    ap.add_argument("--steps", type=int, default=C.TEACHER_DDIM_STEPS)
    ap.add_argument("--steps-offset", type=int, default=0,
                    help="added to every DDIM timestep; 750 with --steps 1 runs a 4-step student's first step alone")
    ap.add_argument("--prediction", default="epsilon", choices=["epsilon", "v_prediction"])
    ap.add_argument("--name", default="system2_teacher64")
    ap.add_argument("--form", default="fp32", choices=["fp32", "fp16w", "int8w"], help="weights of the main file")
    ap.add_argument("--quant", default=None, choices=["int8w", "fp16w"], help="also export a <variant>-quant form")
    ap.add_argument("--resume-copy", action="store_true", help="also write fp16 weights to resume training from")
    ap.add_argument("--system1", help="System-1 checkpoint (.pt)")
    ap.add_argument("--name1", default="system1_vit64")
    ap.add_argument("--variant1", default="vit",
                    help="manifest variant of the ViT-T (`host --system1`); vit-no-motion for a --no-motion run")
    ap.add_argument("--quant-of", help="a model already in the manifest (its name): write its --quant form only")
    ap.add_argument("--lineage", action="append", default=[],
                    help="a line for the model cards, e.g. which exported model acted in a DAgger dataset")
    ap.add_argument("--out", default=str(OUT))
    a = ap.parse_args()
    out = pathlib.Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    if a.system2:
        if a.quant and a.form != "fp32":
            raise SystemExit("--quant compresses the fp32 export: use it with --form fp32")
        export_system2(a, out, rng, C.PROFILE_64)
    if a.system1:
        export_system1(a, out, rng, C.PROFILE_64)
    if a.quant_of:
        if not a.quant:
            raise SystemExit("--quant-of needs --quant int8w|fp16w")
        quant_of(a, out)


if __name__ == "__main__":
    main()
