//! A client of `host serve`, and the simulator policy that plays through it (`host eval
//! --remote`): every observation the in-process policy sees goes over the wire, in the
//! profile's size, so the server's episode is the in-process one.

use std::net::TcpStream;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use ltm_sim::render::{camera_id, camera_of};
use ltm_sim::{Env, Frame, Policy, PolicyStats};
use tungstenite::protocol::WebSocketConfig;
use tungstenite::{Message, WebSocket};

use super::msgpack::{self, Encoder, Value};
use super::wire::{self, Dtype};

/// A connection to a policy server.
#[derive(Debug)]
pub struct Client {
    ws: WebSocket<TcpStream>,
    metadata: Vec<u8>,
}

impl Client {
    /// Connects to `url` (`ws://host:port`) and reads the metadata frame.
    pub fn connect(url: &str) -> Result<Self> {
        let hostport = url.strip_prefix("ws://").with_context(|| format!("{url}: expected ws://HOST:PORT"))?;
        let hostport = hostport.trim_end_matches('/');
        let stream = TcpStream::connect(hostport).with_context(|| format!("cannot connect to {url}"))?;
        stream.set_nodelay(true)?;
        stream.set_read_timeout(Some(Duration::from_secs(300)))?;
        let cfg = WebSocketConfig::default().max_message_size(Some(256 << 20));
        let (mut ws, _) = tungstenite::client::client_with_config(url, stream, Some(cfg))
            .map_err(|e| anyhow::anyhow!("WebSocket handshake with {url}: {e}"))?;
        let metadata = match ws.read()? {
            Message::Binary(b) => b.to_vec(),
            Message::Text(t) => bail!("server refused the connection: {t}"),
            m => bail!("expected the metadata frame, got {m:?}"),
        };
        msgpack::decode(&metadata).context("metadata frame")?;
        Ok(Client { ws, metadata })
    }

    /// The metadata frame.
    pub fn metadata(&self) -> Result<Value<'_>> {
        Ok(msgpack::decode(&self.metadata)?)
    }

    /// Sends one message and returns the reply's bytes; an error frame becomes an error.
    pub fn call(&mut self, msg: Vec<u8>) -> Result<Vec<u8>> {
        self.ws.send(Message::binary(msg))?;
        loop {
            match self.ws.read()? {
                Message::Binary(b) => return Ok(b.to_vec()),
                Message::Text(t) => bail!("server: {t}"),
                Message::Close(f) => bail!("server closed the connection: {f:?}"),
                _ => continue,
            }
        }
    }

    /// Closes the connection and waits (up to 5 s) for the server's answer, by which time
    /// its session is free.
    pub fn close(mut self) {
        let _ = self.ws.get_ref().set_read_timeout(Some(Duration::from_secs(5)));
        if self.ws.close(None).is_ok() {
            while self.ws.read().is_ok() {}
        }
    }
}

/// One simulator episode played through a server.
#[derive(Debug)]
pub struct RemotePolicy {
    client: Option<Client>,
    camera: &'static str,
    seed: u64,
    /// The server's policy (`ltm-h`, `ltm-planar`, …): what it needs sent.
    policy: String,
    /// Whether the server needs `camera_K` / `world_from_camera` (it has no `--calib`).
    send_camera: bool,
    started: bool,
    stats: PolicyStats,
}

impl Drop for RemotePolicy {
    fn drop(&mut self) {
        if let Some(c) = self.client.take() {
            c.close();
        }
    }
}

impl RemotePolicy {
    /// Connects for one episode seen through `camera`.
    pub fn connect(url: &str, camera: &'static str, seed: u64) -> Result<Self> {
        let client = Client::connect(url)?;
        let meta = client.metadata()?;
        let policy = meta.get("policy").and_then(Value::as_text).unwrap_or("").to_owned();
        // a server with its own calibration does not list the camera keys as needed
        let send_camera = meta
            .get("observation_keys")
            .and_then(|k| k.get("episode"))
            .is_some_and(|keys| matches!(keys, Value::Array(ks) if ks.iter().any(|k| k.as_text() == Some("camera_K"))));
        Ok(RemotePolicy {
            client: Some(client),
            camera,
            seed,
            policy,
            send_camera,
            started: false,
            stats: PolicyStats::default(),
        })
    }
}

impl Policy for RemotePolicy {
    fn needs_frames(&self) -> bool {
        true
    }

    fn act(&mut self, env: &Env, frame: Option<&Frame>) -> Result<[f32; 4]> {
        let frame = frame.context("the LangToMo policies need camera frames")?;
        let first = !self.started;
        let mut e = Encoder::new();
        let ee = env.ee().map(|v| v as f32);
        let hand = self.policy == "ltm-h";
        let calibrated = (hand || self.policy == "ltm-planar") && self.send_camera;
        let per_episode = 2 + if calibrated { 2 } else { 0 } + if hand { 4 } else { 0 };
        let n = 2 + usize::from(hand) * 2 + if first { per_episode } else { 0 };
        e.map(n);
        e.str("image");
        wire::put_ndarray(&mut e, Dtype::U8, &[frame.height, frame.width, 3], &frame.rgb);
        e.str("ee_pos");
        wire::put_f32(&mut e, &[3], &ee);
        if hand {
            e.str("depth");
            wire::put_f32(&mut e, &[frame.height, frame.width], &frame.depth);
            e.str("segmentation");
            wire::put_i32(&mut e, &[frame.height, frame.width], &frame.seg);
        }
        if first {
            e.str("prompt").str(env.instruction());
            e.str("seed").int(i64::try_from(self.seed).context("seed")?);
            if calibrated {
                let cam = camera_of(env.data(), camera_id(env.model(), self.camera)?, frame.width, frame.height)?;
                let (k, t) = crate::calib::camera_keys(&ltm_sim::ltm_h::pinhole(&cam)?);
                e.str("camera_K");
                wire::put_f32(&mut e, &[3, 3], &k);
                e.str("world_from_camera");
                wire::put_f32(&mut e, &[4, 4], &t);
            }
            if hand {
                let ids = ltm_sim::ltm_h::scene_ids(env)?;
                e.str("gripper_ids");
                wire::put_i32(&mut e, &[ids.gripper.len()], &ids.gripper);
                e.str("static_ids");
                wire::put_i32(&mut e, &[ids.statics.len()], &ids.statics);
                e.str("finger_ids");
                wire::put_i32(&mut e, &[2], &ids.fingers);
                e.str("graspable_ids");
                wire::put_i32(&mut e, &[ids.graspable.len()], &ids.graspable);
            }
        }
        let client = self.client.as_mut().context("connection closed")?;
        let reply = client.call(e.buf)?;
        self.started = true;
        let v = msgpack::decode(&reply)?;
        let a = wire::fixed::<4>(&v, "actions")?.context("reply without `actions`")?;
        if let Some(t) = v.get("server_timing") {
            self.stats.system2_ms.extend(t.get("system2_ms").and_then(Value::as_f64));
            self.stats.system1_ms.extend(t.get("system1_ms").and_then(Value::as_f64));
        }
        if let Some(f) = wire::text(&v, "fault")? {
            self.stats.faults.push((env.steps(), f.to_owned()));
        }
        Ok(a)
    }

    fn stats(&self) -> Option<PolicyStats> {
        Some(self.stats.clone())
    }
}
