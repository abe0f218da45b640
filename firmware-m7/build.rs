//! Puts `memory.x` on the linker's path and embeds the canned recording named by `LTM_CANNED`
//! (written by `ltm-firmware-sim --record-canned FILE`) in flash.
use std::path::PathBuf;

fn main() {
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap());
    std::fs::copy("memory.x", out.join("memory.x")).unwrap();
    println!("cargo:rustc-link-search={}", out.display());
    println!("cargo:rerun-if-changed=memory.x");
    println!("cargo:rerun-if-env-changed=LTM_CANNED");
    let canned = std::env::var("LTM_CANNED").unwrap_or_else(|_| {
        panic!("set LTM_CANNED to a recording: ltm-firmware-sim --profile mcu --world synthetic --record-canned FILE")
    });
    let canned = std::fs::canonicalize(&canned).unwrap_or_else(|e| panic!("LTM_CANNED={canned}: {e}"));
    println!("cargo:rerun-if-changed={}", canned.display());
    println!("cargo:rustc-env=LTM_CANNED_PATH={}", canned.display());
}
