//! The figures drawn from `results.json`: Figs. 2 and 5–8 of the paper (Figs. 3, 4, 7, 8
//! copied from the attention stage), the steering histograms, the closed-loop, label-budget
//! and side × look figures.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use steerlab_data::atomic::write_atomic;
use steerlab_spec::Arch;
use steerlab_spec::run::files as run_files;
use steerlab_study::layout::{self, files};
use steerlab_study::{Results, Row};

use super::{Collect, Figure, Predictions, Simulator, open_data, seed_note};
use crate::error::{ReportError, Result, full_chain};

/// Figs. 3, 4, 7, 8 come from the attention stage; copied so the folder stands alone.
pub(super) fn copied_figures(dir: &Path, results: &Results, out: &Path, c: &mut Collect) {
    let with_shares = results
        .rows
        .iter()
        .map(|r| r.values(|s| s.saliency.map(|v| v[0])).len())
        .max()
        .unwrap_or(0);
    let fig8 = format!(
        "Fig. 8 — Saliency share per region, without and with the ROI: per model, the mean ± sd over seeds (n={with_shares}) of each seed's mean share over its images."
    );
    for (file, caption) in [
        (
            files::FIG3,
            "Fig. 3 — Left / Center / Right regions from the detected lane lines of a sample test frame (without ROI).",
        ),
        (
            files::FIG4,
            "Fig. 4 — The road ROI, the Canny edges inside it and the ROI-cut regions.",
        ),
        (
            files::FIG7,
            "Fig. 7 — Mean Integrated Gradients saliency per model over the sampled test images; one colour scale per architecture, each relative to that architecture's largest value (more than four strategies wrap into rows of three).",
        ),
        (files::FIG8, &fig8),
    ] {
        let r = copy_figure(&dir.join(files::FIGURES_DIR).join(file), &out.join(file)).map(|_| {
            Figure {
                file: file.into(),
                caption: caption.to_string(),
            }
        });
        c.add(r, file);
    }
    let strip = copy_figure(
        &dir.join(files::FIGURES_DIR).join(files::LANE_STRIP),
        &out.join(files::LANE_STRIP),
    )
    .map(|_| Figure {
        file: files::LANE_STRIP.into(),
        caption: lane_strip_caption(&dir.join(files::FIGURES_DIR).join(files::LANE_STRIP_JSON)),
    });
    c.add(strip, files::LANE_STRIP);
}

/// The caption of the lane strip, with what `lanes_strip.json` says it shows (a generic one
/// when that file is missing or unreadable).
fn lane_strip_caption(json: &Path) -> String {
    let mut caption = String::from(
        "Lane overlays of sampled test images (the first architecture's first seed): the left line cyan, the right line magenta (dotted: a fallback), Left / Center / Right tinted blue / green / orange, the ROI red, edges yellow; the bars along the top are each line's confidence (green: trusted, orange: both lines detected but one not confident enough, red: a line not detected; the white tick is the threshold).",
    );
    let Some(v) = std::fs::read(json)
        .ok()
        .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
    else {
        return caption;
    };
    let frames = v["frames"].as_array().map_or(&[][..], |a| a.as_slice());
    let shown_excluded = frames.iter().filter(|f| f["used"] == false).count();
    let (sample, excluded) = (v["sample"].as_u64(), v["excluded"].as_u64());
    if let (Some(sample), Some(excluded)) = (sample, excluded) {
        let list = frames
            .iter()
            .filter_map(|f| f["frame"].as_u64().map(|i| i.to_string()))
            .collect::<Vec<_>>()
            .join(", ");
        caption.push_str(&format!(
            " Frames {list}: {} of them excluded from the region shares, of {excluded} excluded among the {sample} sampled images.",
            shown_excluded
        ));
    }
    caption
}

