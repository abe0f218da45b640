//! End-to-end checks of the simulator: determinism, camera geometry against rendered depth,
//! ground-truth motion against the rendered frames, the dataset round trip, name errors and
//! the experts.

use std::path::PathBuf;

use ltm_core::motion;
use ltm_sim::dataset::{self, RecordConfig};
use ltm_sim::episode::{View, play};
use ltm_sim::gtflow::{pixel_motion, warp_back};
use ltm_sim::relabel::Relabel;
use ltm_sim::render::{camera_id, camera_index, parse_cameras};
use ltm_sim::{ALL_TASKS, CAMERAS, Env, Expert, Renderer, Status, Task};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ltm-sim-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn same_seed_same_episode_other_seed_other_episode() {
    let run = |seed| {
        let env = Env::new(Task::PickPlaceBowl, seed).unwrap();
        let mut r = Renderer::new(env.model(), 64, 64).unwrap();
        let view = View { renderer: &mut r, camera: "corner_left", record_every: Some(10) };
        play(Task::PickPlaceBowl, seed, &mut Expert::new(Task::PickPlaceBowl), Some(view)).unwrap()
    };
    let (a, b, c) = (run(3), run(3), run(4));
    assert_eq!(a.final_state_hash, b.final_state_hash);
    assert_eq!(a.actions, b.actions);
    assert_eq!(a.frames, b.frames, "rendering is deterministic too");
    assert_eq!(a.instruction, b.instruction);
    assert_ne!(a.final_state_hash, c.final_state_hash);
    assert_eq!(a.status, Status::Success);
}

#[test]
fn rendered_depth_and_camera_matrices_agree_with_the_scene() {
    let mut env = Env::new(Task::PickRed, 0).unwrap();
    for size in [64, 128] {
        let mut r = Renderer::new(env.model(), size, size).unwrap();
        for name in CAMERAS {
            let cam_id = camera_id(env.model(), name).unwrap();
            let f = r.render(env.data_mut(), cam_id).unwrap();
            let cam = r.camera(env.data(), cam_id).unwrap();
            assert_eq!((f.rgb.len(), f.depth.len(), f.seg.len()), (3 * size * size, size * size, size * size));
            let table = env.model().name_to_id(mujoco_rs::prelude::MjtObjBase::mjOBJ_BODY, "table").unwrap() as i32;
            // every table pixel back-projects onto the table top (z = 0)
            let mut n = 0;
            for row in 0..size {
                for col in 0..size {
                    let i = row * size + col;
                    if f.seg[i] == table {
                        let p = cam.unproject(col as f64 + 0.5, row as f64 + 0.5, f64::from(f.depth[i]));
                        assert!(p[2].abs() < 3e-3, "{name}@{size}: table pixel ({col},{row}) at z = {}", p[2]);
                        n += 1;
                    }
                }
            }
            assert!(n > size * size / 10, "{name}: the table fills part of the view ({n} px)");
            // the red block's centre projects onto a pixel showing the red block
            let block = env.model().name_to_id(mujoco_rs::prelude::MjtObjBase::mjOBJ_BODY, "red_block").unwrap();
            let (u, v, _) = cam.project(env.body_pos("red_block").unwrap());
            let i = v as usize * size + u as usize;
            assert_eq!(f.seg[i], block as i32, "{name}@{size}");
            let px = &f.rgb[3 * i..3 * i + 3];
            assert!(px[0] > px[1] && px[0] > px[2], "{name}@{size}: the block is red, got {px:?}");
        }
    }
}

