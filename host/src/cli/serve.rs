//! `host serve`: the policy as an openpi-compatible WebSocket server (`host/SERVE.md`).

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use anyhow::{Result, bail};

use crate::calib::Calibration;
use crate::policy::{Factory, LtmArgs, PolicyName, PrevMotionSource};
use crate::serve::{self, server::Limits, server::Server};

/// Arguments of `host serve`.
#[derive(clap::Args, Debug)]
pub struct Args {
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1:8000")]
    pub listen: String,
    /// Policy (`expert` needs the simulator's state, so it cannot be served).
    #[arg(long, value_enum, default_value_t = PolicyName::LtmH)]
    pub policy: PolicyName,
    #[command(flatten)]
    pub ltm: LtmArgs,
    /// Model profile: the image side the networks take (64 or 128).
    #[arg(long, default_value_t = 64)]
    pub size: usize,
    /// Most sessions (connections) at once; one more gets an error frame.
    #[arg(long, default_value_t = 8)]
    pub max_sessions: usize,
    /// Largest message accepted (MiB).
    #[arg(long, default_value_t = 16)]
    pub max_message_mb: usize,
    /// Seconds a connection may stay silent before it is closed and its session freed.
    #[arg(long, default_value_t = 120)]
    pub idle_timeout: u64,
    /// Camera calibration (`host calibrate` writes it) for clients that send no `camera_K` /
    /// `world_from_camera` (LTM-planar also takes its table plane); ltm-h and ltm-planar.
    #[arg(long)]
    pub calib: Option<PathBuf>,
}

/// The server `host serve` would run, bound but not yet serving (tests bind port 0).
pub fn bind(a: &Args) -> Result<Server> {
    let Some(variant) = a.policy.variant() else {
        bail!(
            "--policy expert acts on the simulator's state, which a client does not send; serve ltm-h, ltm-s or sys1-only"
        );
    };
    if a.ltm.prev_flow == PrevMotionSource::Gt {
        bail!("--prev-flow gt needs the simulator; a server estimates it (core) or uses zero");
    }
    let factory = Arc::new(Factory::new(variant, &a.ltm, a.size)?);
    if factory.is_oracle() {
        bail!("--model {} needs the simulator's expert; serve a trained model (motion, student, …)", a.ltm.model.model);
    }
    let calib = match &a.calib {
        Some(p) if variant.hand_crafted() => Some(Arc::new(Calibration::load(p)?)),
        Some(_) => bail!("--calib is for the hand-crafted System 1s (ltm-h, ltm-planar); {} needs no camera", a.policy),
        None => None,
    };
    let limits = Limits {
        max_sessions: a.max_sessions,
        max_message: a.max_message_mb.saturating_mul(1 << 20),
        idle: Duration::from_secs(a.idle_timeout.max(1)),
    };
    let label = super::eval::label(a.policy, &a.ltm, &factory);
    // load the networks now, so the first client does not wait for it
    factory.give_back(factory.take()?);
    let metadata = serve::metadata(&factory, &label, &limits, calib.is_some());
    println!("{}", factory.describe());
    Server::bind(&a.listen, factory, calib, metadata, limits)
}

/// Runs `host serve`.
pub fn run(a: Args) -> Result<()> {
    let server = bind(&a)?;
    println!(
        "serving {} on ws://{} (GET /healthz; at most {} sessions)",
        a.policy,
        server.local_addr()?,
        a.max_sessions
    );
    server.run()
}
