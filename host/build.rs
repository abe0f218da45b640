//! Puts the directory of the libmujoco that `ltm-sim` provisioned into the rpath of this
//! package's binaries (a dependency's link arguments do not reach them), so `host` runs
//! without `LD_LIBRARY_PATH`.

fn main() {
    println!("cargo::rerun-if-env-changed=DEP_LTM_MUJOCO_LIBDIR");
    if let Ok(dir) = std::env::var("DEP_LTM_MUJOCO_LIBDIR") {
        println!("cargo::rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
