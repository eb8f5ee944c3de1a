//! Per-frame diagnosis of one condition run: which frames miss the 4-px tolerance, whether
//! the frame's own (untracked) detection or the tracker got them wrong, and overlays of the
//! first of them (frame, adaptive edges with lines and truth, the paper's Canny edges).
//!
//! `cargo run --release -p steerlab-lanes --example condition_frames -- COND DOMAIN SEED
//! [FRAMES] [DATA_DIR] [OUT_DIR] [OVERLAYS]` (defaults 150, `/tmp/lanes-cond`,
//! `/tmp/lanes-frames`, 8; DOMAIN `right-hand` or `left-hand`). The run is the one
//! `condition_table` caches in DATA_DIR (simulated there when missing).

use steerlab_data::SteerDataset;
use steerlab_lanes::overlay::{render_overlay, save_png, tile};
use steerlab_lanes::{
    CannyOptions, DetectionMode, LaneDetector, LaneDetectorConfig, SideLine, canny_luma,
};
use steerlab_sim::{Conditions, Domain, SimConfig, synth_config_steer};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let name = args.get(1).map_or("wet", |s| s.as_str()).to_string();
    let domain: Domain = args.get(2).map_or("left-hand", |s| s.as_str()).parse()?;
    let seed: u64 = args.get(3).map_or(Ok(32), |s| s.parse())?;
    let frames: usize = args.get(4).map_or(Ok(150), |s| s.parse())?;
    let data = std::path::PathBuf::from(args.get(5).map_or("/tmp/lanes-cond", |s| s.as_str()));
    let out = std::path::PathBuf::from(args.get(6).map_or("/tmp/lanes-frames", |s| s.as_str()));
    let n_over: usize = args.get(7).map_or(Ok(8), |s| s.parse())?;
    // `SHOW=12,13`: overlays of those frames instead of the first failing ones.
    let show: Option<Vec<usize>> = std::env::var("SHOW")
        .ok()
        .map(|s| s.split(',').filter_map(|x| x.parse().ok()).collect());
    std::fs::create_dir_all(&data)?;
    std::fs::create_dir_all(&out)?;
    let path = data.join(format!("{name}-{domain}-{seed}-{frames}.steer"));
    if !path.exists() {
        let cfg = SimConfig {
            domain,
            seed,
            frames,
            conditions: Conditions::preset(&name).ok_or("unknown preset")?,
            ..SimConfig::default()
        };
        synth_config_steer(&cfg, &path)?;
    }
    let ds = SteerDataset::open(&path)?;
    let det = LaneDetector::new(LaneDetectorConfig {
        mode: DetectionMode::Adaptive,
        ..LaneDetectorConfig::default()
    })?;
    let idx: Vec<usize> = (0..ds.len()).collect();
    let s = det.detect_dataset(&ds, &idx)?;
    let (w, h) = (200u32, 66u32);
    let bottom = h as f32 - 0.5;
    let err = |side: &SideLine, pts: &[[f32; 2]]| -> Option<f32> {
        if !side.is_detected() {
            return None;
        }
        Some((side.line?.x_at(bottom) - steerlab_lanes::line::polyline_x_at(pts, bottom)?).abs())
    };
    let fmt = |e: Option<f32>| e.map_or("  -  ".to_string(), |e| format!("{e:5.1}"));
    let mut good = 0;
    let mut shown = 0;
    for (k, &i) in idx.iter().enumerate() {
        let t = ds.lanes(i).ok_or("no truth")?;
        let lanes = &s.lanes[k];
        let (el, er) = (err(&lanes.left, &t.left), err(&lanes.right, &t.right));
        let ok = el.is_some_and(|e| e <= 4.0) && er.is_some_and(|e| e <= 4.0);
        if std::env::var("SIGNED").is_ok() {
            let tx = |p: &[[f32; 2]]| steerlab_lanes::line::polyline_x_at(p, bottom);
            let lx = |s: &SideLine| s.line.map(|l| l.x_at(bottom));
            println!(
                "frame {i:4}: truth L {:?} R {:?} tracked L {:?} R {:?}",
                tx(&t.left),
                tx(&t.right),
                lx(&lanes.left),
                lx(&lanes.right)
            );
        }
        good += usize::from(ok);
        if ok && !show.as_ref().is_some_and(|v| v.contains(&i)) {
            continue;
        }
        let (d, single) = det.detect_image_yuv(ds.image(i), w, h)?;
        let (sl, sr) = (err(&single.left, &t.left), err(&single.right, &t.right));
        let c = s.confidence_at(k);
        let sc = |c: Option<steerlab_lanes::LineConfidence>| c.map_or(0.0, |c| c.score);
        println!(
            "frame {i:4}: tracked L {} R {} (conf {:.2} {:.2}; {:?}/{:?}) single L {} R {}",
            fmt(el),
            fmt(er),
            sc(c.left),
            sc(c.right),
            lanes.left.source,
            lanes.right.source,
            fmt(sl),
            fmt(sr)
        );
        let picked = show.as_ref().map_or(shown < n_over, |v| v.contains(&i));
        if picked {
            shown += 1;
            let rgb = steerlab_data::preprocess::yuv_planar_to_image(ds.image(i), w, h);
            let roi = &det.config().roi;
            let mut a = render_overlay(&rgb, &d.edges, lanes, roi, 4);
            for pts in [&t.left, &t.right] {
                for seg in pts.windows(2) {
                    imageproc::drawing::draw_line_segment_mut(
                        &mut a,
                        (seg[0][0] * 4.0, seg[0][1] * 4.0),
                        (seg[1][0] * 4.0, seg[1][1] * 4.0),
                        image::Rgb([255, 255, 255]),
                    );
                }
            }
            let n = (w * h) as usize;
            let canny = canny_luma(&ds.image(i)[..n], w, h, &CannyOptions::default())?;
            let b = render_overlay(&rgb, &canny, &single, roi, 4);
            let plain = image::imageops::resize(&rgb, 4 * w, 4 * h, image::imageops::Nearest);
            save_png(
                &tile(&[plain, a, b], 1),
                &out.join(format!("{name}-{domain}-{seed}-{i}.png")),
            )?;
        }
    }
    println!(
        "{name} {domain} seed {seed}: {good} / {} within 4 px, counts {:?}",
        idx.len(),
        s.counts
    );
    Ok(())
}
