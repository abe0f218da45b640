//! Provisions MuJoCo for `mujoco-rs` inside the normal cargo build.
//!
//! `mujoco-rs` links `-lmujoco` from `MUJOCO_DYNAMIC_LINK_DIR` (set in `.cargo/config.toml`
//! to `host/sim/mujoco/`, whose `libmujoco.so` is a committed one-line linker script
//! `INPUT(libmujoco.so.3.17.0)`). This script puts the real library into a cache directory,
//! adds that directory to the link search path and to the rpath of this package's
//! binaries, and hands it to dependents as `DEP_LTM_MUJOCO_LIBDIR` so their build scripts
//! can set the rpath of theirs (a dependency's link arguments do not reach a dependent's
//! binaries).
//!
//! Source of the library, first that applies:
//! 1. `LTM_MUJOCO_LIB_DIR`: a directory that already holds `libmujoco.so.3.17.0`;
//! 2. the cache `<target dir>/mujoco-3.17.0/` from an earlier build;
//! 3. the official `mujoco==3.17.0` wheel from PyPI (or the file `LTM_MUJOCO_WHEEL`),
//!    fetched with `python3 -m pip download --require-hashes` and unpacked with Python's
//!    `zipfile`; only `libmujoco.so.3.17.0` is kept.
//!
//! The wheel and the library are both checked against pinned SHA-256 digests.

use std::env;
use std::fs;
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, exit};

use sha2::{Digest, Sha256};

const VERSION: &str = "3.17.0";
const LIB_NAME: &str = "libmujoco.so.3.17.0";
const LIB_SHA256: &str = "23496b023ee80fb61ab71167e94bc649f9941710fde96b18bb8204fb332523ad";
/// The CPython 3.11 manylinux x86_64 wheel; its libmujoco is the same in every CPython wheel,
/// so the pip tags below are pinned to it whatever Python runs pip.
const WHEEL_SHA256: &str = "d66928d86a2d1b601bbaa4dc11db50214d17d5301bb8afd84721313b67ff0874";
const HELP: &str = "ltm-sim fetches MuJoCo 3.17.0 from PyPI with `python3 -m pip` during the build. \
Install Python 3 with pip (Debian/Ubuntu: `apt-get install -y python3 python3-pip`), or set \
LTM_MUJOCO_LIB_DIR to a directory holding libmujoco.so.3.17.0, or LTM_MUJOCO_WHEEL to a \
downloaded mujoco-3.17.0 wheel.";

fn fail(msg: &str) -> ! {
    eprintln!("\nerror: {msg}\n\n{HELP}\n");
    exit(1);
}

fn sha256_file(path: &Path) -> std::io::Result<String> {
    let mut f = fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        let n = f.read(&mut buf)?;
        if n == 0 {
            break;
        }
        h.update(&buf[..n]);
    }
    Ok(h.finalize().iter().map(|b| format!("{b:02x}")).collect())
}

fn is_good_lib(path: &Path) -> bool {
    path.is_file() && sha256_file(path).is_ok_and(|d| d == LIB_SHA256)
}

fn run(cmd: &mut Command, what: &str) -> Result<(), String> {
    match cmd.output() {
        Err(e) => Err(format!("could not run {what}: {e}")),
        Ok(o) if !o.status.success() => Err(format!(
            "{what} failed ({}):\n{}{}",
            o.status,
            String::from_utf8_lossy(&o.stdout),
            String::from_utf8_lossy(&o.stderr)
        )),
        Ok(_) => Ok(()),
    }
}

