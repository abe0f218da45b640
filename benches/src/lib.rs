//! Shared set-up for the criterion benches: model paths and deterministic inputs.
//! Run them with `cargo bench -p ltm-benches`.

use std::path::PathBuf;

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// A deterministic RGB frame (gradients plus a bright square), `h × w × 3` bytes.
pub fn frame(h: usize, w: usize) -> Vec<u8> {
    let mut f = Vec::with_capacity(h * w * 3);
    for y in 0..h {
        for x in 0..w {
            let sq = x > w / 4 && x < w / 2 && y > h / 3 && y < h / 2;
            f.extend_from_slice(&[(x * 255 / w) as u8, (y * 255 / h) as u8, if sq { 250 } else { 30 }]);
        }
    }
    f
}
