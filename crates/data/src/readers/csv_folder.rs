//! The generic CSV folder: `labels.csv` with a header, images beside it.
//!
//! Columns (any order; others are ignored):
//! - `frame` (required): image path relative to the folder of `labels.csv`;
//! - exactly one steering column whose name carries its unit: `steering_deg` (steering-wheel
//!   degrees, positive = left), `steering_rad` (radians, converted × 180/π) or
//!   `steering_norm` (normalised, × `--norm-range-deg`, which is then required);
//! - `timestamp_s` (optional; without it `--source-fps` is required and frame `i` is at
//!   `i / fps`), `speed_mps` (optional), `sequence_id` (optional, default 0).
//!
//! A `lanes.csv` beside `labels.csv` (written by `steerlab synth`) is read too: its
//! ground-truth lanes travel into the `.steer` file.

use std::collections::HashMap;
use std::path::Path;

use super::{
    Format, ImageRef, ReaderOptions, Recording, RowErrors, Sample, Sequences, check_deg,
    check_monotonic, check_not_empty, parse_angle, resolve,
};
use crate::csv_text::CsvText;
use crate::error::{DataError, Result};

/// Accepted steering column names.
pub const STEERING_COLUMNS: [&str; 3] = ["steering_deg", "steering_rad", "steering_norm"];

/// Reads a generic `labels.csv`.
pub fn read(path: &Path, opts: &ReaderOptions) -> Result<Recording> {
    if !path.is_file() {
        return Err(DataError::io(
            path,
            std::io::Error::new(std::io::ErrorKind::NotFound, "labels.csv not found"),
        ));
    }
    let base = path.parent().unwrap_or(Path::new("."));
    let text = CsvText::read(path)?;
    let mut rdr = text.reader(
        csv::ReaderBuilder::new()
            .has_headers(true)
            .trim(csv::Trim::All)
            .flexible(false),
    );
    let headers = rdr
        .headers()
        .map_err(|e| DataError::parse(path, 1, e.to_string()))?
        .clone();
    let col = |name: &str| headers.iter().position(|h| h == name);
    let frame_col = col("frame").ok_or_else(|| {
        DataError::parse(
            path,
            1,
            format!(
                "no `frame` column (header: {})",
                headers.iter().collect::<Vec<_>>().join(",")
            ),
        )
    })?;
    let steer: Vec<(usize, &str)> = STEERING_COLUMNS
        .iter()
        .filter_map(|&n| col(n).map(|i| (i, n)))
        .collect();
    let (steer_col, steer_name) = match steer.as_slice() {
        [one] => *one,
        [] => {
            return Err(DataError::parse(
                path,
                1,
                format!(
                    "no steering column: header has {}; accepted names are {} (the name carries the unit)",
                    headers.iter().collect::<Vec<_>>().join(","),
                    STEERING_COLUMNS.join(", ")
                ),
            ));
        }
        many => {
            return Err(DataError::parse(
                path,
                1,
                format!(
                    "more than one steering column ({}); keep exactly one",
                    many.iter().map(|(_, n)| *n).collect::<Vec<_>>().join(", ")
                ),
            ));
        }
    };
    let scale = match steer_name {
        "steering_deg" => 1.0,
        "steering_rad" => 180.0 / std::f64::consts::PI,
        _ => opts.norm_range_deg.ok_or_else(|| {
            DataError::Invalid(format!(
                "{}: column `steering_norm` holds normalised angles; pass --norm-range-deg DEG \
                 (the angle that 1.0 stands for)",
                path.display()
            ))
        })?,
    };
    let ts_col = col("timestamp_s");
    let speed_col = col("speed_mps");
    let seq_col = col("sequence_id");
    if ts_col.is_none() && opts.source_fps.is_none() {
        return Err(DataError::Invalid(format!(
            "{}: no `timestamp_s` column; pass --source-fps F to time frames at i / F",
            path.display()
        )));
    }
    let lanes = read_lanes_beside(path)?;
    let mut errors = RowErrors::new(opts.skip_bad);
    let mut samples = Vec::new();
    for (row, rec) in rdr.records().enumerate() {
        let Some((rec, line)) = errors.record(path, &text, rec)? else {
            continue;
        };
        let parsed = (|| -> std::result::Result<Sample, String> {
            let frame = &rec[frame_col];
            if frame.is_empty() {
                return Err("column `frame` is empty".into());
            }
            let raw = &rec[steer_col];
            let deg = check_deg(parse_angle(raw, steer_name)? * scale, steer_name, raw)?;
            let timestamp_s = match ts_col {
                Some(c) => {
                    let t = parse_angle(&rec[c], "timestamp_s")?;
                    if t < 0.0 {
                        return Err(format!("column `timestamp_s`: {:?} is negative", &rec[c]));
                    }
                    t
                }
                None => row as f64 / opts.source_fps.unwrap_or(1.0),
            };
            let speed_mps = match speed_col {
                Some(c) if !rec[c].is_empty() => Some(parse_angle(&rec[c], "speed_mps")? as f32),
                _ => None,
            };
            let sequence_id = match seq_col {
                Some(c) => rec[c].parse::<u32>().map_err(|_| {
                    format!(
                        "column `sequence_id`: {:?} is not a non-negative integer",
                        &rec[c]
                    )
                })?,
                None => 0,
            };
            let img = resolve(base, frame);
            if !img.is_file() {
                return Err(format!("image {} is listed but not found", img.display()));
            }
            Ok(Sample {
                image: ImageRef::File(img),
                steering_deg: deg,
                timestamp_s,
                sequence_id,
                speed_mps,
                lanes: lanes.as_ref().and_then(|l| l.get(frame).cloned()),
                line,
            })
        })();
        match parsed {
            Ok(s) => samples.push(s),
            Err(m) => errors.handle(path, line, m)?,
        }
    }
    // Without a `sequence_id` column, logged times tell where appended sessions start.
    let sequences = match (seq_col, ts_col) {
        (None, Some(_)) => Sequences::Sessions(opts.session_gap_s),
        _ => Sequences::AsRead,
    };
    let sequences = check_monotonic(&mut samples, path, &mut errors, false, sequences)?;
    check_not_empty(&samples, path, &errors, true)?;
    Ok(Recording {
        format: Format::Csv,
        label_file: path.into(),
        description: format!(
            "generic CSV {} (column {steer_name}{})",
            path.display(),
            if scale != 1.0 {
                format!(" × {scale}")
            } else {
                String::new()
            }
        ),
        samples,
        sequences,
        skipped: errors.skipped,
        video: None,
        labelled: true,
    })
}

fn read_lanes_beside(labels: &Path) -> Result<Option<HashMap<String, crate::lanes::FrameLanes>>> {
    let p = labels.with_file_name("lanes.csv");
    if !p.is_file() {
        return Ok(None);
    }
    Ok(Some(
        crate::lanes::read_lanes_csv(&p)?.into_iter().collect(),
    ))
}
