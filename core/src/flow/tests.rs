use super::*;
use super::{dis, image, refine};
use crate::config::{PROFILE_64, PROFILE_128};

/// A smooth colour texture defined everywhere on the plane (so warps need no border handling):
/// sums of oriented sinusoids and Gaussian blobs, values in 0–255.
fn texture(x: f32, y: f32, c: usize) -> f32 {
    let c = c as f32;
    let mut v = 0.0;
    for k in 0..6 {
        let k = k as f32;
        let (fx, fy) = (0.05 + 0.045 * k, 0.11 - 0.017 * k);
        v += (fx * x + fy * y + 1.3 * k + 0.7 * c).sin() * (1.0 / (1.0 + 0.3 * k));
    }
    for (bx, by) in [(20.0, 30.0), (45.0, 15.0), (90.0, 70.0), (60.0, 100.0)] {
        let r2 = (x - bx) * (x - bx) + (y - by) * (y - by);
        v += 1.5 * (-r2 / 60.0).exp();
    }
    (128.0 + 40.0 * v).clamp(0.0, 255.0)
}

/// Renders `H×W×3` bytes with pixel `q` showing the texture at `src(q)`.
fn render(shape: ImageShape, src: impl Fn(f32, f32) -> (f32, f32)) -> Vec<u8> {
    let mut f = vec![0u8; config::frame_len(shape)];
    for y in 0..shape.height {
        for x in 0..shape.width {
            let (sx, sy) = src(x as f32, y as f32);
            for c in 0..3 {
                f[3 * (y * shape.width + x) + c] = texture(sx, sy, c).round() as u8;
            }
        }
    }
    f
}

const PRESETS: [(&str, FlowConfig); 3] =
    [("default", FlowConfig::DEFAULT), ("fast", FlowConfig::FAST), ("ultrafast", FlowConfig::ULTRAFAST)];

fn flow_px(shape: ImageShape, a: &[u8], b: &[u8]) -> Vec<f32> {
    flow_px_with(shape, FlowConfig::DEFAULT, a, b)
}

fn flow_px_with(shape: ImageShape, cfg: FlowConfig, a: &[u8], b: &[u8]) -> Vec<f32> {
    let mut scratch = vec![0.0; scratch_len(shape)];
    let mut fl = DenseFlow::new(shape, cfg, &mut scratch).unwrap();
    let mut out = vec![f32::NAN; config::flow_len(shape)];
    fl.estimate_px(a, b, &mut out).unwrap();
    out
}

/// Mean end-point error against `gt(x, y)`, over pixels at least `margin` from the border.
fn epe(shape: ImageShape, flow: &[f32], margin: usize, gt: impl Fn(f32, f32) -> (f32, f32)) -> f32 {
    let n = shape.pixels();
    let (mut s, mut cnt) = (0.0, 0.0);
    for y in margin..shape.height - margin {
        for x in margin..shape.width - margin {
            let i = y * shape.width + x;
            let (gx, gy) = gt(x as f32, y as f32);
            s += (flow[i] - gx).hypot(flow[n + i] - gy);
            cnt += 1.0;
        }
    }
    s / cnt
}

#[test]
fn recovers_subpixel_translation() {
    for shape in [PROFILE_64, PROFILE_128] {
        for (name, cfg) in PRESETS {
            let (tx, ty) = (2.3, -1.7);
            let a = render(shape, |x, y| (x, y));
            // Target pixel q shows the point at q − t, so reference pixel p appears at p + t.
            let b = render(shape, |x, y| (x - tx, y - ty));
            let f = flow_px_with(shape, cfg, &a, &b);
            let e = epe(shape, &f, 4, |_, _| (tx, ty));
            eprintln!("translation {}: {name} EPE {e:.3}", shape.width);
            assert!(e < 0.12, "{shape:?} {name}: EPE {e}");
        }
    }
}

#[test]
fn recovers_large_translation() {
    let shape = PROFILE_64;
    let (tx, ty) = (-7.5, 5.2);
    let a = render(shape, |x, y| (x, y));
    let b = render(shape, |x, y| (x - tx, y - ty));
    for (name, cfg) in PRESETS {
        let f = flow_px_with(shape, cfg, &a, &b);
        let e = epe(shape, &f, 8, |_, _| (tx, ty));
        eprintln!("large translation: {name} EPE {e:.3}");
        assert!(e < 0.2, "{name}: EPE {e}");
    }
}

