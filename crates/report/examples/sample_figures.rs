//! Renders every figure of steerlab-report from generated data shaped like the paper's
//! (Table I numbers for the bars), to look at them.
//!
//! ```text
//! cargo run -p steerlab-report --example sample_figures -- [OUT_DIR]   # default /tmp/report-look
//! ```

use std::f64::consts::PI;
use std::path::PathBuf;

use steerlab_report::{
    Dataset, RegionShares, SaliencyPanel, ShareGroup, TrainingSeries, histograms, mse_bars,
    region_share_bars, saliency_grid, scatter_fit, time_series, training_curves,
};

/// A small deterministic pseudo-random generator (xorshift64*), uniform in [0, 1).
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Standard normal (Box–Muller).
    fn normal(&mut self) -> f64 {
        let (u, v) = (self.next().max(1e-12), self.next());
        (-2.0 * u.ln()).sqrt() * (2.0 * PI * v).cos()
    }
}

const W: usize = 200;
const H: usize = 66;

/// A mean road frame: sky, grass, grey road narrowing to the horizon, lane lines.
fn mean_frame() -> Vec<u8> {
    let mut f = vec![0u8; W * H * 3];
    for y in 0..H {
        for x in 0..W {
            let (xf, yf) = (x as f64, y as f64);
            let horizon = 18.0;
            let c = if yf < horizon {
                [150, 175, 200]
            } else {
                let t = (yf - horizon) / (H as f64 - horizon);
                let half = 8.0 + t * 95.0;
                let d = (xf - 100.0).abs();
                if d < half {
                    let line = ((d - half * 0.92).abs() < 1.0 + t * 1.5) || (d < 0.6 + t);
                    if line {
                        [225, 225, 215]
                    } else {
                        [105, 105, 108]
                    }
                } else {
                    [90, 120, 70]
                }
            };
            f[(y * W + x) * 3..(y * W + x) * 3 + 3].copy_from_slice(&c);
        }
    }
    f
}

