//! A long-lived host does not grow: 1,000 controller lifetimes, 100 distinct sentences through
//! the real encoder and 10,000 through the same bounded cache leave the heap where it was once
//! the caches are warm. Controllers own their buffers and are
//! freed with them (nothing is leaked to outlive its owner); the sentence cache is bounded.
//!
//! Live heap bytes are counted by this binary's allocator; it holds this one test so no other
//! test allocates meanwhile.

use half::f16;
use ltm_host::policy::factory::TEXT_CACHE;
use ltm_host::policy::{Factory, LtmArgs, ModelArgs, PrevMotionSource, Variant};
use ltm_models::text::{Embedding, TEXT_LEN, TextCache};
use ltm_sim::Task;

#[path = "common/live_heap.rs"]
mod live_heap;
use live_heap::live;

/// Growth allowed between the warm heap and the end (allocator slack, not per-item storage:
/// one leaked controller alone is ~100 kB, 100 leaked embeddings with their keys ~160 kB).
const SLACK: i64 = 32 * 1024;

#[test]
fn sentences_and_controller_lifetimes_leave_the_heap_flat() {
    // LTM-H on the oracle with the core's flow: no network to load per controller, but every
    // buffer a controller has (forecast, previous motion, start frame, flow scratch)
    let args = LtmArgs { model: ModelArgs::new("oracle"), prev_flow: PrevMotionSource::Core, k: 10, model_threads: 1 };
    let factory = Factory::new(Variant::LtmH, &args, 64).unwrap();

    // controllers: built and dropped, and pooled through episode policies
    for _ in 0..10 {
        drop(factory.build().unwrap());
        drop(factory.policy(Task::PickRed, "corner_right", 0).unwrap());
    }
    let warm = live();
    for i in 0..1000 {
        let c = factory.build().unwrap();
        assert_eq!(c.forecasts(), 0);
        drop(c);
        drop(factory.policy(Task::PickRed, "corner_right", i).unwrap());
    }
    let after_controllers = live();
    assert!(
        after_controllers - warm < SLACK,
        "1,000 controller lifetimes grew the heap by {} bytes",
        after_controllers - warm
    );

    // sentences through the factory (the real encoder, ~0.1 s each in a test build): once
    // its cache (TEXT_CACHE = 64) is full, 100 more distinct sentences leave the heap flat;
    // a leak of one embedding per sentence (~1.6 kB with its key) would exceed the slack
    let first = factory.text("sentence 0").unwrap();
    for i in 1..80 {
        factory.text(&format!("sentence {i}")).unwrap();
    }
    let warm = live();
    for i in 80..180 {
        let t = factory.text(&format!("sentence {i}")).unwrap();
        assert!(t.iter().all(|v| v.is_finite()));
    }
    let grew = live() - warm;
    assert!(grew < SLACK, "100 more distinct sentences grew the heap by {grew} bytes");
    // an evicted sentence is encoded again, to the same embedding
    assert_eq!(factory.text("sentence 0").unwrap(), first);

    // 10,000 distinct sentences through the same bounded cache (an embedding derived from the
    // sentence stands in for the encoder, which would take ~15 minutes here)
    let mut cache = TextCache::new(TEXT_CACHE);
    let fake = |s: &str| -> anyhow::Result<Embedding> { Ok([f16::from_f32(s.len() as f32); TEXT_LEN]) };
    for i in 0..200 {
        cache.get_or_embed(&format!("sentence number {i}"), fake).unwrap();
    }
    let warm = live();
    for i in 200..10_200 {
        let t = cache.get_or_embed(&format!("sentence number {i}"), fake).unwrap();
        assert_eq!(t[0].to_f32(), format!("sentence number {i}").len() as f32);
    }
    let grew = live() - warm;
    assert_eq!(cache.len(), TEXT_CACHE);
    assert!(grew < SLACK, "10,000 distinct sentences grew the heap by {grew} bytes");
}