#[test]
fn recovers_rotation() {
    let shape = PROFILE_64;
    let (cx, cy) = (31.5, 31.5);
    let th = 6f32.to_radians();
    let (c, s) = (th.cos(), th.sin());
    let a = render(shape, |x, y| (x, y));
    // Target = reference rotated by θ about the centre: q = R(p − c) + c, rendered by R⁻¹.
    let b = render(shape, |x, y| {
        let (dx, dy) = (x - cx, y - cy);
        (cx + c * dx + s * dy, cy - s * dx + c * dy)
    });
    for (name, cfg) in PRESETS {
        let f = flow_px_with(shape, cfg, &a, &b);
        let e = epe(shape, &f, 6, |x, y| {
            let (dx, dy) = (x - cx, y - cy);
            (c * dx - s * dy - dx, s * dx + c * dy - dy)
        });
        eprintln!("rotation: {name} EPE {e:.3}");
        // Patches are translations: without refinement a rotation's field is piecewise flat.
        let bound = if cfg.refine_outer > 0 { 0.3 } else { 0.6 };
        assert!(e < bound, "{name}: EPE {e}");
    }
}

#[test]
fn identical_frames_give_exactly_zero_motion() {
    let shape = PROFILE_64;
    let a = render(shape, |x, y| (x, y));
    for (name, cfg) in PRESETS {
        let f = flow_px_with(shape, cfg, &a, &a);
        assert!(f.iter().all(|&d| d == 0.0), "{name}: max {}", f.iter().fold(0f32, |m, d| m.max(d.abs())));
    }
    let mut scratch = vec![0.0; scratch_len(shape)];
    let mut fl = DenseFlow::new(shape, FlowConfig::DEFAULT, &mut scratch).unwrap();
    let mut enc = vec![f16::ONE; config::flow_len(shape)];
    fl.previous_motion(&a, &a, &mut enc).unwrap();
    assert!(enc.iter().all(|&v| v == f16::from_f32(motion::ZERO_MOTION)));
}

#[test]
fn textureless_and_saturated_frames_stay_finite_and_still() {
    let shape = PROFILE_64;
    let n = config::frame_len(shape);
    let grey = vec![128u8; n];
    let darker = vec![90u8; n];
    let white = vec![255u8; n];
    let black = vec![0u8; n];
    let textured = render(shape, |x, y| (x, y));
    let mut clipped = render(shape, |x, y| (x - 1.0, y));
    clipped.iter_mut().for_each(|v| *v = v.saturating_mul(3));
    let cases: [(&str, &[u8], &[u8], f32); 6] = [
        ("grey/grey", &grey, &grey, 0.0),
        ("grey/darker", &grey, &darker, 0.0),
        ("white/black", &white, &black, 0.0),
        ("black/white", &black, &white, 0.0),
        ("white/textured", &white, &textured, 1e9),
        ("saturated texture", &clipped, &clipped, 0.0),
    ];
    for (name, a, b, bound) in cases {
        for (preset, cfg) in PRESETS {
            let f = flow_px_with(shape, cfg, a, b);
            assert!(f.iter().all(|d| d.is_finite()), "{name} {preset}: non-finite");
            let max = f.iter().fold(0f32, |m, d| m.max(d.abs()));
            assert!(max <= bound, "{name} {preset}: max |d| = {max}");
        }
    }
}

#[test]
fn any_size_runs_and_is_deterministic() {
    for (h, w) in [(1, 1), (1, 7), (5, 3), (17, 9), (37, 128), (128, 128), (64, 100)] {
        let shape = ImageShape { height: h, width: w };
        let a = render(shape, |x, y| (x, y));
        let b = render(shape, |x, y| (x - 1.5, y + 0.5));
        let f1 = flow_px(shape, &a, &b);
        let f2 = flow_px(shape, &a, &b);
        assert!(f1.iter().all(|d| d.is_finite()), "{h}x{w}");
        assert!(f1.iter().zip(&f2).all(|(x, y)| x.to_bits() == y.to_bits()), "{h}x{w} not deterministic");
    }
}

