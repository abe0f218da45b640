//! The LangToMo policies in the simulator: same seed ⇒ identical episode, and models that do
//! not match the manifest are refused.

use ltm_core::config::FORECAST_STEPS;
use ltm_host::policy::{Factory, LtmArgs, ModelArgs, PrevMotionSource, Variant, default_models_dir};
use ltm_sim::{Env, Policy, Renderer, Task};

fn args(steps: usize, prev_flow: PrevMotionSource) -> LtmArgs {
    LtmArgs { model: ModelArgs { steps: Some(steps), ..ModelArgs::new("teacher") }, prev_flow, k: 5, model_threads: 1 }
}

/// A fresh episode of `task` at `seed`, a 64-px renderer of it and its `corner_right` camera.
fn scene(task: Task, seed: u64) -> (Env, Renderer, usize) {
    let env = Env::new(task, seed).unwrap();
    let r = Renderer::new(env.model(), 64, 64).unwrap();
    let cam = ltm_sim::render::camera_id(env.model(), "corner_right").unwrap();
    (env, r, cam)
}

/// The first `n` actions of an episode under `variant`, and the System-2 call count.
fn actions(variant: Variant, a: &LtmArgs, task: Task, seed: u64, n: usize) -> (Vec<[f32; 4]>, usize) {
    let factory = Factory::new(variant, a, 64).unwrap();
    let (mut env, mut r, cam) = scene(task, seed);
    let mut p = factory.policy(task, "corner_right", seed).unwrap();
    let mut out = vec![];
    for _ in 0..n {
        let f = r.render(env.data_mut(), cam).unwrap();
        let act = p.act(&env, Some(&f)).unwrap();
        assert!(act.iter().all(|v| v.is_finite() && v.abs() <= 1.0), "{act:?}");
        env.step(act);
        out.push(act);
    }
    let stats = p.stats().unwrap();
    assert!(stats.faults.is_empty(), "{:?}", stats.faults);
    (out, stats.system2_ms.len())
}

#[test]
fn same_seed_gives_the_same_episode() {
    for prev in [PrevMotionSource::Core, PrevMotionSource::Gt] {
        let a = args(2, prev);
        let (one, calls) = actions(Variant::LtmH, &a, Task::PickRed, 4, 16);
        assert!(calls >= 16 / 5, "System 2 ran {calls} times in 16 steps with k = 5");
        let (two, _) = actions(Variant::LtmH, &a, Task::PickRed, 4, 16);
        assert_eq!(one, two, "{prev:?}");
        let (other, _) = actions(Variant::LtmH, &a, Task::PickRed, 5, 16);
        assert_ne!(one, other, "another seed changes the scene and the noise");
    }
}

#[test]
fn a_model_that_is_not_in_the_manifest_is_refused() {
    let mut a = args(2, PrevMotionSource::Zero);
    a.model.model = "no-such-variant".into();
    let e = Factory::new(Variant::LtmH, &a, 64).unwrap_err();
    assert!(format!("{e:#}").contains("no system2 model \"no-such-variant\""), "{e:#}");
    let e = Factory::new(Variant::LtmH, &args(2, PrevMotionSource::Zero), 128).unwrap_err();
    assert!(format!("{e:#}").contains("at 128 px"), "{e:#}");
    let mut a = args(2, PrevMotionSource::Zero);
    a.model.models = std::env::temp_dir().join("ltm-no-manifest-here");
    let e = Factory::new(Variant::LtmH, &a, 64).unwrap_err();
    assert!(format!("{e:#}").contains("manifest"), "{e:#}");
    let mut a = args(2, PrevMotionSource::Zero);
    a.model.system1 = "no-such-vit".into();
    let e = Factory::new(Variant::LtmS, &a, 64).unwrap_err();
    let m = format!("{e:#}");
    assert!(m.contains("no system1 model \"no-such-vit\"") && m.contains("vit-quant (64 px)"), "{m}");
}

