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

use super::rows::{Finish, LabelRows, check_deg, parse_angle, require_file, resolve};
use super::sequences::Sequences;
use super::{Format, ImageRef, ReaderOptions, Recording, Sample};
use crate::csv_text::CsvText;
use crate::error::{DataError, Result};
use crate::lanes::FrameLanes;

/// Accepted steering column names.
pub const STEERING_COLUMNS: [&str; 3] = ["steering_deg", "steering_rad", "steering_norm"];

/// Reads a generic `labels.csv`.
pub fn read(path: &Path, opts: &ReaderOptions) -> Result<Recording> {
    require_file(path, "labels.csv not found")?;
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
    let cols = Columns::of(&headers, path, opts)?;
    let lanes = read_lanes_beside(path)?;
    let mut rows = LabelRows::new(path, opts.skip_bad);
    for (row, rec) in rdr.records().enumerate() {
        let Some((rec, line)) = rows.record(&text, rec)? else {
            continue;
        };
        let parsed = cols.sample(&rec, row, line, base, lanes.as_ref(), opts);
        rows.push(line, parsed.map(Some))?;
    }
    // Without a `sequence_id` column, logged times tell where appended sessions start.
    let sequences = match (cols.seq, cols.ts) {
        (None, Some(_)) => Sequences::Sessions(opts.session_gap_s),
        _ => Sequences::AsRead,
    };
    let (steer_name, scale) = (cols.steer_name, cols.scale);
    rows.finish(Finish {
        format: Format::Csv,
        description: format!(
            "generic CSV {} (column {steer_name}{})",
            path.display(),
            if scale != 1.0 {
                format!(" × {scale}")
            } else {
                String::new()
            }
        ),
        allow_equal: false,
        sequences,
        header: true,
    })
}

/// Where `labels.csv` keeps each field, found from its header, and the steering unit.
struct Columns {
    frame: usize,
    steer: usize,
    steer_name: &'static str,
    /// Degrees per unit of the steering column.
    scale: f64,
    ts: Option<usize>,
    speed: Option<usize>,
    seq: Option<usize>,
}

impl Columns {
    /// The columns of `headers` (line 1 of `path`); errors name the header.
    fn of(headers: &csv::StringRecord, path: &Path, opts: &ReaderOptions) -> Result<Self> {
        let col = |name: &str| headers.iter().position(|h| h == name);
        let frame = col("frame").ok_or_else(|| {
            DataError::parse(
                path,
                1,
                format!(
                    "no `frame` column (header: {})",
                    headers.iter().collect::<Vec<_>>().join(",")
                ),
            )
        })?;
        let (steer, steer_name) = steering_column(headers, path)?;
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
        let ts = col("timestamp_s");
        if ts.is_none() && opts.source_fps.is_none() {
            return Err(DataError::Invalid(format!(
                "{}: no `timestamp_s` column; pass --source-fps F to time frames at i / F",
                path.display()
            )));
        }
        Ok(Self {
            frame,
            steer,
            steer_name,
            scale,
            ts,
            speed: col("speed_mps"),
            seq: col("sequence_id"),
        })
    }

    /// The sample of data row `row` (0-based), on `line`; the error says which field is bad.
    fn sample(
        &self,
        rec: &csv::StringRecord,
        row: usize,
        line: u64,
        base: &Path,
        lanes: Option<&HashMap<String, FrameLanes>>,
        opts: &ReaderOptions,
    ) -> std::result::Result<Sample, String> {
        let frame = &rec[self.frame];
        if frame.is_empty() {
            return Err("column `frame` is empty".into());
        }
        let (raw, name) = (&rec[self.steer], self.steer_name);
        let deg = check_deg(parse_angle(raw, name)? * self.scale, name, raw)?;
        let timestamp_s = match self.ts {
            Some(c) => {
                let t = parse_angle(&rec[c], "timestamp_s")?;
                if t < 0.0 {
                    return Err(format!("column `timestamp_s`: {:?} is negative", &rec[c]));
                }
                t
            }
            None => row as f64 / opts.source_fps.unwrap_or(1.0),
        };
        let speed_mps = match self.speed {
            Some(c) if !rec[c].is_empty() => Some(parse_angle(&rec[c], "speed_mps")? as f32),
            _ => None,
        };
        let sequence_id = match self.seq {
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
            lanes: lanes.and_then(|l| l.get(frame).cloned()),
            line,
        })
    }
}

/// The one steering column of `headers` and its name (which carries the unit).
fn steering_column(headers: &csv::StringRecord, path: &Path) -> Result<(usize, &'static str)> {
    let steer: Vec<(usize, &'static str)> = STEERING_COLUMNS
        .iter()
        .filter_map(|&n| headers.iter().position(|h| h == n).map(|i| (i, n)))
        .collect();
    match steer.as_slice() {
        [one] => Ok(*one),
        [] => Err(DataError::parse(
            path,
            1,
            format!(
                "no steering column: header has {}; accepted names are {} (the name carries the unit)",
                headers.iter().collect::<Vec<_>>().join(","),
                STEERING_COLUMNS.join(", ")
            ),
        )),
        many => Err(DataError::parse(
            path,
            1,
            format!(
                "more than one steering column ({}); keep exactly one",
                many.iter().map(|(_, n)| *n).collect::<Vec<_>>().join(", ")
            ),
        )),
    }
}

fn read_lanes_beside(labels: &Path) -> Result<Option<HashMap<String, FrameLanes>>> {
    let p = labels.with_file_name("lanes.csv");
    if !p.is_file() {
        return Ok(None);
    }
    Ok(Some(
        crate::lanes::read_lanes_csv(&p)?.into_iter().collect(),
    ))
}
