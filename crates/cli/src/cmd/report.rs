//! `steerlab report DIR`: the browsable report of an experiment folder — Table I and the
//! paper's figures as PNG beside `DIR/report/index.html` — regenerated from the files in the
//! folder, no retraining.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, ValueHint};
use steerlab_data::SteerDataset;

use crate::experiment::table::{HEADERS, model_name};
use crate::experiment::{Results, compare};
use crate::progress::Ui;

/// Arguments of `steerlab report`.
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The experiment folder (holds results.json).
    #[arg(value_hint = ValueHint::DirPath)]
    dir: PathBuf,
}

/// Runs `steerlab report`.
pub fn run(a: ReportArgs, _ui: &Ui) -> Result<()> {
    let index = write_report(&a.dir)?;
    println!("wrote {}", index.display());
    Ok(())
}

/// Reads `DIR/results.json`; a syntax error names the file, line and column.
pub fn read_results(dir: &Path) -> Result<Results> {
    let path = dir.join("results.json");
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| {
        anyhow::anyhow!(
            "{}: line {}, column {}: {e}",
            path.display(),
            e.line(),
            e.column()
        )
    })
}

/// One run's `predictions.csv`: dataset frame index, time (test blocks joined back to back),
/// truth and prediction in degrees.
struct Predictions {
    index: Vec<usize>,
    t_s: Vec<f64>,
    truth: Vec<f64>,
    pred: Vec<f64>,
}

/// One training curve: label, (epoch, train loss, val MSE) points, fine-tuning start.
struct Curve {
    label: String,
    points: Vec<(f64, f64, f64)>,
    finetune_start: Option<f64>,
}

/// One figure of the report: file name and caption.
struct Figure {
    file: String,
    caption: String,
}

