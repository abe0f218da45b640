//! Headless rendering with MuJoCo's own OpenGL renderer in an EGL surfaceless context
//! ([`crate::egl`]): RGB, metric depth and per-pixel body segmentation.
//!
//! Shadows are off and the model sets `offsamples="0"` and `shadowsize="0"`, which keeps
//! llvmpipe at hundreds of frames per second at 64 px. Segmentation is a second pass with
//! `mjRND_SEGMENT | mjRND_IDCOLOR`; each pixel's colour encodes `segid + 1` of the geom it
//! shows, which is mapped to that geom's body id (−1: background/sky).

use anyhow::{Context, Result, bail};
use mujoco_rs::mujoco_c::mjtRndFlag;
use mujoco_rs::prelude::MjtObjBase as Obj;
use mujoco_rs::prelude::*;
use mujoco_rs::wrappers::mj_model::traits::ModelType;
use std::mem::ManuallyDrop;

use crate::camera::Camera;
use crate::egl::GlContext;
use crate::env::init_mujoco;

/// The scene's cameras, in listing order.
pub const CAMERAS: [&str; 3] = ["corner_left", "corner_right", "top"];

/// Parses a camera name; an unknown name's error lists the valid ones.
pub fn camera_index(name: &str) -> Result<usize> {
    CAMERAS
        .iter()
        .position(|c| *c == name)
        .ok_or_else(|| anyhow::anyhow!("unknown camera {name:?}; valid cameras: {}", CAMERAS.join(", ")))
}

/// Parses a comma-separated camera list; `all` is every camera.
pub fn parse_cameras(s: &str) -> Result<Vec<&'static str>> {
    if s == "all" {
        return Ok(CAMERAS.to_vec());
    }
    s.split(',').map(|n| camera_index(n.trim()).map(|i| CAMERAS[i])).collect()
}

/// One rendered view.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Width (pixels).
    pub width: usize,
    /// Height (pixels).
    pub height: usize,
    /// Interleaved 8-bit RGB, row 0 at the top (`H·W·3`).
    pub rgb: Vec<u8>,
    /// Metric depth along the optical axis (m), `H·W`; the far plane where nothing is hit.
    pub depth: Vec<f32>,
    /// Body id per pixel, `H·W`; −1 where no geom is hit.
    pub seg: Vec<i32>,
}

/// A headless renderer for one model (or models with the same layout) at one image size.
/// Owns its GL context, so it stays on the thread that created it.
#[derive(Debug)]
pub struct Renderer {
    width: usize,
    height: usize,
    scene: MjvScene,
    opt: MjvOption,
    // Dropped by hand in `Drop`, under the GL lock: the MuJoCo context first, while the GL
    // context still exists.
    context: ManuallyDrop<MjrContext>,
    gl: ManuallyDrop<GlContext>,
    near: f64,
    far: f64,
    buf_rgb: Vec<u8>,
    buf_depth: Vec<f32>,
    buf_seg: Vec<u8>,
}

fn flip_rows<T: Copy>(buf: &mut [T], row_len: usize) {
    let rows = buf.len() / row_len.max(1);
    for r in 0..rows / 2 {
        let (top, bottom) = buf.split_at_mut((rows - 1 - r) * row_len);
        top[r * row_len..(r + 1) * row_len].swap_with_slice(&mut bottom[..row_len]);
    }
}

impl Renderer {
    /// A renderer of `width × height` frames (at most the model's `offwidth × offheight`).
    pub fn new(model: &MjModel, width: usize, height: usize) -> Result<Self> {
        init_mujoco();
        let global = &model.vis().global;
        if width == 0 || height == 0 || width > global.offwidth as usize || height > global.offheight as usize {
            bail!(
                "cannot render {width}×{height}: the model's offscreen buffer is {}×{}",
                global.offwidth,
                global.offheight
            );
        }
        let _gl = crate::egl::gl_lock();
        let gl = GlContext::new().context("creating the headless OpenGL context")?;
        // SAFETY: `gl` is current on this thread and outlives `context` (field order, Drop).
        let mut context = unsafe { MjrContext::new(model) };
        context.offscreen();
        let scene = MjvScene::new(model, model.ffi().ngeom as usize + 50);
        let extent = model.stat().extent;
        let map = &model.vis().map;
        let n = width * height;
        Ok(Renderer {
            width,
            height,
            scene,
            opt: MjvOption::default(),
            context: ManuallyDrop::new(context),
            gl: ManuallyDrop::new(gl),
            near: f64::from(map.znear) * extent,
            far: f64::from(map.zfar) * extent,
            buf_rgb: vec![0; 3 * n],
            buf_depth: vec![0.0; n],
            buf_seg: vec![0; 3 * n],
        })
    }

    /// Image width.
    pub fn width(&self) -> usize {
        self.width
    }
    /// Image height.
    pub fn height(&self) -> usize {
        self.height
    }

    /// The geometry of camera `cam` (index into the model's cameras) in the current state.
    pub fn camera<M: ModelType>(&self, data: &MjData<M>, cam: usize) -> Result<Camera> {
        camera_of(data, cam, self.width, self.height)
    }

    fn set_flag(&mut self, flag: mjtRndFlag, on: bool) {
        // SAFETY: writes one rendering flag, a plain byte the renderer reads.
        unsafe { self.scene.ffi_mut().flags[flag as usize] = u8::from(on) };
    }

