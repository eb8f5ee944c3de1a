//! The browsable report of an experiment folder: Table I and the paper's figures as PNG beside
//! `DIR/report/index.html`, regenerated from the folder's result files (no libtorch, no
//! retraining). What cannot be drawn is listed under "Missing"; the page links figures
//! relatively, so the folder can be zipped and opened anywhere.

mod inputs;
mod page;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use steerlab_data::atomic::write_atomic;
use steerlab_spec::Arch;
use steerlab_spec::run::files as run_files;
use steerlab_study::layout::{self, files};
use steerlab_study::{Results, Strategy};

pub use inputs::{Predictions, open_data, read_columns, read_metrics, read_predictions};

/// One figure of the report: file name (in `DIR/report/`) and caption.
#[derive(Debug, Clone, PartialEq)]
pub struct Figure {
    /// File name.
    pub file: String,
    /// Caption.
    pub caption: String,
}

/// What the report collects as it goes: the figures drawn and what could not be read.
struct Collect {
    figures: Vec<Figure>,
    missing: Vec<String>,
}

impl Collect {
    fn add(&mut self, r: Result<Figure>, what: &str) {
        match r {
            Ok(f) => self.figures.push(f),
            Err(e) => self.missing.push(format!("{what}: {e:#}")),
        }
    }

    /// Adds every figure of `r`, each with the caption `caption(file name)`; an error is
    /// listed as missing `what`.
    fn add_all(
        &mut self,
        r: crate::Result<Vec<PathBuf>>,
        what: &str,
        caption: impl Fn(&str) -> String,
    ) {
        match r {
            Ok(paths) => {
                for p in paths {
                    let file = p
                        .file_name()
                        .map_or(String::new(), |n| n.to_string_lossy().into_owned());
                    self.figures.push(Figure {
                        caption: caption(&file),
                        file,
                    });
                }
            }
            Err(e) => self.missing.push(format!("{what}: {e:#}")),
        }
    }
}

/// Writes `DIR/report/` (figures and `index.html`), `DIR/findings.md` and, with the side ×
/// look ablation, `DIR/table_shift.md` (Table A), and returns the path
/// of `index.html`. What cannot be drawn (a run folder, a file or `results.json` that is
/// missing or damaged) is listed under "Missing" in the page and returned on stderr. It is an
/// error when nothing at all can be reported, or when `results.json` exists but does not parse
/// (the error names its line and column).
pub fn write_report(dir: &Path) -> Result<PathBuf> {
    if !dir.is_dir() {
        bail!(
            "{}: not an experiment folder (no such folder)",
            dir.display()
        );
    }
    let results_path = dir.join(files::RESULTS_JSON);
    let mut c = Collect {
        figures: Vec::new(),
        missing: Vec::new(),
    };
    let results = if results_path.exists() {
        let mut r = Results::read(dir)?;
        if r.test_blocks == 0 {
            // A one-seed (schema 1) folder did not record its blocks: count them from the
            // test set, as the findings do.
            if let Ok(b) = crate::findings::TestBlocks::read(dir, &r) {
                r.test_blocks = b.count;
            }
        }
        Some(r)
    } else {
        c.missing.push(format!(
            "{}: not written yet (the experiment has not finished evaluating; run `steerlab experiment --out {}` again to continue it)",
            results_path.display(),
            dir.display()
        ));
        None
    };
    let out = dir.join(files::REPORT_DIR);
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let archs = match &results {
        Some(r) => r.config.archs.clone(),
        None => archs_with_runs(dir),
    };
    training_figures(dir, results.as_ref(), &archs, &out, &mut c);
    let mut findings = None;
    if let Some(results) = &results {
        let preds = read_all_predictions(dir, results);
        preprocessing_figure(dir, results, &out, &mut c);
        copied_figures(dir, results, &out, &mut c);
        mse_figure(results, &out, &mut c);
        fit_figures(results, &preds.found, &out, &mut c);
        histogram_figure(dir, results, &out, &mut c);
        driving_figures(dir, results, &out, &mut c);
        budget_figures(results, &out, &mut c);
        shift_figures(results, &out, &mut c);
        findings = match crate::findings::answer(dir, results, &preds.found) {
            Ok(f) => Some(f),
            Err(e) => {
                c.missing
                    .push(format!("research-question comparisons: {e:#}"));
                None
            }
        };
        c.missing.extend(preds.unread);
        let md = findings.as_ref().map_or_else(
            || {
                "# Findings\n\nNo comparison could be computed (see the report's \"Missing\").\n"
                    .to_string()
            },
            |f| f.markdown(),
        );
        write_atomic(&dir.join(files::FINDINGS_MD), md.as_bytes())?;
        let table_a = dir.join(files::TABLE_SHIFT_MD);
        if !results.shift.is_empty() {
            write_atomic(&table_a, crate::shift::markdown(results).as_bytes())?;
        } else if table_a.exists() {
            // The ablation was dropped from the study: its table and figures are not kept
            // beside results that no longer hold them.
            std::fs::remove_file(&table_a)
                .with_context(|| format!("removing the stale {}", table_a.display()))?;
            for &arch in &results.config.archs {
                let fig = out.join(crate::shift::figure_name(arch));
                if fig.exists() {
                    std::fs::remove_file(&fig)
                        .with_context(|| format!("removing the stale {}", fig.display()))?;
                }
            }
        }
    }
    let provenance = inputs::provenance(dir, &mut c.missing);
    paper_order(&mut c.figures);
    let index = out.join(files::REPORT_INDEX);
    // Timings are optional (an older folder, or a report before the jobs finished).
    let timings: Option<serde_json::Value> = std::fs::read_to_string(dir.join(files::TIMINGS_JSON))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let page = page::html(
        results.as_ref(),
        findings.as_ref(),
        &c.figures,
        &c.missing,
        &provenance,
        timings.as_ref(),
    );
    write_atomic(&index, page.as_bytes())?;
    finish(dir, index, &c)
}

