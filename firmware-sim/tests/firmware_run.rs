//! The firmware image runs its cycles with the allocator locked after init.

use std::process::Command;

#[test]
fn runs_with_zero_allocations_after_init_and_prints_memory_map() {
    let out = Command::new(env!("CARGO_BIN_EXE_ltm-firmware-sim")).output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "exit {:?}\n{stdout}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    assert!(stdout.contains("memory map (64x64 profile)"), "{stdout}");
    assert!(stdout.contains("total                      119552 B"), "{stdout}");
    assert!(stdout.contains("ran 10/10 System-2 cycles"), "{stdout}");
    assert!(stdout.contains("allocations after init: 0"), "{stdout}");
}

#[test]
fn an_allocation_after_init_aborts_the_image() {
    let out = Command::new(env!("CARGO_BIN_EXE_ltm-firmware-sim")).arg("--selftest-alloc-after-init").output().unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the guard let an allocation through:\n{stdout}");
    assert!(!stdout.contains("guard failed"), "{stdout}");
    assert!(stderr.contains("memory allocation of 64 bytes failed"), "{stderr}");
}
