//! The core's `Pinhole` (f32, OpenCV axes) agrees with the simulator's `Camera` (f64,
//! MuJoCo axes) for every scene camera: same pixels and depth for world points, same world
//! points for pixels and depths.

use ltm_core::camera::{Pinhole, Vec3};
use ltm_sim::render::{camera_id, camera_of};
use ltm_sim::{CAMERAS, Camera, Env, Task};

fn core_camera(c: &Camera) -> Pinhole {
    let f = |v: f64| v as f32;
    Pinhole::from_mujoco(c.width, c.height, f(c.fx), f(c.fy), f(c.cx), f(c.cy), c.pos.map(f), c.rot.map(f)).unwrap()
}

#[test]
fn core_pinhole_matches_the_sim_camera() {
    let env = Env::new(Task::PickRed, 0).unwrap();
    for size in [64, 128] {
        for name in CAMERAS {
            let sim = camera_of(env.data(), camera_id(env.model(), name).unwrap(), size, size).unwrap();
            let core = core_camera(&sim);
            // world points over the table and the workspace
            let mut n = 0;
            for ix in 0..7 {
                for iy in 0..7 {
                    for iz in 0..4 {
                        let p = [-0.35 + 0.1 * ix as f64, 0.1 + 0.1 * iy as f64, 0.15 * iz as f64];
                        let (u, v, d) = sim.project(p);
                        let q = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
                        let (uv, dc) = core.project(q).unwrap();
                        assert!((f64::from(uv.x) - u).abs() < 1e-3, "{name}@{size} {p:?}: u {} vs {u}", uv.x);
                        assert!((f64::from(uv.y) - v).abs() < 1e-3, "{name}@{size} {p:?}: v {} vs {v}", uv.y);
                        assert!((f64::from(dc) - d).abs() < 1e-4, "{name}@{size} {p:?}: depth {dc} vs {d}");
                        n += 1;
                    }
                }
            }
            assert_eq!(n, 196);
            // pixels at several depths
            for row in (0..size).step_by(size / 8) {
                for col in (0..size).step_by(size / 8) {
                    for depth in [0.3f64, 0.8, 1.5] {
                        let (u, v) = (col as f64 + 0.5, row as f64 + 0.5);
                        let w = sim.unproject(u, v, depth);
                        let c = core.unproject(u as f32, v as f32, depth as f32);
                        let err = (0..3).map(|i| (f64::from(c[i]) - w[i]).abs()).fold(0.0, f64::max);
                        assert!(err < 1e-4, "{name}@{size} ({col},{row}) d={depth}: {c} vs {w:?}");
                    }
                }
            }
        }
    }
}