#[test]
fn ground_truth_motion_warps_the_next_frame_back() {
    let task = Task::PickPlaceBowl;
    let env = Env::new(task, 1).unwrap();
    let mut r = Renderer::new(env.model(), 64, 64).unwrap();
    let rec = play(
        task,
        1,
        &mut Expert::new(task),
        Some(View { renderer: &mut r, camera: "corner_right", record_every: Some(5) }),
    )
    .unwrap();
    let cam = rec.camera.unwrap();
    let (mut checked, mut err_flow, mut err_still, mut seg_agree) = (0usize, 0f64, 0f64, 0usize);
    for i in 0..rec.frames.len().saturating_sub(2) {
        let j = i + 2; // k = 10 control steps
        let (fi, fj) = (&rec.frames[i], &rec.frames[j]);
        let m = pixel_motion(&cam, fi, &rec.poses[i], &cam, fj, &rec.poses[j]).unwrap();
        let back = warp_back(&fj.rgb, &m);
        for p in 0..64 * 64 {
            let moving = m.dx[p].hypot(m.dy[p]) > 1.0;
            // skip pixels next to an object boundary, where bilinear sampling mixes surfaces
            let (c, rw) = (p % 64, p / 64);
            let interior = c > 0
                && c < 63
                && rw > 0
                && rw < 63
                && [p - 1, p + 1, p - 64, p + 64].iter().all(|&q| fi.seg[q] == fi.seg[p]);
            if m.visible[p] == 1 && moving && interior {
                checked += 1;
                let e = |a: &[u8]| {
                    (0..3).map(|c| (f64::from(a[3 * p + c]) - f64::from(fi.rgb[3 * p + c])).abs()).sum::<f64>() / 3.0
                };
                err_flow += e(&back);
                err_still += e(&fj.rgb);
                let (x, y) = ((c as f32 + 0.5 + m.dx[p]) as usize, (rw as f32 + 0.5 + m.dy[p]) as usize);
                seg_agree += usize::from(fj.seg[y.min(63) * 64 + x.min(63)] == fi.seg[p]);
            }
        }
        // the encoding is the core's
        let enc = m.encoded();
        assert_eq!(enc.len(), 2 * 64 * 64);
        assert!((motion::decode(enc[100], 64) - m.dx[100]).abs() < 1e-3 || m.dx[100].abs() >= 16.0);
    }
    assert!(checked > 500, "the arm moves in view ({checked} moving visible pixels)");
    let (err_flow, err_still) = (err_flow / checked as f64, err_still / checked as f64);
    let agree = seg_agree as f64 / checked as f64;
    eprintln!(
        "warp check: {checked} px, mean |Δ| {err_flow:.2} (no motion: {err_still:.2}), segmentation agrees {agree:.3}"
    );
    assert!(
        err_flow < 10.0,
        "warping by the ground truth reproduces frame i within 10/255 on average, got {err_flow:.2}"
    );
    assert!(err_flow < 0.25 * err_still, "and does much better than assuming no motion ({err_still:.2})");
    assert!(agree > 0.97, "the warped pixel lands on the same body: {agree:.3}");
}

/// One button-top episode (seed 2, top camera, 64 px, stride 5, k 10) recorded into `root`.
fn button_top_seed2(root: &std::path::Path, keep_failures: bool) -> RecordConfig {
    RecordConfig {
        root: root.to_path_buf(),
        tasks: vec![Task::ButtonTop],
        cameras: vec!["top"],
        seeds: vec![2],
        size: 64,
        frame_stride: 5,
        k_steps: 10,
        keep_failures,
    }
}

#[test]
fn a_second_recorder_on_the_same_root_is_refused() {
    let root = scratch("dataset_locked");
    std::fs::create_dir_all(&root).unwrap();
    // what a running `host sim record` holds for its whole run
    let held = std::fs::File::create(root.join(".record.lock")).unwrap();
    held.try_lock().unwrap();
    let e = format!("{:#}", dataset::record(&button_top_seed2(&root, true), |_| {}).unwrap_err());
    assert!(e.contains("another recording is writing this dataset root"), "{e}");
    assert!(!root.join("button-top").exists(), "nothing was written");
    drop(held);
    let index = dataset::record(&button_top_seed2(&root, true), |_| {}).unwrap();
    assert_eq!(index.episodes.len(), 1, "once the other recorder is gone the root records");
}

