//! Reading an experiment folder's result files: predictions, training metrics, provenance and
//! the datasets named in `results.json`. Every error names the file (and line, column).

use std::path::{Path, PathBuf};

use crate::error::{ReportError, Result};
use steerlab_data::SteerDataset;
use steerlab_spec::run::{METRICS_COLUMNS, PREDICTIONS_COLUMNS, Provenance, Session, files};
use steerlab_study::layout::files::RUNS_DIR;

/// One run's `predictions.csv`: dataset frame index, time (test blocks joined back to back),
/// truth and prediction in degrees.
pub struct Predictions {
    /// Dataset frame indices.
    pub index: Vec<usize>,
    /// Time, seconds, with the gaps between test blocks closed.
    pub t_s: Vec<f64>,
    /// True steering, degrees.
    pub truth: Vec<f64>,
    /// Predicted steering, degrees.
    pub pred: Vec<f64>,
}

/// The named columns of a CSV file with a header, parsed as numbers, in the order of `names`;
/// a bad cell names the file, line and column.
pub fn read_columns(path: &Path, names: &[&str]) -> Result<Vec<Vec<f64>>> {
    read_columns_with_gaps(path, names, &[])
}

/// [`read_columns`], where an empty cell of a column in `gaps` reads as NaN ("not computed").
fn read_columns_with_gaps(path: &Path, names: &[&str], gaps: &[&str]) -> Result<Vec<Vec<f64>>> {
    let read = |source| ReportError::ReadCsv {
        path: path.to_path_buf(),
        source,
    };
    let mut r = csv::Reader::from_path(path).map_err(read)?;
    let header = r.headers().map_err(read)?.clone();
    let at: Vec<usize> = names
        .iter()
        .map(|n| {
            header
                .iter()
                .position(|h| h == *n)
                .ok_or_else(|| ReportError::NoColumn {
                    path: path.to_path_buf(),
                    column: n.to_string(),
                })
        })
        .collect::<Result<_>>()?;
    let mut cols = vec![Vec::new(); names.len()];
    for (k, rec) in r.records().enumerate() {
        let rec = rec.map_err(|source| ReportError::CsvLine {
            path: path.to_path_buf(),
            line: k + 2,
            source,
        })?;
        for ((col, &i), name) in cols.iter_mut().zip(&at).zip(names) {
            let cell = rec.get(i);
            if cell == Some("") && gaps.contains(name) {
                col.push(f64::NAN);
                continue;
            }
            let v = cell
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| ReportError::BadCell {
                    path: path.to_path_buf(),
                    line: k + 2,
                    column: name.to_string(),
                })?;
            col.push(v);
        }
    }
    Ok(cols)
}

/// A run's `predictions.csv`, with the test split's time blocks joined back to back.
pub fn read_predictions(path: &Path) -> Result<Predictions> {
    let cols = read_columns(path, &PREDICTIONS_COLUMNS)?;
    let [index, t, truth, pred]: [Vec<f64>; 4] = cols.try_into().expect("four columns");
    if t.is_empty() {
        return Err(ReportError::NoRows {
            path: path.to_path_buf(),
            what: "predictions",
        });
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

/// `(epoch, train loss, val MSE)` per row of a `metrics.csv`; the val MSE is NaN where the
/// run had no validation frames (an empty cell).
pub fn read_metrics(path: &Path) -> Result<Vec<(f64, f64, f64)>> {
    let c = read_columns_with_gaps(path, &METRICS_COLUMNS[..3], &[METRICS_COLUMNS[2]])?;
    Ok((0..c[0].len())
        .map(|i| (c[0][i], c[1][i], c[2][i]))
        .collect())
}

/// Opens a dataset named in `results.json` (relative to the experiment folder, or absolute).
pub fn open_data(dir: &Path, path: &str) -> Result<SteerDataset> {
    let path = if Path::new(path).is_absolute() {
        PathBuf::from(path)
    } else {
        dir.join(path)
    };
    SteerDataset::open_unverified(&path).map_err(|source| ReportError::Data { path, source })
}

/// Each run's sessions (run name, sessions), from `runs/<cell>/seed-<s>/provenance.json`
/// (run name `<cell>/seed-<s>`) and, for one-seed folders of the older layout,
/// `runs/<cell>/provenance.json` (run name `<cell>`), sorted by run. A file that cannot be
/// read is listed in `unreadable` (the run's other files still tell its numbers).
pub fn provenance(dir: &Path, unreadable: &mut Vec<String>) -> Vec<(String, Vec<Session>)> {
    let Ok(entries) = std::fs::read_dir(dir.join(RUNS_DIR)) else {
        return Vec::new();
    };
    let mut runs: Vec<(String, PathBuf)> = Vec::new();
    for cell in entries.flatten() {
        let name = cell.file_name().to_string_lossy().into_owned();
        runs.push((name.clone(), cell.path()));
        let Ok(seeds) = std::fs::read_dir(cell.path()) else {
            continue;
        };
        for seed in seeds.flatten() {
            let s = seed.file_name().to_string_lossy().into_owned();
            if s.starts_with("seed-") {
                runs.push((format!("{name}/{s}"), seed.path()));
            }
        }
    }
    let mut out: Vec<(String, Vec<Session>)> = Vec::new();
    for (name, run) in runs {
        let path = run.join(files::PROVENANCE);
        if !path.exists() {
            continue;
        }
        match Provenance::read(&path) {
            Ok(p) => out.push((name, p.sessions)),
            Err(err) => unreadable.push(format!("provenance: {err}")),
        }
    }
    out.sort_by_key(|a| natural(&a.0));
    out
}

/// A sort key that orders `seed-2` before `seed-10`.
fn natural(name: &str) -> (String, u64) {
    match name.rsplit_once("/seed-") {
        Some((cell, s)) => (cell.to_string(), s.parse().unwrap_or(u64::MAX)),
        None => (name.to_string(), 0),
    }
}
