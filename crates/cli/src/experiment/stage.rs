//! The attention stage of the experiment: saliency of every model on one seeded sample of the
//! target test split, lane regions detected once on that split, Table I's Left / Center /
//! Right columns (with and without the ROI), and Figs. 3, 4, 7 and 8 in `DIR/figures/`.
//!
//! A model's analysis is kept in `RUN/saliency/` (`saliency.json`, `shares.csv`,
//! `mean_map.npy`, `mean_map.png`) and reused when its configuration, images and data match.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use image::RgbImage;
use steerlab_data::{Split, SteerDataset};
use steerlab_lanes::LaneDetector;
use steerlab_nn::Arch;
use steerlab_nn::saliency::{read_npy, sample_indices};

use super::config::ExperimentConfig;
use super::table::{Row, model_name};
use crate::attention::{self, AttentionReport, SplitLanes};
use crate::progress::Ui;

/// Runs the stage and fills the rows' saliency columns.
pub fn run(
    cfg: &ExperimentConfig,
    dir: &Path,
    target: &SteerDataset,
    rows: &mut [Row],
    device: tch::Device,
    ui: &Ui,
    timings: &mut Vec<(String, f64)>,
) -> Result<()> {
    let a = &cfg.attention;
    a.saliency.validate()?;
    let t = Instant::now();
    let detector = LaneDetector::new(a.lanes.clone())?;
    let lanes = SplitLanes::detect(&detector, target, Split::Test)?;
    let test = target.indices(Split::Test);
    let (sample, clamped) = sample_indices(&test, a.samples, a.seed);
    if clamped && ui.verbose() {
        eprintln!(
            "attention: the target test split has {} frames, fewer than attention.samples = {}; using all",
            test.len(),
            a.samples
        );
    }
    timings.push((
        "lanes (target test split)".into(),
        t.elapsed().as_secs_f64(),
    ));
    let figures = dir.join("figures");
    std::fs::create_dir_all(&figures).with_context(|| format!("creating {}", figures.display()))?;
    lane_figures(target, &sample, &detector, &lanes, &figures)?;

    let mut panels: Vec<(String, Vec<f32>, RgbImage)> = Vec::new();
    for row in rows.iter_mut() {
        let arch: Arch = row.arch.parse()?;
        let frames = if arch == Arch::ResNet18 && a.resnet18_samples < sample.len() {
            sample_indices(&sample, a.resnet18_samples, a.seed).0
        } else {
            sample.clone()
        };
        let run_dir = dir.join(&row.run);
        let out = run_dir.join("saliency");
        let t = Instant::now();
        let name = format!("{}-{}", row.arch, row.strategy);
        let report = match reusable(&out, target, &frames, cfg) {
            Some(r) => {
                if ui.verbose() {
                    eprintln!("{name}: saliency complete, skipped");
                }
                r
            }
            None => {
                if ui.verbose() {
                    eprintln!(
                        "{name}: {} of {} test images",
                        a.saliency.method,
                        frames.len()
                    );
                }
                let (model, _) =
                    steerlab_nn::load_model(run_dir.join(steerlab_nn::train::files::BEST), device)
                        .with_context(|| format!("loading {}", run_dir.display()))?;
                let att = attention::analyse(
                    &model,
                    &run_dir,
                    target,
                    Split::Test,
                    &frames,
                    frames.len(),
                    &a.saliency,
                    &detector,
                    &lanes,
                )?;
                attention::write_files(&att, &out)?;
                crate::cmd::saliency::heatmap_png(
                    &format!(
                        "{} · {} · mean of {} images",
                        name,
                        a.saliency.method,
                        frames.len()
                    ),
                    &att.mean_map,
                    &att.mean_frame,
                    &out.join("mean_map.png"),
                )?;
                att.report
            }
        };
        timings.push((format!("saliency {name}"), t.elapsed().as_secs_f64()));
        let three = |s: steerlab_lanes::RegionShares| [s.left, s.center, s.right];
        row.saliency = report.shares.map(|s| three(s.mean));
        row.saliency_sd = report.shares.map(|s| three(s.sd));
        row.saliency_roi = report.shares_roi.map(|s| three(s.mean));
        row.saliency_roi_sd = report.shares_roi.map(|s| three(s.sd));
        row.saliency_images = report.shares.map(|s| s.count);
        let npy = out.join("mean_map.npy");
        let (_, map) = read_npy(&npy).with_context(|| format!("reading {}", npy.display()))?;
        panels.push((
            format!("{} · {}", model_name(&row.arch), row.strategy),
            map,
            attention::mean_frame(target, &frames),
        ));
    }

    // Fig. 7: one grid, a row per architecture, a column per strategy, one colour scale.
    let grid: Vec<steerlab_report::SaliencyPanel<'_>> = panels
        .iter()
        .map(|(title, map, frame)| steerlab_report::SaliencyPanel {
            title,
            saliency: map,
            frame: frame.as_raw(),
            width: frame.width() as usize,
            height: frame.height() as usize,
        })
        .collect();
    steerlab_report::saliency_grid(&grid, 4, &figures.join("fig7_mean_saliency.png"))?;

    // Fig. 8: the shares per model, without and with the ROI.
    let groups: Vec<steerlab_report::ShareGroup> = rows
        .iter()
        .filter_map(|r| {
            let share = |m: Option<[f64; 3]>, s: Option<[f64; 3]>| {
                Some(steerlab_report::RegionShares {
                    mean_pct: m?,
                    std_pct: s.unwrap_or([0.0; 3]),
                })
            };
            Some(steerlab_report::ShareGroup {
                label: format!("{} · {}", model_name(&r.arch), r.strategy),
                without_roi: share(r.saliency, r.saliency_sd)?,
                with_roi: share(r.saliency_roi, r.saliency_roi_sd)?,
            })
        })
        .collect();
    if !groups.is_empty() {
        steerlab_report::region_share_bars(&groups, &figures.join("fig8_region_shares.png"))?;
    }
    Ok(())
}