/// The architectures that have at least one run folder (when `results.json` is missing).
fn archs_with_runs(dir: &Path) -> Vec<Arch> {
    Arch::ALL
        .into_iter()
        .filter(|&a| {
            Strategy::ALL
                .iter()
                .any(|&s| found_run(dir, a, s).is_some())
        })
        .collect()
}

/// The run folder (relative to `dir`) of a cell's first seed: the one `results.json` names,
/// else (no `results.json` yet) the lowest `runs/<arch>-<strategy>/seed-<s>/` on disk, else a
/// one-seed folder `runs/<arch>-<strategy>/` of the older layout holding a `metrics.csv`.
fn first_run(
    dir: &Path,
    results: Option<&Results>,
    arch: Arch,
    strategy: Strategy,
) -> Option<(String, String)> {
    match results {
        Some(r) => {
            let row = r
                .rows
                .iter()
                .find(|r| r.arch == arch && r.strategy == strategy)?;
            let first = row.first()?;
            Some((first.run.clone(), seed_note(first.seed, row.seeds.len())))
        }
        None => found_run(dir, arch, strategy),
    }
}

/// "seed N (first of n)", or "seed N" for one seed.
fn seed_note(seed: u64, n: usize) -> String {
    if n > 1 {
        format!("seed {seed} (first of {n})")
    } else {
        format!("seed {seed}")
    }
}

/// [`first_run`] without `results.json`: scans `runs/<arch>-<strategy>/` for `seed-<s>/`.
fn found_run(dir: &Path, arch: Arch, strategy: Strategy) -> Option<(String, String)> {
    let cell = format!("{}/{}", files::RUNS_DIR, layout::run_name(arch, strategy));
    let seeds: Vec<u64> = std::fs::read_dir(dir.join(&cell))
        .ok()?
        .flatten()
        .filter(|e| e.path().is_dir())
        .filter_map(|e| e.file_name().to_str()?.strip_prefix("seed-")?.parse().ok())
        .collect();
    match seeds.iter().min() {
        Some(&s) => Some((
            layout::run_dir(arch, strategy, s),
            seed_note(s, seeds.len()),
        )),
        None => dir
            .join(&cell)
            .join(run_files::METRICS)
            .is_file()
            .then(|| (cell, "one seed".to_string())),
    }
}