    /// Renders camera `cam` in the current state of `data`.
    pub fn render<M: ModelType>(&mut self, data: &mut MjData<M>, cam: usize) -> Result<Frame> {
        let mut f = Frame { width: self.width, height: self.height, rgb: vec![], depth: vec![], seg: vec![] };
        self.render_into(data, cam, &mut f)?;
        Ok(f)
    }

    /// Renders camera `cam` into `frame` (reusing its buffers).
    pub fn render_into<M: ModelType>(&mut self, data: &mut MjData<M>, cam: usize, frame: &mut Frame) -> Result<()> {
        let ncam = data.model().ffi().ncam as usize;
        if cam >= ncam {
            bail!("camera index {cam} out of range (the model has {ncam})");
        }
        if !self.scene.is_compatible_with_model(data.model()) || !self.context.is_compatible_with_model(data.model()) {
            bail!("the renderer was made for a model with a different layout");
        }
        let _gl = crate::egl::gl_lock();
        self.gl.make_current()?;
        let mut camera = MjvCamera::new_fixed(cam);
        self.scene.update(data, &self.opt, &MjvPerturb::default(), &mut camera);
        let vp = MjrRectangle::new(0, 0, self.width as i32, self.height as i32);

        self.set_flag(mjtRndFlag::mjRND_SHADOW, false);
        self.set_flag(mjtRndFlag::mjRND_SEGMENT, false);
        self.set_flag(mjtRndFlag::mjRND_IDCOLOR, false);
        self.scene.render(&vp, &self.context);
        self.context
            .read_pixels(Some(&mut self.buf_rgb), Some(&mut self.buf_depth), &vp)
            .map_err(|e| anyhow::anyhow!("{e}"))?;

        self.set_flag(mjtRndFlag::mjRND_SEGMENT, true);
        self.set_flag(mjtRndFlag::mjRND_IDCOLOR, true);
        self.scene.render(&vp, &self.context);
        self.context.read_pixels(Some(&mut self.buf_seg), None, &vp).map_err(|e| anyhow::anyhow!("{e}"))?;
        self.set_flag(mjtRndFlag::mjRND_SEGMENT, false);
        self.set_flag(mjtRndFlag::mjRND_IDCOLOR, false);

        flip_rows(&mut self.buf_rgb, 3 * self.width);
        flip_rows(&mut self.buf_depth, self.width);
        flip_rows(&mut self.buf_seg, 3 * self.width);

        // segid + 1 → body id
        let geom_body = data.model().geom_bodyid();
        let mut seg_body = vec![-1i32; 1];
        for g in self.scene.geoms() {
            let Ok(s) = usize::try_from(g.segid) else { continue };
            if seg_body.len() <= s + 1 {
                seg_body.resize(s + 2, -1);
            }
            if g.objtype == Obj::mjOBJ_GEOM as i32
                && let Some(b) = usize::try_from(g.objid).ok().and_then(|i| geom_body.get(i))
            {
                seg_body[s + 1] = *b;
            }
        }

        frame.width = self.width;
        frame.height = self.height;
        frame.rgb.clear();
        frame.rgb.extend_from_slice(&self.buf_rgb);
        // window depth d ∈ [0, 1] of a standard perspective projection → metric z
        let (n, fa) = (self.near, self.far);
        frame.depth.clear();
        frame.depth.extend(self.buf_depth.iter().map(|&d| (n / (1.0 - f64::from(d) * (1.0 - n / fa))) as f32));
        frame.seg.clear();
        frame.seg.extend(self.buf_seg.chunks_exact(3).map(|c| {
            let id = usize::from(c[0]) | usize::from(c[1]) << 8 | usize::from(c[2]) << 16;
            seg_body.get(id).copied().unwrap_or(-1)
        }));
        Ok(())
    }
}

impl Drop for Renderer {
    fn drop(&mut self) {
        // MjrContext's drop frees GL objects: the context must be current. The lock is held
        // until the fields (the MuJoCo context, then the GL context) have been dropped.
        let _gl = crate::egl::gl_lock();
        let _ = self.gl.make_current();
        // SAFETY: both are dropped exactly once, here, the MuJoCo context (which frees GL
        // objects) before the GL context it needs, and never touched again.
        unsafe {
            ManuallyDrop::drop(&mut self.context);
            ManuallyDrop::drop(&mut self.gl);
        }
    }
}

/// The geometry of camera `cam` at `width × height` in the current state of `data`.
pub fn camera_of<M: ModelType>(data: &MjData<M>, cam: usize, width: usize, height: usize) -> Result<Camera> {
    let m = data.model();
    let fovy = *m.cam_fovy().get(cam).with_context(|| format!("camera index {cam} out of range"))?;
    let pos = *data.cam_xpos().get(cam).with_context(|| format!("camera index {cam} out of range"))?;
    let rot = *data.cam_xmat().get(cam).with_context(|| format!("camera index {cam} out of range"))?;
    Ok(Camera::new(width, height, fovy, pos, rot))
}

/// The model's index of camera `name` (one of [`CAMERAS`]).
pub fn camera_id(model: &MjModel, name: &str) -> Result<usize> {
    camera_index(name)?;
    model.name_to_id(Obj::mjOBJ_CAMERA, name).with_context(|| format!("the scene has no camera {name:?}"))
}
