//! Measures lane detection accuracy on simulated data of both domains and writes overlays of
//! the worst frames: `cargo run -p steerlab-lanes --example eval_sim -- [FRAMES] [OUT_DIR]`.

use steerlab_data::{Split, SteerDataset};
use steerlab_lanes::overlay::{render_overlay, save_png};
use steerlab_lanes::{LaneDetector, LaneDetectorConfig, lane_accuracy};
use steerlab_sim::{Domain, synth_steer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let frames: usize = args.get(1).map_or(Ok(600), |s| s.parse())?;
    let out = std::path::PathBuf::from(args.get(2).map_or("/tmp/lanes-eval", |s| s.as_str()));
    std::fs::create_dir_all(&out)?;
    let mut cfg = LaneDetectorConfig::default();
    if let (Ok(l), Ok(h)) = (std::env::var("LOW"), std::env::var("HIGH")) {
        cfg.canny = steerlab_lanes::CannyOptions::new(l.parse()?, h.parse()?);
    }
    // `TRACKING=0`: frames detected one by one (fallbacks only), for comparison.
    cfg.tracking = std::env::var("TRACKING").map_or(true, |v| v != "0");
    // `HORIZON=auto`: the horizon estimated per frame instead of the paper camera's.
    if std::env::var("HORIZON").is_ok_and(|v| v == "auto") {
        cfg.horizon_y = None;
    }
    let det = LaneDetector::new(cfg)?;
    // `SEEDS=r21,l22` picks the runs (r = right-hand, l = left-hand traffic).
    let runs: Vec<(Domain, u64)> = match std::env::var("SEEDS") {
        Ok(s) => s
            .split(',')
            .map(|t| {
                let d = if t.starts_with('l') {
                    Domain::LeftHand
                } else {
                    Domain::RightHand
                };
                Ok((d, t[1..].parse()?))
            })
            .collect::<Result<_, std::num::ParseIntError>>()?,
        Err(_) => vec![
            (Domain::RightHand, 11u64),
            (Domain::LeftHand, 12),
            (Domain::RightHand, 13),
            (Domain::LeftHand, 14),
        ],
    };
    for (domain, seed) in runs {
        let path = out.join(format!("{domain}-{seed}-{frames}.steer"));
        if !path.exists() {
            synth_steer(domain, seed, frames, &path)?;
        }
        let ds = SteerDataset::open(&path)?;
        // `SPLIT=test` (or train / val): only that split's frames (tracking restarts at the gaps
        // between its blocks); default all frames.
        let idx: Vec<usize> = match std::env::var("SPLIT").as_deref() {
            Ok("test") => ds.indices(Split::Test),
            Ok("val") => ds.indices(Split::Val),
            Ok("train") => ds.indices(Split::Train),
            _ => (0..ds.len()).collect(),
        };
        let t = std::time::Instant::now();
        let s = det.detect_dataset(&ds, &idx)?;
        let el = t.elapsed();
        let truth: Vec<_> = idx.iter().map(|&i| ds.lanes(i)).collect();
        let acc = lane_accuracy(&s.lanes, &truth, 66, &det.config().roi, 4.0);
        let test = ds.indices(Split::Test).len();
        println!(
            "{domain} seed {seed}: {} frames ({test} test) in {el:?}: detected {:.3}, within 4px {:.3}, bottom mean {:.2} p95 {:.2} max {:.1}, mid mean {:.2} p95 {:.2}; counts {:?}",
            acc.frames,
            acc.detection_rate,
            acc.within_tolerance_rate,
            acc.bottom.mean_px,
            acc.bottom.p95_px,
            acc.bottom.max_px,
            acc.mid_roi.mean_px,
            acc.mid_roi.p95_px,
            s.counts
        );
        // Worst frames.
        let mut errs: Vec<(f32, usize)> = (0..idx.len())
            .map(|k| {
                let t = truth[k].as_ref().unwrap();
                let l = &s.lanes[k];
                let e = |side: &steerlab_lanes::SideLine, pts: &[[f32; 2]]| {
                    if !side.is_detected() {
                        return 99.0;
                    }
                    (side.line.unwrap().x_at(65.5)
                        - steerlab_lanes::line::polyline_x_at(pts, 65.5).unwrap())
                    .abs()
                };
                (e(&l.left, &t.left).max(e(&l.right, &t.right)), k)
            })
            .collect();
        let mut sorted: Vec<f32> = errs.iter().map(|e| e.0).collect();
        sorted.sort_by(f32::total_cmp);
        println!(
            "  frame max-side bottom error quantiles: 10% {:.1} 50% {:.1} 80% {:.1} 90% {:.1} 95% {:.1}",
            sorted[sorted.len() / 10],
            sorted[sorted.len() / 2],
            sorted[sorted.len() * 8 / 10],
            sorted[sorted.len() * 9 / 10],
            sorted[sorted.len() * 95 / 100]
        );
        errs.sort_by(|a, b| b.0.total_cmp(&a.0));
        for &(e, k) in errs
            .iter()
            .take(3)
            .chain([(0.0f32, 100usize), (0.0, 250)].iter())
            .filter(|(_, k)| *k < idx.len())
        {
            let i = idx[k];
            let d = det.detect_yuv(ds.image(i), 200, 66)?;
            let rgb = steerlab_data::preprocess::yuv_planar_to_image(ds.image(i), 200, 66);
            let mut img = render_overlay(&rgb, &d.edges, &s.lanes[k], &det.config().roi, 4);
            // Truth in white dots.
            let t = truth[k].as_ref().unwrap();
            for pts in [&t.left, &t.right] {
                for w in pts.windows(2) {
                    imageproc::drawing::draw_line_segment_mut(
                        &mut img,
                        (w[0][0] * 4.0, w[0][1] * 4.0),
                        (w[1][0] * 4.0, w[1][1] * 4.0),
                        image::Rgb([255, 255, 255]),
                    );
                }
            }
            for y in [65.5f32, 50.0, 35.0, 20.0, 10.0] {
                let px = |side: &steerlab_lanes::SideLine, pts: &[[f32; 2]]| {
                    (
                        side.line.map(|l| l.x_at(y)),
                        steerlab_lanes::line::polyline_x_at(pts, y),
                    )
                };
                println!(
                    "    y {y}: left {:?} right {:?}",
                    px(&s.lanes[k].left, &t.left),
                    px(&s.lanes[k].right, &t.right)
                );
            }
            println!(
                "  worst {i}: {e:.1} px  left {:?} right {:?}",
                s.lanes[k].left.line, s.lanes[k].right.line
            );
            save_png(&img, &out.join(format!("worst-{domain}-{seed}-{i}.png")))?;
        }
    }
    Ok(())
}
