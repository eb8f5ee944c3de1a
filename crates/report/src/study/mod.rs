//! The browsable report of an experiment folder: Table I and the paper's figures as PNG beside
//! `DIR/report/index.html`, regenerated from the folder's result files (no libtorch, no
//! retraining). What cannot be drawn is listed under "Missing"; the page links figures
//! relatively, so the folder can be zipped and opened anywhere.

mod curves;
mod drive_figures;
mod figures;
mod inputs;
mod page;
mod simulator;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use steerlab_data::atomic::write_atomic;
use steerlab_spec::Arch;
use steerlab_spec::run::files as run_files;
use steerlab_study::layout::{self, files};
use steerlab_study::{Results, Strategy};

pub use inputs::{Predictions, open_data, read_columns, read_metrics, read_predictions};
pub use simulator::{NoSimulator, RouteMap, SimError, Simulator};

use crate::error::{ReportError, Result, full_chain};
use crate::findings::Findings;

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
            Err(e) => self.missing.push(format!("{what}: {}", full_chain(&e))),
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
///
/// This is [`write_report_with`] without a simulator ([`NoSimulator`]): for a simulated
/// target, Fig. 2 shows a prepared test frame and the steering histograms leave out the
/// frames before selection.
pub fn write_report(dir: &Path) -> Result<PathBuf> {
    write_report_with(dir, &NoSimulator)
}

/// [`write_report`] with the simulator `sim` (the report does not link it; its callers do):
/// the intervention threshold of the closed-loop figures and, for a simulated target, Fig. 2
/// from a re-rendered raw frame and the target's steering before selection.
pub fn write_report_with(dir: &Path, sim: &dyn Simulator) -> Result<PathBuf> {
    if !dir.is_dir() {
        return Err(ReportError::NotAFolder {
            dir: dir.to_path_buf(),
        });
    }
    let mut c = Collect {
        figures: Vec::new(),
        missing: Vec::new(),
    };
    let results = read_results(dir, &mut c.missing)?;
    let out = dir.join(files::REPORT_DIR);
    std::fs::create_dir_all(&out).map_err(|source| ReportError::File {
        action: "creating",
        path: out.clone(),
        source,
    })?;
    let archs = match &results {
        Some(r) => r.config.archs.clone(),
        None => archs_with_runs(dir),
    };
    curves::training_figures(dir, results.as_ref(), &archs, &out, &mut c);
    let findings = match &results {
        Some(results) => study_outputs(dir, results, sim, &out, &mut c)?,
        None => None,
    };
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
        &figure_entries(&out, &c.figures),
        &c.missing,
        &provenance,
        timings.as_ref(),
    );
    write_atomic(&index, page.as_bytes())?;
    finish(dir, index, &c)
}

/// Each figure with the files beside it in `out` that hold it as data: its SVG (a plot's
/// vectors) and its CSV (the numbers drawn), when they exist.
fn figure_entries<'f>(out: &Path, figures: &'f [Figure]) -> Vec<(&'f Figure, Vec<String>)> {
    figures
        .iter()
        .map(|f| {
            let png = Path::new(&f.file);
            let beside = ["svg", "csv"]
                .iter()
                .map(|e| png.with_extension(e).display().to_string())
                .filter(|name| out.join(name).is_file())
                .collect();
            (f, beside)
        })
        .collect()
}

/// `results.json`, when it exists (else it is listed as missing); a one-seed (schema 1) folder's
/// test blocks counted from the test set, as the findings do.
fn read_results(dir: &Path, missing: &mut Vec<String>) -> Result<Option<Results>> {
    let results_path = dir.join(files::RESULTS_JSON);
    if !results_path.exists() {
        missing.push(format!(
            "{}: not written yet (the experiment has not finished evaluating; run `steerlab experiment --out {}` again to continue it)",
            results_path.display(),
            dir.display()
        ));
        return Ok(None);
    }
    let mut r = Results::read(dir)?;
    if r.test_blocks == 0
        && let Ok(b) = crate::findings::TestBlocks::read(dir, &r)
    {
        r.test_blocks = b.count;
    }
    Ok(Some(r))
}

