//! `host eval-forecast` on an episode recorded here: the recorded motion as the forecast gives
//! LTM-H the oracle's own plan (angle 0, full agreement, EPE 0), a trained model finite numbers
//! that differ from it, and bad data or an unknown model a named error.

use std::path::{Path, PathBuf};

use ltm_host::cli::eval_forecast::{self, Args, evaluate};
use ltm_host::policy::ModelArgs;
use ltm_sim::Task;
use ltm_sim::dataset::{RecordConfig, record};

/// A dataset of one expert episode (pick-red, corner_right, seed 3) under the temp dir.
fn dataset(tag: &str) -> PathBuf {
    let root = std::env::temp_dir().join(format!("ltm-eval-forecast-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&root);
    let cfg = RecordConfig {
        root: root.clone(),
        tasks: vec![Task::PickRed],
        cameras: vec!["corner_right"],
        seeds: vec![3],
        size: 64,
        frame_stride: 5,
        k_steps: 10,
        keep_failures: true,
    };
    let index = record(&cfg, |_| {}).unwrap();
    assert_eq!(index.episodes.len(), 1);
    root
}

fn args(data: &Path, model: &str) -> Args {
    Args { data: data.to_owned(), model: ModelArgs::new(model), seed: 0, threads: Some(1), json: None }
}

#[test]
fn the_oracle_agrees_with_itself_and_a_trained_model_gives_finite_numbers() {
    let root = dataset("run");
    let json = root.join("oracle.json");
    eval_forecast::run(Args { json: Some(json.clone()), ..args(&root, "oracle") }).unwrap();
    let r: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(r["format"], eval_forecast::REPORT_FORMAT);
    let o = &r["overall"];
    let states = o["states"].as_u64().unwrap();
    assert!(states >= 3, "{o}");
    assert_eq!(r["states"].as_array().unwrap().len() as u64, states);
    assert!(o["angle_states"].as_u64().unwrap() >= 1, "no state with a subgoal to compare: {o}");
    assert_eq!(o["median_angle_deg"], 0.0, "{o}");
    assert_eq!(o["mean_angle_deg"], 0.0, "{o}");
    assert_eq!(o["median_length_ratio"], 1.0, "{o}");
    assert_eq!(o["grip_agreement"], 1.0, "{o}");
    assert_eq!(o["source_agreement"], 1.0, "{o}");
    assert!(o["moving_px"].as_u64().unwrap() > 0, "nothing moves: {o}");
    assert_eq!(o["epe_moving_px"], 0.0, "{o}");
    assert_eq!(o["faults"], 0);
    assert_eq!(r["per_task"][0]["task"], "pick-red");
    assert_eq!(r["per_task"][0]["states"], o["states"]);
    // the controller's cadence: every k = 2 frames from the first
    let frames: Vec<u64> = r["states"].as_array().unwrap().iter().map(|s| s["frame"].as_u64().unwrap()).collect();
    assert_eq!(frames, (0..states).map(|i| 2 * i).collect::<Vec<_>>());
    // the finger gaps: the oracle's own, and in the exact motion the expert's grasp closes them
    let gap =
        |s: &serde_json::Value, k: &str| s[k].as_array().map(|g| [g[0].as_f64().unwrap(), g[1].as_f64().unwrap()]);
    let rows = r["states"].as_array().unwrap();
    assert!(rows.iter().all(|s| gap(s, "oracle_gap_m") == gap(s, "forecast_gap_m")), "{rows:?}");
    assert!(
        rows.iter().any(|s| gap(s, "oracle_gap_m").is_some_and(|[now, then]| then < now - 0.02)),
        "no forecast closes the fingers on the block: {rows:?}"
    );
    // the block nearest the hand: the oracle's own, and once lifted it moves with the hand
    let held = |s: &serde_json::Value, k: &str| {
        s[k].as_array().map(|h| h.iter().map(|v| v.as_f64().unwrap()).collect::<Vec<_>>())
    };
    assert!(rows.iter().all(|s| held(s, "oracle_held_m") == held(s, "forecast_held_m")), "{rows:?}");
    assert!(
        rows.iter().any(|s| held(s, "oracle_held_m").is_some_and(|h| {
            let leave = (h[1] * h[1] + h[2] * h[2] + h[3] * h[3]).sqrt();
            h[0] <= 0.04 && leave < 0.01 && s["oracle_move_m"].as_f64().unwrap() > 0.02
        })),
        "the block never moves with the hand: {rows:?}"
    );

    let s = evaluate(&args(&root, "student"), false).unwrap();
    let o = &s.overall;
    assert_eq!(o.states as u64, states);
    assert_eq!(o.faults, 0, "{:?}", s.states.iter().filter_map(|r| r.fault.as_ref()).collect::<Vec<_>>());
    let angle = o.mean_angle_deg.unwrap();
    assert!((0.0..=180.0).contains(&angle) && o.median_angle_deg.unwrap().is_finite(), "{o:?}");
    assert!(o.median_length_ratio.unwrap().is_finite() && o.median_length_ratio.unwrap() >= 0.0, "{o:?}");
    assert!((0.0..=1.0).contains(&o.grip_agreement.unwrap()), "{o:?}");
    let epe = o.epe_moving_px.unwrap();
    assert!(epe.is_finite() && epe > 0.0, "a trained model is not the exact motion: {o:?}");
    assert!(o.mean_system2_ms.is_some_and(|m| m > 0.0), "{o:?}");
    let md = s.markdown();
    assert!(md.contains("| pick-red | 1 |") && md.contains("| **all** | 1 |"), "{md}");
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn bad_data_and_unknown_models_are_named_errors() {
    let root = dataset("bad");
    let err = |a: &Args| format!("{:#}", evaluate(a, false).unwrap_err());
    let e = err(&args(&root, "no-such-variant"));
    assert!(e.contains("no system2 model \"no-such-variant\""), "{e}");
    let e = err(&args(&root, "oracle-teacher"));
    assert!(e.contains("oracle-teacher") && e.contains("recorded motion"), "{e}");
    let e = err(&args(&root.join("nothing-here"), "oracle"));
    assert!(e.contains("dataset.json"), "{e}");

    let ep = root.join("pick-red/corner_right/00003");
    ltm_sim::npy::write(ep.join("seg.npy"), &[1, 64, 64], &vec![0i32; 64 * 64]).unwrap();
    let e = err(&args(&root, "oracle"));
    assert!(e.contains("seg.npy") && e.contains("shape [1, 64, 64]"), "{e}");
    std::fs::remove_file(ep.join("depth.npy")).unwrap();
    let e = err(&args(&root, "oracle"));
    assert!(e.contains("depth.npy"), "{e}");
    std::fs::remove_dir_all(&root).ok();
}