fn download_wheel(work: &Path) -> Result<PathBuf, String> {
    if let Ok(w) = env::var("LTM_MUJOCO_WHEEL") {
        return Ok(PathBuf::from(w));
    }
    run(Command::new("python3").arg("--version"), "`python3`")
        .map_err(|e| format!("{e}\n(python3 was not found on PATH)"))?;
    run(Command::new("python3").args(["-m", "pip", "--version"]), "`python3 -m pip`")
        .map_err(|e| format!("{e}\n(pip is not installed for python3)"))?;
    let req = work.join("requirements.txt");
    fs::write(&req, format!("mujoco=={VERSION} --hash=sha256:{WHEEL_SHA256}\n"))
        .map_err(|e| format!("writing {}: {e}", req.display()))?;
    run(
        Command::new("python3")
            .args(["-m", "pip", "download", "--no-deps", "--only-binary", ":all:", "--require-hashes"])
            .args(["--python-version", "3.11", "--implementation", "cp", "--abi", "cp311"])
            .args(["--platform", "manylinux_2_28_x86_64", "--disable-pip-version-check", "-q", "-r"])
            .arg(&req)
            .arg("-d")
            .arg(work),
        &format!("downloading the mujoco=={VERSION} wheel from PyPI (`python3 -m pip download`)"),
    )?;
    let wheel = fs::read_dir(work)
        .map_err(|e| format!("listing {}: {e}", work.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|p| p.extension().is_some_and(|x| x == "whl"))
        .ok_or_else(|| format!("pip reported success but left no wheel in {}", work.display()))?;
    Ok(wheel)
}

fn provision(cache: &Path) -> Result<(), String> {
    fs::create_dir_all(cache).map_err(|e| format!("creating {}: {e}", cache.display()))?;
    let work = cache.join(format!(".fetch-{}", std::process::id()));
    let _ = fs::remove_dir_all(&work);
    fs::create_dir_all(&work).map_err(|e| format!("creating {}: {e}", work.display()))?;
    let result = (|| {
        let wheel = download_wheel(&work)?;
        let digest = sha256_file(&wheel).map_err(|e| format!("reading {}: {e}", wheel.display()))?;
        if digest != WHEEL_SHA256 {
            return Err(format!("{} has SHA-256 {digest}, expected {WHEEL_SHA256}", wheel.display()));
        }
        let tmp = work.join(LIB_NAME);
        run(
            Command::new("python3")
                .arg("-c")
                .arg(
                    "import shutil, sys, zipfile\n\
                     with zipfile.ZipFile(sys.argv[1]) as z, z.open(sys.argv[2]) as s, open(sys.argv[3], 'wb') as d:\n\
                     \x20   shutil.copyfileobj(s, d)\n",
                )
                .arg(&wheel)
                .arg(format!("mujoco/{LIB_NAME}"))
                .arg(&tmp),
            "unpacking libmujoco from the wheel (python3 zipfile)",
        )?;
        let digest = sha256_file(&tmp).map_err(|e| format!("reading {}: {e}", tmp.display()))?;
        if digest != LIB_SHA256 {
            return Err(format!("{LIB_NAME} from the wheel has SHA-256 {digest}, expected {LIB_SHA256}"));
        }
        fs::rename(&tmp, cache.join(LIB_NAME)).map_err(|e| format!("moving {LIB_NAME} into {}: {e}", cache.display()))
    })();
    let _ = fs::remove_dir_all(&work);
    result
}

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=LTM_MUJOCO_LIB_DIR");
    println!("cargo::rerun-if-env-changed=LTM_MUJOCO_WHEEL");
    if env::var("CARGO_CFG_TARGET_OS").as_deref() != Ok("linux")
        || env::var("CARGO_CFG_TARGET_ARCH").as_deref() != Ok("x86_64")
    {
        fail("ltm-sim provisions MuJoCo only for x86_64 Linux targets");
    }

    let dir = if let Ok(d) = env::var("LTM_MUJOCO_LIB_DIR") {
        let d = PathBuf::from(d);
        if !is_good_lib(&d.join(LIB_NAME)) {
            fail(&format!("LTM_MUJOCO_LIB_DIR={} holds no {LIB_NAME} with SHA-256 {LIB_SHA256}", d.display()));
        }
        d
    } else {
        let out = PathBuf::from(env::var("OUT_DIR").unwrap_or_else(|_| fail("cargo did not set OUT_DIR")));
        // OUT_DIR is <target>/<profile>/build/<pkg>-<hash>/out.
        let target = out.ancestors().nth(4).unwrap_or_else(|| fail("unexpected OUT_DIR layout"));
        let cache = target.join(format!("mujoco-{VERSION}"));
        if !is_good_lib(&cache.join(LIB_NAME))
            && let Err(e) = provision(&cache)
        {
            fail(&e);
        }
        cache
    };
    let dir = dir.canonicalize().unwrap_or(dir);
    println!("cargo::rerun-if-changed={}", dir.join(LIB_NAME).display());
    println!("cargo::rustc-link-search=native={}", dir.display());
    println!("cargo::rustc-link-arg=-Wl,-rpath,{}", dir.display());
    println!("cargo::metadata=libdir={}", dir.display());
}
