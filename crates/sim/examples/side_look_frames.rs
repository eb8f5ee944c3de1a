//! Writes the four (side, look) combinations of one shared world as the figures of
//! `docs/conventions.md` ("Simulator worlds: side and look"): seed 3, frame 40, prepared
//! 200×66 and shown 2×, to a folder (default `docs/figures`).
//!
//! `cargo run --release -p steerlab-sim --example side_look_frames -- [OUT_DIR]`

use std::path::PathBuf;

use steerlab_data::{PreprocessConfig, Preprocessor};
use steerlab_sim::{Domain, Look, SimConfig, render_frame_rgb};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("docs/figures"));
    std::fs::create_dir_all(&out)?;
    let index = 40;
    for side in Domain::ALL {
        for look in Look::ALL {
            let cfg = SimConfig {
                domain: side,
                seed: 3,
                frames: index + 1,
                shared_world: true,
                ..SimConfig::default()
            }
            .with_look(look);
            let (img, info) = render_frame_rgb(&cfg, index)?;
            let prep = Preprocessor::new().crop_resize(&img, &PreprocessConfig::default());
            let big =
                image::imageops::resize(&prep, 400, 132, image::imageops::FilterType::Nearest);
            let path = out.join(format!("side-look-{side}-{look}.png"));
            big.save(&path)?;
            println!(
                "{}: steering {:.2} deg, lane offset {:.2} m",
                path.display(),
                info.steering_deg,
                info.lane_offset_m
            );
        }
    }
    Ok(())
}