/// What needs `results.json`: the figures drawn from it, `findings.md` and Table A; returns
/// the findings (`None` when they could not be computed: listed as missing).
fn study_outputs(
    dir: &Path,
    results: &Results,
    sim: &dyn Simulator,
    out: &Path,
    c: &mut Collect,
) -> Result<Option<Findings>> {
    let preds = read_all_predictions(dir, results);
    figures::preprocessing_figure(dir, results, sim, out, c);
    figures::copied_figures(dir, results, out, c);
    figures::mse_figure(results, out, c);
    figures::fit_figures(results, &preds.found, out, c);
    figures::histogram_figure(dir, results, sim, out, c);
    figures::driving_figures(dir, results, sim, out, c);
    figures::budget_figures(results, out, c);
    figures::shift_figures(results, out, c);
    let findings = match crate::findings::answer(dir, results, &preds.found) {
        Ok(f) => Some(f),
        Err(e) => {
            c.missing
                .push(format!("research-question comparisons: {}", full_chain(&e)));
            None
        }
    };
    c.missing.extend(preds.unread);
    if let Some(f) = &findings {
        forest_figure(f, out, c);
    }
    let md = findings.as_ref().map_or_else(
        || {
            "# Findings\n\nNo comparison could be computed (see the report's \"Missing\").\n"
                .to_string()
        },
        |f| f.markdown(),
    );
    write_atomic(&dir.join(files::FINDINGS_MD), md.as_bytes())?;
    write_table_a(dir, results, out)?;
    Ok(findings)
}

/// The findings' forest plot ([`FOREST_PNG`]): every MSE contrast's relative difference with
/// its interval, primary first; shown in the research questions, not among the figures. A
/// failure is listed as missing.
fn forest_figure(f: &Findings, out: &Path, c: &mut Collect) {
    if f.contrasts.is_empty() {
        return;
    }
    let rows: Vec<_> = f.contrasts.iter().map(|c| c.forest_row()).collect();
    if let Err(e) = crate::forest::forest_figure(
        &rows,
        "test MSE difference, % of the baseline's (axis from −100 % to at most +300 %)",
        "Findings: each contrast's difference and interval",
        Some((-100.0, 300.0)),
        &out.join(FOREST_PNG),
    ) {
        c.missing
            .push(format!("the findings' forest plot: {}", full_chain(&e)));
    }
}

/// The forest plot's file in `DIR/report/`.
pub const FOREST_PNG: &str = "findings_forest.png";

/// Writes Table A (`table_shift.md`) with the side × look ablation; without it, removes a
/// stale Table A and its figures (the ablation was dropped from the study: they are not kept
/// beside results that no longer hold them).
fn write_table_a(dir: &Path, results: &Results, out: &Path) -> Result<()> {
    let table_a = dir.join(files::TABLE_SHIFT_MD);
    if !results.shift.is_empty() {
        write_atomic(&table_a, crate::shift::markdown(results).as_bytes())?;
        return Ok(());
    }
    if !table_a.exists() {
        return Ok(());
    }
    let remove = |path: PathBuf| {
        std::fs::remove_file(&path).map_err(|source| ReportError::File {
            action: "removing the stale",
            path,
            source,
        })
    };
    remove(table_a)?;
    for &arch in &results.config.archs {
        let fig = out.join(crate::shift::figure_name(arch));
        // The PNG, its SVG and its data.
        for f in [fig.with_extension("svg"), fig.with_extension("csv"), fig] {
            if f.exists() {
                remove(f)?;
            }
        }
    }
    Ok(())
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
            Err(e) => p.unread.push(format!("{}: {}", s.run, full_chain(&e))),
        }
    }
    p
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
        return Err(ReportError::NothingToReport {
            dir: dir.to_path_buf(),
            missing: c.missing.join("; "),
        });
    }
    for m in &c.missing {
        eprintln!("report: missing {m}");
    }
    Ok(index)
}
