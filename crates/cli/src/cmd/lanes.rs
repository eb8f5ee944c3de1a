//! `steerlab lanes`: Canny lane lines, ROI and Left / Center / Right regions for a dataset or
//! for camera images, with overlays, edge maps and (with ground truth) detection accuracy.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueHint};
use image::RgbImage;
use steerlab_data::preprocess::yuv_planar_to_image;
use steerlab_data::{PreprocessConfig, Preprocessor, Split, SteerDataset};
use steerlab_lanes::overlay::{render_fig3, render_fig4, render_overlay, save_edges_png, save_png};
use steerlab_lanes::{
    CannyOptions, DEFAULT_TOLERANCE_PX, EgoLanes, FallbackCounts, LaneDetector,
    LaneDetectorConfig, Roi, lane_accuracy,
};

use crate::progress::Ui;

/// Arguments of `steerlab lanes`.
#[derive(Args, Debug)]
pub struct LanesArgs {
    /// A prepared .steer dataset (lines over a split, overlays for a seeded sample).
    #[arg(long, value_hint = ValueHint::FilePath, conflicts_with = "image", required_unless_present = "image")]
    data: Option<PathBuf>,
    /// Split of the dataset (train, val, test).
    #[arg(long, default_value = "test")]
    split: String,
    /// Frames drawn as overlays from the split (seeded).
    #[arg(long, default_value_t = 8)]
    samples: usize,
    /// Seed of the sample.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Camera images (raw frames, cropped and resized like `prepare` does).
    #[arg(long, num_args = 1.., value_hint = ValueHint::FilePath)]
    image: Vec<PathBuf>,
    /// Images are already prepared 200×66 RGB frames (no crop or resize).
    #[arg(long, requires = "image")]
    prepared: bool,
    /// Canny low threshold (L2 Sobel magnitude, 0–1140).
    #[arg(long)]
    low: Option<f32>,
    /// Canny high threshold.
    #[arg(long)]
    high: Option<f32>,
    /// ROI polygon as fractions of width and height: `x,y;x,y;...`.
    #[arg(long)]
    roi: Option<String>,
    /// Output folder.
    #[arg(long, value_hint = ValueHint::DirPath)]
    out: PathBuf,
}

/// Turns the arguments into the library's detector settings.
fn detector_config(a: &LanesArgs) -> Result<LaneDetectorConfig> {
    let mut cfg = LaneDetectorConfig::default();
    let d = CannyOptions::default();
    cfg.canny = CannyOptions::new(a.low.unwrap_or(d.low), a.high.unwrap_or(d.high));
    if let Some(r) = &a.roi {
        cfg.roi = r
            .parse::<Roi>()
            .with_context(|| format!("--roi {r:?}"))?;
    }
    cfg.validate().context("lane detector settings")?;
    Ok(cfg)
}

/// Runs `steerlab lanes`.
pub fn run(a: LanesArgs, ui: &Ui) -> Result<()> {
    let cfg = detector_config(&a)?;
    let det = LaneDetector::new(cfg)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    match &a.data {
        Some(data) => run_dataset(&a, data, &det, ui),
        None => run_images(&a, &det, ui),
    }
}

/// Writes the edge PNG and the overlay of one frame; returns their file names.
fn write_frame(
    det: &LaneDetector,
    out: &Path,
    stem: &str,
    rgb: &RgbImage,
    edges: &image::GrayImage,
    lanes: &EgoLanes,
) -> Result<()> {
    let e = out.join(format!("{stem}.edges.png"));
    save_edges_png(edges, &e).with_context(|| format!("writing {}", e.display()))?;
    let o = out.join(format!("{stem}.overlay.png"));
    save_png(&render_overlay(rgb, edges, lanes, &det.config().roi, 4), &o)
        .with_context(|| format!("writing {}", o.display()))?;
    Ok(())
}

