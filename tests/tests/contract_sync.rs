//! `models/ltm_contract.py` (what exporters and training use) agrees with `core/src/config.rs`.

use ltm_core::config as c;
use ltm_tests::repo;

fn python_constants() -> Vec<(String, String)> {
    let text = std::fs::read_to_string(repo().join("models/ltm_contract.py")).unwrap();
    text.lines()
        .filter_map(|raw| {
            // only top-level bindings: an indented line belongs to a class or function
            if raw.starts_with(char::is_whitespace) {
                return None;
            }
            let l = raw.split('#').next()?.trim();
            let (k, v) = l.split_once(" = ")?;
            (k.chars().all(|ch| ch.is_ascii_uppercase() || ch.is_ascii_digit() || ch == '_') && !k.is_empty())
                .then(|| (k.to_string(), v.trim().to_string()))
        })
        .collect()
}

#[test]
fn every_shared_constant_matches() {
    let py = python_constants();
    let get = |k: &str| {
        py.iter().rev().find(|(n, _)| n == k).map(|(_, v)| v.clone()).unwrap_or_else(|| panic!("{k} missing"))
    };
    let ints: [(&str, usize); 17] = [
        ("UNET_NOISY_FLOW_AT", c::UNET_NOISY_FLOW_AT),
        ("UNET_RGB_AT", c::UNET_RGB_AT),
        ("UNET_PREV_FLOW_AT", c::UNET_PREV_FLOW_AT),
        ("VIT_FLOW_AT", c::VIT_FLOW_AT),
        ("VIT_START_RGB_AT", c::VIT_START_RGB_AT),
        ("VIT_CURRENT_RGB_AT", c::VIT_CURRENT_RGB_AT),
        ("PROFILE_64", c::PROFILE_64.width),
        ("PROFILE_128", c::PROFILE_128.width),
        ("FLOW_CHANNELS", c::FLOW_CHANNELS),
        ("RGB_CHANNELS", c::RGB_CHANNELS),
        ("UNET_IN_CHANNELS", c::UNET_IN_CHANNELS),
        ("UNET_OUT_CHANNELS", c::UNET_OUT_CHANNELS),
        ("TEXT_EMBED_DIM", c::TEXT_EMBED_DIM),
        ("TEXT_TOKENS", c::TEXT_TOKENS),
        ("VIT_IN_CHANNELS", c::VIT_IN_CHANNELS),
        ("ACTION_DIM", c::ACTION_DIM),
        ("TEACHER_DDIM_STEPS", c::TEACHER_DDIM_STEPS),
    ];
    for (k, v) in ints {
        assert_eq!(get(k).parse::<usize>().unwrap(), v, "{k}");
    }
    assert_eq!(get("TRAIN_TIMESTEPS").parse::<u32>().unwrap(), c::TRAIN_TIMESTEPS);
    for (k, v) in [("MOTION_RANGE", c::MOTION_RANGE), ("BETA_START", c::BETA_START), ("BETA_END", c::BETA_END)] {
        assert_eq!(get(k).parse::<f32>().unwrap(), v, "{k}");
    }
    let names = format!("({:?}, {:?}, {:?})", c::unet_io::SAMPLE, c::unet_io::TIMESTEP, c::unet_io::TEXT);
    assert_eq!(get("UNET_INPUTS"), names);
    assert_eq!(get("UNET_OUTPUT"), format!("{:?}", c::unet_io::OUT));
    assert_eq!(get("VIT_INPUT"), format!("{:?}", c::vit_io::INPUT));
    assert_eq!(get("VIT_OUTPUT"), format!("{:?}", c::vit_io::OUT));
}
