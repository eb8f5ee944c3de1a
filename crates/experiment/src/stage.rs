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
use steerlab_spec::run::files as run_files;
use steerlab_study::attention::AttentionReport;
use steerlab_study::layout::files;
use steerlab_study::{ExperimentConfig, Row};

use crate::Event;
use crate::attention::{self, SplitLanes};
use crate::runner::Timings;

/// Runs the stage and fills the rows' saliency columns.
pub fn run(
    cfg: &ExperimentConfig,
    dir: &Path,
    target: &SteerDataset,
    rows: &mut [Row],
    device: tch::Device,
    on_event: &mut dyn FnMut(Event<'_>),
    timings: &mut Timings,
) -> Result<()> {
    let a = &cfg.attention;
    a.saliency.validate()?;
    let t = Instant::now();
    let detector = LaneDetector::new(a.lanes.clone())?;
    let lanes = SplitLanes::detect(&detector, target, Split::Test)?;
    let test = target.indices(Split::Test);
    let (sample, clamped) = sample_indices(&test, a.samples, a.seed);
    if clamped {
        on_event(Event::Note(&format!(
            "attention: the target test split has {} frames, fewer than attention.samples = {}; using all",
            test.len(),
            a.samples
        )));
    }
    timings.push((
        "lanes (target test split)".into(),
        t.elapsed().as_secs_f64(),
    ));
    let figures = dir.join(files::FIGURES_DIR);
    std::fs::create_dir_all(&figures).with_context(|| format!("creating {}", figures.display()))?;
    lane_figures(target, &sample, &detector, &lanes, &figures)?;

    let mut panels: Vec<(String, Vec<f32>, RgbImage)> = Vec::new();
    for row in rows.iter_mut() {
        let arch = row.arch;
        let frames = if arch == Arch::ResNet18 && a.resnet18_samples < sample.len() {
            sample_indices(&sample, a.resnet18_samples, a.seed).0
        } else {
            sample.clone()
        };
        let run_dir = dir.join(&row.run);
        let out = run_dir.join(run_files::SALIENCY_DIR);
        let t = Instant::now();
        let name = format!("{}-{}", row.arch, row.strategy);
        let saved = reusable(&out, target, &frames, cfg);
        on_event(Event::Attention {
            name: &name,
            method: a.saliency.method.as_str(),
            images: frames.len(),
            reused: saved.is_some(),
        });
        let report = match saved {
            Some(r) => r,
            None => {
                let (model, _) = steerlab_nn::load_model(run_dir.join(run_files::BEST), device)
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
                attention::heatmap_png(
                    &format!(
                        "{} · {} · mean of {} images",
                        name,
                        a.saliency.method,
                        frames.len()
                    ),
                    &att.mean_map,
                    &att.mean_frame,
                    &out.join(run_files::MEAN_MAP_PNG),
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
        let npy = out.join(run_files::MEAN_MAP_NPY);
        let (_, map) = read_npy(&npy).with_context(|| format!("reading {}", npy.display()))?;
        panels.push((
            format!("{} · {}", row.arch.display_name(), row.strategy),
            map,
            attention::mean_frame(target, &frames),
        ));
    }

    // Fig. 7: one grid, a row per architecture, a column per strategy, a colour scale per
    // row (ResNet-18's maps are far more diffuse than PilotNet's: on one scale its row would
    // be nearly black).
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
    let per_arch = rows
        .first()
        .map_or(1, |f| rows.iter().filter(|r| r.arch == f.arch).count());
    steerlab_report::saliency_grid_scaled(
        &grid,
        per_arch,
        steerlab_report::ColourScale::PerRow,
        &figures.join(files::FIG7),
    )?;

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
                label: format!("{} · {}", r.arch.display_name(), r.strategy),
                without_roi: share(r.saliency, r.saliency_sd)?,
                with_roi: share(r.saliency_roi, r.saliency_roi_sd)?,
            })
        })
        .collect();
    if !groups.is_empty() {
        steerlab_report::region_share_bars(&groups, &figures.join(files::FIG8))?;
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
    let r = AttentionReport::read(&out.join(run_files::SALIENCY_JSON)).ok()?;
    let same = r.saliency == cfg.attention.saliency
        && r.data_checksum == target.checksum()
        && r.images.iter().map(|i| i.frame).eq(frames.iter().copied())
        && out.join(run_files::MEAN_MAP_NPY).exists();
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
    steerlab_lanes::overlay::save_png(&fig3, &figures.join(files::FIG3))?;
    let fig4 =
        steerlab_lanes::overlay::render_fig4(&rgb, &det.edges, &ego, &detector.config().roi, 4)?;
    steerlab_lanes::overlay::save_png(&fig4, &figures.join(files::FIG4))?;
    Ok(())
}