/// Every run's predictions, read once (Fig. 6 and the research questions use them).
pub(crate) struct AllPredictions {
    pub(crate) found: BTreeMap<String, Predictions>,
    pub(crate) unread: Vec<String>,
}

pub(crate) fn read_all_predictions(dir: &Path, results: &Results) -> AllPredictions {
    let mut p = AllPredictions {
        found: BTreeMap::new(),
        unread: Vec::new(),
    };
    let budget = results.budget.iter().flat_map(|r| &r.seeds);
    for s in results.rows.iter().flat_map(|r| &r.seeds).chain(budget) {
        match read_predictions(&dir.join(&s.run).join(run_files::PREDICTIONS)) {
            Ok(x) => {
                p.found.insert(s.run.clone(), x);
            }
            Err(e) => p.unread.push(format!("{}: {e:#}", s.run)),
        }
    }
    p
}

/// Training curves need only the run folders: pretraining then fine-tuning on one axis, of
/// each cell's first seed.
fn training_figures(
    dir: &Path,
    results: Option<&Results>,
    archs: &[Arch],
    out: &Path,
    c: &mut Collect,
) {
    for &arch in archs {
        let file = format!("training_{arch}.png");
        let r = training_curves(dir, results, arch, &out.join(&file), &mut c.missing).map(
            |seeds| Figure {
                file: file.clone(),
                caption: format!(
                    "Training curves of {}: train loss and validation MSE per epoch (deg², log scale) of {seeds}; fine-tuning continues each pretraining's epochs.",
                    arch.display_name()
                ),
            },
        );
        c.add(r, &file);
    }
}