#[test]
fn encoded_output_matches_pixels() {
    let shape = ImageShape { height: 48, width: 64 };
    let a = render(shape, |x, y| (x, y));
    let b = render(shape, |x, y| (x - 3.0, y - 1.0));
    let px = flow_px(shape, &a, &b);
    let mut scratch = vec![0.0; scratch_len(shape)];
    let mut fl = DenseFlow::new(shape, FlowConfig::DEFAULT, &mut scratch).unwrap();
    let mut enc = vec![f16::ZERO; config::flow_len(shape)];
    fl.estimate(&a, &b, &mut enc).unwrap();
    let n = shape.pixels();
    for i in 0..n {
        assert_eq!(enc[i], f16::from_f32(motion::encode(px[i], shape.width)));
        assert_eq!(enc[n + i], f16::from_f32(motion::encode(px[n + i], shape.height)));
    }
}

#[test]
fn wrong_lengths_and_configs_are_named_errors() {
    let shape = PROFILE_64;
    let len = scratch_len(shape);
    let mut short = vec![0.0; len - 1];
    assert_eq!(
        DenseFlow::new(shape, FlowConfig::DEFAULT, &mut short).unwrap_err(),
        Error::Length { slot: Slot::FlowScratch, expected: len, got: len - 1 }
    );
    let mut scratch = vec![0.0; len];
    for bad in [ImageShape { height: 0, width: 8 }, ImageShape { height: 8, width: MAX_SIDE + 1 }] {
        assert!(matches!(DenseFlow::new(bad, FlowConfig::DEFAULT, &mut scratch), Err(Error::Config(_))));
    }
    let bad_cfgs = [
        FlowConfig { patch: 3, ..FlowConfig::DEFAULT },
        FlowConfig { patch: MAX_PATCH + 1, ..FlowConfig::DEFAULT },
        FlowConfig { stride: 1, ..FlowConfig::DEFAULT },
        FlowConfig { stride: 9, ..FlowConfig::DEFAULT },
        FlowConfig { iterations: 0, ..FlowConfig::DEFAULT },
        FlowConfig { finest_level: MAX_LEVELS, ..FlowConfig::DEFAULT },
        FlowConfig { smoothness: f32::NAN, ..FlowConfig::DEFAULT },
        FlowConfig { smoothness: 1e-30, ..FlowConfig::DEFAULT },
        FlowConfig { refine_outer: 17, ..FlowConfig::DEFAULT },
        FlowConfig { still_window: 2, ..FlowConfig::DEFAULT },
        FlowConfig { still_window: MAX_STILL_WINDOW + 2, ..FlowConfig::DEFAULT },
        FlowConfig { still_ssd: f32::NAN, ..FlowConfig::DEFAULT },
    ];
    for cfg in bad_cfgs {
        assert!(matches!(DenseFlow::new(shape, cfg, &mut scratch), Err(Error::Config(_))), "{cfg:?}");
    }
    let mut fl = DenseFlow::new(shape, FlowConfig::DEFAULT, &mut scratch).unwrap();
    let fl_n = config::flow_len(shape);
    let fr_n = config::frame_len(shape);
    let frame = vec![0u8; fr_n];
    let mut out = vec![f16::ZERO; fl_n];
    let other = vec![0u8; config::frame_len(PROFILE_128)];
    assert_eq!(
        fl.estimate(&frame, &other, &mut out),
        Err(Error::Length { slot: Slot::Frame, expected: fr_n, got: other.len() })
    );
    assert_eq!(
        fl.estimate(&frame[..fr_n - 1], &frame, &mut out),
        Err(Error::Length { slot: Slot::Frame, expected: fr_n, got: fr_n - 1 })
    );
    assert_eq!(
        fl.estimate(&frame, &frame, &mut out[..fl_n - 2]),
        Err(Error::Length { slot: Slot::Flow, expected: fl_n, got: fl_n - 2 })
    );
    let mut px = vec![0.0f32; fl_n + 1];
    assert_eq!(
        fl.estimate_px(&frame, &frame, &mut px),
        Err(Error::Length { slot: Slot::Flow, expected: fl_n, got: fl_n + 1 })
    );
}