/// Fig. 5: MSE per strategy and architecture, mean ± sd over seeds.
pub(super) fn mse_figure(results: &Results, out: &Path, c: &mut Collect) {
    let mse: Vec<(&str, &str, f64, f64)> = results
        .rows
        .iter()
        .filter_map(|r| {
            let s = r.summary(|s| Some(s.mse_deg2))?;
            Some((
                r.strategy.as_str(),
                r.arch.display_name(),
                s.mean,
                s.sd.unwrap_or(0.0),
            ))
        })
        .collect();
    let n: BTreeSet<usize> = results.rows.iter().map(|r| r.seeds.len()).collect();
    let n = n.iter().map(usize::to_string).collect::<Vec<_>>().join("–");
    let caption = if results.rows.iter().all(|r| r.seeds.len() <= 1) {
        "Fig. 5 — Test MSE (deg²) per strategy and architecture (one seed per cell: no error bars)."
            .to_string()
    } else {
        format!(
            "Fig. 5 — Test MSE (deg²) per strategy and architecture: mean over seeds, error bars ± one sd over seeds (n={n} seeds per cell)."
        )
    };
    let r = crate::mse_bars_with_sd(&mse, &out.join("fig5_mse.png")).map(|_| Figure {
        file: "fig5_mse.png".into(),
        caption,
    });
    c.add(r, "fig5_mse.png");
}

/// Fig. 6: per model, scatter and fit; per architecture, the time series of all strategies.
pub(super) fn fit_figures(
    results: &Results,
    preds: &BTreeMap<String, Predictions>,
    out: &Path,
    c: &mut Collect,
) {
    for r in &results.rows {
        let Some(first) = r.first() else { continue };
        let Some(p) = preds.get(&first.run) else {
            continue;
        };
        let note = seed_note(first.seed, r.seeds.len());
        let title = format!("{} · {}", r.arch.display_name(), r.strategy);
        let file = format!("fig6_scatter_{}.png", layout::run_name(r.arch, r.strategy));
        let drawn = crate::scatter_fit(
            &p.truth,
            &p.pred,
            first.slope.unwrap_or(f64::NAN),
            first.bias_deg.unwrap_or(f64::NAN),
            &title,
            &out.join(&file),
        )
        .map(|_| Figure {
            file: file.clone(),
            caption: format!(
                "Fig. 6 — {title}, {note}: predicted vs true steering on the test set, least-squares line."
            ),
        });
        c.add(drawn, &file);
    }
    for &arch in &results.config.archs {
        let mine: Vec<(&str, &Predictions, String)> = results
            .rows
            .iter()
            .filter(|r| r.arch == arch)
            .filter_map(|r| {
                let s = r.first()?;
                Some((
                    r.strategy.as_str(),
                    preds.get(&s.run)?,
                    seed_note(s.seed, r.seeds.len()),
                ))
            })
            .collect();
        let Some((_, first, note)) = mine.first() else {
            continue;
        };
        let (t, truth) = (&first.t_s, &first.truth);
        let series: Vec<(&str, &[f64])> = mine
            .iter()
            .filter(|(_, p, _)| p.t_s == *t)
            .map(|(strategy, p, _)| (*strategy, p.pred.as_slice()))
            .collect();
        let file = format!("fig6_time_series_{arch}.png");
        let drawn = crate::time_series(t, truth, &series, zoom_of(t), &out.join(&file))
                .map(|_| Figure {
                file: file.clone(),
                caption: format!(
                    "Fig. 6 — {}, each strategy's {note}: truth and predictions over the test set (test blocks joined), with a zoomed segment.",
                    arch.display_name()
                ),
            });
        c.add(drawn, &file);
    }
}

/// The label-budget curve's figures (test MSE, and autonomy where the models drove).
pub(super) fn budget_figures(results: &Results, out: &Path, c: &mut Collect) {
    if results.budget.is_empty() {
        return;
    }
    let [a, b] = results.config.budget.compare;
    c.add_all(
        crate::budget::budget_figures(results, out),
        "label-budget figures",
        |file| {
            let what = if file.starts_with("budget_mse") {
                "test MSE"
            } else {
                "closed-loop autonomy"
            };
            format!(
                "Label budget (beyond the paper): {what} against the number N of labelled left-hand frames each label-using strategy was trained on (every label it read; the same number of optimiser steps at every N), mean and 95 % t interval over seeds; N = 0 is the model it starts from. Dashed: the study's models trained without target labels. The budget finding compares {a} with {b}, as named in [budget] before any result."
            )
        },
    );
}