fn run_images(a: &LanesArgs, det: &LaneDetector, ui: &Ui) -> Result<()> {
    let pre = PreprocessConfig::default();
    let mut p = Preprocessor::new();
    let mut counts = FallbackCounts::default();
    let bar = ui.bar(a.image.len() as u64, "lanes");
    for path in &a.image {
        let img = image::open(path)
            .with_context(|| format!("reading image {}", path.display()))?
            .to_rgb8();
        let rgb = if a.prepared {
            if img.dimensions() != (pre.width, pre.height) {
                bail!(
                    "{}: a prepared frame must be {}×{}, this one is {}×{}",
                    path.display(),
                    pre.width,
                    pre.height,
                    img.width(),
                    img.height()
                );
            }
            img
        } else {
            p.crop_resize(&img, &pre)
        };
        let mut yuv = vec![0u8; pre.frame_bytes()];
        steerlab_data::color::rgb_interleaved_to_yuv_planar(rgb.as_raw(), &mut yuv);
        let n = (pre.width * pre.height) as usize;
        let (d, lanes) = det
            .detect_image(&yuv[..n], pre.width, pre.height)
            .with_context(|| format!("detecting lanes in {}", path.display()))?;
        counts.add(&lanes);
        let stem = path
            .file_stem()
            .map_or_else(|| "image".to_string(), |s| s.to_string_lossy().into_owned());
        write_frame(det, &a.out, &stem, &rgb, &d.edges, &lanes)?;
        let j = a.out.join(format!("{stem}.lanes.json"));
        let json = serde_json::json!({
            "image": path.display().to_string(),
            "prepared": a.prepared,
            "width": pre.width,
            "height": pre.height,
            "lanes": lanes,
            "left_points": lanes.left.line.map(|l| l.polyline(pre.height as f32, 0.0, 12)),
            "right_points": lanes.right.line.map(|l| l.polyline(pre.height as f32, 0.0, 12)),
            "left_inliers": d.left_inliers,
            "right_inliers": d.right_inliers,
            "config": det.config(),
        });
        std::fs::write(&j, serde_json::to_string_pretty(&json)? + "\n")
            .with_context(|| format!("writing {}", j.display()))?;
        if ui.verbose() {
            println!(
                "{}: left {:?}, right {:?}",
                path.display(),
                lanes.left.source,
                lanes.right.source
            );
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(())
}

/// A seeded sample of `k` of `items` (splitmix64 Fisher–Yates), in ascending order.
fn sample(items: &[usize], k: usize, seed: u64) -> Vec<usize> {
    let mut v = items.to_vec();
    let mut s = seed.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut next = || {
        s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = s;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    };
    for i in (1..v.len()).rev() {
        let j = (next() % (i as u64 + 1)) as usize;
        v.swap(i, j);
    }
    v.truncate(k);
    v.sort_unstable();
    v
}

fn run_dataset(a: &LanesArgs, data: &Path, det: &LaneDetector, ui: &Ui) -> Result<()> {
    let ds = SteerDataset::open(data).with_context(|| format!("reading {}", data.display()))?;
    let split: Split = a
        .split
        .parse()
        .map_err(|e| anyhow::anyhow!("--split {:?}: {e}", a.split))?;
    let idx = ds.indices(split);
    if idx.is_empty() {
        bail!("{}: the {} split is empty", data.display(), split.name());
    }
    let (w, h) = (ds.meta().width, ds.meta().height);
    let seq = det
        .detect_dataset(&ds, &idx)
        .with_context(|| format!("detecting lanes in {}", data.display()))?;
    let c = seq.counts;
    println!(
        "{}: {} {} frames, both lines detected in {} ({:.1} %)",
        data.display(),
        c.frames,
        split.name(),
        c.both_detected,
        100.0 * c.both_detected as f64 / c.frames.max(1) as f64
    );
    println!(
        "  fallbacks  left: previous frame {}, median {}, missing {}; right: previous frame {}, median {}, missing {}",
        c.left.previous_frame,
        c.left.dataset_median,
        c.left.missing,
        c.right.previous_frame,
        c.right.dataset_median,
        c.right.missing
    );
    let accuracy = if ds.meta().has_lanes {
        let truth: Vec<_> = idx.iter().map(|&i| ds.lanes(i)).collect();
        let acc = lane_accuracy(&seq.lanes, &truth, h, &det.config().roi, DEFAULT_TOLERANCE_PX);
        println!(
            "  accuracy   {:.1} % of {} frames within {} px at the bottom row; bottom error mean {:.2} px, p95 {:.2} px; mid-ROI mean {:.2} px, p95 {:.2} px",
            100.0 * acc.within_tolerance_rate,
            acc.frames,
            acc.tolerance_px,
            acc.bottom.mean_px,
            acc.bottom.p95_px,
            acc.mid_roi.mean_px,
            acc.mid_roi.p95_px
        );
        Some(acc)
    } else {
        None
    };
    let picks = sample(&(0..idx.len()).collect::<Vec<_>>(), a.samples, a.seed);
    let bar = ui.bar(picks.len() as u64, "overlays");
    let mut figs_done = false;
    for &k in &picks {
        let i = idx[k];
        let yuv = ds.image(i);
        let d = det
            .detect_yuv(yuv, w, h)
            .with_context(|| format!("{}: frame {i}", data.display()))?;
        let rgb = yuv_planar_to_image(yuv, w, h);
        let lanes = seq.lanes[k];
        write_frame(det, &a.out, &format!("frame{i:06}"), &rgb, &d.edges, &lanes)?;
        if !figs_done && lanes.lines().is_some() {
            let f3 = a.out.join("fig3_regions.png");
            save_png(&render_fig3(&rgb, &lanes, 4)?, &f3)
                .with_context(|| format!("writing {}", f3.display()))?;
            let f4 = a.out.join("fig4_roi_regions.png");
            save_png(&render_fig4(&rgb, &d.edges, &lanes, &det.config().roi, 4)?, &f4)
                .with_context(|| format!("writing {}", f4.display()))?;
            figs_done = true;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let j = a.out.join("lanes.json");
    let json = serde_json::json!({
        "data": data.display().to_string(),
        "split": split.name(),
        "frames": c.frames,
        "counts": c,
        "median_left": seq.median_left,
        "median_right": seq.median_right,
        "accuracy": accuracy,
        "samples": picks.iter().map(|&k| idx[k]).collect::<Vec<_>>(),
        "seed": a.seed,
        "config": det.config(),
    });
    std::fs::write(&j, serde_json::to_string_pretty(&json)? + "\n")
        .with_context(|| format!("writing {}", j.display()))?;
    println!("wrote {}", j.display());
    Ok(())
}