/// Writes `DIR/report/` (figures and `index.html`) and returns the path of `index.html`.
/// What cannot be drawn (a run folder, a file or `results.json` that is missing or damaged)
/// is listed under "Missing" in the page and on stderr. It is an error when nothing at all
/// can be reported, or when `results.json` exists but does not parse (the error names its
/// line and column).
pub fn write_report(dir: &Path) -> Result<PathBuf> {
    if !dir.is_dir() {
        bail!(
            "{}: not an experiment folder (no such folder)",
            dir.display()
        );
    }
    let results_path = dir.join("results.json");
    let mut missing: Vec<String> = Vec::new();
    let results = if results_path.exists() {
        Some(read_results(dir)?)
    } else {
        missing.push(format!(
            "{}: not written yet (the experiment has not finished evaluating; run `steerlab experiment --out {}` again to continue it)",
            results_path.display(),
            dir.display()
        ));
        None
    };
    let out = dir.join("report");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let mut figures: Vec<Figure> = Vec::new();
    let mut add = |r: Result<Figure>, what: &str, missing: &mut Vec<String>| match r {
        Ok(f) => figures.push(f),
        Err(e) => missing.push(format!("{what}: {e:#}")),
    };
    // Training curves need only the run folders: pretraining then fine-tuning on one axis.
    for arch in ["pilotnet", "resnet18"] {
        let file = format!("training_{arch}.png");
        add(
            training_curves(dir, arch, &out.join(&file), &mut missing).map(|_| Figure {
                file: file.clone(),
                caption: format!(
                    "Training curves of {}: train loss and validation MSE per epoch (deg², log scale); fine-tuning continues each pretraining's epochs.",
                    model_name(arch)
                ),
            }),
            &file,
            &mut missing,
        );
    }
    let Some(results) = results else {
        let index = out.join("index.html");
        let provenance = provenance(dir);
        paper_order(&mut figures);
        crate::experiment::write_atomic(&index, &html(None, &[], &figures, &missing, &provenance))?;
        return finish(dir, index, &figures, &missing);
    };
    let mut add = |r: Result<Figure>, what: &str| add(r, what, &mut missing);
    let mut missing_runs = Vec::new();
    // Every run's predictions, read once (Fig. 6 and the research questions use them).
    let mut preds: BTreeMap<String, Predictions> = BTreeMap::new();
    for r in &results.rows {
        match read_predictions(&dir.join(&r.run).join("predictions.csv")) {
            Ok(p) => {
                preds.insert(r.run.clone(), p);
            }
            Err(e) => missing_runs.push(format!("{}: {e:#}", r.run)),
        }
    }
    // Fig. 2: one target frame through the preprocessing.
    add(
        preprocessing_figure(dir, &results, &out.join("fig2_preprocessing.png")).map(|raw| {
            Figure {
                file: "fig2_preprocessing.png".into(),
                caption: if raw {
                    "Fig. 2 — Preprocessing of a simulated left-hand frame: the sky (top rows) is cut, the rest resized to the network input and converted to YUV.".into()
                } else {
                    "Fig. 2 — Preprocessing: a prepared target test frame and its Y, U, V planes (the raw frames are not kept in a .steer file).".into()
                },
            }
        }),
        "fig2_preprocessing.png",
    );

    // Figs. 3, 4, 7, 8 come from the attention stage; copied so the folder stands alone.
    for (file, caption) in [
        (
            "fig3_regions.png",
            "Fig. 3 — Left / Center / Right regions from the detected lane lines of a sample test frame (without ROI).",
        ),
        (
            "fig4_roi_regions.png",
            "Fig. 4 — The road ROI, the Canny edges inside it and the ROI-cut regions.",
        ),
        (
            "fig7_mean_saliency.png",
            "Fig. 7 — Mean Integrated Gradients saliency per model over the sampled test images, one colour scale.",
        ),
        (
            "fig8_region_shares.png",
            "Fig. 8 — Saliency share per region (mean ± sd over images), without and with the ROI.",
        ),
    ] {
        add(
            copy_figure(&dir.join("figures").join(file), &out.join(file)).map(|_| Figure {
                file: file.into(),
                caption: caption.into(),
            }),
            file,
        );
    }
    // Fig. 5: MSE per strategy and architecture.
    let mse: Vec<(&str, &str, f64)> = results
        .rows
        .iter()
        .map(|r| (r.strategy.as_str(), model_name(&r.arch), r.mse_deg2))
        .collect();
    add(
        steerlab_report::mse_bars(&mse, &out.join("fig5_mse.png"))
            .map_err(Into::into)
            .map(|_| Figure {
                file: "fig5_mse.png".into(),
                caption: "Fig. 5 — Test MSE (deg²) per strategy and architecture.".into(),
            }),
        "fig5_mse.png",
    );
    // Fig. 6: per model, scatter and fit; per architecture, the time series of all four.
    for r in &results.rows {
        let Some(p) = preds.get(&r.run) else { continue };
        let name = format!("{}-{}", r.arch, r.strategy);
        let file = format!("fig6_scatter_{name}.png");
        add(
            (|| {
                steerlab_report::scatter_fit(
                    &p.truth,
                    &p.pred,
                    r.slope.unwrap_or(f64::NAN),
                    r.bias_deg.unwrap_or(f64::NAN),
                    &format!("{} · {}", model_name(&r.arch), r.strategy),
                    &out.join(&file),
                )?;
                Ok(Figure {
                    file: file.clone(),
                    caption: format!(
                        "Fig. 6 — {} · {}: predicted vs true steering on the target test split, least-squares line.",
                        model_name(&r.arch),
                        r.strategy
                    ),
                })
            })(),
            &file,
        );
    }
    for arch in ["pilotnet", "resnet18"] {
        let mine: Vec<(&str, &Predictions)> = results
            .rows
            .iter()
            .filter(|r| r.arch == arch)
            .filter_map(|r| Some((r.strategy.as_str(), preds.get(&r.run)?)))
            .collect();
        let Some(&(_, first)) = mine.first() else {
            continue;
        };
        let (t, truth) = (&first.t_s, &first.truth);
        let series: Vec<(&str, &[f64])> = mine
            .iter()
            .filter(|(_, p)| p.t_s == *t)
            .map(|(strategy, p)| (*strategy, p.pred.as_slice()))
            .collect();
        let zoom = zoom_of(t);
        let file = format!("fig6_time_series_{arch}.png");
        add(
            steerlab_report::time_series(t, truth, &series, zoom, &out.join(&file))
                .map_err(Into::into)
                .map(|_| Figure {
                    file: file.clone(),
                    caption: format!(
                        "Fig. 6 — {}: truth and predictions over the target test split (time blocks joined), with a zoomed segment.",
                        model_name(arch)
                    ),
                }),
            &file,
        );
    }
    // Steering histograms of the data.
    add(
        histograms(dir, &results, &out.join("steering_histograms.png")).map(|_| Figure {
            file: "steering_histograms.png".into(),
            caption: "Steering distributions (share of frames per bin): source (right-hand), mirrored source, and the target (left-hand) data before and after selection by steering variation.".into(),
        }),
        "steering_histograms.png",
    );

    let findings = match findings(dir, &results, &preds) {
        Ok(f) => f,
        Err(e) => {
            missing.push(format!("research-question comparisons: {e:#}"));
            Vec::new()
        }
    };
    missing.extend(missing_runs);
    let mut md = String::from("# Findings\n\n");
    for (q, s) in &findings {
        md += &format!("- {q} {s}\n");
    }
    crate::experiment::write_atomic(&dir.join("findings.md"), &md)?;
    let index = out.join("index.html");
    let provenance = provenance(dir);
    paper_order(&mut figures);
    crate::experiment::write_atomic(
        &index,
        &html(Some(&results), &findings, &figures, &missing, &provenance),
    )?;
    finish(dir, index, &figures, &missing)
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
fn finish(dir: &Path, index: PathBuf, figures: &[Figure], missing: &[String]) -> Result<PathBuf> {
    if figures.is_empty() {
        bail!(
            "{}: nothing to report: {}",
            dir.display(),
            missing.join("; ")
        );
    }
    for m in missing {
        eprintln!("report: missing {m}");
    }
    Ok(index)
}

/// Copies a figure into the report folder (atomically: the page never links a partial PNG).
fn copy_figure(from: &Path, to: &Path) -> Result<()> {
    let bytes = std::fs::read(from).with_context(|| format!("copying {}", from.display()))?;
    crate::experiment::write_atomic_bytes(to, &bytes)
}

/// The named columns of a CSV file with a header, parsed as numbers, in the order of `names`;
/// a bad cell names the file, line and column.
fn read_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>> {
    let mut r =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let header = r
        .headers()
        .with_context(|| format!("reading {}", path.display()))?
        .clone();
    let at: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == *n)
                .with_context(|| format!("{}: no column `{n}`", path.display()))
        })
        .collect::<Result<_>>()?;
    let mut cols = vec![Vec::new(); names.len()];
    for (k, rec) in r.records().enumerate() {
        let rec = rec.with_context(|| format!("{}: line {}", path.display(), k + 2))?;
        for ((col, &i), name) in cols.iter_mut().zip(&at).zip(names) {
            let v = rec
                .get(i)
                .and_then(|v| v.parse().ok())
                .with_context(|| format!("{}: line {}: bad {name}", path.display(), k + 2))?;
            col.push(v);
        }
    }
    Ok(cols)
}

