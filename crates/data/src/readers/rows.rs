//! Row handling shared by the label-file readers ([`super::csv_folder`], [`super::udacity`],
//! [`super::sullychen`]): a bad row recorded with `--skip-bad` or returned as a `file:line`
//! error, the value checks that quote the field and value, and the end of every read (the
//! sequences cut and checked, a file without frames refused).

use std::path::{Path, PathBuf};

use super::sequences::{Sequences, check_monotonic};
use super::{Format, MAX_ABS_STEERING_DEG, ReaderOptions, Recording, Sample, Skipped};
use crate::csv_text::CsvText;
use crate::error::{DataError, Result};

/// Row-level error handling shared by the readers: with `skip_bad` the error is recorded and
/// the row skipped, otherwise it is returned.
pub(crate) struct RowErrors {
    pub skip_bad: bool,
    pub skipped: Vec<Skipped>,
}

impl RowErrors {
    pub fn new(skip_bad: bool) -> Self {
        Self {
            skip_bad,
            skipped: Vec::new(),
        }
    }

    /// Unwraps a CSV record of `text` with its line: a malformed row is recorded (and `None`
    /// returned) or returned as an error, like any bad row.
    pub fn record(
        &mut self,
        path: &Path,
        text: &CsvText,
        rec: csv::Result<csv::StringRecord>,
    ) -> Result<Option<(csv::StringRecord, u64)>> {
        match rec {
            Ok(r) => {
                let line = text.line(r.position());
                Ok(Some((r, line)))
            }
            Err(e) => {
                let line = text.line(e.position());
                self.handle(path, line, format!("malformed row: {e}"))?;
                Ok(None)
            }
        }
    }

    /// Records or returns `err` for `path:line`.
    pub fn handle(&mut self, path: &Path, line: u64, message: String) -> Result<()> {
        if self.skip_bad {
            self.skipped.push(Skipped {
                path: path.into(),
                line,
                reason: message,
            });
            Ok(())
        } else {
            Err(DataError::parse(path, line, message))
        }
    }
}

/// The samples of a label file as its rows are read, with the rows skipped.
pub(crate) struct LabelRows<'a> {
    /// The label file.
    pub path: &'a Path,
    /// Bad rows (`--skip-bad`).
    pub errors: RowErrors,
    /// The samples kept, in file order.
    pub samples: Vec<Sample>,
}

/// How [`LabelRows::finish`] checks and describes a reader's samples.
pub(crate) struct Finish {
    /// The recording's format.
    pub format: Format,
    /// Its one-line description ([`Recording::description`]).
    pub description: String,
    /// Whether equal timestamps are allowed within a sequence.
    pub allow_equal: bool,
    /// How the samples get their sequence ids.
    pub sequences: Sequences,
    /// Whether the file had a header line (for the message of a file without frames).
    pub header: bool,
}

impl<'a> LabelRows<'a> {
    /// No rows read yet from `path`.
    pub fn new(path: &'a Path, skip_bad: bool) -> Self {
        Self {
            path,
            errors: RowErrors::new(skip_bad),
            samples: Vec::new(),
        }
    }

    /// [`RowErrors::record`] for this file.
    pub fn record(
        &mut self,
        text: &CsvText,
        rec: csv::Result<csv::StringRecord>,
    ) -> Result<Option<(csv::StringRecord, u64)>> {
        self.errors.record(self.path, text, rec)
    }

    /// Keeps the samples parsed from `line`, or records (or returns) its error; returns
    /// whether the row was kept.
    pub fn push<I: IntoIterator<Item = Sample>>(
        &mut self,
        line: u64,
        parsed: std::result::Result<I, String>,
    ) -> Result<bool> {
        match parsed {
            Ok(s) => {
                self.samples.extend(s);
                Ok(true)
            }
            Err(m) => {
                self.errors.handle(self.path, line, m)?;
                Ok(false)
            }
        }
    }

    /// Checks the timestamps per sequence (cutting sessions as `finish.sequences` says) and
    /// that frames are left, and makes the labelled recording.
    pub fn finish(mut self, finish: Finish) -> Result<Recording> {
        let path = self.path;
        let sequences = check_monotonic(
            &mut self.samples,
            path,
            &mut self.errors,
            finish.allow_equal,
            finish.sequences,
        )?;
        check_not_empty(&self.samples, path, &self.errors, finish.header)?;
        Ok(Recording {
            format: finish.format,
            label_file: path.into(),
            description: finish.description,
            samples: self.samples,
            sequences,
            skipped: self.errors.skipped,
            video: None,
            labelled: true,
        })
    }
}

/// Fails unless the label file `path` exists (`message`: e.g. `labels.csv not found`).
pub(crate) fn require_file(path: &Path, message: &str) -> Result<()> {
    if path.is_file() {
        return Ok(());
    }
    Err(DataError::io(
        path,
        std::io::Error::new(std::io::ErrorKind::NotFound, message.to_string()),
    ))
}

/// The sequences of a label file whose rows carry timestamps, unless `needs_fps` (some row
/// had none and was timed by `--source-fps`, which must then be given: else the error
/// `PATH: {no_times}`). Logged times cut appended sessions; rows timed at `i / fps` stay
/// as read.
pub(crate) fn timed_sequences(
    path: &Path,
    needs_fps: bool,
    opts: &ReaderOptions,
    no_times: &str,
) -> Result<Sequences> {
    if needs_fps && opts.source_fps.is_none() {
        return Err(DataError::Invalid(format!(
            "{}: {no_times}",
            path.display()
        )));
    }
    Ok(if needs_fps {
        Sequences::AsRead
    } else {
        Sequences::Sessions(opts.session_gap_s)
    })
}

/// Parses a finite steering value of column `col`, quoting the value in errors.
pub(crate) fn parse_angle(raw: &str, col: &str) -> std::result::Result<f64, String> {
    let v: f64 = raw
        .trim()
        .parse()
        .map_err(|_| format!("column `{col}`: {raw:?} is not a number"))?;
    if !v.is_finite() {
        return Err(format!("column `{col}`: {raw:?} is not a finite number"));
    }
    Ok(v)
}

/// Checks a converted angle for plausibility.
pub(crate) fn check_deg(deg: f64, col: &str, raw: &str) -> std::result::Result<f32, String> {
    if deg.abs() > MAX_ABS_STEERING_DEG {
        return Err(format!(
            "column `{col}`: {raw:?} gives {deg:.1} steering-wheel degrees, beyond ±{MAX_ABS_STEERING_DEG} \
             (wrong unit?)"
        ));
    }
    Ok(deg as f32)
}

/// Fails when a label file gave no samples: `header` says whether it had a header line;
/// with `--skip-bad`, how many rows were skipped and the first reason.
pub(crate) fn check_not_empty(
    samples: &[Sample],
    path: &Path,
    errors: &RowErrors,
    header: bool,
) -> Result<()> {
    if !samples.is_empty() {
        return Ok(());
    }
    let message = match errors.skipped.first() {
        Some(first) => format!(
            "no frames: all {} rows were skipped as bad (first, line {}: {})",
            errors.skipped.len(),
            first.line,
            first.reason
        ),
        None if header => "no frames: only a header".to_string(),
        None => "no frames: the file has no lines".to_string(),
    };
    Err(DataError::parse(path, 1, message))
}

/// Resolves an image path listed in a label file: relative to the label file's folder.
pub(crate) fn resolve(base: &Path, listed: &str) -> PathBuf {
    let p = Path::new(listed.trim());
    if p.is_absolute() {
        p.to_path_buf()
    } else {
        base.join(p)
    }
}
