//! Renders the three cameras of a task after N expert steps into one PNG: RGB on top,
//! segmentation (false colour) below, and prints each camera's depth range.
//!
//! `cargo run -p ltm-sim --example views -- pick-red 40 128 views.png`

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};
use ltm_sim::render::camera_id;
use ltm_sim::{CAMERAS, Env, Expert, Renderer, Task};

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let task = Task::from_name(args.get(1).map_or("pick-red", String::as_str))?;
    let steps: usize = args.get(2).map_or(Ok(0), |s| s.parse()).context("steps")?;
    let size: usize = args.get(3).map_or(Ok(128), |s| s.parse()).context("size")?;
    let out = args.get(4).map_or("views.png", String::as_str);
    let mut env = Env::new(task, 0)?;
    let mut expert = Expert::new(task);
    for _ in 0..steps {
        let a = expert.act(&env)?;
        env.step(a);
    }
    let mut r = Renderer::new(env.model(), size, size)?;
    let mut pic = RgbImage::new((3 * size) as u32, (2 * size) as u32);
    for (k, name) in CAMERAS.iter().enumerate() {
        let cam = camera_id(env.model(), name)?;
        let f = r.render(env.data_mut(), cam)?;
        let (lo, hi) = f.depth.iter().fold((f32::MAX, f32::MIN), |(a, b), &d| (a.min(d), b.max(d)));
        println!("{name}: depth {lo:.3}..{hi:.3} m, {:?}", r.camera(env.data(), cam)?);
        for (i, px) in f.rgb.chunks_exact(3).enumerate() {
            let (x, y) = ((k * size + i % size) as u32, (i / size) as u32);
            pic.put_pixel(x, y, Rgb([px[0], px[1], px[2]]));
            let s = f.seg[i].max(-1) as i64 + 1;
            let c = [(s * 67 % 256) as u8, (s * 131 % 256) as u8, (s * 29 % 256) as u8];
            pic.put_pixel(x, y + size as u32, Rgb(c));
        }
    }
    pic.save(out).with_context(|| format!("writing {out}"))?;
    println!("{}: \"{}\", {:?} after {} steps; wrote {out}", task.name(), env.instruction(), env.status(), env.steps());
    Ok(())
}
