//! `host serve`'s own overhead at 64 px: a loopback round trip of one control step (LTM-S
//! observation in, reply out) minus the inference the server reports (`server_timing.infer_ms`),
//! i.e. client encode + WebSocket + TCP + server decode + reply encode + client decode. Also the
//! msgpack-numpy encode and decode of one observation alone. One client, `sys1-only` (the ViT-T
//! on every call, no System 2), 1 tract thread.
//! `cargo bench -p ltm-benches --bench serve`

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{Criterion, criterion_group, criterion_main};
use ltm_host::cli::serve::{Args, bind};
use ltm_host::policy::{LtmArgs, ModelArgs, PolicyName, PrevMotionSource};
use ltm_host::serve::client::Client;
use ltm_host::serve::msgpack::{self, Encoder, Value};
use ltm_host::serve::wire::{self, Dtype};

fn observation(rgb: &[u8]) -> Vec<u8> {
    let mut e = Encoder::new();
    e.map(3).str("prompt").str("open the drawer").str("image");
    wire::put_ndarray(&mut e, Dtype::U8, &[64, 64, 3], rgb);
    e.str("ee_pos");
    wire::put_f32(&mut e, &[3], &[0.0, 0.4, 0.2]);
    e.buf
}

fn bench(c: &mut Criterion) {
    let a = Args {
        listen: "127.0.0.1:0".into(),
        policy: PolicyName::Sys1Only,
        ltm: LtmArgs { model: ModelArgs::new("motion"), prev_flow: PrevMotionSource::Zero, k: 10, model_threads: 1 },
        size: 64,
        max_sessions: 2,
        max_message_mb: 16,
        idle_timeout: 600,
        calib: None,
    };
    let server = bind(&a).expect("server");
    let url = format!("ws://{}", server.local_addr().expect("addr"));
    std::thread::spawn(move || server.run());
    let mut client = Client::connect(&url).expect("connect");
    let rgb: Vec<u8> = (0..64 * 64 * 3).map(|p| (p * 7 % 251) as u8).collect();
    let msg = observation(&rgb);
    let mut g = c.benchmark_group("serve_64px");
    g.bench_function("round_trip_minus_inference", |b| {
        b.iter_custom(|n| {
            let mut overhead = Duration::ZERO;
            for _ in 0..n {
                let t0 = Instant::now();
                let reply = client.call(msg.clone()).expect("call");
                let v = msgpack::decode(&reply).expect("reply");
                let rt = t0.elapsed();
                let infer =
                    v.get("server_timing").and_then(|t| t.get("infer_ms")).and_then(Value::as_f64).unwrap_or(0.0);
                overhead += rt.saturating_sub(Duration::from_secs_f64(infer / 1e3));
                black_box(v);
            }
            overhead
        })
    });
    g.bench_function("encode_observation", |b| b.iter(|| black_box(observation(black_box(&rgb)))));
    g.bench_function("decode_observation", |b| {
        b.iter(|| black_box(msgpack::decode(black_box(&msg)).map(|v| v.kind())))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
