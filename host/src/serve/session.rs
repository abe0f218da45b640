//! One connection's episodes: a pooled controller of the shared [`Factory`], the episode's
//! sentence, camera and System 1, and the step from a wire observation to a reply.
//!
//! The step is the one `host eval` runs in process ([`crate::policy::LtmPolicy`]): the same
//! controller reset (seed · 1000, the sentence's embedding), the same LTM-H configuration
//! (camera, body ids, the arm's action scale) and `Controller::step` on the same
//! observation, so an episode played through the wire is the in-process episode, bit for bit.

use std::sync::Arc;
use std::time::Instant;

use half::f16;
use ltm_core::camera::Pinhole;
use ltm_core::config::{self, MOTION_RANGE};
use ltm_core::control::Observation;
use ltm_core::ltm_h::{LtmH, LtmHConfig};
use ltm_core::ltm_planar::{LtmPlanar, PlanarConfig};

use super::msgpack::{Encoder, Value};
use super::wire::{self, Dtype, NdArray, WireError};
use crate::calib::{self, Calibration};
use crate::geometry::Geometry;
use crate::policy::{Ctl, Factory, System1Choice, Variant};

/// Keys every observation needs.
pub const STEP_KEYS: [&str; 2] = ["image", "ee_pos"];

/// Keys LTM-H needs besides [`STEP_KEYS`]: per episode, then per step.
pub const LTM_H_EPISODE_KEYS: [&str; 4] = ["camera_K", "world_from_camera", "gripper_ids", "static_ids"];
/// Per-step keys of LTM-H.
pub const LTM_H_STEP_KEYS: [&str; 2] = ["depth", "segmentation"];
/// Keys LTM-planar needs at the start of an episode (the table plane, `table_point` and
/// `table_normal`, defaults to the simulator's: z = 0, normal +z).
pub const LTM_PLANAR_EPISODE_KEYS: [&str; 2] = ["camera_K", "world_from_camera"];

/// What an episode knows from its reset.
#[derive(Debug)]
struct Episode {
    prompt: String,
    number: u64,
    /// LTM-H's scene description, until the first frame gives the image size.
    scene: Option<Scene>,
    /// The source frame's geometry, fixed by the episode's first frame.
    geometry: Option<Geometry>,
    steps: u64,
}

/// Where an episode's camera comes from: the message's keys, or the server's `--calib`.
#[derive(Debug, Clone)]
enum SceneCamera {
    Keys { k: [f32; 9], world_from_camera: [f32; 16] },
    Calib(Arc<Calibration>),
}

/// A hand-crafted System 1's description of the scene, in the source frame's terms.
#[derive(Debug, Clone)]
struct Scene {
    camera: SceneCamera,
    /// LTM-H's body ids; LTM-planar has none.
    ids: Option<SceneIds>,
    /// LTM-planar's table plane (point, normal).
    table: ([f32; 3], [f32; 3]),
}

#[derive(Debug, Clone)]
struct SceneIds {
    gripper: Vec<i32>,
    statics: Vec<i32>,
    fingers: Option<[i32; 2]>,
    graspable: Vec<i32>,
}

/// One connection: its controller and the episode it is in.
#[derive(Debug)]
pub struct Session {
    factory: Arc<Factory>,
    calib: Option<Arc<Calibration>>,
    ctl: Option<Ctl>,
    episode: Option<Episode>,
    episodes: u64,
    rgb: Vec<u8>,
    depth: Vec<f32>,
    seg: Vec<i32>,
}

impl Drop for Session {
    fn drop(&mut self) {
        if let Some(c) = self.ctl.take() {
            self.factory.give_back(c);
        }
    }
}

/// A failed call: a named problem with the message (the session goes on), or an internal
/// error (the connection closes).
#[derive(Debug)]
pub enum CallError {
    /// The client's message was refused; the text names the key.
    Bad(WireError),
    /// The server could not serve the call.
    Internal(anyhow::Error),
}

impl From<WireError> for CallError {
    fn from(e: WireError) -> Self {
        CallError::Bad(e)
    }
}

fn bad(msg: String) -> CallError {
    CallError::Bad(WireError(msg))
}