#[test]
fn noise_and_extreme_frames_stay_finite() {
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut noise = |len: usize| -> Vec<u8> {
        (0..len)
            .map(|_| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 56) as u8
            })
            .collect()
    };
    for (h, w) in [(64, 64), (128, 128), (3, 128), (128, 2)] {
        let shape = ImageShape { height: h, width: w };
        let len = config::frame_len(shape);
        let (a, b) = (noise(len), noise(len));
        // A checkerboard of 0/255 against its one-pixel shift: maximal gradients everywhere.
        let checker: Vec<u8> = (0..len).map(|i| if ((i / 3) % w + (i / 3) / w) % 2 == 0 { 255 } else { 0 }).collect();
        let shifted: Vec<u8> = (0..len).map(|i| 255 - checker[i]).collect();
        for (name, cfg) in PRESETS {
            for (x, y) in [(&a, &b), (&checker, &shifted), (&a, &checker)] {
                let f = flow_px_with(shape, cfg, x, y);
                assert!(f.iter().all(|d| d.is_finite()), "{h}x{w} {name}: non-finite");
                // The search never leaves the image by more than one side.
                assert!(f.iter().all(|d| d.abs() <= 2.0 * MAX_SIDE as f32), "{h}x{w} {name}: runaway");
            }
        }
    }
}

/// The pre-split refinement: plain red-black SOR over row-major planes, the definition the
/// colour-split implementation must reproduce.
#[allow(clippy::too_many_arguments)]
fn refine_reference(
    rf: &[f32],
    tg: &[f32],
    w: usize,
    h: usize,
    u: &mut [f32],
    v: &mut [f32],
    sweeps: usize,
    alpha: f32,
) {
    let grad = |img: &[f32], x: usize, y: usize| {
        let (xl, xr) = (x.saturating_sub(1), (x + 1).min(w - 1));
        let (yu, yd) = (y.saturating_sub(1), (y + 1).min(h - 1));
        let sx = if xr - xl == 2 { 0.5 } else { 1.0 };
        let sy = if yd - yu == 2 { 0.5 } else { 1.0 };
        (sx * (img[y * w + xr] - img[y * w + xl]), sy * (img[yd * w + x] - img[yu * w + x]))
    };
    let n = w * h;
    let warped: Vec<f32> =
        (0..n).map(|p| image::sample(tg, w, h, (p % w) as f32 + u[p], (p / w) as f32 + v[p])).collect();
    let mut coef = vec![[0.0f32; 5]; n];
    for y in 0..h {
        for x in 0..w {
            let p = y * w + x;
            let ((rx, ry), (tx, ty)) = (grad(rf, x, y), grad(&warped, x, y));
            let (ix, iy) = (0.5 * (rx + tx), 0.5 * (ry + ty));
            let iz = warped[p] - rf[p];
            let wd = 1.0 / (iz * iz + 1.0).sqrt();
            let cnt = (x > 0) as u32 + (x + 1 < w) as u32 + (y > 0) as u32 + (y + 1 < h) as u32;
            let ac = alpha * cnt as f32;
            let (a11, a12, a22) = (wd * ix * ix + ac, wd * ix * iy, wd * iy * iy + ac);
            let inv_det = 1.0 / (a11 * a22 - a12 * a12);
            let iz0 = iz - ix * u[p] - iy * v[p];
            coef[p] = [a22 * inv_det, -a12 * inv_det, a11 * inv_det, -wd * ix * iz0, -wd * iy * iz0];
        }
    }
    for _ in 0..sweeps {
        for colour in 0..2 {
            for y in 0..h {
                for x in ((y + colour) % 2..w).step_by(2) {
                    let p = y * w + x;
                    let (mut su, mut sv) = (0.0, 0.0);
                    for (ok, q) in
                        [(x > 0, p.wrapping_sub(1)), (x + 1 < w, p + 1), (y > 0, p.wrapping_sub(w)), (y + 1 < h, p + w)]
                    {
                        if ok {
                            su += u[q];
                            sv += v[q];
                        }
                    }
                    let [i11, i12, i22, b1, b2] = coef[p];
                    let (r1, r2) = (b1 + alpha * su, b2 + alpha * sv);
                    u[p] += 1.6 * (i11 * r1 + i12 * r2 - u[p]);
                    v[p] += 1.6 * (i12 * r1 + i22 * r2 - v[p]);
                }
            }
        }
    }
}