/// A saliency map: Gaussian blobs at (x, y, sigma, weight), normalised to sum 1.
fn blobs(spec: &[(f64, f64, f64, f64)]) -> Vec<f32> {
    let mut m = vec![0f64; W * H];
    for y in 0..H {
        for x in 0..W {
            for &(bx, by, s, w) in spec {
                let d2 = (x as f64 - bx).powi(2) + (y as f64 - by).powi(2);
                m[y * W + x] += w * (-d2 / (2.0 * s * s)).exp();
            }
        }
    }
    let sum: f64 = m.iter().sum();
    m.iter().map(|v| (v / sum) as f32).collect()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "/tmp/report-look".into()),
    );
    let mut rng = Rng(0x5EED_1234_ABCD_0001);

    // Fig. 7
    let frame = mean_frame();
    let strategies = ["source", "source-flipped", "finetuned", "finetuned-flipped"];
    let specs: [&[(f64, f64, f64, f64)]; 4] = [
        &[(110.0, 40.0, 14.0, 1.0), (150.0, 50.0, 10.0, 0.6)],
        &[(50.0, 45.0, 12.0, 1.4), (90.0, 30.0, 8.0, 0.4)],
        &[(80.0, 42.0, 12.0, 1.0), (105.0, 50.0, 16.0, 0.8)],
        &[
            (60.0, 45.0, 11.0, 1.3),
            (100.0, 40.0, 14.0, 0.7),
            (150.0, 55.0, 9.0, 0.3),
        ],
    ];
    let mut maps = Vec::new();
    let mut titles = Vec::new();
    for arch in ["PilotNet", "ResNet-18"] {
        for (s, spec) in strategies.iter().zip(specs) {
            maps.push(blobs(spec));
            titles.push(format!("{arch} · {s}"));
        }
    }
    let panels: Vec<SaliencyPanel> = maps
        .iter()
        .zip(&titles)
        .map(|(m, t)| SaliencyPanel {
            title: t,
            saliency: m,
            frame: &frame,
            width: W,
            height: H,
        })
        .collect();
    println!(
        "{}",
        saliency_grid(&panels, 2, &dir.join("fig7_saliency_grid.png"))?.display()
    );

    // Fig. 8 (Table I shares; ROI shares made up, std 4–9 %)
    let table = [
        ("PilotNet · source", [25.3, 42.2, 32.5]),
        ("PilotNet · source-flipped", [74.97, 21.0, 4.42]),
        ("PilotNet · finetuned", [41.16, 48.46, 10.3]),
        ("PilotNet · finetuned-flipped", [53.35, 27.0, 19.2]),
        ("ResNet-18 · source", [16.14, 32.08, 51.77]),
        ("ResNet-18 · source-flipped", [64.92, 15.9, 19.17]),
        ("ResNet-18 · finetuned", [43.95, 27.1, 28.93]),
        ("ResNet-18 · finetuned-flipped", [52.19, 27.94, 19.85]),
    ];
    let groups: Vec<ShareGroup> = table
        .iter()
        .map(|(l, m)| ShareGroup {
            label: l.to_string(),
            without_roi: RegionShares {
                mean_pct: *m,
                std_pct: [6.0, 5.0, 4.5],
            },
            with_roi: RegionShares {
                mean_pct: [
                    m[0] * 0.9 + 4.0,
                    m[1] * 1.1,
                    100.0 - (m[0] * 0.9 + 4.0) - m[1] * 1.1,
                ],
                std_pct: [8.0, 7.0, 9.0],
            },
        })
        .collect();
    println!(
        "{}",
        region_share_bars(&groups[..4], &dir.join("fig8_region_shares_pilotnet.png"))?.display()
    );
    println!(
        "{}",
        region_share_bars(&groups, &dir.join("fig8_region_shares_all.png"))?.display()
    );

    // Fig. 5 (Table I MSE)
    let rows = [
        ("source", "PilotNet", 343.59),
        ("source-flipped", "PilotNet", 930.03),
        ("finetuned", "PilotNet", 4.17),
        ("finetuned-flipped", "PilotNet", 3.51),
        ("source", "ResNet-18", 359.57),
        ("source-flipped", "ResNet-18", 824.27),
        ("finetuned", "ResNet-18", 4.18),
        ("finetuned-flipped", "ResNet-18", 3.88),
    ];
    println!("{}", mse_bars(&rows, &dir.join("fig5_mse.png"))?.display());
    println!(
        "{}",
        mse_bars(&rows[2..4], &dir.join("fig5_mse_linear.png"))?.display()
    );

    // Fig. 6
    let n = 600;
    let t_s: Vec<f64> = (0..n).map(|i| i as f64 / 10.0).collect();
    let truth: Vec<f64> = t_s
        .iter()
        .map(|t| 8.0 * (t / 6.0).sin() + 3.0 * (t / 1.7).sin() + 0.8 * rng.normal())
        .collect();
    let ft: Vec<f64> = truth
        .iter()
        .map(|v| 0.44 * v + 0.08 + 2.5 * rng.normal())
        .collect();
    let src: Vec<f64> = truth
        .iter()
        .map(|v| -0.18 * v + 25.0 * rng.normal())
        .collect();
    println!(
        "{}",
        scatter_fit(
            &truth,
            &ft,
            0.4399,
            0.0808,
            "PilotNet · finetuned-flipped",
            &dir.join("fig6a_scatter.png")
        )?
        .display()
    );
    println!(
        "{}",
        scatter_fit(
            &truth,
            &src,
            -0.1819,
            -1.2,
            "PilotNet · source — pretrained only",
            &dir.join("fig6a_scatter_source.png")
        )?
        .display()
    );
    let preds: [(&str, &[f64]); 2] = [("source", &src), ("finetuned-flipped", &ft)];
    println!(
        "{}",
        time_series(
            &t_s,
            &truth,
            &preds,
            Some((20.0, 30.0)),
            &dir.join("fig6b_time_series.png")
        )?
        .display()
    );
    println!(
        "{}",
        time_series(
            &t_s,
            &truth,
            &preds[1..],
            None,
            &dir.join("fig6b_time_series_nozoom.png")
        )?
        .display()
    );

    // Training curves: 30 pretraining epochs then 20 fine-tuning epochs.
    let curve = |scale: f64, rng: &mut Rng| -> Vec<(f64, f64, f64)> {
        (1..=50)
            .map(|e| {
                let e = e as f64;
                let (tr, va) = if e <= 30.0 {
                    (scale * (40.0 / e + 5.0), scale * (400.0 - 3.0 * e))
                } else {
                    (
                        scale * (6.0 / (e - 29.0) + 2.0),
                        scale * (30.0 / (e - 29.0) + 3.5),
                    )
                };
                (
                    e,
                    tr * (1.0 + 0.05 * rng.normal()),
                    va * (1.0 + 0.05 * rng.normal()),
                )
            })
            .collect()
    };
    let (c1, c2) = (curve(1.0, &mut rng), curve(1.2, &mut rng));
    let series = [
        TrainingSeries {
            label: "PilotNet",
            points: &c1,
            finetune_start: Some(30.5),
        },
        TrainingSeries {
            label: "ResNet-18",
            points: &c2,
            finetune_start: Some(30.5),
        },
    ];
    println!(
        "{}",
        training_curves(&series, &dir.join("training_curves.png"))?.display()
    );

    // Histograms
    let source: Vec<f64> = (0..4000).map(|_| 6.0 * rng.normal() + 2.0).collect();
    let mirrored: Vec<f64> = source.iter().map(|v| -v).collect();
    let target: Vec<f64> = (0..3000).map(|_| 3.0 * rng.normal() - 1.0).collect();
    let selected: Vec<f64> = target
        .iter()
        .copied()
        .filter(|v| v.abs() > 1.0)
        .take(800)
        .collect();
    let sets = [
        Dataset {
            label: "source",
            steering_deg: &source,
        },
        Dataset {
            label: "source (mirrored)",
            steering_deg: &mirrored,
        },
        Dataset {
            label: "target",
            steering_deg: &target,
        },
        Dataset {
            label: "target after selection",
            steering_deg: &selected,
        },
    ];
    println!(
        "{}",
        histograms(&sets, 41, &dir.join("histograms.png"))?.display()
    );
    Ok(())
}
