//! `host serve`: an episode played through the server is the in-process episode, bit for bit;
//! bad input gets an error frame that names the problem and the server goes on serving.

use std::io::{Read, Write};
use std::net::TcpStream;
use std::time::{Duration, Instant};

use ltm_host::cli::serve::{Args, bind};
use ltm_host::policy::{Factory, LtmArgs, ModelArgs, PolicyName, PrevMotionSource};
use ltm_host::serve::client::{Client, RemotePolicy};
use ltm_host::serve::msgpack::{self, Encoder, Value};
use ltm_host::serve::server::Stopper;
use ltm_host::serve::wire::{self, Dtype};
use ltm_sim::{Env, Policy, Renderer, Task};

fn ltm(model: &str) -> LtmArgs {
    LtmArgs { model: ModelArgs::new(model), prev_flow: PrevMotionSource::Core, k: 10, model_threads: 1 }
}

struct Running {
    url: String,
    addr: std::net::SocketAddr,
    stop: Stopper,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Drop for Running {
    fn drop(&mut self) {
        self.stop.stop();
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn serve(policy: PolicyName, model: &str, max_sessions: usize, max_message_mb: usize) -> Running {
    serve_with(policy, model, max_sessions, max_message_mb, None)
}

fn serve_with(
    policy: PolicyName,
    model: &str,
    max_sessions: usize,
    max_message_mb: usize,
    calib: Option<std::path::PathBuf>,
) -> Running {
    let a = Args {
        listen: "127.0.0.1:0".into(),
        policy,
        ltm: ltm(model),
        size: 64,
        max_sessions,
        max_message_mb,
        idle_timeout: 5,
        calib,
    };
    let server = bind(&a).unwrap();
    let addr = server.local_addr().unwrap();
    let stop = server.stopper().unwrap();
    let thread = std::thread::spawn(move || server.run().unwrap());
    Running { url: format!("ws://{addr}"), addr, stop, thread: Some(thread) }
}

/// The first `n` actions (and faults) of an episode, in process or through `url`.
fn actions(
    policy: PolicyName,
    url: Option<&str>,
    task: Task,
    seed: u64,
    n: usize,
) -> (Vec<[f32; 4]>, Vec<(usize, String)>, usize) {
    let mut env = Env::new(task, seed).unwrap();
    let mut r = Renderer::new(env.model(), 64, 64).unwrap();
    let cam = ltm_sim::render::camera_id(env.model(), "corner_right").unwrap();
    let factory;
    let mut p: Box<dyn Policy> = match url {
        Some(u) => Box::new(RemotePolicy::connect(u, "corner_right", seed).unwrap()),
        None => {
            factory = Factory::new(policy.variant().unwrap(), &ltm("motion"), 64).unwrap();
            Box::new(factory.policy(task, "corner_right", seed).unwrap())
        }
    };
    let mut out = vec![];
    for _ in 0..n {
        let f = r.render(env.data_mut(), cam).unwrap();
        let act = p.act(&env, Some(&f)).unwrap();
        env.step(act);
        out.push(act);
    }
    let s = p.stats().unwrap();
    (out, s.faults, s.system2_ms.len())
}

#[test]
fn an_episode_through_the_server_is_the_in_process_episode() {
    for (policy, task, seed, n) in [
        (PolicyName::LtmH, Task::DrawerClose, 1, 60),
        // the blocks are graspable: the first forecast's close is not obeyed in either
        (PolicyName::LtmH, Task::PickRed, 2, 30),
        (PolicyName::LtmS, Task::PickRed, 2, 25),
        (PolicyName::LtmPlanar, Task::Push, 3, 40),
    ] {
        let srv = serve(policy, "motion", 2, 16);
        let (local, lf, calls) = actions(policy, None, task, seed, n);
        let (remote, rf, rcalls) = actions(policy, Some(&srv.url), task, seed, n);
        assert!(calls >= n / 10, "{policy}: System 2 ran {calls} times in {n} steps");
        assert_eq!(calls, rcalls, "{policy}");
        let bits = |v: &[[f32; 4]]| v.iter().flat_map(|a| a.map(f32::to_bits)).collect::<Vec<_>>();
        assert_eq!(bits(&local), bits(&remote), "{policy}: the actions differ");
        assert_eq!(lf, rf, "{policy}: the faults differ");
        assert!(local.iter().any(|a| a[..3].iter().any(|v| v.abs() > 1e-3)), "{policy}: the arm never moved");
    }
}

#[test]
fn a_calibrated_server_needs_no_camera_keys() {
    // the simulator camera's exact calibration, made at twice the frame size: the server
    // scales it to the client's frames, and the episode is the in-process one
    let env = Env::new(Task::Push, 0).unwrap();
    let cam = ltm_sim::render::camera_of(
        env.data(),
        ltm_sim::render::camera_id(env.model(), "corner_right").unwrap(),
        128,
        128,
    )
    .unwrap();
    let calib = ltm_host::calib::Calibration::from_pinhole(
        &ltm_sim::ltm_h::pinhole(&cam).unwrap(),
        ltm_sim::ltm_h::TABLE_POINT,
        ltm_sim::ltm_h::TABLE_NORMAL,
        "test",
    );
    let path = std::env::temp_dir().join(format!("ltm-serve-calib-{}.json", std::process::id()));
    calib.save(&path).unwrap();
    let srv = serve_with(PolicyName::LtmPlanar, "motion", 2, 16, Some(path.clone()));
    let mut c = Client::connect(&srv.url).unwrap();
    let meta = c.metadata().unwrap();
    let episode = format!("{:?}", meta.get("observation_keys").unwrap().get("episode").unwrap());
    assert!(!episode.contains("camera_K"), "{episode}");
    // a half-given camera is refused by name
    let mut msg = Encoder::new();
    msg.map(2).str("prompt").str("push the block").str("camera_K");
    wire::put_f32(&mut msg, &[3, 3], &[1.0; 9]);
    let err = err_of(&mut c, msg.buf);
    assert!(err.contains("`world_from_camera`") && err.contains("together"), "{err}");
    drop(c);
    let (local, lf, _) = actions(PolicyName::LtmPlanar, None, Task::Push, 3, 40);
    let (remote, rf, _) = actions(PolicyName::LtmPlanar, Some(&srv.url), Task::Push, 3, 40);
    let bits = |v: &[[f32; 4]]| v.iter().flat_map(|a| a.map(f32::to_bits)).collect::<Vec<_>>();
    assert_eq!(bits(&local), bits(&remote), "the calibrated server's actions differ");
    assert_eq!(lf, rf);
    // --calib is refused where no camera is needed
    let a = Args {
        listen: "127.0.0.1:0".into(),
        policy: PolicyName::LtmS,
        ltm: ltm("motion"),
        size: 64,
        max_sessions: 1,
        max_message_mb: 1,
        idle_timeout: 5,
        calib: Some(path.clone()),
    };
    assert!(bind(&a).err().unwrap().to_string().contains("--calib is for"));
    std::fs::remove_file(&path).ok();
}

/// A step message for LTM-H without the episode keys.
fn step_msg(e: &mut Encoder, extra: usize) {
    e.map(2 + extra);
    e.str("image");
    wire::put_ndarray(e, Dtype::U8, &[64, 64, 3], &[90u8; 64 * 64 * 3]);
    e.str("ee_pos");
    wire::put_f32(e, &[3], &[0.0, 0.4, 0.2]);
}

fn err_of(c: &mut Client, msg: Vec<u8>) -> String {
    format!("{:#}", c.call(msg).unwrap_err())
}

#[test]
fn bad_input_gets_a_named_error_and_the_session_goes_on() {
    let srv = serve(PolicyName::LtmS, "motion", 4, 1);
    let mut c = Client::connect(&srv.url).unwrap();
    let meta = c.metadata().unwrap();
    assert_eq!(meta.get("policy").and_then(Value::as_text), Some("ltm-s"));
    let Some(Value::Array(models)) = meta.get("models") else { panic!("no models in {meta:?}") };
    assert!(models.iter().all(|m| m.get("sha256").and_then(Value::as_text).is_some_and(|s| s.len() == 64)));
    // not msgpack
    assert!(err_of(&mut c, vec![0xc1, 1, 2]).contains("starts no value"));
    // not a map
    let mut e = Encoder::new();
    e.array(0);
    assert!(err_of(&mut c, e.buf).contains("must be a map"));
    // no prompt at an episode's start
    let mut e = Encoder::new();
    step_msg(&mut e, 0);
    assert!(err_of(&mut c, e.buf).contains("missing key `prompt`"));
    // image of the wrong dtype
    let mut e = Encoder::new();
    e.map(3).str("prompt").str("push the block");
    e.str("image");
    wire::put_f32(&mut e, &[64, 64, 3], &vec![0.5; 64 * 64 * 3]);
    e.str("ee_pos");
    wire::put_f32(&mut e, &[3], &[0.0, 0.4, 0.2]);
    let m = err_of(&mut c, e.buf);
    assert!(m.contains("`image`: expected uint8 H×W×3, got <f4"), "{m}");
    // no ee_pos
    let mut e = Encoder::new();
    e.map(2).str("prompt").str("push the block").str("image");
    wire::put_ndarray(&mut e, Dtype::U8, &[48, 80, 3], &[7u8; 48 * 80 * 3]);
    assert!(err_of(&mut c, e.buf).contains("missing key `ee_pos`"));
    // NaN in ee_pos
    let mut e = Encoder::new();
    e.map(2).str("image");
    wire::put_ndarray(&mut e, Dtype::U8, &[48, 80, 3], &[7u8; 48 * 80 * 3]);
    e.str("ee_pos");
    wire::put_f32(&mut e, &[3], &[0.0, f32::NAN, 0.2]);
    assert!(err_of(&mut c, e.buf).contains("`ee_pos`: element 1 is not finite"));
    // the session still serves a good call, at any image size
    let mut e = Encoder::new();
    e.map(4).str("prompt").str("push the block").str("return_motion").bool(true).str("image");
    wire::put_ndarray(&mut e, Dtype::U8, &[48, 80, 3], &[7u8; 48 * 80 * 3]);
    e.str("ee_pos");
    wire::put_f32(&mut e, &[3], &[0.0, 0.4, 0.2]);
    let r = c.call(e.buf).unwrap();
    let v = msgpack::decode(&r).unwrap();
    let a = wire::fixed::<4>(&v, "actions").unwrap().unwrap();
    assert!(a.iter().all(|x| x.abs() <= 1.0));
    assert_eq!(v.get("forecast"), Some(&Value::Bool(true)));
    assert_eq!(v.get("fault"), Some(&Value::Nil));
    let motion = wire::NdArray::field(&v, "motion").unwrap().unwrap();
    assert_eq!(motion.shape, [2, 64, 64]);
    // a frame far over the 1 MiB limit: refused by size, connection closed; the client is
    // still sending when the server refuses, and reads why rather than a reset
    let mut e = Encoder::new();
    e.map(1).str("image").bin(&vec![0u8; 16 << 20]);
    let m = err_of(&mut c, e.buf);
    assert!(m.contains("message refused") && m.contains("Message too long"), "{m}");
    // the server goes on
    let mut c2 = Client::connect(&srv.url).unwrap();
    let mut e = Encoder::new();
    e.map(1).str("reset").bool(true);
    assert!(err_of(&mut c2, e.buf).contains("missing key `prompt`"));
}

#[test]
fn ltm_h_names_the_scene_keys_it_lacks_and_refuses_nan_depth() {
    let srv = serve(PolicyName::LtmH, "motion", 2, 16);
    let mut c = Client::connect(&srv.url).unwrap();
    let mut e = Encoder::new();
    step_msg(&mut e, 2);
    e.str("prompt").str("close the drawer").str("gripper_ids").array(1).int(3);
    let m = err_of(&mut c, e.buf);
    assert!(m.contains("missing: `camera_K`, `world_from_camera`, `static_ids`"), "{m}");
    // a whole scene, then NaN depth
    let mut e = Encoder::new();
    step_msg(&mut e, 8);
    e.str("prompt").str("close the drawer");
    e.str("camera_K");
    wire::put_f32(&mut e, &[3, 3], &[60.0, 0.0, 32.0, 0.0, 60.0, 32.0, 0.0, 0.0, 1.0]);
    e.str("world_from_camera");
    let t = [1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, -1.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    wire::put_f32(&mut e, &[4, 4], &t);
    e.str("gripper_ids").array(1).int(3).str("static_ids").array(1).int(0);
    e.str("segmentation");
    wire::put_i32(&mut e, &[64, 64], &[0; 64 * 64]);
    e.str("depth");
    let mut d = vec![1.0f32; 64 * 64];
    d[5] = f32::NAN;
    wire::put_f32(&mut e, &[64, 64], &d);
    e.str("seed").int(3);
    let m = err_of(&mut c, e.buf);
    assert!(m.contains("`depth`: 1 values are NaN or infinite"), "{m}");
}

#[test]
fn busy_vanished_and_plain_http_clients() {
    let srv = serve(PolicyName::LtmS, "motion", 1, 16);
    // /healthz
    let mut s = TcpStream::connect(srv.addr).unwrap();
    s.write_all(b"GET /healthz HTTP/1.1\r\nHost: x\r\n\r\n").unwrap();
    let mut body = String::new();
    s.read_to_string(&mut body).unwrap();
    assert!(body.starts_with("HTTP/1.1 200 OK") && body.ends_with("OK\n"), "{body}");
    // one session in use: the next client is told so
    let first = Client::connect(&srv.url).unwrap();
    let e = format!("{:#}", Client::connect(&srv.url).unwrap_err());
    assert!(e.contains("server busy: all 1 sessions in use"), "{e}");
    // the first vanishes mid-frame: its session is freed
    drop(first);
    let mut raw = TcpStream::connect(srv.addr).unwrap();
    raw.write_all(b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n").unwrap();
    drop(raw);
    let t0 = Instant::now();
    while srv.stop.sessions() > 0 && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(srv.stop.sessions(), 0);
    Client::connect(&srv.url).unwrap();
}

/// A small deterministic generator (xorshift) for the fuzz test.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
}

#[test]
fn random_and_mutated_frames_never_take_the_server_down() {
    let srv = serve(PolicyName::LtmS, "motion", 2, 1);
    let mut good = Encoder::new();
    good.map(3).str("prompt").str("open the drawer").str("image");
    wire::put_ndarray(&mut good, Dtype::U8, &[64, 64, 3], &[30u8; 64 * 64 * 3]);
    good.str("ee_pos");
    wire::put_f32(&mut good, &[3], &[0.0, 0.4, 0.2]);
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    // the decoder alone, on many inputs
    for i in 0..20_000 {
        let mut b = if i % 2 == 0 {
            (0..rng.next() % 64).map(|_| rng.next() as u8).collect::<Vec<_>>()
        } else {
            good.buf[..(rng.next() as usize % good.buf.len())].to_vec()
        };
        if !b.is_empty() {
            let at = rng.next() as usize % b.len();
            b[at] = rng.next() as u8;
        }
        let _ = msgpack::decode(&b);
    }
    // the server, on fewer
    let mut c = Client::connect(&srv.url).unwrap();
    let (mut replies, mut errors) = (0, 0);
    for _ in 0..200 {
        let mut b = good.buf.clone();
        for _ in 0..1 + rng.next() % 4 {
            let at = rng.next() as usize % 64; // the keys and headers, not the pixels
            b[at] = rng.next() as u8;
        }
        match c.call(b) {
            Ok(_) => replies += 1,
            Err(e) if format!("{e:#}").starts_with("server: ") => errors += 1,
            Err(e) => panic!("the connection broke: {e:#}"),
        }
    }
    assert_eq!(replies + errors, 200);
    assert!(c.call(good.buf.clone()).is_ok());
}

/// The Python client (`clients/python`) against a live server: run where `LTM_CLIENT_PYTHON`
/// names a Python with the client's requirements (`.ci/run` makes one); elsewhere it says it
/// was skipped.
#[test]
fn the_python_client_drives_the_server() {
    let Ok(python) = std::env::var("LTM_CLIENT_PYTHON") else {
        eprintln!("skipped: LTM_CLIENT_PYTHON is not set (a Python with clients/python/requirements.txt)");
        return;
    };
    let srv = serve(PolicyName::LtmS, "motion", 2, 16);
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../clients/python/check_client.py");
    let out = std::process::Command::new(python).arg(script).arg(&srv.url).output().unwrap();
    let text = format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success() && text.contains("python client: ok"), "{text}");
}