#[test]
fn split_colour_refinement_matches_plain_red_black() {
    for (h, w) in [(64, 64), (37, 90), (2, 2), (1, 5), (5, 1), (7, 3), (3, 8)] {
        let grey = |x: f32, y: f32| 0.299 * texture(x, y, 0) + 0.587 * texture(x, y, 1) + 0.114 * texture(x, y, 2);
        let rf: Vec<f32> = (0..w * h).map(|p| grey((p % w) as f32, (p / w) as f32)).collect();
        let tg: Vec<f32> = (0..w * h).map(|p| grey((p % w) as f32 - 1.3, (p / w) as f32 + 0.6)).collect();
        let u0: Vec<f32> = (0..w * h).map(|p| 1.0 + 0.01 * (p % 7) as f32).collect();
        let v0: Vec<f32> = (0..w * h).map(|p| -0.4 - 0.02 * (p % 5) as f32).collect();
        let (mut ur, mut vr) = (u0.clone(), v0.clone());
        refine_reference(&rf, &tg, w, h, &mut ur, &mut vr, 5, 2.0);
        let (mut u, mut v) = (u0, v0);
        let mut buf = vec![f32::NAN; refine::scratch_len(w, h)];
        refine::refine(&rf, &tg, w, h, &mut u, &mut v, &mut buf, refine::Params { outer: 1, sweeps: 5, alpha: 2.0 });
        let worst = ur.iter().chain(&vr).zip(u.iter().chain(&v)).fold(0f32, |m, (a, b)| m.max((a - b).abs()));
        assert!(worst <= 1e-5, "{h}x{w}: max |Δ| {worst}");
    }
}

/// Patch flows of one search level over `rf`/`tg` (`w × w`) with every patch started at
/// `init`.
fn search_level(rf: &[f32], tg: &[f32], w: usize, init: (f32, f32), zero_start: bool) -> Vec<(f32, f32)> {
    search_level_with(rf, tg, w, init, zero_start, -1.0)
}

fn search_level_with(
    rf: &[f32],
    tg: &[f32],
    w: usize,
    init: (f32, f32),
    zero_start: bool,
    still_ssd: f32,
) -> Vec<(f32, f32)> {
    let (mut gx, mut gy) = (vec![0.0; w * w], vec![0.0; w * w]);
    image::gradients(rf, w, w, &mut gx, &mut gy);
    let lv = dis::Level { rf, tg, w, h: w };
    let grid = dis::Grid::new(w, 8, 4);
    let s = dis::Search { iterations: 6, zero_start, still_ssd, gx: grid, gy: grid };
    let mut patches = vec![f32::NAN; 2 * grid.count * grid.count];
    dis::search(&lv, (&gx, &gy), &s, |_, _| init, &mut patches);
    patches.chunks_exact(2).map(|p| (p[0], p[1])).collect()
}

#[test]
fn zero_start_drops_smeared_motion_only_where_zero_fits_better() {
    let w = 32;
    let textured: Vec<f32> = (0..w * w).map(|p| texture((3 * (p % w)) as f32, (3 * (p / w)) as f32, 0)).collect();
    let init = (5.0, -4.0);
    // A static textured scene started from a wrong (smeared) field: zero fits exactly.
    let with = search_level(&textured, &textured, w, init, true);
    assert!(with.iter().all(|&f| f == (0.0, 0.0)), "{with:?}");
    let without = search_level(&textured, &textured, w, init, false);
    assert!(without.iter().any(|&(u, v)| u.hypot(v) > 1.0), "{without:?}");
    // A flat scene: zero fits no better than the propagated field, which is kept.
    let flat = vec![100.0; w * w];
    let kept = search_level(&flat, &flat, w, init, true);
    assert!(kept.iter().all(|&f| f == init), "{kept:?}");
}

