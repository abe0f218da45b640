//! The firmware image: memory map, zero control-task allocations after init, the guard, every
//! injected fault detected and answered with its defined response, golden files.
//!
//! All runs use the synthetic world (no MuJoCo) and the `mcu` profile with the scripted
//! co-processor, so they are deterministic; no assertion looks at a time.

use std::path::Path;
use std::process::{Command, Output};

fn run(args: &[&str]) -> (Output, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_ltm-firmware-sim")).args(args).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    (out, stdout)
}

fn ok(args: &[&str]) -> String {
    let (out, stdout) = run(args);
    assert!(out.status.success(), "exit {:?}\n{stdout}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    assert!(!stdout.contains("panicked"), "{stdout}");
    stdout
}

const BASE: [&str; 6] = ["--profile", "mcu", "--world", "synthetic", "--seed", "7"];

fn with_fault(fault: &str, extra: &[&str]) -> String {
    let mut a: Vec<&str> = BASE.to_vec();
    a.extend(["--fault", fault]);
    if !extra.contains(&"--max-ticks") {
        a.extend(["--max-ticks", "300"]);
    }
    a.extend(extra);
    ok(&a)
}

/// The number after `name` in the fault-counter block.
fn counter(stdout: &str, name: &str) -> u64 {
    let block = stdout.split("fault counters").nth(1).unwrap();
    let line = block.lines().find(|l| l.trim_start().starts_with(&format!("{name} "))).unwrap();
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// `name=N` in the responses line.
fn response(stdout: &str, name: &str) -> u64 {
    let line = stdout.lines().find(|l| l.trim_start().starts_with("responses:")).unwrap();
    let item = line.split_whitespace().find(|w| w.starts_with(&format!("{name}="))).unwrap();
    item.split('=').nth(1).unwrap().parse().unwrap()
}

fn others_zero(stdout: &str, except: &str) {
    for k in ["drop-frames", "stale-frames", "corrupt-frames", "nan-model", "coproc-silent", "saturation"] {
        if k != except {
            assert_eq!(counter(stdout, k), 0, "{k} without injection:\n{stdout}");
        }
    }
}

#[test]
fn runs_with_zero_allocations_after_init_and_prints_map_table_and_counters() {
    for profile in ["mcu", "edge"] {
        let s = ok(&["--profile", profile, "--world", "synthetic", "--seed", "7", "--max-ticks", "120"]);
        assert!(s.contains(&format!("memory map ({profile} profile, 64x64)")), "{s}");
        assert!(s.contains("total (static)"), "{s}");
        assert!(s.contains("deadline table"), "{s}");
        assert!(s.contains("tick (total)") && s.contains("system2"), "{s}");
        assert!(s.contains("fault counters"), "{s}");
        assert!(s.contains("allocations after init: 0"), "{s}");
        others_zero(&s, "");
    }
}

#[test]
fn an_allocation_in_the_control_task_after_init_aborts_the_image() {
    let mut a = BASE.to_vec();
    a.push("--selftest-alloc-after-init");
    let (out, stdout) = run(&a);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the guard let an allocation through:\n{stdout}");
    assert!(stdout.contains("init done"), "{stdout}");
    assert!(!stdout.contains("guard failed"), "{stdout}");
    assert!(stderr.contains("memory allocation of 64 bytes failed"), "{stderr}");
}

#[test]
fn dropped_frames_reuse_the_last_frame_or_hold() {
    let s = with_fault("drop-frames:0.3", &[]);
    assert!(counter(&s, "drop-frames") > 10, "{s}");
    assert!(response(&s, "reuse-frame") > 0, "{s}");
    others_zero(&s, "drop-frames");
    // frames every 2 ticks and a 40 ms staleness bound: a long gap must hold
    let s = with_fault("drop-frames:0.5", &["--camera-every", "2", "--stale-ms", "40"]);
    assert!(counter(&s, "drop-frames") > 0 && response(&s, "hold") > 3, "{s}");
}

#[test]
fn stale_frames_are_discarded_and_hold() {
    let s = with_fault("stale-frames:0.2", &[]);
    let n = counter(&s, "stale-frames");
    assert!(n > 10, "{s}");
    // every stale frame holds its tick (plus the startup ticks)
    assert!(response(&s, "hold") >= n, "{s}");
    others_zero(&s, "stale-frames");
}

#[test]
fn corrupted_frames_fail_the_crc_and_hold() {
    let s = with_fault("corrupt-frames:0.2", &[]);
    let n = counter(&s, "corrupt-frames");
    assert!(n > 10, "{s}");
    assert!(response(&s, "hold") >= n, "{s}");
    others_zero(&s, "corrupt-frames");
}

#[test]
fn nan_forecasts_are_rejected_and_hold() {
    let s = with_fault("nan-model:0.5", &[]);
    let n = counter(&s, "nan-model");
    assert!(n > 3, "{s}");
    assert!(s.contains(&format!("non-finite {n}")), "link and firmware agree:\n{s}");
    assert!(response(&s, "hold") >= n, "{s}");
    others_zero(&s, "nan-model");
}

#[test]
fn a_silent_coprocessor_keeps_the_forecast_then_slows_down_then_stops() {
    // silent from the first tick on, for good: no forecast ever → the loop only holds
    let s = with_fault("coproc-silent:1", &[]);
    assert!(counter(&s, "coproc-silent") > 0, "{s}");
    assert!(s.contains("acted 0,"), "{s}");
    // silent bursts during the episode: keep, slow down, stop, all seen
    let s = with_fault(
        "coproc-silent:0.01",
        &["--max-ticks", "500", "--link-timeout-ms", "500", "--max-age-ms", "1000", "--stop-age-ms", "2000"],
    );
    assert!(counter(&s, "coproc-silent") > 0, "{s}");
    for r in ["keep-forecast", "slow-down", "stop"] {
        assert!(response(&s, r) > 0, "{r}:\n{s}");
    }
    others_zero(&s, "coproc-silent");
}

#[test]
fn a_saturated_actuator_is_detected_and_slows_down() {
    let s = with_fault("saturation:0.03", &[]);
    assert!(counter(&s, "saturation") > 0, "{s}");
    assert!(response(&s, "slow-down") > 0, "{s}");
    others_zero(&s, "saturation");
}

#[test]
fn all_faults_at_once_no_panic_and_no_allocation() {
    let s = with_fault(
        "drop-frames:0.1,stale-frames:0.05,corrupt-frames:0.05,nan-model:0.2,coproc-silent:0.005,saturation:0.02",
        &["--max-ticks", "500"],
    );
    assert!(s.contains("allocations after init: 0"), "{s}");
    for k in ["drop-frames", "stale-frames", "corrupt-frames", "nan-model", "saturation"] {
        assert!(counter(&s, k) > 0, "{k}:\n{s}");
    }
}

#[test]
fn bad_fault_lists_are_refused_by_name() {
    let mut a = BASE.to_vec();
    a.extend(["--fault", "gremlins:0.1"]);
    let (out, _) = run(&a);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown fault"));
}

/// rtic-style golden files: `LTM_BLESS=1 cargo test -p ltm-firmware-sim --test firmware_run`
/// (or the binary's `--bless`) rewrites them.
#[test]
fn golden_memory_map_and_summary() {
    let golden = Path::new(env!("CARGO_MANIFEST_DIR")).join("golden");
    let args = [
        "--profile",
        "mcu",
        "--world",
        "synthetic",
        "--seed",
        "7",
        "--fault",
        "drop-frames:0.05,stale-frames:0.02,corrupt-frames:0.02,nan-model:0.1,coproc-silent:0.003,saturation:0.01",
    ];
    let bless = std::env::var_os("LTM_BLESS").is_some();
    let mut a = args.to_vec();
    if bless {
        a.push("--bless");
    }
    let s = ok(&a);
    let map = s
        .lines()
        .skip_while(|l| !l.starts_with("memory map"))
        .take_while(|l| !l.starts_with("fault response"))
        .collect::<Vec<_>>()
        .join("\n");
    let summary = s
        .lines()
        .skip_while(|l| *l != "== summary ==")
        .take_while(|l| *l != "== end summary ==")
        .chain(["== end summary =="])
        .collect::<Vec<_>>()
        .join("\n");
    for (file, got) in [("mcu-synthetic-seed7.memory.txt", map), ("mcu-synthetic-seed7.summary.txt", summary)] {
        let want = std::fs::read_to_string(golden.join(file))
            .unwrap_or_else(|e| panic!("{file}: {e}; run with LTM_BLESS=1 to create it"));
        assert_eq!(
            want.trim_end(),
            got.trim_end(),
            "{file} differs; LTM_BLESS=1 regenerates it after a deliberate change"
        );
    }
}