impl Session {
    /// A session on a controller of `factory` (pooled or new); `calib` is the server's camera
    /// calibration, used when an episode's first message sends none.
    pub fn new(factory: Arc<Factory>, calib: Option<Arc<Calibration>>) -> anyhow::Result<Self> {
        let ctl = factory.take()?;
        let n = factory.shape().pixels();
        Ok(Session {
            factory,
            calib,
            ctl: Some(ctl),
            episode: None,
            episodes: 0,
            rgb: vec![0; n * 3],
            depth: vec![0.0; n],
            seg: vec![0; n],
        })
    }

    /// Serves one decoded message and returns the encoded reply.
    ///
    /// A message with `reset: true`, the first message, and a message whose `prompt` differs
    /// from the episode's start an episode; a message with an `image` is a control step.
    pub fn call(&mut self, msg: &Value<'_>) -> Result<Vec<u8>, CallError> {
        let t0 = Instant::now();
        if !matches!(msg, Value::Map(_)) {
            return Err(bad(format!("a message must be a map of observation keys, got {}", msg.kind())));
        }
        let reset = wire::flag(msg, "reset")?;
        let prompt = wire::text(msg, "prompt")?;
        let new_prompt = matches!((&self.episode, prompt), (Some(e), Some(p)) if e.prompt != p);
        if reset || self.episode.is_none() || new_prompt {
            self.start(msg, prompt)?;
        }
        let has_image = msg.get("image").is_some_and(|v| !matches!(v, Value::Nil));
        if !has_image {
            let ep = self.episode.as_ref().map_or(0, |e| e.number);
            let mut e = Encoder::new();
            e.map(2).str("reset").bool(true).str("episode").int(ep as i64);
            return Ok(e.buf);
        }
        self.step(msg, t0)
    }

    fn start(&mut self, msg: &Value<'_>, prompt: Option<&str>) -> Result<(), CallError> {
        self.episode = None;
        let prompt =
            prompt.ok_or_else(|| bad("missing key `prompt`: the instruction an episode starts with".into()))?;
        if prompt.trim().is_empty() {
            return Err(bad("`prompt` is empty".into()));
        }
        let seed = wire::uint(msg, "seed")?.unwrap_or(0);
        let variant = self.factory.variant();
        let scene = if variant.hand_crafted() { Some(scene(msg, variant, self.calib.as_ref())?) } else { None };
        let text = self.factory.text(prompt).map_err(CallError::Internal)?;
        let ctl = self.ctl.as_mut().ok_or_else(|| CallError::Internal(anyhow::anyhow!("session closed")))?;
        match &mut ctl.system1_mut().kind {
            System1Choice::Hand(h) => *h = None,
            System1Choice::Planar(p) => *p = None,
            System1Choice::Vit(_) => {}
        }
        ctl.reset(seed.wrapping_mul(1000), &text).map_err(|e| CallError::Internal(anyhow::anyhow!("{e}")))?;
        ctl.system2_mut().take_ms();
        self.episodes += 1;
        self.episode =
            Some(Episode { prompt: prompt.to_owned(), number: self.episodes, scene, geometry: None, steps: 0 });
        Ok(())
    }