/// The side × look ablation's 2 × 2 figure per architecture.
pub(super) fn shift_figures(results: &Results, out: &Path, c: &mut Collect) {
    if results.shift.is_empty() {
        return;
    }
    c.add_all(
        crate::shift::shift_figures(results, out),
        "side × look figures",
        |_| "Side × look ablation (beyond the paper): test MSE of the plain, mirrored and mirrored fine-tuned models in the four simulator worlds, on the same held-out routes in every world (left-hand routes are the right-hand ones mirrored); rows: driving side, columns: look; mean and 95 % t interval over seeds. Top left is the source's world, bottom right the target's. Table A (table_shift.md) has the numbers, the findings the seed-paired contrasts.".into(),
    );
}

/// The closed-loop figures per architecture, where the models drove: the lateral offset over
/// distance of each strategy's first seed on the first route, autonomy against test MSE of
/// every model, per strategy every route's offsets (small multiples), a bird's-eye map of the
/// first route (where the simulator gives its lane centre), and every strategy's test MSE
/// beside its interventions per km with their intervals.
pub(super) fn driving_figures(
    dir: &Path,
    results: &Results,
    sim: &dyn Simulator,
    out: &Path,
    c: &mut Collect,
) {
    let Some(&route) = results.config.drive.routes.first() else {
        return;
    };
    let threshold_m = sim.intervention_threshold_m();
    for &arch in &results.config.archs {
        let rows: Vec<&Row> = results.rows.iter().filter(|r| r.arch == arch).collect();
        if !rows
            .iter()
            .any(|r| r.seeds.iter().any(|s| s.autonomy_pct.is_some()))
        {
            continue;
        }
        offset_figure(dir, arch, &rows, (route, threshold_m), out, c);
        mse_autonomy_figure(results, arch, &rows, out, c);
        super::drive_figures::route_figures(dir, arch, &rows, threshold_m, out, c);
        super::drive_figures::map_figure(dir, results, arch, &rows, (sim, route), out, c);
        super::drive_figures::intervals_figure(arch, &rows, out, c);
    }
}

/// The lateral offset over distance of each of `rows`' first seed on `route`, with the
/// intervention threshold `threshold_m`; a `drive.csv` that cannot be read is listed as
/// missing.
fn offset_figure(
    dir: &Path,
    arch: Arch,
    rows: &[&Row],
    (route, threshold_m): (u64, f64),
    out: &Path,
    c: &mut Collect,
) {
    use crate::driving::{self, OffsetTrace};
    let mut read = Vec::new();
    for r in rows {
        let Some(first) = r.first() else { continue };
        let csv = driving::route_dir(dir, &first.run, route).join(run_files::DRIVE_CSV);
        match driving::read_offsets(&csv) {
            Ok(t) => read.push((format!("{} (seed {})", r.strategy, first.seed), t)),
            Err(e) => c
                .missing
                .push(format!("{}: {}", csv.display(), full_chain(&e))),
        }
    }
    if read.is_empty() {
        return;
    }
    let traces: Vec<OffsetTrace<'_>> = read
        .iter()
        .map(|(label, (d, off, at))| OffsetTrace {
            label,
            distance_m: d,
            offset_m: off,
            interventions_m: at,
        })
        .collect();
    let file = format!("drive_offset_{arch}.png");
    let title = format!("{} · route {route}", arch.display_name());
    let r = driving::lateral_offset_figure(&traces, threshold_m, &title, &out.join(&file)).map(
        |_| Figure {
            file: file.clone(),
            caption: format!(
                "Closed loop — {}: the car's lateral offset from the lane centre over distance on held-out left-hand route {route}, each strategy's first seed; crosses mark interventions (the car reset to the reference driver's pose), dashed lines the ±{threshold_m} m threshold.",
                arch.display_name()
            ),
        },
    );
    c.add(r, &file);
}

