//! Prints a checksum of rendered frames of both domains and several seeds (full 1920×1200
//! frames through [`render_frame_rgb`] and a small `.steer` file through [`synth_to_steer`]),
//! one line per case. Run it before and after a change to the renderer and `diff` the
//! outputs: a refactoring must leave every line unchanged.
//!
//! `cargo run --release -p steerlab-sim --example render_checksums [CONDITION...]` — each
//! argument is a condition preset name (see `Conditions::preset`), `clean` by default.

use std::hash::{Hash, Hasher};

use steerlab_data::{PreprocessConfig, SplitOptions};
use steerlab_sim::{Conditions, Domain, SimConfig, render_frame_rgb, synth_to_steer};

/// FNV-1a, 64 bit: stable across Rust versions and platforms (unlike `DefaultHasher`).
struct Fnv(u64);

impl Hasher for Fnv {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 = (self.0 ^ b as u64).wrapping_mul(0x100_0000_01b3);
        }
    }
}

fn fnv(bytes: &[u8]) -> u64 {
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    bytes.hash(&mut h);
    h.finish()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut names: Vec<String> = std::env::args().skip(1).collect();
    if names.is_empty() {
        names.push("clean".into());
    }
    let dir = tempfile::tempdir()?;
    for name in &names {
        let conditions =
            Conditions::preset(name).ok_or_else(|| format!("unknown preset {name}"))?;
        for domain in [Domain::RightHand, Domain::LeftHand] {
            for (seed, index) in [(1u64, 150usize), (2, 400), (3, 777), (4, 60)] {
                let cfg = SimConfig {
                    domain,
                    seed,
                    frames: index + 1,
                    conditions: conditions.clone(),
                    ..SimConfig::default()
                };
                let (img, _) = render_frame_rgb(&cfg, index)?;
                println!(
                    "{name} {domain} seed {seed} frame {index}: {:016x}",
                    fnv(img.as_raw())
                );
            }
            for seed in [1u64, 5] {
                let cfg = SimConfig {
                    domain,
                    seed,
                    frames: 120,
                    conditions: conditions.clone(),
                    ..SimConfig::default()
                };
                let out = dir.path().join("c.steer");
                synth_to_steer(
                    &cfg,
                    &out,
                    &PreprocessConfig::default(),
                    &SplitOptions::default(),
                    &|_| {},
                )?;
                println!(
                    "{name} {domain} seed {seed} steer 120: {:016x}",
                    fnv(&std::fs::read(&out)?)
                );
            }
        }
    }
    Ok(())
}