    fn step(&mut self, msg: &Value<'_>, t0: Instant) -> Result<Vec<u8>, CallError> {
        let shape = self.factory.shape();
        let side = shape.width;
        let variant = self.factory.variant();
        let ep = self.episode.as_mut().ok_or_else(|| bad("no episode: send `prompt` first".into()))?;
        let image = NdArray::field(msg, "image")?.ok_or_else(|| bad("missing key `image`".into()))?;
        let (h, w) = match (image.dtype, image.shape.as_slice()) {
            (Dtype::U8, &[h, w, 3]) => (h, w),
            (d, s) => return Err(bad(format!("`image`: expected uint8 H×W×3, got {} {s:?}", d.numpy()))),
        };
        let g = match ep.geometry {
            Some(g) if g.src == (w, h) => g,
            Some(g) => {
                return Err(bad(format!(
                    "`image` is {w}×{h}, this episode's frames are {}×{} (reset to change size)",
                    g.src.0, g.src.1
                )));
            }
            None => Geometry::new(w, h, side).ok_or_else(|| bad(format!("`image` of {w}×{h} is empty")))?,
        };
        let ee = wire::fixed::<3>(msg, "ee_pos")?
            .ok_or_else(|| bad("missing key `ee_pos`: the end effector's position (m), for the safety clamp".into()))?;
        g.rgb(image.data, &mut self.rgb);
        let hand = variant == Variant::LtmH;
        if hand {
            let depth = NdArray::field(msg, "depth")?.ok_or_else(|| bad("missing key `depth` (LTM-H)".into()))?;
            if depth.shape != [h, w] || !matches!(depth.dtype, Dtype::F32 | Dtype::F16 | Dtype::F64) {
                return Err(bad(format!(
                    "`depth`: expected float H×W = {h}×{w} like `image`, got {} {:?}",
                    depth.dtype.numpy(),
                    depth.shape
                )));
            }
            let d = depth.to_f32();
            let nonfinite = d.iter().filter(|v| !v.is_finite()).count();
            if nonfinite > 0 {
                return Err(bad(format!(
                    "`depth`: {nonfinite} values are NaN or infinite (send 0 where depth is unknown)"
                )));
            }
            g.nearest(&d, &mut self.depth);
            let seg =
                NdArray::field(msg, "segmentation")?.ok_or_else(|| bad("missing key `segmentation` (LTM-H)".into()))?;
            let ids = match (seg.shape == [h, w], seg.to_i32()) {
                (true, Some(ids)) => ids,
                _ => {
                    return Err(bad(format!(
                        "`segmentation`: expected integer H×W = {h}×{w} like `image`, got {} {:?}",
                        seg.dtype.numpy(),
                        seg.shape
                    )));
                }
            };
            g.nearest(&ids, &mut self.seg);
        }
        let ctl = self.ctl.as_mut().ok_or_else(|| CallError::Internal(anyhow::anyhow!("session closed")))?;
        if ep.geometry.is_none() {
            let scale = ltm_sim::arm::ACTION_SCALE as f32;
            if let Some(sc) = &ep.scene {
                let camera = g.camera(&sc.pinhole(w, h)?);
                match &sc.ids {
                    Some(ids) => {
                        let mut cfg = LtmHConfig::new(camera);
                        for id in &ids.gripper {
                            cfg.gripper_ids.push(*id).map_err(|_| bad("`gripper_ids`: too many ids".into()))?;
                        }
                        for id in &ids.statics {
                            cfg.static_ids.push(*id).map_err(|_| bad("`static_ids`: too many ids".into()))?;
                        }
                        cfg.finger_ids = ids.fingers;
                        for id in &ids.graspable {
                            cfg.graspable_ids.push(*id).map_err(|_| bad("`graspable_ids`: too many ids".into()))?;
                        }
                        cfg.action_scale = scale;
                        let lh = LtmH::new(cfg).map_err(|e| bad(format!("LTM-H refuses the scene: {e}")))?;
                        ctl.system1_mut().kind = System1Choice::Hand(Some(lh));
                    }
                    None => {
                        let (point, normal) = sc.table;
                        let mut cfg = PlanarConfig::new(camera, point.into(), normal.into());
                        cfg.action_scale = scale;
                        let lp = LtmPlanar::new(cfg)
                            .map_err(|e| bad(format!("LTM-planar refuses the calibration or table plane: {e}")))?;
                        ctl.system1_mut().kind = System1Choice::Planar(Some(lp));
                    }
                }
            }
            ep.geometry = Some(g);
        }
        let obs = Observation {
            rgb: &self.rgb,
            depth: hand.then_some(self.depth.as_slice()),
            seg: hand.then_some(self.seg.as_slice()),
            ee,
        };
        let d = ctl.step(&obs, None);
        ep.steps += 1;
        let system2_ms = ctl.system2_mut().take_ms();
        let system1_ms = ctl.system1_mut().take_ms();
        let fault = d.fault.map(|f| format!("{f} {}", ctl.system2().last_error()).trim().to_owned());
        let motion = wire::flag(msg, "return_motion")?;
        let mut e = Encoder::new();
        e.map(if motion { 6 } else { 5 });
        e.str("actions");
        wire::put_f32(&mut e, &[1, config::ACTION_DIM], &d.action);
        e.str("forecast").bool(d.forecast.is_some());
        e.str("fault");
        match &fault {
            Some(f) => e.str(f),
            None => e.nil(),
        };
        e.str("episode").int(ep.number as i64);
        if motion {
            let scale = 2.0 * MOTION_RANGE * side as f32;
            let px: Vec<f32> = ctl.forecast().iter().map(|v: &f16| (v.to_f32() - 0.5) * scale).collect();
            e.str("motion");
            wire::put_f32(&mut e, &[2, shape.height, shape.width], &px);
        }
        e.str("server_timing").map(3);
        e.str("infer_ms").f64(t0.elapsed().as_secs_f64() * 1e3);
        e.str("system2_ms");
        opt_f64(&mut e, system2_ms);
        e.str("system1_ms");
        opt_f64(&mut e, system1_ms);
        Ok(e.buf)
    }
}

