//! A soak of `host serve`: 8 clients at once, each reconnecting every 100 calls (a new
//! session) and changing the sentence every 25 (a new episode, 120 sentences in all, more than
//! the sentence cache holds), `LTM_SOAK_CALLS` calls in all (default 2,000; the README's
//! number is from 10,000). No call fails, and the server's live heap after the run is where it
//! was once warm: nothing grows with sessions served or sentences seen.
//!
//! Live heap bytes are counted by this binary's allocator (server and clients share it; the
//! clients' buffers are freed before each reading); it holds this one test.

use std::time::Instant;

use ltm_host::cli::serve::{Args, bind};
use ltm_host::policy::{LtmArgs, ModelArgs, PolicyName, PrevMotionSource};
use ltm_host::serve::client::Client;
use ltm_host::serve::msgpack::{self, Encoder};
use ltm_host::serve::wire::{self, Dtype};

#[path = "common/live_heap.rs"]
mod live_heap;
use live_heap::live;

const CLIENTS: usize = 8;

/// Growth allowed between the warm heap and the end: allocator and thread-local slack, not
/// per-session storage (one leaked session alone is > 100 kB of controller buffers).
const SLACK: i64 = 64 * 1024;

/// Call `n` of client `c`; its sentence changes every 25 calls, client `c` starting at
/// sentence `15 c` (so 8 clients see 64 distinct sentences in their first 200 calls).
fn message(c: usize, n: usize, first: bool) -> Vec<u8> {
    let i = c * 1_009 + n;
    let mut e = Encoder::new();
    e.map(if first { 4 } else { 3 });
    e.str("prompt").str(&format!("move the block {} centimetres to the left", (c * 15 + n / 25) % 120));
    e.str("image");
    let rgb: Vec<u8> = (0..64 * 64 * 3).map(|p| ((p * 7 + i) % 251) as u8).collect();
    wire::put_ndarray(&mut e, Dtype::U8, &[64, 64, 3], &rgb);
    e.str("ee_pos");
    wire::put_f32(&mut e, &[3], &[0.0, 0.4, 0.2]);
    if first {
        e.str("seed").int(i as i64);
    }
    e.buf
}

/// `calls` calls from each of [`CLIENTS`] threads, reconnecting every 100.
fn run(url: &str, calls: usize, offset: usize) -> usize {
    std::thread::scope(|s| {
        let handles: Vec<_> = (0..CLIENTS)
            .map(|c| {
                s.spawn(move || {
                    let mut ok = 0;
                    let mut client = None;
                    for n in 0..calls {
                        if n % 100 == 0 {
                            client = Some(Client::connect(url).unwrap());
                        }
                        let r = client.as_mut().unwrap().call(message(c, offset + n, n % 100 == 0)).unwrap();
                        let v = msgpack::decode(&r).unwrap();
                        assert!(wire::fixed::<4>(&v, "actions").unwrap().is_some());
                        assert_eq!(wire::text(&v, "fault").unwrap(), None);
                        ok += 1;
                        if n % 100 == 99 {
                            client.take().unwrap().close();
                        }
                    }
                    ok
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).sum()
    })
}

#[test]
fn eight_clients_many_sessions_and_sentences_leave_the_heap_flat() {
    let total: usize = std::env::var("LTM_SOAK_CALLS").ok().and_then(|v| v.parse().ok()).unwrap_or(2_000);
    let per = (total / CLIENTS).max(200) / 100 * 100;
    let a = Args {
        listen: "127.0.0.1:0".into(),
        policy: PolicyName::LtmS,
        ltm: LtmArgs { model: ModelArgs::new("motion"), prev_flow: PrevMotionSource::Core, k: 10, model_threads: 1 },
        size: 64,
        max_sessions: CLIENTS,
        max_message_mb: 16,
        idle_timeout: 30,
        calib: None,
    };
    let server = bind(&a).unwrap();
    let url = format!("ws://{}", server.local_addr().unwrap());
    let stop = server.stopper().unwrap();
    let thread = std::thread::spawn(move || server.run().unwrap());

    // warm: every session slot's controller built, the sentence cache full
    let warm_calls = 200;
    assert_eq!(run(&url, warm_calls, 0), warm_calls * CLIENTS);
    let settle = |n: usize| {
        let t0 = Instant::now();
        while stop.sessions() > 0 && t0.elapsed().as_secs() < 10 {
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        assert_eq!(stop.sessions(), 0, "sessions still open after {n} calls");
        std::thread::sleep(std::time::Duration::from_millis(100));
        live()
    };
    let warm = settle(warm_calls);
    let t0 = Instant::now();
    assert_eq!(run(&url, per, 1_000), per * CLIENTS);
    let secs = t0.elapsed().as_secs_f64();
    let end = settle(per);
    let served = stop.served();
    eprintln!(
        "{} calls in {secs:.1} s from {CLIENTS} clients ({served} sessions in all): live heap warm {warm} B, end {end} B \
         ({:+} B)",
        per * CLIENTS,
        end - warm
    );
    assert!(end - warm <= SLACK, "the heap grew by {} B over {} calls", end - warm, per * CLIENTS);
    stop.stop();
    thread.join().unwrap();
}