#[test]
fn dataset_roundtrip_and_resume() {
    let root = scratch("dataset");
    let cfg = button_top_seed2(&root, true);
    let mut outcomes = vec![];
    let index = dataset::record(&cfg, |p| outcomes.push(p.outcome.clone())).unwrap();
    assert_eq!(index.episodes.len(), 1);
    assert!(outcomes[0].starts_with("written"), "{outcomes:?}");
    let dir = root.join(&index.episodes[0].path);
    let got = dataset::read_episode(&dir).unwrap();

    // replay the same episode and compare with what was written
    let env = Env::new(Task::ButtonTop, 2).unwrap();
    let mut r = Renderer::new(env.model(), 64, 64).unwrap();
    let rec = play(
        Task::ButtonTop,
        2,
        &mut Expert::new(Task::ButtonTop),
        Some(View { renderer: &mut r, camera: "top", record_every: Some(5) }),
    )
    .unwrap();
    let t = rec.frames.len();
    assert_eq!(got.meta.num_frames, t);
    assert_eq!(got.meta.instruction, rec.instruction);
    assert_eq!(got.meta.frame_steps, rec.frame_steps);
    assert_eq!(got.meta.k_frames, 2);
    assert!(got.meta.success);
    assert_eq!(got.rgb.shape, vec![t, 64, 64, 3]);
    assert_eq!(got.rgb.data, rec.frames.iter().flat_map(|f| f.rgb.clone()).collect::<Vec<_>>());
    assert_eq!(got.depth.data, rec.frames.iter().flat_map(|f| f.depth.clone()).collect::<Vec<_>>());
    assert_eq!(got.seg.data, rec.frames.iter().flat_map(|f| f.seg.clone()).collect::<Vec<_>>());
    assert_eq!(got.actions.shape, vec![rec.steps, 4]);
    assert_eq!(got.actions.data, rec.actions.iter().flatten().copied().collect::<Vec<_>>());
    assert_eq!(got.flow.shape, vec![t, 2, 64, 64]);
    let (next, prev) = dataset::motions(&rec, 2).unwrap();
    assert_eq!(got.flow.data, next.iter().flat_map(|m| m.encoded()).collect::<Vec<_>>());
    assert_eq!(got.flow_prev.data, prev.iter().flat_map(|m| m.encoded()).collect::<Vec<_>>());
    assert!(got.flow_prev.data[..2 * 64 * 64].iter().all(|v| *v == 0.5), "y(0, -k) clamps to zero motion");
    assert_eq!(got.body_pose.shape, vec![t, rec.body_names.len(), 7]);
    assert_eq!(got.meta.body_names, rec.body_names);
    assert_eq!(got.meta.camera_params.fx, rec.camera.unwrap().fx);

    // a second run finds the episode complete and leaves no temporary files
    let mut again = vec![];
    dataset::record(&cfg, |p| again.push(p.outcome.clone())).unwrap();
    assert_eq!(again, vec!["present".to_owned()]);
    assert!(!root.join(".tmp").exists());
    // other settings on the same root are refused
    let other = RecordConfig { frame_stride: 2, ..cfg.clone() };
    assert!(dataset::record(&other, |_| {}).unwrap_err().to_string().contains("recorded with"));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_free_bodies_are_graspable_and_nothing_else_is() {
    // (graspable ids, the ids of `bodies`), sorted
    let ids = |task: Task, bodies: &[&str]| {
        let env = Env::new(task, 0).unwrap();
        let mut want: Vec<i32> = bodies.iter().map(|n| env.body_id(n).unwrap() as i32).collect();
        want.sort_unstable();
        (ltm_sim::ltm_h::scene_ids(&env).unwrap().graspable, want)
    };
    for (task, bodies) in [
        (Task::PickRed, &["red_block", "blue_block"][..]),
        (Task::PickPlaceBowl, &["block"]),
        (Task::Push, &["puck"]),
        (Task::ButtonTop, &[]),
        (Task::DoorOpen, &[]),
        (Task::DrawerClose, &[]),
        (Task::FaucetTurn, &[]),
    ] {
        let (got, want) = ids(task, bodies);
        assert_eq!(got, want, "{task:?}");
    }
}

#[test]
fn unknown_names_list_the_valid_ones() {
    let e = Task::from_name("stack-blocks").unwrap_err().to_string();
    for t in ALL_TASKS {
        assert!(e.contains(t.name()), "{e}");
    }
    let e = camera_index("front").unwrap_err().to_string();
    for c in CAMERAS {
        assert!(e.contains(c), "{e}");
    }
    assert!(parse_cameras("top,nope").is_err());
    assert_eq!(parse_cameras("all").unwrap(), CAMERAS.to_vec());
    let env = Env::new(Task::Push, 0).unwrap();
    let mut r = Renderer::new(env.model(), 64, 64).unwrap();
    let e = play(
        Task::Push,
        0,
        &mut Expert::new(Task::Push),
        Some(View { renderer: &mut r, camera: "side", record_every: Some(5) }),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("corner_left"), "{e}");
    assert!(Renderer::new(env.model(), 256, 256).is_err(), "larger than the offscreen buffer");
}

#[test]
fn experts_solve_every_task() {
    for task in ALL_TASKS {
        let solved = (0..5)
            .filter(|&seed| {
                let rec = play(task, seed, &mut Expert::new(task), None).unwrap();
                rec.status == Status::Success
            })
            .count();
        assert!(solved >= 4, "{}: {solved}/5", task.name());
    }
}

#[test]
fn bad_actions_do_not_break_the_simulation() {
    let mut env = Env::new(Task::DoorOpen, 0).unwrap();
    for i in 0..60 {
        let a = if i % 3 == 0 { [f32::NAN, f32::INFINITY, -1e30, f32::NAN] } else { [1.0, -1.0, -1.0, 1.0] };
        env.step(a);
    }
    assert!(!matches!(env.status(), Status::Failed(_)), "{:?}", env.status());
    assert!(env.ee().iter().all(|v| v.is_finite()));
}

#[test]
fn eval_report_does_not_depend_on_the_thread_count() {
    use ltm_sim::eval::{EvalConfig, evaluate};
    let cfg = |threads| EvalConfig {
        policy: "expert".into(),
        tasks: vec![Task::ButtonFront, Task::Push],
        cameras: vec!["top", "corner_right"],
        seeds: vec![0, 1, 2],
        size: 64,
        threads: Some(threads),
        progress: false,
        log: None,
        identity: String::new(),
    };
    let one = evaluate(&cfg(1), |t, _, _| Ok(Expert::new(t))).unwrap();
    let two = evaluate(&cfg(2), |t, _, _| Ok(Expert::new(t))).unwrap();
    assert_eq!(one, two);
    assert_eq!(one.episodes.len(), 12);
    assert_eq!(one.cells.len(), 4);
    assert_eq!(one.overall.episodes, 12);
    let md = one.markdown();
    assert!(md.contains("| button-front |") && md.contains("**all**"), "{md}");
    let json: serde_json::Value = serde_json::from_str(&one.to_json().unwrap()).unwrap();
    assert_eq!(json["format"], "ltm-sim-eval/1");
    assert_eq!(json["cells"].as_array().unwrap().len(), 4);
}

#[test]
fn an_eval_with_a_log_resumes_where_it_stopped_and_refuses_another_policys_log() {
    use std::sync::atomic::{AtomicUsize, Ordering};

    use ltm_sim::eval::{EvalConfig, evaluate};
    let dir = std::env::temp_dir().join(format!("ltm_eval_log_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let log = dir.join("push.jsonl");
    let cfg = |seeds: Vec<u64>, log: Option<std::path::PathBuf>| EvalConfig {
        policy: "expert".into(),
        tasks: vec![Task::Push, Task::ButtonTop],
        cameras: vec!["top"],
        seeds,
        size: 64,
        threads: Some(2),
        progress: false,
        log,
        identity: "expert".into(),
    };
    let played = AtomicUsize::new(0);
    let make = |t, _, _| {
        played.fetch_add(1, Ordering::Relaxed);
        Ok(Expert::new(t))
    };
    let first = evaluate(&cfg(vec![0, 1], Some(log.clone())), make).unwrap();
    assert_eq!((first.episodes.len(), played.load(Ordering::Relaxed)), (4, 4));
    // a stop in the middle of a line leaves a partial last line: it is dropped, not misread
    let mut text = std::fs::read_to_string(&log).unwrap();
    assert_eq!(text.lines().count(), 5, "a header and four episodes:\n{text}");
    text.push_str("{\"task\":\"push\",\"cam");
    std::fs::write(&log, text).unwrap();
    played.store(0, Ordering::Relaxed);
    let resumed = evaluate(&cfg(vec![0, 1, 2], Some(log.clone())), make).unwrap();
    assert_eq!(played.load(Ordering::Relaxed), 2, "only seed 2 of both tasks is played");
    let fresh = evaluate(&cfg(vec![0, 1, 2], None), |t, _, _| Ok(Expert::new(t))).unwrap();
    assert_eq!(resumed, fresh);
    assert_eq!(std::fs::read_to_string(&log).unwrap().lines().count(), 7);
    // a log of another policy, or of the same label with other models, is refused, naming both
    let mut other = cfg(vec![0], Some(log.clone()));
    other.policy = "ltm-h model=student".into();
    let e = format!("{:#}", evaluate(&other, |t, _, _| Ok(Expert::new(t))).unwrap_err());
    assert!(e.contains("\"expert\"") && e.contains("ltm-h model=student") && e.contains("push.jsonl"), "{e}");
    let mut retrained = cfg(vec![0], Some(log.clone()));
    retrained.identity = "system2 student.onnx 0123".into();
    let e = format!("{:#}", evaluate(&retrained, |t, _, _| Ok(Expert::new(t))).unwrap_err());
    assert!(e.contains("student.onnx 0123"), "{e}");
    // an episode logged twice counts once
    let mut text = std::fs::read_to_string(&log).unwrap();
    let dup = text.lines().nth(1).unwrap().to_owned();
    text.push_str(&dup);
    text.push('\n');
    std::fs::write(&log, text).unwrap();
    assert_eq!(evaluate(&cfg(vec![0, 1, 2], Some(log.clone())), make).unwrap(), fresh);
    // while another evaluation holds the log's lock, a second one is refused
    let held = std::fs::File::create(dir.join("push.jsonl.lock")).unwrap();
    held.try_lock().unwrap();
    let e = format!("{:#}", evaluate(&cfg(vec![0], Some(log.clone())), make).unwrap_err());
    assert!(e.contains("another evaluation"), "{e}");
    drop(held);
    // a file that is not a log is refused, not overwritten
    let not_a_log = dir.join("report.jsonl");
    std::fs::write(&not_a_log, "{\"format\":\"ltm-sim-eval/1\"}").unwrap();
    let e = format!("{:#}", evaluate(&cfg(vec![0], Some(not_a_log.clone())), make).unwrap_err());
    assert!(e.contains("not an episode log"), "{e}");
    assert_eq!(std::fs::read_to_string(&not_a_log).unwrap(), "{\"format\":\"ltm-sim-eval/1\"}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_forked_env_continues_bit_identically() {
    let mut a = Env::new(Task::Push, 1).unwrap();
    let mut ex = Expert::new(Task::Push);
    for _ in 0..30 {
        let act = ex.act(&a).unwrap();
        a.step(act);
    }
    let mut b = a.clone();
    assert_eq!(a.state_hash(), b.state_hash());
    let mut ex_b = ex.clone();
    for _ in 0..40 {
        let (x, y) = (ex.act(&a).unwrap(), ex_b.act(&b).unwrap());
        assert_eq!(x, y);
        a.step(x);
        b.step(y);
    }
    assert_eq!(a.state_hash(), b.state_hash());
    assert_eq!(a.steps(), b.steps());
    // the fork is independent: stepping it leaves the original where it was
    let before = a.state_hash();
    b.step([1.0, 0.0, 0.0, 1.0]);
    assert_eq!(a.state_hash(), before);
    assert_ne!(b.state_hash(), before);
}

/// Acts without moving: the expert's labels must still say where to go.
struct Hold;
impl ltm_sim::Policy for Hold {
    fn act(&mut self, _: &Env, _: Option<&ltm_sim::Frame>) -> anyhow::Result<[f32; 4]> {
        Ok([0.0, 0.0, 0.0, -1.0])
    }
}

#[test]
fn relabelling_the_experts_own_episode_gives_back_its_motion_and_actions() {
    let task = Task::ButtonTop;
    let env = Env::new(task, 2).unwrap();
    let mut r = Renderer::new(env.model(), 64, 64).unwrap();
    let view = View { renderer: &mut r, camera: "top", record_every: Some(5) };
    let rec = play(task, 2, &mut Expert::new(task), Some(view)).unwrap();
    let mut rl = Relabel::new(Box::new(Expert::new(task)), task, "top", 5, 10);
    let view = View { renderer: &mut r, camera: "top", record_every: Some(5) };
    let rec2 = play(task, 2, &mut rl, Some(view)).unwrap();
    assert_eq!(rec2.actions, rec.actions);
    assert_eq!(rl.labels.expert_actions, rec.actions, "the shadow expert takes the acting expert's actions");
    let (next, _) = dataset::motions(&rec, 2).unwrap();
    let last = *rec.frame_steps.last().unwrap();
    let mut checked = 0;
    for (t, step) in rec.frame_steps.iter().enumerate() {
        let Some((_, m)) = rl.labels.targets.iter().find(|(s, _)| s == step) else {
            assert_eq!(*step, last, "only the final frame has no label");
            continue;
        };
        assert_eq!((&m.dx, &m.dy), (&next[t].dx, &next[t].dy), "frame {t} (step {step})");
        checked += 1;
    }
    assert!(checked >= 5, "{checked} labelled frames");
    assert!(next.iter().any(|m| m.dx.iter().any(|d| d.abs() > 0.5)), "the episode moves");
}

/// Records button-top seed 2 with the policy `policy()` acting, relabelled by the expert, into a
/// scratch root named after `tag`; `name` is the acting policy's name in meta.json.
fn record_relabelled(
    tag: &str,
    name: &str,
    policy: impl Fn() -> Box<dyn ltm_sim::Policy>,
) -> (PathBuf, dataset::DatasetIndex) {
    let root = scratch(tag);
    let cfg = button_top_seed2(&root, false);
    let mut make = |_: Task, _: &'static str, _: u64| -> anyhow::Result<Box<dyn ltm_sim::Policy>> { Ok(policy()) };
    let actor = dataset::Actor::Relabelled { name, make: &mut make };
    let index = dataset::record_with(&cfg, actor, |_| {}).unwrap();
    (root, index)
}

#[test]
fn a_relabelled_recording_keeps_the_experts_motion_and_every_episode() {
    let (root, index) = record_relabelled("relabel", "hold", || Box::new(Hold));
    assert_eq!(index.episodes.len(), 1, "a policy's unsolved episode is written: its labels are the expert's");
    let got = dataset::read_episode(&root.join(&index.episodes[0].path)).unwrap();
    assert_eq!(got.meta.relabelled_from.as_deref(), Some("hold"));
    assert_eq!(got.meta.status, "timeout");
    assert!(got.actions.data.chunks(4).all(|a| a == [0.0, 0.0, 0.0, -1.0]), "actions.npy: what was done");
    let ea: ltm_sim::npy::Array<f32> =
        ltm_sim::npy::read(root.join(&index.episodes[0].path).join("expert_actions.npy")).unwrap();
    assert_eq!(ea.shape, vec![got.meta.steps, 4]);
    assert!(ea.data.chunks(4).any(|a| a[..3].iter().any(|v| v.abs() > 0.1)), "the expert wants to move");
    // the arm never moved, yet the stored motion is the expert's: the gripper moves in it
    let px = |v: f32| (v - 0.5) * 2.0 * ltm_core::config::MOTION_RANGE * 64.0;
    let moving = |d: &[f32]| d.chunks(2 * 64 * 64).filter(|f| f.iter().any(|v| px(*v).abs() > 0.5)).count();
    assert!(moving(&got.flow.data) >= got.meta.num_frames - 1, "every labelled frame has the expert's motion");
    assert_eq!(moving(&got.flow_prev.data), 0, "what happened: nothing moved");
    let _ = std::fs::remove_dir_all(&root);
}

/// Drifts sideways and reports a "forecast" made every 10 steps whose every value is its step / 1000.
struct Sees(usize);
impl ltm_sim::Policy for Sees {
    fn act(&mut self, env: &Env, _: Option<&ltm_sim::Frame>) -> anyhow::Result<[f32; 4]> {
        self.0 = env.steps();
        Ok([0.3, 0.0, 0.0, -1.0])
    }
    fn seen_motion(&self) -> Option<ltm_sim::SeenMotion> {
        let j = self.0 % 10;
        Some(ltm_sim::SeenMotion { j, flow: vec![(self.0 - j) as f32 / 1000.0; 2 * 64 * 64] })
    }
}

#[test]
fn a_relabelled_recording_keeps_what_system_1_saw_beside_each_frame() {
    let (root, index) = record_relabelled("seen", "sees", || Box::new(Sees(0)));
    let dir = root.join(&index.episodes[0].path);
    let got = dataset::read_episode(&dir).unwrap();
    let flow: ltm_sim::npy::Array<f32> = ltm_sim::npy::read(dir.join("seen_flow.npy")).unwrap();
    let rgb: ltm_sim::npy::Array<u8> = ltm_sim::npy::read(dir.join("seen_rgb.npy")).unwrap();
    let js: ltm_sim::npy::Array<i32> = ltm_sim::npy::read(dir.join("seen_j.npy")).unwrap();
    let t = got.meta.num_frames;
    assert_eq!(
        (flow.shape.clone(), rgb.shape.clone(), js.shape.clone()),
        (vec![t, 2, 64, 64], vec![t, 64, 64, 3], vec![t])
    );
    let steps = &got.meta.frame_steps;
    let frame = |i: usize| &got.rgb.data[i * 64 * 64 * 3..(i + 1) * 64 * 64 * 3];
    for i in 0..t - 1 {
        let (step, j) = (steps[i], js.data[i] as usize);
        assert_eq!(j, step % 10, "frame {i} (step {step})");
        assert!(flow.data[i * 8192..(i + 1) * 8192].iter().all(|&v| v == (step - j) as f32 / 1000.0), "frame {i}");
        // the forecast's frame: this one (j = 0) or the recorded one 5 steps back
        let anchor = steps.iter().position(|&s| s == step - j).unwrap();
        assert_eq!(&rgb.data[i * 12288..(i + 1) * 12288], frame(anchor), "frame {i} (step {step})");
    }
    // the final frame was never acted on: the last motion, as much older as the frame is later
    assert_eq!(js.data[t - 1] as usize, js.data[t - 2] as usize + steps[t - 1] - steps[t - 2]);
    assert!((0..t).any(|i| frame(i) != frame(0)), "the view changes (the anchor check can fail)");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_policy_without_system_2_leaves_no_seen_motion() {
    let (root, index) = record_relabelled("unseen", "hold", || Box::new(Hold));
    let dir = root.join(&index.episodes[0].path);
    assert!(dir.join("flow.npy").is_file());
    assert!(!dir.join("seen_flow.npy").exists() && !dir.join("seen_j.npy").exists());
    let _ = std::fs::remove_dir_all(&root);
}

/// The expert acting, with a teacher beside it that must say the same at every step.
struct WithTeacher {
    acting: Expert,
    teacher: Expert,
    disagreements: usize,
}

impl ltm_sim::Policy for WithTeacher {
    fn act(&mut self, env: &Env, _: Option<&ltm_sim::Frame>) -> anyhow::Result<[f32; 4]> {
        let a = self.acting.act(env)?;
        if self.teacher.act(env)? != a {
            self.disagreements += 1;
        }
        Ok(a)
    }
}

#[test]
fn the_teacher_acts_as_the_expert_on_the_experts_own_episodes() {
    for task in ALL_TASKS {
        for seed in 0..4 {
            let mut p = WithTeacher { acting: Expert::new(task), teacher: Expert::teacher(task), disagreements: 0 };
            let rec = play(task, seed, &mut p, None).unwrap();
            assert_eq!(
                p.disagreements,
                0,
                "{} seed {seed}: {} of {} steps",
                task.name(),
                p.disagreements,
                rec.actions.len()
            );
        }
    }
}

/// Euclidean distance of two points (m).
fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// Drives the hand of `env` straight to `goal` (not through any expert waypoint) for `steps`
/// steps with grip `grip`, as a learned policy might.
fn drive(env: &mut Env, goal: [f64; 3], grip: f32, steps: usize) {
    for _ in 0..steps {
        let ee = env.ee();
        let a = |i: usize| ((goal[i] - ee[i]) * 25.0).clamp(-1.0, 1.0) as f32;
        env.step([a(0), a(1), a(2), grip]);
    }
}

/// Pick-red, seed 0: the open hand goes straight down the line over the block to 4 cm above its
/// grasp point, below the expert's waypoint 9 cm over the block, then closes on the block there.
/// The expert, which never reached its waypoint, says "rise, open" both times; the teacher
/// descends, then lifts the block it holds.
#[test]
fn a_pick_teacher_descends_from_below_its_waypoint_and_lifts_a_grasped_block() {
    let task = Task::PickRed;
    let mut env = Env::new(task, 0).unwrap();
    let b = env.body_pos("red_block").unwrap();
    let grasp = [b[0], b[1], b[2] - 0.012];
    drive(&mut env, [grasp[0], grasp[1], grasp[2] + 0.04], -1.0, 120);
    let (expert, teacher) = (Expert::new(task).act(&env).unwrap(), Expert::teacher(task).act(&env).unwrap());
    assert!(expert[2] > 0.5 && expert[3] < 0.0, "the expert rises to its waypoint, open: {expert:?}");
    assert!(teacher[2] < -0.5 && teacher[3] < 0.0, "the teacher descends, open: {teacher:?}");
    drive(&mut env, grasp, -1.0, 60);
    drive(&mut env, grasp, 1.0, 40);
    let o = env.finger_opening();
    assert!(o > 0.008 && o < 0.03, "the hand closed on the block: finger travel {o}");
    let (expert, teacher) = (Expert::new(task).act(&env).unwrap(), Expert::teacher(task).act(&env).unwrap());
    assert!(expert[3] < 0.0, "the expert still says open: {expert:?}");
    assert!(teacher[2] > 0.5 && teacher[3] > 0.0, "the teacher lifts, closed: {teacher:?}");
}

/// Drives the hand of `env` to `side` (beside the line of a press, away from the expert's
/// approach point), then onto `spot` on that line, closed, as a policy that comes to a button
/// or handle from the side leaves it; returns what the expert and the teacher say there.
fn from_the_side(env: &mut Env, task: Task, side: [f64; 3], spot: [f64; 3]) -> ([f32; 4], [f32; 4]) {
    drive(env, side, 1.0, 80);
    drive(env, spot, 1.0, 60);
    let ee = env.ee();
    let d = dist(ee, spot);
    assert!(d < 0.006, "{}: the hand reached {spot:?}: {ee:?}", task.name());
    (Expert::new(task).act(env).unwrap(), Expert::teacher(task).act(env).unwrap())
}

/// Button-top, seed 0: the closed hand comes from the side to 1 cm over the button, below the
/// expert's approach point 5 cm over it. The expert says "up, back to the approach point"; the
/// teacher presses down.
#[test]
fn a_button_teacher_presses_from_below_its_approach_point() {
    let task = Task::ButtonTop;
    let mut env = Env::new(task, 0).unwrap();
    let b = env.geom_pos("button").unwrap();
    let top = b[2] + 0.012;
    let (expert, teacher) = from_the_side(&mut env, task, [b[0] + 0.08, b[1], top + 0.01], [b[0], b[1], top + 0.01]);
    assert!(expert[2] > 0.5, "the expert rises to its approach point: {expert:?}");
    assert!(teacher[2] < -0.5, "the teacher presses down: {teacher:?}");
}

/// Drawer-close, seed 0: the closed hand comes from the side to 5 mm in front of the handle,
/// nearer than the expert's approach point 4 cm in front of it. The expert pulls back to that
/// point; the teacher pushes the drawer.
#[test]
fn a_drawer_close_teacher_pushes_from_nearer_than_its_approach_point() {
    let task = Task::DrawerClose;
    let mut env = Env::new(task, 0).unwrap();
    let bar = env.geom_pos("drawer_handle").unwrap();
    let y = bar[1] - 0.008 - 0.016 - 0.005;
    let (expert, teacher) = from_the_side(&mut env, task, [bar[0] + 0.1, y, 0.05], [bar[0], y, 0.05]);
    assert!(expert[1] < -0.5, "the expert backs off to its approach point: {expert:?}");
    assert!(teacher[1] > 0.5, "the teacher pushes the drawer: {teacher:?}");
}

/// Push, seed 0: the closed hand comes down beside the puck and slides in low behind it, 1 cm
/// short of touching it on its line to the goal. The expert rises to go over its approach
/// point; the teacher pushes along the line.
#[test]
fn a_push_teacher_pushes_from_low_behind_the_puck() {
    let task = Task::Push;
    let mut env = Env::new(task, 0).unwrap();
    let p = env.body_pos("puck").unwrap();
    let g = env.geom_pos("goal").unwrap();
    let len = (g[0] - p[0]).hypot(g[1] - p[1]);
    let d = [(g[0] - p[0]) / len, (g[1] - p[1]) / len];
    let back = 0.03 + 0.016 + 0.003 + 0.01;
    let spot = [p[0] - d[0] * back, p[1] - d[1] * back, 0.015];
    // beside the line, 8 cm to its left, then in to the spot
    let side = [spot[0] - d[1] * 0.08, spot[1] + d[0] * 0.08, 0.015];
    let (expert, teacher) = from_the_side(&mut env, task, side, spot);
    let puck = env.body_pos("puck").unwrap();
    assert!((puck[0] - p[0]).hypot(puck[1] - p[1]) < 0.003, "the puck was not touched: {p:?} -> {puck:?}");
    assert!(expert[2] > 0.5, "the expert rises: {expert:?}");
    let toward_goal = teacher[0] as f64 * d[0] + teacher[1] as f64 * d[1];
    assert!(teacher[2].abs() < 0.3 && toward_goal > 0.3, "the teacher pushes towards the goal: {teacher:?}");
}

/// Door-close, seed 0: the closed hand comes down where the expert starts, 12 cm out from the
/// open door's face, and in low towards it, stopping 2 cm short. The expert rises to its travel
/// height to go over its start again; the teacher pushes the door shut from there.
#[test]
fn a_door_close_teacher_pushes_from_against_the_door() {
    let task = Task::DoorClose;
    let mut env = Env::new(task, 0).unwrap();
    let hinge = env.body_pos("door").unwrap();
    let theta = env.joint_q("door").unwrap();
    let at = |x: f64, y: f64| {
        let (s, c) = theta.sin_cos();
        [hinge[0] + c * x - s * y, hinge[1] + s * x + c * y, 0.025]
    };
    let side = at(0.16, -0.14);
    drive(&mut env, [side[0], side[1], 0.2], 1.0, 80);
    let (expert, teacher) = from_the_side(&mut env, task, side, at(0.16, -0.041));
    assert!(expert[2] > 0.5, "the expert rises: {expert:?}");
    // the door's face moves along +y of its frame as it shuts
    let (s, c) = theta.sin_cos();
    let shut = -s * teacher[0] as f64 + c * teacher[1] as f64;
    assert!(teacher[2].abs() < 0.3 && shut > 0.3, "the teacher pushes the door shut: {teacher:?}");
}

/// Faucet-turn, seed 0: the closed hand comes in at the lever's height, 7 mm behind it, from
/// beyond its tip, nearer than the expert's start 5 cm behind it. The expert rises to its
/// travel height; the teacher pushes the lever round.
#[test]
fn a_faucet_teacher_pushes_from_just_behind_the_lever() {
    let task = Task::FaucetTurn;
    let mut env = Env::new(task, 0).unwrap();
    let post = env.body_pos("faucet_lever").unwrap();
    let m = env.body_mat("faucet_lever").unwrap();
    let phi = m[3].atan2(m[0]);
    let (s, c) = phi.sin_cos();
    let at = |radial: f64, back: f64| [post[0] + radial * c + back * s, post[1] + radial * s - back * c, 0.085];
    let (expert, teacher) = from_the_side(&mut env, task, at(0.17, 0.032), at(0.09, 0.032));
    assert!(expert[2] > 0.5, "the expert rises: {expert:?}");
    let round = -s * teacher[0] as f64 + c * teacher[1] as f64;
    assert!(teacher[2].abs() < 0.3 && round > 0.3, "the teacher pushes the lever round: {teacher:?}");
}

/// Drawer-open, seed 0: the hand is put low in front of the handle, 4 cm from the point the
/// expert hooks, as a learned policy that has not quite found the hook leaves it.
#[test]
fn beside_a_drawer_handle_the_teacher_lines_up_where_the_expert_rises() {
    let task = Task::DrawerOpen;
    let mut env = Env::new(task, 0).unwrap();
    let bar = env.geom_pos("drawer_handle").unwrap();
    let hook = [bar[0], bar[1] + 0.031, 0.05];
    let spot = [hook[0], hook[1] - 0.04, hook[2] + 0.03];
    for _ in 0..80 {
        let ee = env.ee();
        let a = |i: usize| ((spot[i] - ee[i]) * 25.0).clamp(-1.0, 1.0) as f32;
        env.step([a(0), a(1), a(2), 1.0]);
    }
    let ee = env.ee();
    let off = dist(ee, spot);
    assert!(off < 0.015, "the hand reached {ee:?}, {off} m from {spot:?}");
    let expert = Expert::new(task).act(&env).unwrap();
    let teacher = Expert::teacher(task).act(&env).unwrap();
    assert!(expert[2] > 0.5, "the expert rises to its travel height first: {expert:?}");
    assert!(teacher[2].abs() < 0.1, "the teacher keeps the hand's height: {teacher:?}");
    assert!(teacher[1] > 0.5, "and moves towards the hook: {teacher:?}");
}