#[test]
fn still_patches_skip_the_search() {
    let w = 32;
    let textured: Vec<f32> = (0..w * w).map(|p| texture((3 * (p % w)) as f32, (3 * (p / w)) as f32, 0)).collect();
    // Without zero_start, a wrong start survives on a static scene unless the patch is still.
    let init = (5.0, -4.0);
    let skipped = search_level_with(&textured, &textured, w, init, false, 0.0);
    assert!(skipped.iter().all(|&f| f == (0.0, 0.0)), "{skipped:?}");
    let searched = search_level_with(&textured, &textured, w, init, false, -1.0);
    assert!(searched.iter().any(|&(u, v)| u.hypot(v) > 1.0), "{searched:?}");
    // A moving scene is not still: its patches are searched and find the motion.
    let moved: Vec<f32> = (0..w * w).map(|p| texture((3 * (p % w)) as f32 - 3.0, (3 * (p / w)) as f32, 0)).collect();
    let found = search_level_with(&textured, &moved, w, (0.0, 0.0), true, 1.0);
    assert!(found.iter().filter(|&&(u, v)| (u - 1.0).hypot(v) < 0.25).count() > found.len() / 2, "{found:?}");
}

#[test]
fn still_test_clears_the_halo_around_a_moving_object_only() {
    // A textured square moves by (3, 2) px over a static, flat background with a faint
    // shading: patch search and densification smear the square's motion onto the background.
    let shape = PROFILE_64;
    let (tx, ty) = (3.0, 2.0);
    let in_square = |x: f32, y: f32| (20.0..40.0).contains(&x) && (20.0..40.0).contains(&y);
    let frame = |dx: f32, dy: f32| {
        let mut f = vec![0u8; config::frame_len(shape)];
        for y in 0..shape.height {
            for x in 0..shape.width {
                let (sx, sy) = (x as f32 - dx, y as f32 - dy);
                for c in 0..3 {
                    let bg = 110.0 + 0.2 * x as f32 + 10.0 * c as f32;
                    let v = if in_square(sx, sy) { texture(3.0 * sx, 3.0 * sy, c) } else { bg };
                    f[3 * (y * shape.width + x) + c] = v.round() as u8;
                }
            }
        }
        f
    };
    let (a, b) = (frame(0.0, 0.0), frame(tx, ty));
    let n = shape.pixels();
    let with = flow_px_with(shape, FlowConfig::FAST, &a, &b);
    let without = flow_px_with(shape, FlowConfig { still_window: 0, ..FlowConfig::FAST }, &a, &b);
    let mag = |f: &[f32], p: usize| f[p].hypot(f[n + p]);
    // The background ring 2–8 px from where the square is in either frame.
    let square_near = |x: f32, y: f32, r: f32| {
        let box_near = |x0: f32, y0: f32| (x0 - r..x0 + 20.0 + r).contains(&x) && (y0 - r..y0 + 20.0 + r).contains(&y);
        box_near(20.0, 20.0) || box_near(20.0 + tx, 20.0 + ty)
    };
    let (mut halo_with, mut halo_without, mut ring_n) = (0.0f32, 0.0f32, 0.0f32);
    let (mut inside_err, mut inside_n) = (0.0f32, 0.0f32);
    for p in 0..n {
        let (x, y) = ((p % shape.width) as f32, (p / shape.width) as f32);
        if square_near(x, y, 8.0) && !square_near(x, y, 2.0) {
            halo_with += mag(&with, p);
            halo_without += mag(&without, p);
            ring_n += 1.0;
        }
        if (24.0..36.0).contains(&x) && (24.0..36.0).contains(&y) {
            inside_err += (with[p] - tx).hypot(with[n + p] - ty);
            inside_n += 1.0;
        }
    }
    let (halo_with, halo_without) = (halo_with / ring_n, halo_without / ring_n);
    eprintln!("halo mean |d| {halo_with} with the test, {halo_without} without; inside EPE {}", inside_err / inside_n);
    assert!(halo_without > 0.5, "the scene should smear motion without the test: {halo_without}");
    assert!(halo_with < 0.25 * halo_without, "halo {halo_with} vs {halo_without}");
    assert!(inside_err / inside_n < 0.3, "moving texture lost: EPE {}", inside_err / inside_n);
}