/// A run's `predictions.csv`, with the test split's time blocks joined back to back.
fn read_predictions(path: &Path) -> Result<Predictions> {
    let cols = read_columns(path, &["index", "timestamp_s", "truth_deg", "pred_deg"])?;
    let [index, t, truth, pred]: [Vec<f64>; 4] = cols.try_into().expect("four columns");
    if t.is_empty() {
        bail!("{}: no predictions", path.display());
    }
    // Test blocks are separated by train/val blocks: plot them back to back.
    let mut joined = Vec::with_capacity(t.len());
    let mut offset = 0.0;
    for i in 0..t.len() {
        if i > 0 {
            let dt = t[i] - t[i - 1];
            let step = if dt > 0.0 && dt < 1.0 { dt } else { 0.1 };
            offset = joined[i - 1] + step - t[i];
        }
        joined.push(t[i] + offset);
    }
    Ok(Predictions {
        index: index.iter().map(|&i| i as usize).collect(),
        t_s: joined,
        truth,
        pred,
    })
}

/// Opens a dataset named in `results.json` (relative to the experiment folder, or absolute).
fn open_data(dir: &Path, path: &str) -> Result<SteerDataset> {
    let path = if Path::new(path).is_absolute() {
        PathBuf::from(path)
    } else {
        dir.join(path)
    };
    SteerDataset::open_unverified(&path).with_context(|| format!("reading {}", path.display()))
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

fn read_metrics(path: &Path) -> Result<Vec<(f64, f64, f64)>> {
    let c = read_columns(path, &["epoch", "train_loss_deg2", "val_mse_deg2"])?;
    Ok((0..c[0].len())
        .map(|i| (c[0][i], c[1][i], c[2][i]))
        .collect())
}

/// The training curves of `arch`'s four runs; a run whose `metrics.csv` is missing or damaged
/// is left out and listed in `missing` (an error only when none of them can be read).
fn training_curves(dir: &Path, arch: &str, out: &Path, missing: &mut Vec<String>) -> Result<()> {
    let mut owned: Vec<Curve> = Vec::new();
    let mut unread = Vec::new();
    for (pre, fine) in [
        ("source", "finetuned"),
        ("source-flipped", "finetuned-flipped"),
    ] {
        let mut read = |run: &str| {
            let path = dir.join(format!("runs/{arch}-{run}/metrics.csv"));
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
        let f = read(fine);
        let epochs = p.as_ref().map_or(0, Vec::len) as f64;
        if let Some(p) = p {
            owned.push(Curve {
                label: pre.to_string(),
                points: p,
                finetune_start: None,
            });
        }
        if let Some(f) = f {
            owned.push(Curve {
                label: fine.to_string(),
                points: f.into_iter().map(|(e, a, b)| (e + epochs, a, b)).collect(),
                finetune_start: (epochs > 0.0).then_some(epochs + 0.5),
            });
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
    let series: Vec<steerlab_report::TrainingSeries<'_>> = owned
        .iter()
        .map(|c| steerlab_report::TrainingSeries {
            label: &c.label,
            points: &c.points,
            finetune_start: c.finetune_start,
        })
        .collect();
    steerlab_report::training_curves(&series, out)?;
    Ok(())
}

/// Fig. 2 for a frame in the middle of the target recording: re-rendered by the simulator with
/// the experiment's settings when the data is simulated (returns `true`), else the first test
/// frame of the user's `.steer` file, prepared steps only (`false`).
fn preprocessing_figure(dir: &Path, results: &Results, out: &Path) -> Result<bool> {
    let c = &results.config.target;
    let pre = steerlab_data::PreprocessConfig::default();
    let (w, h) = (pre.width as usize, pre.height as usize);
    if let Some(sim) = c.sim_config(steerlab_sim::Domain::LeftHand) {
        let (raw, _) = steerlab_sim::render_frame_rgb(&sim, c.frames / 2)
            .context("rendering a target frame")?;
        let mut p = steerlab_data::Preprocessor::new();
        let yuv = p.prepare(&raw, &pre);
        let rgb = steerlab_data::preprocess::yuv_planar_to_image(&yuv, pre.width, pre.height);
        steerlab_report::preprocessing_steps(
            &steerlab_report::PreprocessSteps {
                raw: Some(steerlab_report::RawFrame {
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
    let ds = open_data(dir, &results.target.path)?;
    let i = *ds
        .indices(steerlab_data::Split::Test)
        .first()
        .context("the target data has no test frame")?;
    let m = ds.meta();
    let (w, h) = (m.width as usize, m.height as usize);
    let yuv = ds.image(i);
    let rgb = steerlab_data::preprocess::yuv_planar_to_image(yuv, m.width, m.height);
    steerlab_report::preprocessing_steps(
        &steerlab_report::PreprocessSteps {
            raw: None,
            prepared_rgb: rgb.as_raw(),
            yuv,
            width: w,
            height: h,
        },
        out,
    )?;
    Ok(false)
}

/// One training or resume session of a run, from its `provenance.json`.
#[derive(serde::Deserialize)]
struct Session {
    kind: String,
    unix_time_s: u64,
    #[serde(default)]
    host: String,
    #[serde(default)]
    cpu: String,
    #[serde(default)]
    cpus: u64,
    #[serde(default)]
    torch_threads: i64,
    #[serde(default)]
    device: String,
    #[serde(default)]
    steerlab_version: String,
}

#[derive(serde::Deserialize)]
struct ProvenanceFile {
    sessions: Vec<Session>,
}

/// Each run's sessions (run name, sessions), from `runs/*/provenance.json`, sorted by run.
/// Unreadable files are skipped (the run's other files still tell its numbers).
fn provenance(dir: &Path) -> Vec<(String, Vec<Session>)> {
    let Ok(entries) = std::fs::read_dir(dir.join("runs")) else {
        return Vec::new();
    };
    let mut out: Vec<(String, Vec<Session>)> = entries
        .filter_map(|e| {
            let e = e.ok()?;
            let text = std::fs::read_to_string(e.path().join("provenance.json")).ok()?;
            let p: ProvenanceFile = serde_json::from_str(&text).ok()?;
            Some((e.file_name().to_string_lossy().into_owned(), p.sessions))
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

/// `unix_time_s` as `YYYY-MM-DD HH:MM UTC` (proleptic Gregorian calendar).
fn utc(unix_time_s: u64) -> String {
    let days = (unix_time_s / 86_400) as i64;
    let secs = unix_time_s % 86_400;
    // Days since 1970-01-01 to a civil date (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!(
        "{y:04}-{m:02}-{d:02} {:02}:{:02} UTC",
        secs / 3600,
        secs % 3600 / 60
    )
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
        steerlab_report::Dataset {
            label: "source (right-hand)",
            steering_deg: &s,
        },
        steerlab_report::Dataset {
            label: "source mirrored",
            steering_deg: &m,
        },
    ];
    if let Some(b) = &before {
        sets.push(steerlab_report::Dataset {
            label: "target (left-hand), all frames",
            steering_deg: b,
        });
    }
    sets.push(steerlab_report::Dataset {
        label: if c.select.is_some() {
            "target (left-hand), selected"
        } else {
            "target (left-hand)"
        },
        steering_deg: &t,
    });
    steerlab_report::histograms(&sets, 31, out)?;
    Ok(())
}

/// Escapes text for HTML.
fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// The research questions answered per architecture: (question, sentence).
fn findings(
    dir: &Path,
    results: &Results,
    preds: &BTreeMap<String, Predictions>,
) -> Result<Vec<(String, String)>> {
    let target = open_data(dir, &results.target.path)?;
    let blocks = steerlab_data::split::time_blocks(
        target.timestamps_s(),
        target.sequence_ids(),
        results.config.target.block_s,
    );
    let errors = |run: &str| -> Result<(&[usize], Vec<f64>)> {
        let p = preds
            .get(run)
            .with_context(|| format!("{run}: no predictions"))?;
        let sq = p.truth.iter().zip(&p.pred).map(|(t, y)| (y - t).powi(2));
        Ok((&p.index, sq.collect()))
    };
    let mut out = Vec::new();
    for arch in ["pilotnet", "resnet18"] {
        for (k, (base, other, question)) in compare::QUESTIONS.iter().enumerate() {
            let row = |s: &str| {
                results
                    .rows
                    .iter()
                    .find(|r| r.arch == arch && r.strategy == s)
            };
            let (Some(a), Some(b)) = (row(base), row(other)) else {
                continue;
            };
            let (ia, ea) = errors(&a.run)?;
            let (ib, eb) = errors(&b.run)?;
            if ia != ib {
                bail!("{} and {} were evaluated on different frames", a.run, b.run);
            }
            let bl: Vec<(u32, u64)> = ia
                .iter()
                .map(|&i| blocks.get(i).copied().unwrap_or((u32::MAX, i as u64)))
                .collect();
            let seed = results.config.seed ^ (k as u64) << 8;
            let Some((diff, ci, nb)) = compare::block_bootstrap_diff(&ea, &eb, &bl, seed) else {
                continue;
            };
            let c = compare::Comparison {
                arch: arch.into(),
                question: (*question).into(),
                baseline: (*base).into(),
                strategy: (*other).into(),
                baseline_mse_deg2: a.mse_deg2,
                mse_deg2: b.mse_deg2,
                diff_deg2: diff,
                ci95_deg2: ci,
                blocks: nb,
                significant: ci[0] > 0.0 || ci[1] < 0.0,
            };
            let mut text = compare::sentence(&c, model_name(arch));
            if let Some(shares) = share_comparison(dir, &a.run, &b.run, seed) {
                text += &format!(" Saliency, {shares}.");
            }
            out.push(((*question).to_string(), text));
        }
    }
    Ok(out)
}

/// The Left and Right share differences (whole image) between two runs' analyses of the same
/// images, if both have one.
fn share_comparison(dir: &Path, run_a: &str, run_b: &str, seed: u64) -> Option<String> {
    let read = |run: &str| -> Option<crate::attention::AttentionReport> {
        let text = std::fs::read_to_string(dir.join(run).join("saliency/saliency.json")).ok()?;
        serde_json::from_str(&text).ok()
    };
    let (a, b) = (read(run_a)?, read(run_b)?);
    let by_frame: BTreeMap<usize, steerlab_lanes::RegionShares> = a
        .images
        .iter()
        .filter_map(|i| Some((i.frame, i.shares?)))
        .collect();
    let pairs: Vec<(steerlab_lanes::RegionShares, steerlab_lanes::RegionShares)> = b
        .images
        .iter()
        .filter_map(|i| Some((*by_frame.get(&i.frame)?, i.shares?)))
        .collect();
    if pairs.is_empty() {
        return None;
    }
    let part = |what: &str, f: fn(&steerlab_lanes::RegionShares) -> f64, k: u64| {
        let xa: Vec<f64> = pairs.iter().map(|p| f(&p.0)).collect();
        let xb: Vec<f64> = pairs.iter().map(|p| f(&p.1)).collect();
        let (d, ci) = compare::paired_bootstrap_mean_diff(&xa, &xb, seed ^ k)?;
        Some(compare::share_sentence(what, d, ci, pairs.len()))
    };
    Some(format!(
        "{}; {}",
        part("Left share", |s| s.left, 1)?,
        part("Right share", |s| s.right, 2)?
    ))
}

/// The four strategies (paper Fig. 1) as a table: strategy, pretraining data, fine-tuning data.
const STRATEGY_DATA: [(&str, &str, &str); 4] = [
    ("source", "right-hand (source), as recorded", "—"),
    (
        "source-flipped",
        "right-hand (source), mirrored: image flipped, steering negated",
        "—",
    ),
    (
        "finetuned",
        "right-hand (source), as recorded",
        "left-hand (target) train split",
    ),
    (
        "finetuned-flipped",
        "right-hand (source), mirrored",
        "left-hand (target) train split",
    ),
];

fn html(
    results: Option<&Results>,
    findings: &[(String, String)],
    figures: &[Figure],
    missing: &[String],
    provenance: &[(String, Vec<Session>)],
) -> String {
    let mut h = String::from(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<title>steerlab report</title>\n<style>\nbody{font-family:sans-serif;max-width:1300px;margin:2em auto;padding:0 1em;color:#222}\ntable{border-collapse:collapse;font-size:14px;margin:.5em 0}td,th{border:1px solid #bbb;padding:4px 8px;text-align:right}th{background:#eee}td:first-child,td:nth-child(2){text-align:left}\ntable.text td{text-align:left}\nfigure{margin:2em 0}img{max-width:100%;border:1px solid #ddd}figcaption{color:#444;margin-top:.4em}\ncode,pre{background:#f6f6f6}.missing{color:#a40000}\n</style>\n</head>\n<body>\n<h1>steerlab: right-hand → left-hand steering study</h1>\n",
    );
    if let Some(results) = results {
        let _ = writeln!(
            h,
            "<p>steerlab {} · seed {} · target test split: {} frames · constant predictor (target train mean) MSE {:.3} deg²</p>",
            esc(&results.steerlab_version),
            results.config.seed,
            results.rows.first().map_or(0, |r| r.count),
            results.constant_baseline_mse_deg2
        );
        h += "<h2>Table I</h2>\n<table>\n<tr>";
        for c in HEADERS {
            let _ = write!(h, "<th>{}</th>", esc(c));
        }
        h += "</tr>\n";
        for line in crate::experiment::table::markdown(&results.rows)
            .lines()
            .skip(2)
        {
            h += "<tr>";
            for cell in line.trim_matches('|').split('|') {
                let cell = cell.trim();
                let cell = match cell.strip_prefix("**").and_then(|c| c.strip_suffix("**")) {
                    Some(b) => format!("<b>{}</b>", esc(b)),
                    None => esc(cell),
                };
                let _ = write!(h, "<td>{cell}</td>");
            }
            h += "</tr>\n";
        }
        h += "</table>\n<p>Slope: least-squares slope of prediction on truth (the paper's \"Correlation\"); best MSE per architecture in bold; shares in % of each image's saliency. Also in <code>table.md</code> and <code>table.csv</code> beside <code>results.json</code>.</p>\n";
        if !findings.is_empty() {
            h += "<h2>Research questions</h2>\n<ul>\n";
            for (q, s) in findings {
                let _ = writeln!(h, "<li><b>{}</b> {}</li>", esc(q), esc(s));
            }
            h += "</ul>\n<p>Intervals: 95 % percentile block bootstrap of the MSE difference, resampling the target test split's time blocks (2,000 resamples, seeded). Saliency-share intervals resample the sampled images (paired, 2,000 resamples); the images come from few time blocks and neighbours look alike, so those intervals understate the uncertainty: read differences of a point or two as none. One training seed: all intervals cover test-set sampling, not training randomness.</p>\n";
        }
        h += "<h2>Strategies (Fig. 1)</h2>\n<table class=\"text\">\n<tr><th>Strategy</th><th>Pretraining data</th><th>Fine-tuning data</th>";
        for &arch in &results.config.archs {
            let _ = write!(
                h,
                "<th>{} epochs (lr)</th>",
                esc(model_name(&arch.to_string()))
            );
        }
        h += "</tr>\n";
        for (name, pre, fine) in STRATEGY_DATA {
            let _ = write!(
                h,
                "<tr><td>{}</td><td>{}</td><td>{}</td>",
                esc(name),
                esc(pre),
                esc(fine)
            );
            for &arch in &results.config.archs {
                let p = results.config.pretrain.get(arch);
                let cell = if fine == "—" {
                    format!("{} ({})", p.epochs, p.lr)
                } else {
                    let f = results.config.finetune.get(arch);
                    format!("{} ({}) + {} ({})", p.epochs, p.lr, f.epochs, f.lr)
                };
                let _ = write!(h, "<td>{}</td>", esc(&cell));
            }
            h += "</tr>\n";
        }
        h += "</table>\n<p>Every model is evaluated on the left-hand (target) test split. Fine-tuning starts from the weights of the pretraining run above it and trains every layer.</p>\n";
    }
    if !missing.is_empty() {
        h += "<h2 class=\"missing\">Missing</h2>\n<p>These parts of the experiment folder could not be read; the rest of the report is drawn without them.</p>\n<ul>\n";
        for m in missing {
            let _ = writeln!(h, "<li>{}</li>", esc(m));
        }
        h += "</ul>\n";
    }
    h += "<h2>Figures</h2>\n";
    for f in figures {
        let _ = writeln!(
            h,
            "<figure><img src=\"{}\" alt=\"{}\"><figcaption>{}</figcaption></figure>",
            esc(&f.file),
            esc(&f.file),
            esc(&f.caption)
        );
    }
    h += "<h2>Provenance</h2>\n";
    if let Some(results) = results {
        h += "<ul>\n";
        for (side, d) in [("source", &results.source), ("target", &results.target)] {
            let _ = writeln!(
                h,
                "<li>{side}: <code>{}</code>, {} frames (train/val/test {}/{}/{}), checksum <code>{}</code></li>",
                esc(&d.path),
                d.frames,
                d.splits[0],
                d.splits[1],
                d.splits[2],
                esc(&d.checksum)
            );
        }
        let _ = writeln!(
            h,
            "<li>steerlab {}, seed {}</li>\n</ul>",
            esc(&results.steerlab_version),
            results.config.seed
        );
    }
    if !provenance.is_empty() {
        h += "<p>Training sessions, from each run's <code>provenance.json</code>:</p>\n<table class=\"text\">\n<tr><th>Run</th><th>Session</th><th>Date</th><th>Host</th><th>CPU</th><th>Cores</th><th>Torch threads</th><th>Device</th><th>steerlab</th></tr>\n";
        for (run, sessions) in provenance {
            for s in sessions {
                let _ = writeln!(
                    h,
                    "<tr><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
                    esc(run),
                    esc(&s.kind),
                    utc(s.unix_time_s),
                    esc(&s.host),
                    esc(&s.cpu),
                    s.cpus,
                    s.torch_threads,
                    esc(&s.device),
                    esc(&s.steerlab_version)
                );
            }
        }
        h += "</table>\n";
    }
    if let Some(results) = results {
        h += "<h3>Configuration</h3>\n<pre>";
        h += &esc(&results.config.to_toml());
        h += "</pre>\n";
    }
    h += "<p>Run folders hold <code>config.toml</code>, <code>metrics.csv</code>, <code>eval.json</code>, <code>predictions.csv</code>, <code>provenance.json</code> and <code>saliency/</code>.</p>\n</body>\n</html>\n";
    h
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates() {
        assert_eq!(utc(0), "1970-01-01 00:00 UTC");
        assert_eq!(utc(951_782_400), "2000-02-29 00:00 UTC");
        assert_eq!(utc(1_797_277_706), "2026-12-14 19:48 UTC");
    }
}