fn opt_f64(e: &mut Encoder, v: Option<f64>) {
    match v {
        Some(x) => e.f64(x),
        None => e.nil(),
    };
}

fn scene(msg: &Value<'_>, variant: Variant, calib: Option<&Arc<Calibration>>) -> Result<Scene, CallError> {
    let (name, keys): (&str, &[&str]) = match variant {
        Variant::LtmH => ("LTM-H", &LTM_H_EPISODE_KEYS),
        _ => ("LTM-planar", &LTM_PLANAR_EPISODE_KEYS),
    };
    let absent = |k: &str| msg.get(k).is_none_or(|v| matches!(v, Value::Nil));
    // the camera keys come as a pair; without them the server's --calib stands in
    let camera_keys = ["camera_K", "world_from_camera"];
    let use_calib = calib.is_some() && camera_keys.iter().all(|k| absent(k));
    let missing: Vec<&str> =
        keys.iter().copied().filter(|k| absent(k) && !(use_calib && camera_keys.contains(k))).collect();
    if !missing.is_empty() {
        let list = |ks: &[&str]| ks.iter().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", ");
        return Err(bad(format!(
            "{name} needs {} at the start of an episode{}; missing: {}",
            list(keys),
            if calib.is_some() {
                " (`camera_K` and `world_from_camera` together, or neither: the server's --calib)"
            } else {
                ""
            },
            list(&missing)
        )));
    }
    let camera = match calib {
        Some(c) if use_calib => SceneCamera::Calib(c.clone()),
        _ => SceneCamera::Keys {
            k: wire::fixed::<9>(msg, "camera_K")?.unwrap_or_default(),
            world_from_camera: wire::fixed::<16>(msg, "world_from_camera")?.unwrap_or([0.0; 16]),
        },
    };
    if variant != Variant::LtmH {
        let (p0, n0) = match calib {
            Some(c) => (c.table_point.map(|v| v as f32), c.table_normal.map(|v| v as f32)),
            None => (ltm_sim::ltm_h::TABLE_POINT, ltm_sim::ltm_h::TABLE_NORMAL),
        };
        let point = wire::fixed::<3>(msg, "table_point")?.unwrap_or(p0);
        let normal = wire::fixed::<3>(msg, "table_normal")?.unwrap_or(n0);
        return Ok(Scene { camera, ids: None, table: (point, normal) });
    }
    let gripper_ids = wire::ids(msg, "gripper_ids")?.unwrap_or_default();
    let static_ids = wire::ids(msg, "static_ids")?.unwrap_or_default();
    let finger_ids = match wire::ids(msg, "finger_ids")? {
        None => None,
        Some(v) => match v[..] {
            [l, r] => Some([l, r]),
            _ => return Err(bad(format!("`finger_ids`: expected the two finger bodies' ids, got {}", v.len()))),
        },
    };
    if gripper_ids.is_empty() {
        return Err(bad("`gripper_ids` is empty: LTM-H fits the gripper's motion from its pixels".into()));
    }
    let graspable = wire::ids(msg, "graspable_ids")?.unwrap_or_default();
    let ids = SceneIds { gripper: gripper_ids, statics: static_ids, fingers: finger_ids, graspable };
    Ok(Scene { camera, ids: Some(ids), table: ([0.0; 3], [0.0, 0.0, 1.0]) })
}

impl Scene {
    /// The camera of the source frame (`w × h`): `K` and the world-from-camera pose in OpenCV
    /// axes (x right, y down, z forward), row-major; or the server's calibration, scaled to
    /// the frame.
    fn pinhole(&self, w: usize, h: usize) -> Result<Pinhole, CallError> {
        match &self.camera {
            SceneCamera::Keys { k, world_from_camera } => calib::pinhole_from(k, world_from_camera, w, h).map_err(bad),
            SceneCamera::Calib(c) => c.pinhole_for(w, h).map_err(|e| bad(format!("the server's --calib: {e}"))),
        }
    }
}
