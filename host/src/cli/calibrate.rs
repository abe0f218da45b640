//! `host calibrate`: the table-plane calibration `host run --calib` and `host serve --calib`
//! read, from clicked points ([`crate::calib`]) or, for the simulator, from its exact camera.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};

use crate::calib::{self, Calibration};
use crate::camera::parse_size;

/// Arguments of `host calibrate`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Points file: one line per table spot, `u v X Y [Z]` (pixel; world m, the arm's frame).
    #[arg(long, conflicts_with = "sim_camera")]
    pub points: Option<PathBuf>,
    /// Size of the frames the pixels were read on (`WxH`).
    #[arg(long, default_value = "640x480")]
    pub image_size: String,
    /// Focal length in pixels, when known (otherwise estimated from the points).
    #[arg(long, conflicts_with = "fov_deg")]
    pub fx: Option<f64>,
    /// Horizontal field of view (degrees), when known instead of `--fx`.
    #[arg(long)]
    pub fov_deg: Option<f64>,
    /// The simulator's exact calibration of this camera instead (no points).
    #[arg(long)]
    pub sim_camera: Option<String>,
    /// With `--sim-camera`: the square image side.
    #[arg(long, default_value_t = 64)]
    pub size: usize,
    /// Output file.
    #[arg(long, default_value = "calib.json")]
    pub out: PathBuf,
}

/// Runs `host calibrate`.
pub fn run(a: Args) -> Result<()> {
    let c = if let Some(name) = &a.sim_camera {
        // any task's scene has the same cameras; the table is the simulator's
        let env = ltm_sim::Env::new(ltm_sim::Task::from_name("door-open")?, 0)?;
        let cam_id = ltm_sim::render::camera_id(env.model(), name)?;
        let cam = ltm_sim::render::camera_of(env.data(), cam_id, a.size, a.size)?;
        let p = ltm_sim::ltm_h::pinhole(&cam)?;
        Calibration::from_pinhole(
            &p,
            ltm_sim::ltm_h::TABLE_POINT,
            ltm_sim::ltm_h::TABLE_NORMAL,
            &format!("simulator camera {name}"),
        )
    } else {
        let Some(path) = &a.points else { bail!("pass --points FILE (clicked table points) or --sim-camera NAME") };
        let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let pts = calib::parse_points(&text).with_context(|| path.display().to_string())?;
        let (w, h) = parse_size(&a.image_size)?;
        let fx = match (a.fx, a.fov_deg) {
            (Some(f), _) => Some(f),
            (None, Some(d)) if d > 0.0 && d < 179.0 => Some(w as f64 / 2.0 / (d.to_radians() / 2.0).tan()),
            (None, Some(d)) => bail!("--fov-deg {d}: expected 0 < degrees < 179"),
            (None, None) => None,
        };
        let s = calib::calibrate(&pts, w, h, fx)?;
        for (i, (p, r)) in pts.iter().zip(&s.residuals_px).enumerate() {
            println!(
                "point {i}: pixel ({:.1}, {:.1}) ↔ ({:.3}, {:.3}, {:.3}) m   reprojects {r:.2} px off",
                p.uv[0], p.uv[1], p.xyz[0], p.xyz[1], p.xyz[2]
            );
        }
        println!("largest off-plane point {:.1} mm", s.off_plane_m * 1e3);
        s.calib
    };
    let cam = c.pinhole()?;
    println!(
        "camera {}×{} fx {:.1} at ({:.3}, {:.3}, {:.3}) m, looking along ({:.2}, {:.2}, {:.2}); rms {}",
        c.image_size[0],
        c.image_size[1],
        cam.fx,
        cam.position.x,
        cam.position.y,
        cam.position.z,
        cam.world_from_cv.z_axis.x,
        cam.world_from_cv.z_axis.y,
        cam.world_from_cv.z_axis.z,
        c.rms_px.map_or("exact".to_owned(), |r| format!("{r:.2} px"))
    );
    c.save(&a.out)?;
    println!("wrote {}", a.out.display());
    Ok(())
}
