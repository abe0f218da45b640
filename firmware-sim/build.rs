//! Puts the directory of the libmujoco that `ltm-sim` provisioned into the rpath of the
//! binary (as `host/build.rs` does), so it runs without `LD_LIBRARY_PATH`.

fn main() {
    println!("cargo::rerun-if-env-changed=DEP_LTM_MUJOCO_LIBDIR");
    if let Ok(dir) = std::env::var("DEP_LTM_MUJOCO_LIBDIR") {
        println!("cargo::rustc-link-arg-bins=-Wl,-rpath,{dir}");
    }
}
