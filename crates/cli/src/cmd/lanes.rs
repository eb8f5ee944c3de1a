//! `steerlab lanes`: Canny lane lines, ROI and Left / Center / Right regions for a dataset or
//! for camera images, with overlays, edge maps and (with ground truth) detection accuracy.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueHint};
use image::RgbImage;
use steerlab_data::atomic::write_atomic;
use steerlab_data::preprocess::yuv_planar_to_image;
use steerlab_data::{PreprocessConfig, Split, SteerDataset};
use steerlab_lanes::overlay::{
    render_fig3, render_fig4, render_overlay_confidence, save_edges_png, save_png,
};
use steerlab_lanes::{
    DEFAULT_TOLERANCE_PX, EgoLanes, FallbackCounts, FrameConfidence, LaneDetector, TrustPolicy,
    condition_table, lane_accuracy, lane_accuracy_by_group,
};

use super::lanes_opts::LaneArgs;
use crate::progress::Ui;

/// Arguments of `steerlab lanes`.
#[derive(Args, Debug)]
pub struct LanesArgs {
    /// Prepared .steer datasets (lines over a split, overlays for a seeded sample; with
    /// several, or simulator data recording conditions, a per-condition table).
    #[arg(long, num_args = 1.., value_hint = ValueHint::FilePath, conflicts_with = "image", required_unless_present = "image")]
    data: Vec<PathBuf>,
    /// Use every frame with two lines, fallbacks included, instead of only the trusted ones
    /// (affects the `used` count).
    #[arg(long)]
    use_fallbacks: bool,
    /// Smallest confidence of each line of a trusted frame (0–1).
    #[arg(long, default_value_t = steerlab_lanes::confidence::DEFAULT_MIN_CONFIDENCE)]
    min_confidence: f32,
    /// Split of the dataset (train, val, test).
    #[arg(long, default_value = "test")]
    split: Split,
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
    #[command(flatten)]
    lanes: LaneArgs,
    /// Output folder.
    #[arg(long, value_hint = ValueHint::DirPath)]
    out: PathBuf,
}

/// Runs `steerlab lanes`.
pub fn run(a: LanesArgs, ui: &Ui) -> Result<()> {
    let cfg = a.lanes.config()?;
    let det = LaneDetector::new(cfg)?;
    if !(0.0..=1.0).contains(&a.min_confidence) {
        bail!("--min-confidence {}: must be in [0, 1]", a.min_confidence);
    }
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let policy = TrustPolicy {
        min_confidence: a.min_confidence,
        use_fallbacks: a.use_fallbacks,
    };
    if a.data.is_empty() {
        return run_images(&a, &det, &policy, ui);
    }
    let multi = a.data.len() > 1;
    let mut rows = Vec::new();
    for data in &a.data {
        rows.extend(run_dataset(&a, data, &det, &policy, multi, ui)?);
    }
    if !rows.is_empty() {
        let table = condition_table(&rows);
        println!("{table}");
        let p = a.out.join("conditions.md");
        write_atomic(&p, table.as_bytes())?;
        let j = a.out.join("conditions.json");
        write_atomic(&j, (serde_json::to_string_pretty(&rows)? + "\n").as_bytes())?;
        println!("wrote {} and {}", p.display(), j.display());
    }
    Ok(())
}

/// The condition label of each dataset frame `idx[k]`: from the simulator's sidecar
/// (`NAME.conditions.csv`) when it exists, else the file's stem.
fn frame_groups(data: &Path, idx: &[usize]) -> Result<Vec<String>> {
    let side = steerlab_sim::conditions_sidecar(data);
    if side.exists() {
        let rows = steerlab_sim::read_conditions_csv(&side)?;
        return idx
            .iter()
            .map(|&i| {
                rows.get(i)
                    .map(|(_, c)| c.label())
                    .with_context(|| format!("{}: no row for frame {i}", side.display()))
            })
            .collect();
    }
    let stem = data
        .file_stem()
        .map_or_else(|| "data".to_string(), |s| s.to_string_lossy().into_owned());
    Ok(vec![stem; idx.len()])
}

/// Writes the edge PNG and the overlay of one frame; returns their file names.
#[allow(clippy::too_many_arguments)]
fn write_frame(
    det: &LaneDetector,
    policy: &TrustPolicy,
    out: &Path,
    stem: &str,
    rgb: &RgbImage,
    edges: &image::GrayImage,
    lanes: &EgoLanes,
    conf: &FrameConfidence,
) -> Result<()> {
    let e = out.join(format!("{stem}.edges.png"));
    save_edges_png(edges, &e).with_context(|| format!("writing {}", e.display()))?;
    let o = out.join(format!("{stem}.overlay.png"));
    let img = render_overlay_confidence(rgb, edges, lanes, conf, &det.config().roi, policy, 4);
    save_png(&img, &o).with_context(|| format!("writing {}", o.display()))?;
    Ok(())
}

