//! Fuzz target: the experiment definition (`steerlab experiment CONFIG.toml`): parsing over the
//! defaults, validation, and printing (`--print-config`) of whatever is accepted, which must
//! parse back to the same configuration (`steerlab_study::ExperimentConfig`, which builds
//! without libtorch).
#![no_main]

use libfuzzer_sys::fuzz_target;
use steerlab_study::config;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let path = std::path::Path::new("fuzz.toml");
    let Ok(cfg) = config::ExperimentConfig::parse(text, path) else {
        return;
    };
    let printed = cfg.to_toml();
    let back = config::ExperimentConfig::parse(&printed, path)
        .unwrap_or_else(|e| panic!("--print-config output does not parse back: {e:#}\n{printed}"));
    assert_eq!(back, cfg, "{printed}");
});