/// Autonomy against test MSE of every model of `rows`, with Spearman's ρ in the caption.
fn mse_autonomy_figure(results: &Results, arch: Arch, rows: &[&Row], out: &Path, c: &mut Collect) {
    use crate::driving::{self, ModelPoints, Subset};
    let groups: Vec<(String, Vec<(f64, f64)>)> = rows
        .iter()
        .map(|r| {
            let p = r
                .seeds
                .iter()
                .filter_map(|s| Some((s.mse_deg2, s.autonomy_pct?)))
                .collect();
            (r.strategy.to_string(), p)
        })
        .collect();
    let points: Vec<ModelPoints<'_>> = groups
        .iter()
        .filter(|g| !g.1.is_empty())
        .map(|(label, points)| ModelPoints { label, points })
        .collect();
    let rho = |subset| {
        driving::associate(results, arch, subset)
            .and_then(|a| a.spearman)
            .map_or("undefined".to_string(), |c| {
                format!("{:+.2} [{:+.2}, {:+.2}]", c.value, c.ci95[0], c.ci95[1])
            })
    };
    let file = format!("drive_mse_autonomy_{arch}.png");
    let title = format!(
        "{} · offline MSE vs closed-loop autonomy",
        arch.display_name()
    );
    let r = driving::mse_autonomy_figure(&points, &title, &out.join(&file)).map(|_| Figure {
        file: file.clone(),
        caption: format!(
            "Closed loop — {}: autonomy against test MSE, one dot per model (seed), each strategy in its own colour. As a description, Spearman's ρ {} over all strategies (the source models' far larger MSE makes it large) and {} over the fine-tuned ones (95 % cluster-bootstrap intervals over strategies, a rough guide with few strategies); the findings compare the fine-tuned strategies within replicates with a stratified permutation test.",
            arch.display_name(),
            rho(Subset::All),
            rho(Subset::FineTuned)
        ),
    });
    c.add(r, &file);
}

/// Steering histograms of the data.
pub(super) fn histogram_figure(
    dir: &Path,
    results: &Results,
    sim: &dyn Simulator,
    out: &Path,
    c: &mut Collect,
) {
    let r = histograms(dir, results, sim, &out.join("steering_histograms.png")).map(|_| Figure {
        file: "steering_histograms.png".into(),
        caption: "Steering distributions (share of frames per bin): source (right-hand), mirrored source, and the target (left-hand) data before and after selection by steering variation.".into(),
    });
    c.add(r, "steering_histograms.png");
}

/// Copies a figure into the report folder (atomically: the page never links a partial PNG),
/// with the SVG and CSV beside it when it has them (a plot's; a raster figure has none).
fn copy_figure(from: &Path, to: &Path) -> Result<()> {
    let copy = |from: &Path, to: &Path| -> Result<()> {
        let bytes = std::fs::read(from).map_err(|source| ReportError::File {
            action: "copying",
            path: from.to_path_buf(),
            source,
        })?;
        Ok(write_atomic(to, &bytes)?)
    };
    for ext in ["svg", "csv"] {
        let side = from.with_extension(ext);
        if side.is_file() {
            copy(&side, &to.with_extension(ext))?;
        }
    }
    copy(from, to)
}

/// A zoom window: the middle tenth of the series (at least 10 s when the series is longer).
fn zoom_of(t: &[f64]) -> Option<(f64, f64)> {
    let (lo, hi) = (*t.first()?, *t.last()?);
    let span = hi - lo;
    if span <= 0.0 {
        return None;
    }
    let w = (span / 10.0).max(10.0_f64.min(span / 2.0));
    let mid = lo + span / 2.0;
    Some((mid - w / 2.0, mid + w / 2.0))
}