#[test]
fn each_int8_weight_vit_is_the_one_chosen_and_acts_like_its_fp32_one() {
    let default = args(2, PrevMotionSource::Zero);
    assert_eq!(default.model.system1, "vit-small", "the default System 1");
    let mut seen = vec![];
    for (fp32_variant, int8_variant) in [("vit-small", "vit-small-quant"), ("vit", "vit-quant")] {
        let mut a = default.clone();
        a.model.system1 = fp32_variant.into();
        let (fp32, _) = actions(Variant::LtmS, &a, Task::DrawerOpen, 3, 5);
        a.model.system1 = int8_variant.into();
        let (int8w, _) = actions(Variant::LtmS, &a, Task::DrawerOpen, 3, 5);
        assert_ne!(fp32, int8w, "--system1 {int8_variant} ran the fp32 file");
        let d = fp32.iter().flatten().zip(int8w.iter().flatten()).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max);
        println!("{int8_variant}: first 5 actions, int8w vs fp32: max abs diff {d:.4}");
        assert!(d < 0.05, "int8 weights of {fp32_variant} moved an action by {d}");
        seen.push(fp32);
    }
    assert_ne!(seen[0], seen[1], "--system1 vit-small and vit ran the same file");
}

#[test]
fn a_tampered_model_file_is_refused() {
    let dir = std::env::temp_dir().join(format!("ltm-manifest-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(default_models_dir().join("manifest.json"), dir.join("manifest.json")).unwrap();
    std::fs::write(dir.join("system2_teacher64.onnx"), b"not a model").unwrap();
    let mut a = args(2, PrevMotionSource::Zero);
    a.model.models = dir.clone();
    let e = Factory::new(Variant::LtmH, &a, 64).unwrap_err();
    assert!(format!("{e:#}").contains("does not match the manifest"), "{e:#}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_manifest_that_disagrees_with_the_core_contract_is_refused() {
    let dir = edited_models("contract", |e| e["contract"]["in_channels"] = serde_json::json!(6));
    let mut a = args(2, PrevMotionSource::Zero);
    a.model.models = dir.clone();
    let e = Factory::new(Variant::LtmH, &a, 64).unwrap_err();
    assert!(format!("{e:#}").contains("the core expects"), "{e:#}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A copy of `models/trained` whose System-2 entries are edited by `edit`.
fn edited_models(tag: &str, edit: impl Fn(&mut serde_json::Value)) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("ltm-manifest-{tag}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let src = default_models_dir();
    let text = std::fs::read_to_string(src.join("manifest.json")).unwrap();
    let mut m: serde_json::Value = serde_json::from_str(&text).unwrap();
    for e in m["models"].as_array_mut().unwrap() {
        std::fs::copy(src.join(e["file"].as_str().unwrap()), dir.join(e["file"].as_str().unwrap())).unwrap();
        if e["role"] == "system2" {
            edit(e);
        }
    }
    std::fs::write(dir.join("manifest.json"), serde_json::to_string(&m).unwrap()).unwrap();
    dir
}

#[test]
fn the_manifest_steps_offset_is_the_default_and_an_impossible_one_is_refused() {
    let dir = edited_models("offset", |e| {
        e["steps"] = serde_json::json!(1);
        e["steps_offset"] = serde_json::json!(750);
    });
    let mut a = args(2, PrevMotionSource::Zero);
    a.model.models = dir.clone();
    a.model.model = "student".into();
    a.model.steps = None;
    let f = Factory::new(Variant::LtmH, &a, 64).unwrap();
    assert_eq!((f.steps(), f.steps_offset()), (1, 750));
    assert!(f.describe().contains("1 DDIM steps, offset 750"), "{}", f.describe());
    // `--steps` alone means the plain leading schedule
    a.model.steps = Some(4);
    let f = Factory::new(Variant::LtmH, &a, 64).unwrap();
    assert_eq!((f.steps(), f.steps_offset()), (4, 0));
    // 4 steps shifted by 750 would reach timestep 1500
    a.model.steps_offset = Some(750);
    let e = Factory::new(Variant::LtmH, &a, 64).unwrap_err();
    assert!(format!("{e:#}").contains("4 steps, steps offset 750"), "{e:#}");
    std::fs::remove_dir_all(&dir).ok();
    let dir = edited_models("bad-offset", |e| e["steps_offset"] = serde_json::json!(999));
    a.model.models = dir.clone();
    (a.model.steps, a.model.steps_offset) = (None, None);
    let e = Factory::new(Variant::LtmH, &a, 64).unwrap_err();
    assert!(format!("{e:#}").contains("steps offset 999"), "{e:#}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_trace_logs_every_system2_call_with_its_ltm_h_plan() {
    let a = args(2, PrevMotionSource::Core);
    let factory = Factory::new(Variant::LtmH, &a, 64).unwrap();
    let (task, seed) = (Task::PickRed, 4);
    let (mut env, mut r, cam) = scene(task, seed);
    let mut p = factory.policy(task, "corner_right", seed).unwrap();
    p.record_forecasts();
    for _ in 0..16 {
        let f = r.render(env.data_mut(), cam).unwrap();
        let act = p.act(&env, Some(&f)).unwrap();
        env.step(act);
    }
    let calls = p.stats().unwrap().system2_ms.len();
    let forecasts: Vec<_> = p.trace.iter().filter(|e| e.event == "forecast").collect();
    assert_eq!(forecasts.len(), calls);
    assert_eq!(forecasts.len(), p.forecasts.len());
    for (e, (step, _)) in forecasts.iter().zip(&p.forecasts) {
        assert_eq!(e.step, *step);
        let plan = e.plan.as_ref().expect("LTM-H plans every forecast");
        assert!(plan.subgoal.iter().all(|v| v.is_finite()) && plan.grip.abs() == 1.0, "{plan:?}");
        assert_eq!(plan.hand_move.is_some(), plan.gripper_inliers.is_some(), "the hand's move when it was fitted");
    }
    // the blocks are graspable: the one nearest the hand is reported, 10+ cm away at the start
    let held = forecasts[0].plan.as_ref().unwrap().held.expect("a block is seen");
    assert!(held.1 > 0.1 && held.2.iter().all(|v| v.is_finite()), "{held:?}");
    assert!(p.trace.iter().filter(|e| e.event == "replan").all(|e| e.reason.is_some() && e.plan.is_none()));
    let line = serde_json::to_string(forecasts[0]).unwrap();
    assert!(line.contains("\"source\"") && line.contains("\"subgoal\""), "{line}");
}

#[test]
fn the_motion_system_1_saw_is_the_forecast_of_its_step_with_j_counting_from_it() {
    seen_motion_is_the_look_ahead_of("oracle", ltm_sim::Expert::new);
}

#[test]
fn oracle_teacher_forecasts_the_dagger_teachers_look_ahead_under_its_own_name() {
    seen_motion_is_the_look_ahead_of("oracle-teacher", ltm_sim::Expert::teacher);
    // an evaluation log keyed by identity never mixes the two oracles' episodes
    let id = |m: &str| {
        let a = LtmArgs { model: ModelArgs::new(m), prev_flow: PrevMotionSource::Zero, k: 10, model_threads: 1 };
        Factory::new(Variant::LtmH, &a, 64).unwrap().identity()
    };
    assert_ne!(id("oracle"), id("oracle-teacher"));
    assert!(id("oracle-teacher").contains("system2 oracle-teacher;"), "{}", id("oracle-teacher"));
}

/// With oracle motion the forecast is the shadow expert's look-ahead from the forecast's state
/// over the span of a forecast (`FORECAST_STEPS`, also when System 2 is called every k = 5
/// steps), which a shadow kept here (`shadow_of`) gives independently.
fn seen_motion_is_the_look_ahead_of(model: &str, shadow_of: fn(Task) -> ltm_sim::Expert) {
    let a = LtmArgs { model: ModelArgs::new(model), prev_flow: PrevMotionSource::Zero, k: 5, model_threads: 1 };
    let factory = Factory::new(Variant::LtmH, &a, 64).unwrap();
    let (task, seed) = (Task::DrawerOpen, 3);
    let (mut env, mut r, id) = scene(task, seed);
    let mut p = factory.policy(task, "corner_right", seed).unwrap();
    assert!(p.seen_motion().is_none(), "nothing is seen before the first step");
    let mut shadow = shadow_of(task);
    let (mut forecasts, mut moving, mut last_j) = (0, 0, None);
    let px = |v: f32| (v - 0.5) * 2.0 * ltm_core::config::MOTION_RANGE * 64.0;
    for step in 0..16 {
        let f = r.render(env.data_mut(), id).unwrap();
        let cam = ltm_sim::render::camera_of(env.data(), id, 64, 64).unwrap();
        let want = ltm_sim::relabel::expert_motion(&env, &shadow, FORECAST_STEPS, &cam, &f).unwrap().encoded();
        let act = p.act(&env, Some(&f)).unwrap();
        shadow.act(&env).unwrap();
        env.step(act);
        let seen = p.seen_motion().unwrap();
        assert_eq!(seen.flow.len(), want.len());
        if seen.j == 0 {
            let err = seen.flow.iter().zip(&want).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(err < 1e-3, "step {step}: the seen forecast is {err} from the look-ahead of its state");
            forecasts += 1;
            moving += usize::from(want.iter().any(|v| px(*v).abs() > 0.5));
        } else {
            assert_eq!(
                Some(seen.j),
                last_j.map(|j: usize| j + 1),
                "step {step}: j counts the steps since the forecast"
            );
        }
        last_j = Some(seen.j);
    }
    assert!(forecasts >= 3, "{forecasts} forecasts in 16 steps with k = 5");
    assert!(moving > 0, "no forecast moved: the comparison would hold for any zero field");
}

#[test]
fn oracle_teacher_descends_beside_the_drawer_where_the_expert_would_rise_first() {
    // a hand held low beside the drawer's hook (below the teacher's low height, within its
    // near distance): the teacher lines up at that height, the expert rises to the travel
    // height first; the oracle-teacher's forecast is the teacher's look-ahead, not the expert's
    let a =
        LtmArgs { model: ModelArgs::new("oracle-teacher"), prev_flow: PrevMotionSource::Zero, k: 5, model_threads: 1 };
    let factory = Factory::new(Variant::LtmH, &a, 64).unwrap();
    let (task, seed) = (Task::DrawerOpen, 3);
    let (mut env, mut r, id) = scene(task, seed);
    let mut p = factory.policy(task, "corner_right", seed).unwrap();
    let bar = env.geom_pos("drawer_handle").unwrap();
    let low = [bar[0] + 0.02, bar[1], 0.10];
    let (mut expert, mut teacher) = (ltm_sim::Expert::new(task), ltm_sim::Expert::teacher(task));
    let (mut forecasts, mut differed) = (0, 0);
    for step in 0..60 {
        let f = r.render(env.data_mut(), id).unwrap();
        let cam = ltm_sim::render::camera_of(env.data(), id, 64, 64).unwrap();
        let want = ltm_sim::relabel::expert_motion(&env, &teacher, FORECAST_STEPS, &cam, &f).unwrap().encoded();
        let other = ltm_sim::relabel::expert_motion(&env, &expert, FORECAST_STEPS, &cam, &f).unwrap().encoded();
        p.act(&env, Some(&f)).unwrap(); // the policy's own action is not taken: the test holds the hand
        teacher.act(&env).unwrap();
        expert.act(&env).unwrap();
        let ee = env.ee();
        let toward = |i: usize| ((low[i] - ee[i]) * 25.0).clamp(-1.0, 1.0) as f32;
        env.step([toward(0), toward(1), toward(2), 1.0]);
        let seen = p.seen_motion().unwrap();
        if seen.j == 0 {
            let gap = |w: &[f32]| seen.flow.iter().zip(w).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
            assert!(gap(&want) < 1e-3, "step {step}: the forecast is {} from the teacher's look-ahead", gap(&want));
            forecasts += 1;
            differed += usize::from(gap(&other) > 1e-2);
        }
    }
    assert!(forecasts >= 10, "{forecasts} forecasts in 60 steps with k = 5");
    assert!(differed >= 2, "only {differed} of {forecasts} forecasts told the teacher from the expert");
}
