//! Simulator workloads: one control step (10 physics steps of 2 ms), one rendered view (RGB +
//! depth + segmentation passes) at 64 and 128 px, and one ground-truth motion field.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ltm_sim::gtflow::pixel_motion;
use ltm_sim::render::camera_id;
use ltm_sim::{Env, Expert, Renderer, Task};

fn bench(c: &mut Criterion) {
    // a mid-episode state: the expert has grasped the block
    let task = Task::PickPlaceBowl;
    let mut env = Env::new(task, 0).expect("scene");
    let mut expert = Expert::new(task);
    for _ in 0..60 {
        let a = expert.act(&env).expect("expert");
        env.step(a);
    }

    let mut g = c.benchmark_group("sim");
    g.throughput(Throughput::Elements(10));
    g.bench_function("sim_control_step_x10", |b| {
        b.iter_batched(
            || Env::new(task, 0).expect("scene"),
            |mut e| {
                for _ in 0..10 {
                    e.step([0.3, -0.2, 0.1, 1.0]);
                }
                e
            },
            criterion::BatchSize::LargeInput,
        )
    });
    g.finish();

    let mut g = c.benchmark_group("render");
    g.throughput(Throughput::Elements(1));
    for size in [64, 128] {
        let mut r = Renderer::new(env.model(), size, size).expect("renderer");
        let cam = camera_id(env.model(), "corner_left").expect("camera");
        let mut frame = r.render(env.data_mut(), cam).expect("render");
        g.bench_function(format!("render_rgb_depth_seg_{size}"), |b| {
            b.iter(|| r.render_into(env.data_mut(), cam, &mut frame).expect("render"))
        });
        let camera = r.camera(env.data(), cam).expect("camera");
        let poses = env.body_poses();
        g.bench_function(format!("gt_motion_{size}"), |b| {
            b.iter(|| pixel_motion(&camera, &frame, &poses, &camera, &frame, &poses).expect("motion"))
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