fn run_images(a: &LanesArgs, det: &LaneDetector, policy: &TrustPolicy, ui: &Ui) -> Result<()> {
    let pre = PreprocessConfig::default();
    let frames = super::predict::load_frames(&a.image, a.prepared, &pre)?;
    let mut counts = FallbackCounts::default();
    let bar = ui.bar(a.image.len() as u64, "lanes");
    for (path, yuv) in a.image.iter().zip(&frames) {
        let rgb = yuv_planar_to_image(yuv, pre.width, pre.height);
        let n = (pre.width * pre.height) as usize;
        let (d, lanes) = if yuv.len() == 3 * n {
            det.detect_image_yuv(yuv, pre.width, pre.height)
        } else {
            det.detect_image(&yuv[..n.min(yuv.len())], pre.width, pre.height)
        }
        .with_context(|| format!("detecting lanes in {}", path.display()))?;
        counts.add(&lanes);
        let trusted = policy.is_trusted(&lanes, &d.confidence);
        let stem = path
            .file_stem()
            .map_or_else(|| "image".to_string(), |s| s.to_string_lossy().into_owned());
        write_frame(
            det,
            policy,
            &a.out,
            &stem,
            &rgb,
            &d.edges,
            &lanes,
            &d.confidence,
        )?;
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
            "confidence": d.confidence,
            "trusted": trusted,
            "adaptive": d.adaptive,
            "config": det.config(),
        });
        write_atomic(&j, (serde_json::to_string_pretty(&json)? + "\n").as_bytes())?;
        if ui.verbose() {
            println!(
                "{}: left {:?} ({:.2}), right {:?} ({:.2}), trusted {trusted}",
                path.display(),
                lanes.left.source,
                d.confidence.left.map_or(0.0, |c| c.score),
                lanes.right.source,
                d.confidence.right.map_or(0.0, |c| c.score),
            );
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok(())
}

fn run_dataset(
    a: &LanesArgs,
    data: &Path,
    det: &LaneDetector,
    policy: &TrustPolicy,
    multi: bool,
    ui: &Ui,
) -> Result<Vec<steerlab_lanes::ConditionAccuracy>> {
    let prefix = if multi {
        format!(
            "{}_",
            data.file_stem()
                .map_or_else(|| "data".to_string(), |s| s.to_string_lossy().into_owned())
        )
    } else {
        String::new()
    };
    let ds = SteerDataset::open(data).with_context(|| format!("reading {}", data.display()))?;
    let split = a.split;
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
    let trust = seq.trust_counts(policy);
    println!(
        "  trust      {} trusted, {} low confidence, {} not detected; {} used, {} excluded (min confidence {}, fallbacks {})",
        trust.trusted,
        trust.low_confidence,
        trust.not_detected,
        trust.used,
        trust.excluded(),
        policy.min_confidence,
        if policy.use_fallbacks {
            "used"
        } else {
            "not used"
        }
    );
    let mut rows = Vec::new();
    let accuracy = if ds.meta().has_lanes {
        let truth: Vec<_> = idx.iter().map(|&i| ds.lanes(i)).collect();
        let acc = lane_accuracy(
            &seq.lanes,
            &truth,
            h,
            &det.config().roi,
            DEFAULT_TOLERANCE_PX,
        );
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
        rows = lane_accuracy_by_group(
            &seq.lanes,
            &seq.confidence,
            &truth,
            &frame_groups(data, &idx)?,
            h,
            &det.config().roi,
            policy,
        );
        Some(acc)
    } else {
        None
    };
    let positions: Vec<usize> = (0..idx.len()).collect();
    let (picks, _) = steerlab_nn::saliency::sample_indices(&positions, a.samples, a.seed);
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
        write_frame(
            det,
            policy,
            &a.out,
            &format!("{prefix}frame{i:06}"),
            &rgb,
            &d.edges,
            &lanes,
            &seq.confidence_at(k),
        )?;
        if !figs_done && lanes.lines().is_some() {
            let f3 = a.out.join(format!("{prefix}fig3_regions.png"));
            save_png(&render_fig3(&rgb, &lanes, 4)?, &f3)
                .with_context(|| format!("writing {}", f3.display()))?;
            let f4 = a.out.join(format!("{prefix}fig4_roi_regions.png"));
            save_png(
                &render_fig4(&rgb, &d.edges, &lanes, &det.config().roi, 4)?,
                &f4,
            )
            .with_context(|| format!("writing {}", f4.display()))?;
            figs_done = true;
        }
        bar.inc(1);
    }
    bar.finish_and_clear();
    let j = a.out.join(format!("{prefix}lanes.json"));
    let json = serde_json::json!({
        "data": data.display().to_string(),
        "split": split.name(),
        "frames": c.frames,
        "counts": c,
        "median_left": seq.median_left,
        "median_right": seq.median_right,
        "accuracy": accuracy,
        "trust": trust,
        "policy": policy,
        "conditions": rows,
        "samples": picks.iter().map(|&k| idx[k]).collect::<Vec<_>>(),
        "seed": a.seed,
        "config": det.config(),
    });
    write_atomic(&j, (serde_json::to_string_pretty(&json)? + "\n").as_bytes())?;
    println!("wrote {}", j.display());
    Ok(rows)
}
