//! Writes sample frames of both domains (and a mirrored one, and a prepared 200×66 frame
//! scaled up) as PNG to a folder (default `/tmp/simframes`), with the ground-truth lanes drawn
//! on copies suffixed `_lanes`.

use std::path::PathBuf;

use steerlab_data::{PreprocessConfig, Preprocessor};
use steerlab_sim::{Domain, SimConfig, render_frame_rgb};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/tmp/simframes"));
    std::fs::create_dir_all(&out)?;
    for (domain, name) in [(Domain::RightHand, "rh"), (Domain::LeftHand, "lh")] {
        for (seed, index) in [(1u64, 150usize), (2, 400), (3, 777)] {
            let cfg = SimConfig {
                domain,
                seed,
                frames: index + 1,
                ..SimConfig::default()
            };
            let (img, info) = render_frame_rgb(&cfg, index)?;
            img.save(out.join(format!("{name}_s{seed}_{index}.png")))?;
            let mut ov = img.clone();
            for (pts, col) in [
                (&info.lanes.left, [255, 0, 255]),
                (&info.lanes.right, [0, 255, 255]),
                (&info.lanes.roi, [255, 128, 0]),
            ] {
                for p in pts.iter() {
                    for dy in -4i32..=4 {
                        for dx in -4i32..=4 {
                            let (x, y) = (p[0] as i32 + dx, p[1] as i32 + dy);
                            if x >= 0
                                && y >= 0
                                && (x as u32) < ov.width()
                                && (y as u32) < ov.height()
                            {
                                ov.put_pixel(x as u32, y as u32, image::Rgb(col));
                            }
                        }
                    }
                }
            }
            ov.save(out.join(format!("{name}_s{seed}_{index}_lanes.png")))?;
            if seed == 1 {
                image::imageops::flip_horizontal(&img)
                    .save(out.join(format!("{name}_s{seed}_{index}_mirrored.png")))?;
                let prep = Preprocessor::new().crop_resize(&img, &PreprocessConfig::default());
                image::imageops::resize(&prep, 800, 264, image::imageops::FilterType::Nearest)
                    .save(out.join(format!("{name}_s{seed}_{index}_prepared_x4.png")))?;
            }
            println!(
                "{name} seed {seed} frame {index}: steering {:.2} deg, speed {:.1} m/s, offset {:.2} m, curvature {:.5}",
                info.steering_deg, info.speed_mps, info.lane_offset_m, info.road_curvature
            );
        }
    }
    Ok(())
}