/// Fig. 2 for a frame in the middle of the target recording: re-rendered by the simulator with
/// the experiment's settings when the data is simulated, else the first test frame of the
/// user's `.steer` file, prepared steps only.
pub(super) fn preprocessing_figure(
    dir: &Path,
    results: &Results,
    sim: &dyn Simulator,
    out: &Path,
    c: &mut Collect,
) {
    let file = "fig2_preprocessing.png";
    let r = draw_preprocessing(dir, results, sim, &out.join(file)).map(|raw| Figure {
        file: file.into(),
        caption: if raw {
            "Fig. 2 — Preprocessing of a simulated left-hand frame: the sky (top rows) is cut, the rest resized to the network input and converted to YUV.".into()
        } else {
            "Fig. 2 — Preprocessing: a prepared test frame and its Y, U, V planes (the raw frames are not kept in a .steer file).".into()
        },
    });
    c.add(r, file);
}

/// Draws Fig. 2; `true` when from a simulated raw frame.
fn draw_preprocessing(
    dir: &Path,
    results: &Results,
    sim: &dyn Simulator,
    out: &Path,
) -> Result<bool> {
    let c = &results.config.target;
    let pre = steerlab_data::PreprocessConfig::default();
    let (w, h) = (pre.width as usize, pre.height as usize);
    if let Some(raw) = sim.render_target_frame(c, c.frames / 2) {
        let raw = raw.map_err(|source| ReportError::Simulator {
            action: "rendering a target frame",
            source,
        })?;
        let mut p = steerlab_data::Preprocessor::new();
        let yuv = p.prepare(&raw, &pre);
        let rgb = steerlab_data::preprocess::yuv_planar_to_image(&yuv, pre.width, pre.height);
        crate::preprocessing_steps(
            &crate::PreprocessSteps {
                raw: Some(crate::RawFrame {
                    rgb: raw.as_raw(),
                    width: raw.width() as usize,
                    height: raw.height() as usize,
                    crop_top_px: pre.crop_for_height(raw.height()) as usize,
                }),
                prepared_rgb: rgb.as_raw(),
                yuv: &yuv,
                width: w,
                height: h,
            },
            out,
        )?;
        return Ok(true);
    }
    let ds = open_data(dir, &results.test.path)?;
    let i = *ds
        .indices(steerlab_data::Split::Test)
        .first()
        .ok_or(ReportError::NoTestFrame)?;
    let m = ds.meta();
    let yuv = ds.image(i);
    let rgb = steerlab_data::preprocess::yuv_planar_to_image(yuv, m.width, m.height);
    crate::preprocessing_steps(
        &crate::PreprocessSteps {
            raw: None,
            prepared_rgb: rgb.as_raw(),
            yuv,
            width: m.width as usize,
            height: m.height as usize,
        },
        out,
    )?;
    Ok(false)
}

/// Steering histograms: source, mirrored source, and the target before selection (simulated
/// data only: the simulator recomputes the drive without rendering) and after.
fn histograms(dir: &Path, results: &Results, sim: &dyn Simulator, out: &Path) -> Result<()> {
    let source = open_data(dir, &results.source.path)?;
    let target = open_data(dir, &results.target.path)?;
    let f64s = |v: &[f32]| v.iter().map(|&v| f64::from(v)).collect::<Vec<f64>>();
    let s = f64s(source.steering_deg());
    let m: Vec<f64> = s.iter().map(|v| -v).collect();
    let t = f64s(target.steering_deg());
    let c = &results.config.target;
    let before = match c.select {
        Some(_) => sim
            .target_steering_deg(c)
            .transpose()
            .map_err(|source| ReportError::Simulator {
                action: "simulating the target drive",
                source,
            })?
            .map(|v| f64s(&v)),
        None => None,
    };
    let mut sets = vec![
        crate::Dataset {
            label: "source (right-hand)",
            steering_deg: &s,
        },
        crate::Dataset {
            label: "source mirrored",
            steering_deg: &m,
        },
    ];
    if let Some(b) = &before {
        sets.push(crate::Dataset {
            label: "target (left-hand), all frames",
            steering_deg: b,
        });
    }
    sets.push(crate::Dataset {
        label: if c.select.is_some() {
            "target (left-hand), selected"
        } else {
            "target (left-hand)"
        },
        steering_deg: &t,
    });
    crate::histograms(&sets, 31, out)?;
    Ok(())
}
