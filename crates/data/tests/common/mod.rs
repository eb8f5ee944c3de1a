//! Fixtures shared by the integration tests: tiny generated recordings.
#![allow(dead_code)]

use std::path::Path;

use image::{Rgb, RgbImage};

/// Writes a `w`×`h` JPEG with a horizontal gradient tinted by `seed`.
pub fn write_jpeg(path: &Path, w: u32, h: u32, seed: u8) {
    let img = RgbImage::from_fn(w, h, |x, y| {
        Rgb([
            (x * 255 / w.max(1)) as u8,
            (y * 255 / h.max(1)) as u8,
            seed.wrapping_mul(37),
        ])
    });
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    img.save(path).unwrap();
}

/// A generic CSV folder with `n` 96×60 frames at 10 FPS; `steering(i)` gives the angle cell.
pub fn csv_folder(dir: &Path, n: usize, column: &str, steering: impl Fn(usize) -> String) {
    let mut s = format!("frame,timestamp_s,{column},speed_mps\n");
    for i in 0..n {
        let name = format!("frames/{i:06}.jpg");
        write_jpeg(&dir.join(&name), 96, 60, i as u8);
        s += &format!("{name},{:.3},{},25.0\n", i as f64 / 10.0, steering(i));
    }
    std::fs::write(dir.join("labels.csv"), s).unwrap();
}

/// Whether ffmpeg and ffprobe are installed (CI installs them).
pub fn have_ffmpeg() -> bool {
    ["ffmpeg", "ffprobe"].iter().all(|p| {
        std::process::Command::new(p)
            .arg("-version")
            .output()
            .is_ok_and(|o| o.status.success())
    })
}