#[test]
fn still_test_keeps_exact_zero_on_identical_frames_and_handles_thin_images() {
    for (h, w) in [(1, 1), (1, 9), (9, 1), (2, 2), (5, 3), (64, 64)] {
        let shape = ImageShape { height: h, width: w };
        let a = render(shape, |x, y| (x, y));
        let b = render(shape, |x, y| (x - 1.0, y + 0.5));
        for window in [1, 3, MAX_STILL_WINDOW] {
            let cfg = FlowConfig { still_window: window, ..FlowConfig::FAST };
            let same = flow_px_with(shape, cfg, &a, &a);
            assert!(same.iter().all(|&d| d == 0.0), "{h}x{w} window {window}");
            let moved = flow_px_with(shape, cfg, &a, &b);
            assert!(moved.iter().all(|d| d.is_finite()), "{h}x{w} window {window}");
        }
    }
}

#[test]
fn separable_upsampling_matches_the_bilinear_definition() {
    // Fine pixel x sits at coarse (x − ½)/2; its value is the clamped bilinear mix, doubled.
    let reference = |s: &[f32], sw: usize, sh: usize, x: usize, y: usize| {
        let taps = |x: usize, n: usize| -> (usize, usize, f32) {
            let i = x / 2;
            if x.is_multiple_of(2) {
                (i.saturating_sub(1), i.min(n - 1), 0.25)
            } else {
                (i.min(n - 1), (i + 1).min(n - 1), 0.75)
            }
        };
        let ((c0, c1, wx), (r0, r1, wy)) = (taps(x, sw), taps(y, sh));
        let top = wx * s[r0 * sw + c0] + (1.0 - wx) * s[r0 * sw + c1];
        let bot = wx * s[r1 * sw + c0] + (1.0 - wx) * s[r1 * sw + c1];
        2.0 * (wy * top + (1.0 - wy) * bot)
    };
    for (sw, sh, dw, dh) in
        [(1, 1, 1, 2), (1, 1, 2, 1), (3, 2, 5, 4), (4, 3, 8, 5), (16, 16, 32, 32), (64, 19, 128, 37)]
    {
        let su: Vec<f32> = (0..sw * sh).map(|p| (p as f32 * 0.37).sin() * 5.0).collect();
        let sv: Vec<f32> = (0..sw * sh).map(|p| (p as f32 * 0.11).cos() * 3.0).collect();
        let (mut du, mut dv) = (vec![f32::NAN; dw * dh], vec![f32::NAN; dw * dh]);
        image::upsample_flow(&su, &sv, sw, sh, &mut du, &mut dv, dw, dh);
        for y in 0..dh {
            for x in 0..dw {
                let (eu, ev) = (reference(&su, sw, sh, x, y), reference(&sv, sw, sh, x, y));
                let p = y * dw + x;
                assert!((du[p] - eu).abs() < 1e-4 && (dv[p] - ev).abs() < 1e-4, "{sw}x{sh}→{dw}x{dh} at ({x}, {y})");
            }
        }
    }
}

#[test]
fn branch_free_taps_match_clamped_sampling() {
    for (w, h) in [(2, 2), (5, 3), (64, 64)] {
        let img: Vec<f32> = (0..w * h).map(|p| texture((p % w) as f32 * 2.0, (p / w) as f32 * 2.0, 1)).collect();
        let taps = image::Taps::new(&img, w, h).unwrap();
        let pts = [(-3.0, 0.5), (0.0, 0.0), (0.25, 0.75), ((w - 1) as f32, (h - 1) as f32), (w as f32 + 4.0, -1.0)];
        for (x, y) in pts.into_iter().chain((0..50).map(|k| (k as f32 * 0.173 - 1.0, k as f32 * 0.091 - 0.5))) {
            let (a, b) = (taps.at(x, y), image::sample(&img, w, h, x, y));
            assert!((a - b).abs() < 1e-3, "{w}x{h} at ({x}, {y}): {a} vs {b}");
        }
        assert!(taps.at(f32::NAN, f32::NAN).is_finite());
    }
    assert!(image::Taps::new(&[1.0], 1, 1).is_none());
}
