//! Writes one frame of every condition preset (`Conditions::preset`) as PNG contact sheets to a
//! folder (default `/tmp/conditions`): `full.png` (native frames scaled to 480×300) and
//! `prepared.png` (the prepared 200×66 frames the lane detector sees, scaled 2×), presets in
//! the order of `steerlab_sim::PRESETS`, two per row.
//!
//! `cargo run --release -p steerlab-sim --example condition_frames [DIR] [SEED] [FRAME]`

use std::path::PathBuf;

use image::{RgbImage, imageops};
use steerlab_data::{PreprocessConfig, Preprocessor};
use steerlab_sim::{Conditions, Domain, PRESETS, SimConfig, render_frame_rgb};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = args
        .next()
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/conditions"));
    let seed: u64 = args.next().map_or(Ok(2), |s| s.parse())?;
    let index: usize = args.next().map_or(Ok(400), |s| s.parse())?;
    std::fs::create_dir_all(&out)?;
    let (fw, fh, pw, ph) = (480u32, 300u32, 400u32, 132u32);
    let rows = PRESETS.len().div_ceil(2) as u32;
    let mut full = RgbImage::new(2 * fw, rows * fh);
    let mut prep = RgbImage::new(2 * pw, rows * ph);
    for (k, name) in PRESETS.iter().enumerate() {
        let cfg = SimConfig {
            domain: if k % 4 < 2 {
                Domain::RightHand
            } else {
                Domain::LeftHand
            },
            seed,
            frames: index + 1,
            conditions: Conditions::preset(name).expect("a preset"),
            ..SimConfig::default()
        };
        let (img, _) = render_frame_rgb(&cfg, index)?;
        let (x, y) = ((k as u32 % 2), (k as u32 / 2));
        let small = imageops::resize(&img, fw, fh, imageops::FilterType::Triangle);
        imageops::replace(&mut full, &small, (x * fw) as i64, (y * fh) as i64);
        let p = Preprocessor::new().crop_resize(&img, &PreprocessConfig::default());
        let p2 = imageops::resize(&p, pw, ph, imageops::FilterType::Nearest);
        imageops::replace(&mut prep, &p2, (x * pw) as i64, (y * ph) as i64);
        println!("{k}: {name} ({})", cfg.domain);
    }
    full.save(out.join("full.png"))?;
    prep.save(out.join("prepared.png"))?;
    Ok(())
}
