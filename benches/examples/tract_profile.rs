//! Per-op profile of an exported network in tract, single thread, as the host runs it (input
//! facts pinned, `into_optimized`, one plan): each node's evaluation timed over many calls,
//! summed per op kind, with the whole call's time beside it. For issue 24: what dominates, and
//! what to compare with onnxruntime's own profile (`models/bench_ort.py --profile`).
//!
//! `cargo run --release -p ltm-benches --example tract_profile -- models/trained/system2_motion64.onnx [--reps 50]`

use std::collections::HashMap;
use std::time::{Duration, Instant};

use ltm_core::config::{self, unet_io, vit_io};
use tract_onnx::prelude::*;

fn main() -> TractResult<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let path = args.first().ok_or_else(|| anyhow::anyhow!("usage: tract_profile MODEL.onnx [--reps N] [--size 64]"))?;
    let flag = |name: &str, default: usize| -> usize {
        args.iter()
            .position(|a| a == name)
            .and_then(|i| args.get(i + 1))
            .and_then(|v| v.parse().ok())
            .unwrap_or(default)
    };
    let (reps, side) = (flag("--reps", 50), flag("--size", 64));
    let mut model = tract_onnx::onnx().model_for_path(path)?;
    let names: Vec<String> = model.input_outlets()?.iter().map(|o| model.node(o.node).name.clone()).collect();
    let mut inputs: TVec<TValue> = tvec![];
    for (ix, name) in names.iter().enumerate() {
        let shape: Vec<usize> = match name.as_str() {
            unet_io::SAMPLE => vec![1, config::UNET_IN_CHANNELS, side, side],
            unet_io::TIMESTEP => vec![1],
            unet_io::TEXT => vec![1, config::TEXT_TOKENS, config::TEXT_EMBED_DIM],
            vit_io::INPUT => vec![1, config::VIT_IN_CHANNELS, side, side],
            other => anyhow::bail!("unknown input {other:?}"),
        };
        model.set_input_fact(ix, f32::fact(&shape).into())?;
        let n: usize = shape.iter().product();
        let data: Vec<f32> = (0..n).map(|i| ((i * 7919 % 1000) as f32 / 1000.0 - 0.5) * 0.5).collect();
        let t = if name == unet_io::TIMESTEP { tensor1(&[999f32]) } else { Tensor::from_shape(&shape, &data)? };
        inputs.push(t.into_tvalue());
    }
    let typed = model.into_optimized()?;
    let plan = typed.into_runnable()?;
    let mut state = plan.spawn()?;
    for _ in 0..5 {
        state.run(inputs.clone())?;
    }
    // the whole call, untimed per node
    let mut whole = vec![];
    for _ in 0..reps {
        let t = Instant::now();
        state.run(inputs.clone())?;
        whole.push(t.elapsed());
    }
    whole.sort();
    // per node
    let mut per_node: HashMap<usize, Duration> = HashMap::new();
    let t_all = Instant::now();
    for _ in 0..reps {
        state.run_plan_with_eval(inputs.clone(), |ctx, st, node, input| {
            let t = Instant::now();
            let r = tract_onnx::tract_core::plan::eval(ctx, st, node, input);
            *per_node.entry(node.id).or_default() += t.elapsed();
            r
        })?;
    }
    let profiled = t_all.elapsed() / reps as u32;
    let model = plan.model();
    let mut per_op: HashMap<String, (Duration, usize)> = HashMap::new();
    for (&id, &d) in &per_node {
        let e = per_op.entry(model.node(id).op().name().to_string()).or_default();
        e.0 += d;
        e.1 += 1;
    }
    let total: Duration = per_node.values().sum::<Duration>() / reps as u32;
    let median = whole[whole.len() / 2];
    println!(
        "{path}: {} nodes; a call {:.2} ms (median of {reps}); profiled {:.2} ms, in nodes {:.2} ms",
        model.nodes().len(),
        ms(median),
        ms(profiled),
        ms(total)
    );
    println!();
    println!("| op | nodes | ms per call | share |");
    println!("|---|---|---|---|");
    let mut ops: Vec<_> = per_op.into_iter().collect();
    ops.sort_by_key(|o| std::cmp::Reverse(o.1.0));
    for (op, (d, n)) in &ops {
        let per_call = *d / reps as u32;
        println!(
            "| {op} | {n} | {:.3} | {:.1} % |",
            ms(per_call),
            100.0 * per_call.as_secs_f64() / total.as_secs_f64()
        );
    }
    println!();
    println!("slowest nodes:");
    let mut nodes: Vec<_> = per_node.into_iter().collect();
    nodes.sort_by_key(|n| std::cmp::Reverse(n.1));
    for (id, d) in nodes.iter().take(12) {
        let n = model.node(*id);
        let out = n.outputs.first().map(|o| format!("{:?}", o.fact.shape)).unwrap_or_default();
        println!("  {:.3} ms  {} ({}) → {out}", ms(*d / reps as u32), n.name, n.op().name());
    }
    Ok(())
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}