/// The saved analysis in `out`, if it was made with this configuration on these frames of
/// this dataset.
fn reusable(
    out: &Path,
    target: &SteerDataset,
    frames: &[usize],
    cfg: &ExperimentConfig,
) -> Option<AttentionReport> {
    let text = std::fs::read_to_string(out.join("saliency.json")).ok()?;
    let r: AttentionReport = serde_json::from_str(&text).ok()?;
    let same = r.saliency == cfg.attention.saliency
        && r.data_checksum == target.checksum()
        && r.images.iter().map(|i| i.frame).eq(frames.iter().copied())
        && out.join("mean_map.npy").exists();
    same.then_some(r)
}

/// Figs. 3 and 4 for the first sampled test frame whose lines were both detected (else the
/// first with lines at all).
fn lane_figures(
    target: &SteerDataset,
    sample: &[usize],
    detector: &LaneDetector,
    lanes: &SplitLanes,
    figures: &Path,
) -> Result<()> {
    let pos = |f: &usize| lanes.indices.binary_search(f).ok();
    let pick = sample
        .iter()
        .find(|f| pos(f).is_some_and(|p| lanes.lanes.lanes[p].both_detected()))
        .or_else(|| {
            sample
                .iter()
                .find(|f| pos(f).is_some_and(|p| lanes.lanes.lanes[p].lines().is_some()))
        });
    let Some(&frame) = pick else {
        tracing::warn!("no sampled test frame has lane lines: Figs. 3 and 4 not drawn");
        return Ok(());
    };
    let ego = lanes.lanes.lanes[pos(&frame).expect("picked from the split")];
    let m = target.meta();
    let (w, h) = (m.width, m.height);
    let yuv = target.image(frame);
    let rgb = steerlab_data::preprocess::yuv_planar_to_image(yuv, w, h);
    let det = detector.detect_yuv(yuv, w, h)?;
    let fig3 = steerlab_lanes::overlay::render_fig3(&rgb, &ego, 4)?;
    steerlab_lanes::overlay::save_png(&fig3, &figures.join("fig3_regions.png"))?;
    let fig4 =
        steerlab_lanes::overlay::render_fig4(&rgb, &det.edges, &ego, &detector.config().roi, 4)?;
    steerlab_lanes::overlay::save_png(&fig4, &figures.join("fig4_roi_regions.png"))?;
    Ok(())
}
