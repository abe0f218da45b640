//! `host serve`: the policy over the wire robot-learning clients already speak, openpi's
//! policy server protocol (WebSocket, binary msgpack-numpy frames, a metadata frame on
//! connect, one observation in and one reply out per call, errors as text frames).
//!
//! Rooms: [`msgpack`] decodes untrusted frames within fixed bounds; [`wire`] is numpy's
//! conventions on top; [`session`] is one connection's episodes on a pooled controller;
//! [`server`] the listener, limits and `/healthz`; [`client`] the Rust client `host eval
//! --remote` plays the simulator through. The keys: `host/SERVE.md`.

pub mod client;
pub mod msgpack;
pub mod server;
pub mod session;
pub mod wire;

use ltm_core::config::ACTION_DIM;

use crate::policy::{Factory, Variant};
use msgpack::Encoder;
use server::Limits;

/// What a client gets on connect: the policy, its models, the profile, what it must send and
/// what it gets back. `label` and `identity` are what `host eval` writes in its report.
pub fn metadata(factory: &Factory, label: &str, limits: &Limits, calibrated: bool) -> Vec<u8> {
    let side = factory.shape().width;
    let variant = factory.variant();
    let mut e = Encoder::new();
    e.map(12);
    e.str("server").str(concat!("langtomo host ", env!("CARGO_PKG_VERSION")));
    e.str("policy").str(factory.variant().name());
    e.str("label").str(label);
    e.str("identity").str(&factory.identity());
    let (unet, vit) = factory.models();
    let models: Vec<_> =
        [("system2", unet), ("system1", vit)].into_iter().filter_map(|(r, m)| m.map(|m| (r, m))).collect();
    e.str("models").array(models.len());
    for (role, m) in models {
        e.map(4).str("role").str(role).str("file").str(&m.file).str("sha256").str(&m.sha256).str("variant");
        e.str(&m.variant);
    }
    e.str("profile").int(side as i64);
    e.str("k").int(factory.args().k as i64);
    e.str("steps").int(factory.steps() as i64);
    e.str("image_transform").str(&format!(
        "centre crop to the largest square, then resize to {side}x{side} (rgb: area average; depth, \
         segmentation: nearest); camera_K is for the full image and is moved and scaled with it"
    ));
    let (mut episode, step): (Vec<&str>, Vec<&str>) = match variant {
        Variant::LtmH => (
            [&["prompt"][..], &session::LTM_H_EPISODE_KEYS].concat(),
            [&session::STEP_KEYS[..], &session::LTM_H_STEP_KEYS].concat(),
        ),
        Variant::LtmPlanar => {
            ([&["prompt"][..], &session::LTM_PLANAR_EPISODE_KEYS].concat(), session::STEP_KEYS.to_vec())
        }
        _ => (vec!["prompt"], session::STEP_KEYS.to_vec()),
    };
    // with the server's --calib, the camera keys become optional overrides
    let camera_keys = ["camera_K", "world_from_camera"];
    if calibrated {
        episode.retain(|k| !camera_keys.contains(k));
    }
    e.str("observation_keys").map(3);
    e.str("episode").array(episode.len());
    for k in &episode {
        e.str(k);
    }
    e.str("step").array(step.len());
    for k in &step {
        e.str(k);
    }
    let mut optional: Vec<&str> = match variant {
        Variant::LtmH => vec!["reset", "seed", "finger_ids", "graspable_ids", "return_motion"],
        Variant::LtmPlanar => vec!["reset", "seed", "table_point", "table_normal", "return_motion"],
        _ => vec!["reset", "seed", "return_motion"],
    };
    if calibrated {
        optional.extend(camera_keys);
    }
    e.str("optional").array(optional.len());
    for k in &optional {
        e.str(k);
    }
    let safety = ltm_sim::arm::safety();
    e.str("action_space").map(6);
    e.str("shape").array(2).int(1).int(ACTION_DIM as i64);
    e.str("names").array(4).str("dx").str("dy").str("dz").str("grip");
    e.str("low").f64(-1.0).str("high").f64(1.0);
    e.str("action_scale_m").f64(f64::from(safety.action_scale));
    e.str("workspace_m").array(3);
    for [lo, hi] in safety.workspace {
        e.array(2).f64(f64::from(lo)).f64(f64::from(hi));
    }
    e.str("limits").map(2);
    e.str("max_sessions").int(limits.max_sessions as i64);
    e.str("max_message_bytes").int(limits.max_message as i64);
    e.buf
}
