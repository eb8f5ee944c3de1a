//! Times rendering vs JPEG encoding of full frames (single thread).
use std::time::Instant;
use steerlab_sim::{Domain, SimConfig, render_frame_rgb};

fn main() {
    let n: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(6);
    let dump = std::env::args().nth(2);
    let (mut t_sim, mut t_render, mut t_jpeg) = (0.0, 0.0, 0.0);
    let mut k = 0;
    for domain in [Domain::RightHand, Domain::LeftHand] {
        for i in 0..n {
            let index = 20 + i * 37;
            let cfg = SimConfig {
                domain,
                seed: 1 + i as u64 % 3,
                frames: index + 1,
                ..SimConfig::default()
            };
            // Simulation only (tiny frame) to subtract.
            let small = SimConfig {
                width: 64,
                height: 64,
                ..cfg.clone()
            };
            let t0 = Instant::now();
            let _ = render_frame_rgb(&small, index).unwrap();
            let t1 = Instant::now();
            let (img, _) = render_frame_rgb(&cfg, index).unwrap();
            let t2 = Instant::now();
            let mut jpg = Vec::new();
            jpeg_encoder::Encoder::new(&mut jpg, 90)
                .encode(img.as_raw(), 1920, 1200, jpeg_encoder::ColorType::Rgb)
                .unwrap();
            let t3 = Instant::now();
            let sim = (t1 - t0).as_secs_f64();
            t_sim += sim;
            t_render += (t2 - t1).as_secs_f64() - sim;
            t_jpeg += (t3 - t2).as_secs_f64();
            k += 1;
            if let Some(d) = &dump {
                img.save(format!("{d}/{domain}_{index}.png")).unwrap();
            }
        }
    }
    let k = k as f64;
    println!(
        "per frame: sim {:.1} ms, render {:.1} ms, jpeg {:.1} ms",
        1e3 * t_sim / k,
        1e3 * t_render / k,
        1e3 * t_jpeg / k
    );
}
