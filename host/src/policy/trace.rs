//! What `host run --trace` logs: one JSON line per System-2 call (with LTM-H's plan of it),
//! per early-replan request and per fault.

/// What `host run --trace` logs: a System-2 call with the plan LTM-H made of it, System 1's
/// request for an early forecast, or a fault (the step held).
#[derive(Debug, Clone, serde::Serialize)]
pub struct TraceEvent {
    /// Control step.
    pub step: usize,
    /// `forecast`, `replan` or `fault`.
    pub event: &'static str,
    /// End effector at this step (world, m).
    pub ee: [f32; 3],
    /// Steps since the forecast in use.
    pub j: usize,
    /// Why System 1 asked for a new forecast (`replan`), or why the step held (`fault`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub reason: Option<String>,
    /// LTM-H's plan of this forecast (`forecast` events of LTM-H).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<TracePlan>,
    /// `--model oracle`: the shadow expert's end effector at the end of the forecast's
    /// look-ahead (world, m), what the plan's subgoal should be.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub expert_to: Option<[f32; 3]>,
}

/// The parts of an LTM-H [`ltm_core::ltm_h::Plan`] (or an LTM-planar
/// [`ltm_core::ltm_planar::PlanarPlan`]) worth reading in a log.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TracePlan {
    /// Gripper, Object, Hold or Grasp (LTM-H); Planar.
    pub source: String,
    /// End-effector subgoal (world, m).
    pub subgoal: [f32; 3],
    /// +1 close, −1 open.
    pub grip: f32,
    /// Inliers of the gripper's fit, when the gripper was fitted.
    pub gripper_inliers: Option<usize>,
    /// The hand's forecast translation over the look-ahead (world, m), when it was fitted.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hand_move: Option<[f32; 3]>,
    /// Finger gap now and at the end of the forecast (m).
    pub finger_gap: Option<[f32; 2]>,
    /// The most-moving object: id, how far it moves (m), distance to the hand (m).
    pub object: Option<(i32, f32, f32)>,
    /// The graspable object reached for: id, how far the forecast moves it (m), distance to
    /// the hand (m).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub grasp: Option<(i32, f32, f32)>,
    /// The graspable object nearest the hand: id, distance to the hand (m), the forecast
    /// displacement of its centroid (world, m; its `up` part is the lift the grasp rule reads).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub held: Option<(i32, f32, [f32; 3])>,
    /// LTM-H's release rule opened the hand at this plan.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub release: bool,
    /// LTM-planar: the end effector's pixel, the gripper's and the ring's forecast motion (px)
    /// and the gripper's radius (px).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planar: Option<TracePlanar>,
}

/// What LTM-planar read from a forecast.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TracePlanar {
    pub ee_px: Option<[f32; 2]>,
    pub motion_px: [f32; 2],
    pub ring_px: [f32; 2],
    pub radius_px: f32,
    /// The scale change the subgoal was lifted with, when one was read.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub scale: Option<f32>,
    /// That fit's root mean squared residual (px).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fit_rms_px: Option<f32>,
    /// The subgoal each lift would give on the same forecast and observation (`--trace` only:
    /// compares them on the states the policy visits).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lifts: Option<TraceLifts>,
}

/// The subgoal (world, m) of each [`ltm_core::ltm_planar::Lift`] on one forecast.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TraceLifts {
    pub horizontal: [f32; 3],
    pub min_norm: [f32; 3],
    pub scale: [f32; 3],
}

impl TraceLifts {
    /// Plans `forecast` seen from `obs` with a fresh mapping per lift of `cfg`.
    pub(super) fn of(
        cfg: &ltm_core::ltm_planar::PlanarConfig,
        forecast: &[half::f16],
        obs: &ltm_core::control::Observation<'_>,
    ) -> Option<Self> {
        use ltm_core::control::ActionMapper;
        use ltm_core::ltm_planar::{Lift, LtmPlanar};
        let of = |lift| {
            let mut m = LtmPlanar::new(ltm_core::ltm_planar::PlanarConfig { lift, ..*cfg }).ok()?;
            m.plan(forecast, obs).ok()?;
            m.last_plan().map(|p| p.subgoal.to_array())
        };
        Some(TraceLifts { horizontal: of(Lift::Horizontal)?, min_norm: of(Lift::MinNorm)?, scale: of(Lift::Scale)? })
    }
}

impl TracePlan {
    pub(super) fn of(p: &ltm_core::ltm_h::Plan) -> Self {
        TracePlan {
            source: format!("{:?}", p.source),
            subgoal: p.subgoal.to_array(),
            grip: p.grip,
            gripper_inliers: p.gripper.map(|g| g.inliers),
            hand_move: p.gripper.map(|g| g.translation.to_array()),
            finger_gap: p.finger_gap.map(|g| [g.now, g.then]),
            object: p.object.map(|o| (o.id, o.moved_m, o.ee_distance_m)),
            grasp: p.grasp.map(|g| (g.id, g.moved_m, g.ee_distance_m)),
            held: p.held.map(|h| (h.id, h.ee_distance_m, h.displacement.to_array())),
            release: p.release,
            planar: None,
        }
    }

    pub(super) fn of_planar(p: &ltm_core::ltm_planar::PlanarPlan) -> Self {
        TracePlan {
            source: "Planar".into(),
            subgoal: p.subgoal.to_array(),
            grip: p.grip,
            gripper_inliers: None,
            hand_move: None,
            finger_gap: None,
            object: None,
            grasp: None,
            held: None,
            release: false,
            planar: Some(TracePlanar {
                ee_px: p.ee_px.map(|v| v.to_array()),
                motion_px: p.motion_px.to_array(),
                ring_px: p.ring_px.to_array(),
                radius_px: p.radius_px,
                scale: p.scale,
                fit_rms_px: p.fit_rms_px,
                lifts: None,
            }),
        }
    }
}