/// Figs. 3, 4, 7, 8 come from the attention stage; copied so the folder stands alone.
fn copied_figures(dir: &Path, results: &Results, out: &Path, c: &mut Collect) {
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
            "Fig. 7 — Mean Integrated Gradients saliency per model over the sampled test images; one colour scale per architecture (row), each relative to that row's largest value.",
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
fn mse_figure(results: &Results, out: &Path, c: &mut Collect) {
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
    let r = crate::mse_bars_with_sd(&mse, &out.join("fig5_mse.png"))
        .map_err(Into::into)
        .map(|_| Figure {
            file: "fig5_mse.png".into(),
            caption,
        });
    c.add(r, "fig5_mse.png");
}

/// Fig. 6: per model, scatter and fit; per architecture, the time series of all strategies.
fn fit_figures(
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
        .map_err(Into::into)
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
            .map_err(Into::into)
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

/// The closed-loop figures per architecture, where the models drove: the lateral offset over
/// distance of each strategy's first seed on the first route, and autonomy against test MSE of
/// every model, with the rank association in the caption.
/// The label-budget curve's figures (test MSE, and autonomy where the models drove).
fn budget_figures(results: &Results, out: &Path, c: &mut Collect) {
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
fn shift_figures(results: &Results, out: &Path, c: &mut Collect) {
    if results.shift.is_empty() {
        return;
    }
    c.add_all(
        crate::shift::shift_figures(results, out),
        "side × look figures",
        |_| "Side × look ablation (beyond the paper): test MSE of the plain, mirrored and mirrored fine-tuned models in the four simulator worlds, on the same held-out routes in every world (left-hand routes are the right-hand ones mirrored); rows: driving side, columns: look; mean and 95 % t interval over seeds. Top left is the source's world, bottom right the target's. Table A (table_shift.md) has the numbers, the findings the seed-paired contrasts.".into(),
    );
}

fn driving_figures(dir: &Path, results: &Results, out: &Path, c: &mut Collect) {
    use crate::driving::{self, ModelPoints, OffsetTrace, Subset};
    let Some(&route) = results.config.drive.routes.first() else {
        return;
    };
    let threshold = steerlab_sim::DriveOptions::default().intervention_threshold_m;
    for &arch in &results.config.archs {
        let rows: Vec<&steerlab_study::Row> =
            results.rows.iter().filter(|r| r.arch == arch).collect();
        if !rows
            .iter()
            .any(|r| r.seeds.iter().any(|s| s.autonomy_pct.is_some()))
        {
            continue;
        }
        let mut read = Vec::new();
        for r in &rows {
            let Some(first) = r.first() else { continue };
            let csv = driving::route_dir(dir, &first.run, route).join(run_files::DRIVE_CSV);
            match driving::read_offsets(&csv) {
                Ok(t) => read.push((format!("{} (seed {})", r.strategy, first.seed), t)),
                Err(e) => c.missing.push(format!("{}: {e:#}", csv.display())),
            }
        }
        if !read.is_empty() {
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
            let r = driving::lateral_offset_figure(&traces, threshold, &title, &out.join(&file))
                .map_err(Into::into)
                .map(|_| Figure {
                    file: file.clone(),
                    caption: format!(
                        "Closed loop — {}: the car's lateral offset from the lane centre over distance on held-out left-hand route {route}, each strategy's first seed; crosses mark interventions (the car reset to the reference driver's pose), dashed lines the ±{threshold} m threshold.",
                        arch.display_name()
                    ),
                });
            c.add(r, &file);
        }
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
        let r = driving::mse_autonomy_figure(&points, &title, &out.join(&file))
            .map_err(Into::into)
            .map(|_| Figure {
                file: file.clone(),
                caption: format!(
                    "Closed loop — {}: autonomy against test MSE, one dot per model (seed). Spearman's ρ {} over all strategies, {} over the fine-tuned ones (95 % cluster-bootstrap intervals over strategies; see the findings).",
                    arch.display_name(),
                    rho(Subset::All),
                    rho(Subset::FineTuned)
                ),
            });
        c.add(r, &file);
    }
}

/// Steering histograms of the data.
fn histogram_figure(dir: &Path, results: &Results, out: &Path, c: &mut Collect) {
    let r = histograms(dir, results, &out.join("steering_histograms.png")).map(|_| Figure {
        file: "steering_histograms.png".into(),
        caption: "Steering distributions (share of frames per bin): source (right-hand), mirrored source, and the target (left-hand) data before and after selection by steering variation.".into(),
    });
    c.add(r, "steering_histograms.png");
}

/// Sorts figures by their number in the paper (`figN_…`), unnumbered ones last, otherwise
/// keeping the order they were drawn in.
fn paper_order(figures: &mut [Figure]) {
    figures.sort_by_key(|f| {
        f.file
            .strip_prefix("fig")
            .and_then(|r| r.split('_').next())
            .and_then(|n| n.parse::<u32>().ok())
            .unwrap_or(u32::MAX)
    });
}

/// Prints what is missing; an error when not one figure could be drawn.
fn finish(dir: &Path, index: PathBuf, c: &Collect) -> Result<PathBuf> {
    if c.figures.is_empty() {
        bail!(
            "{}: nothing to report: {}",
            dir.display(),
            c.missing.join("; ")
        );
    }
    for m in &c.missing {
        eprintln!("report: missing {m}");
    }
    Ok(index)
}

/// Copies a figure into the report folder (atomically: the page never links a partial PNG).
fn copy_figure(from: &Path, to: &Path) -> Result<()> {
    let bytes = std::fs::read(from).with_context(|| format!("copying {}", from.display()))?;
    Ok(write_atomic(to, &bytes)?)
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

/// One training curve: label, (epoch, train loss, val MSE) points, fine-tuning start.
struct Curve {
    label: String,
    points: Vec<(f64, f64, f64)>,
    finetune_start: Option<f64>,
}

/// The training curves of `arch`'s runs (each cell's first seed), each fine-tuning run
/// continuing its pretraining's epochs; a run whose `metrics.csv` is missing or damaged is
/// left out and listed in `missing` (an error only when none of them can be read). Returns
/// which seed the curves show (for the caption).
fn training_curves(
    dir: &Path,
    results: Option<&Results>,
    arch: Arch,
    out: &Path,
    missing: &mut Vec<String>,
) -> Result<String> {
    let mut owned: Vec<Curve> = Vec::new();
    let mut unread = Vec::new();
    let mut notes = BTreeSet::new();
    // The strategies the study ran for `arch` (all of the paper's without `results.json`);
    // AdaBN trains nothing, so it has no curve.
    let ran = |s: Strategy| {
        s != Strategy::AdaBn
            && results.map_or(s.is_papers(), |r| {
                r.rows
                    .iter()
                    .any(|row| row.arch == arch && row.strategy == s)
            })
    };
    let pretrained = Strategy::ALL
        .into_iter()
        .filter(|&s| !s.finetunes() && ran(s));
    for pre in pretrained {
        let mut read = |s: Strategy| {
            let Some((run, note)) = first_run(dir, results, arch, s) else {
                unread.push(format!("no run folder of {arch}-{s}"));
                return None;
            };
            notes.insert(note);
            let path = dir.join(run).join(run_files::METRICS);
            match read_metrics(&path) {
                Ok(m) if !m.is_empty() => Some(m),
                Ok(_) => {
                    unread.push(format!("{}: no epoch finished yet", path.display()));
                    None
                }
                Err(e) => {
                    unread.push(format!("{e:#}"));
                    None
                }
            }
        };
        let p = read(pre);
        let epochs = p.as_ref().map_or(0, Vec::len) as f64;
        if let Some(p) = p {
            owned.push(Curve {
                label: pre.to_string(),
                points: p,
                finetune_start: None,
            });
        }
        for fine in Strategy::ALL
            .into_iter()
            .filter(|&s| s.starts_from() == Some(pre) && ran(s))
        {
            if let Some(f) = read(fine) {
                owned.push(Curve {
                    label: fine.to_string(),
                    points: f.into_iter().map(|(e, a, b)| (e + epochs, a, b)).collect(),
                    finetune_start: (epochs > 0.0).then_some(epochs + 0.5),
                });
            }
        }
    }
    if owned.is_empty() {
        bail!("no training run of {arch}: {}", unread.join("; "));
    }
    let name = out
        .file_name()
        .map_or(String::new(), |n| n.to_string_lossy().into_owned());
    missing.extend(
        unread
            .into_iter()
            .map(|u| format!("{name} (curve left out): {u}")),
    );
    let series: Vec<crate::TrainingSeries<'_>> = owned
        .iter()
        .map(|c| crate::TrainingSeries {
            label: &c.label,
            points: &c.points,
            finetune_start: c.finetune_start,
        })
        .collect();
    crate::training_curves(&series, out)?;
    Ok(if notes.len() == 1 {
        notes.into_iter().next().expect("one")
    } else {
        "each cell's first seed".to_string()
    })
}

/// Fig. 2 for a frame in the middle of the target recording: re-rendered by the simulator with
/// the experiment's settings when the data is simulated, else the first test frame of the
/// user's `.steer` file, prepared steps only.
fn preprocessing_figure(dir: &Path, results: &Results, out: &Path, c: &mut Collect) {
    let file = "fig2_preprocessing.png";
    let r = draw_preprocessing(dir, results, &out.join(file)).map(|raw| Figure {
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
fn draw_preprocessing(dir: &Path, results: &Results, out: &Path) -> Result<bool> {
    let c = &results.config.target;
    let pre = steerlab_data::PreprocessConfig::default();
    let (w, h) = (pre.width as usize, pre.height as usize);
    if let Some(sim) = c.sim_config(steerlab_sim::Domain::LeftHand) {
        let (raw, _) = steerlab_sim::render_frame_rgb(&sim, c.frames / 2)
            .context("rendering a target frame")?;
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
        .context("the test set has no test frame")?;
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
fn histograms(dir: &Path, results: &Results, out: &Path) -> Result<()> {
    let source = open_data(dir, &results.source.path)?;
    let target = open_data(dir, &results.target.path)?;
    let f64s = |v: &[f32]| v.iter().map(|&v| f64::from(v)).collect::<Vec<f64>>();
    let s = f64s(source.steering_deg());
    let m: Vec<f64> = s.iter().map(|v| -v).collect();
    let t = f64s(target.steering_deg());
    let c = &results.config.target;
    let before = match (c.select, c.sim_config(steerlab_sim::Domain::LeftHand)) {
        (Some(_), Some(sim)) => Some(f64s(
            &steerlab_sim::steering_deg(&sim).context("simulating the target drive")?,
        )),
        _ => None,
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
