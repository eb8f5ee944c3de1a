//! Readers of driving recordings: each turns a recording into a list of [`Sample`]s, i.e.
//! (image, `steering_deg`, `timestamp_s`, sequence id), converting units and signs on read.
//!
//! | format | what it holds | steering conversion |
//! |---|---|---|
//! | [`Format::Csv`] (`labels.csv`) | generic folder: header with `frame` and a steering column whose name carries its unit | `steering_deg` as is; `steering_rad` × 180/π; `steering_norm` × `--norm-range-deg` |
//! | [`Format::SullyChen`] (`data.txt`) | `12.jpg 3.24` or `12.jpg 3.24,2018-07-01 17:09:44:912` | steering-wheel degrees, positive = right in that dataset, so negated |
//! | [`Format::Udacity`] (`driving_log.csv`) | no header: center,left,right,steering,throttle,brake,speed | normalised road-wheel angle, positive = right: `−v × norm_range_deg × steering_ratio` |
//! | [`Format::Video`] | a video file (decoded by `ffmpeg`) + CSV log `timestamp_s,steering_deg` | as logged, linearly interpolated to frame times |

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::lanes::FrameLanes;

pub mod csv_folder;
pub mod sullychen;
pub mod udacity;
pub mod video;

/// Largest plausible steering-wheel angle magnitude (3 turns); larger values almost always mean
/// a wrong unit (e.g. radians labelled as degrees the other way round, or raw CAN counts).
pub const MAX_ABS_STEERING_DEG: f64 = 1080.0;

/// Recording formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Format {
    /// Generic CSV folder (`labels.csv`).
    Csv,
    /// SullyChen driving dataset (`data.txt`).
    SullyChen,
    /// Udacity simulator (`driving_log.csv`).
    Udacity,
    /// Video file plus steering log.
    Video,
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Format::Csv => "csv",
            Format::SullyChen => "sullychen",
            Format::Udacity => "udacity",
            Format::Video => "video",
        })
    }
}

/// Where a sample's image comes from.
#[derive(Debug, Clone, PartialEq)]
pub enum ImageRef {
    /// An image file.
    File(PathBuf),
    /// Frame `index` (0-based, decode order) of the recording's video.
    VideoFrame(u64),
}

/// One labelled frame, image not yet decoded.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// The image.
    pub image: ImageRef,
    /// Steering-wheel angle in degrees, positive = left.
    pub steering_deg: f32,
    /// Time in seconds.
    pub timestamp_s: f64,
    /// Sequence (drive) id.
    pub sequence_id: u32,
    /// Speed in m/s, when known.
    pub speed_mps: Option<f32>,
    /// Ground-truth lanes in native frame pixels (simulator folders).
    pub lanes: Option<FrameLanes>,
    /// Line of the label file that listed this sample (1-based; 0 when none).
    pub line: u64,
}

/// A row left out because of `--skip-bad`.
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    /// Label file.
    pub path: PathBuf,
    /// Line (1-based).
    pub line: u64,
    /// Why.
    pub reason: String,
}

/// Udacity camera choice.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Camera {
    /// The centre camera only.
    #[default]
    Center,
    /// The left camera (steering corrected).
    Left,
    /// The right camera (steering corrected).
    Right,
    /// All three cameras (three samples per row).
    All,
}

/// Options of the readers; defaults as documented per field.
#[derive(Debug, Clone, PartialEq)]
pub struct ReaderOptions {
    /// Full-scale angle of normalised steering values, degrees (`steering_norm`; Udacity
    /// default 25, its simulator's maximum road-wheel angle).
    pub norm_range_deg: Option<f64>,
    /// Steering-wheel : road-wheel ratio used where a format logs road-wheel angles (default 15).
    pub steering_ratio: f64,
    /// Udacity camera(s).
    pub camera: Camera,
    /// Udacity side-camera correction in normalised units (default 0.2, ≈ 5° road wheel):
    /// the left camera sees the car as if it were left of the lane centre, so its label steers
    /// more to the right (`v + 0.2` in Udacity's positive-right sign), the right camera's less.
    pub side_correction: f64,
    /// Frame rate of recordings without timestamps (SullyChen without dates, CSV without
    /// `timestamp_s`); required for them.
    pub source_fps: Option<f64>,
    /// Video: steering log (default: `<video stem>.csv` or `steering.csv` beside the video).
    pub steering_log: Option<PathBuf>,
    /// Video: frames farther than this from the nearest log sample are dropped (default 0.1 s).
    pub max_gap_s: f64,
    /// Skip bad rows (reported in [`Recording::skipped`]) instead of failing.
    pub skip_bad: bool,
}

impl Default for ReaderOptions {
    fn default() -> Self {
        Self {
            norm_range_deg: None,
            steering_ratio: 15.0,
            camera: Camera::Center,
            side_correction: 0.2,
            source_fps: None,
            steering_log: None,
            max_gap_s: 0.1,
            skip_bad: false,
        }
    }
}

/// A recording read from disk.
#[derive(Debug, Clone)]
pub struct Recording {
    /// Its format.
    pub format: Format,
    /// The label file (or steering log for video).
    pub label_file: PathBuf,
    /// The samples, in recording order.
    pub samples: Vec<Sample>,
    /// Rows skipped with `--skip-bad` (and video frames dropped for the gap).
    pub skipped: Vec<Skipped>,
    /// The video, for [`Format::Video`].
    pub video: Option<video::VideoInfo>,
    /// One-line description (format, path, conversion) for provenance.
    pub description: String,
}

const VIDEO_EXTENSIONS: [&str; 7] = ["mp4", "mkv", "avi", "mov", "webm", "m4v", "h264"];

/// Whether `path` has a video file extension.
pub fn is_video(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| VIDEO_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// Detects the format of `input` from what it holds (see the module docs).
pub fn detect_format(input: &Path) -> Result<Format> {
    if input.is_file() {
        return match input.file_name().and_then(|n| n.to_str()) {
            Some("labels.csv") => Ok(Format::Csv),
            Some("data.txt") => Ok(Format::SullyChen),
            Some("driving_log.csv") => Ok(Format::Udacity),
            _ if is_video(input) => Ok(Format::Video),
            _ => Err(DataError::Format {
                path: input.into(),
                message: "cannot tell the format of this file: expected labels.csv, data.txt, \
                          driving_log.csv or a video file (pass --format)"
                    .into(),
            }),
        };
    }
    if !input.is_dir() {
        return Err(DataError::io(
            input,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
        ));
    }
    let mut found = Vec::new();
    for (name, fmt) in [
        ("labels.csv", Format::Csv),
        ("data.txt", Format::SullyChen),
        ("driving_log.csv", Format::Udacity),
    ] {
        if input.join(name).is_file() {
            found.push((name.to_string(), fmt));
        }
    }
    for v in video::videos_in(input)? {
        found.push((
            v.file_name().unwrap().to_string_lossy().into_owned(),
            Format::Video,
        ));
    }
    match found.len() {
        1 => Ok(found[0].1),
        0 => Err(DataError::Format {
            path: input.into(),
            message:
                "no recording found: expected labels.csv (generic CSV), data.txt (SullyChen), \
                      driving_log.csv (Udacity) or a video file with a steering log"
                    .into(),
        }),
        _ => Err(DataError::Format {
            path: input.into(),
            message: format!(
                "ambiguous input, found {}; pass --format csv|sullychen|udacity|video",
                found
                    .iter()
                    .map(|(n, f)| format!("{n} ({f})"))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        }),
    }
}

/// Reads `input` (a folder or a label/video file) as `format`, or detects the format.
pub fn read_recording(
    input: &Path,
    format: Option<Format>,
    opts: &ReaderOptions,
) -> Result<Recording> {
    let format = match format {
        Some(f) => f,
        None => detect_format(input)?,
    };
    let in_dir = |name: &str| -> PathBuf {
        if input.is_dir() {
            input.join(name)
        } else {
            input.to_path_buf()
        }
    };
    let rec = match format {
        Format::Csv => csv_folder::read(&in_dir("labels.csv"), opts)?,
        Format::SullyChen => sullychen::read(&in_dir("data.txt"), opts)?,
        Format::Udacity => udacity::read(&in_dir("driving_log.csv"), opts)?,
        Format::Video => video::read(input, opts)?,
    };
    tracing::info!(
        format = %rec.format,
        samples = rec.samples.len(),
        skipped = rec.skipped.len(),
        "read recording"
    );
    Ok(rec)
}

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

    /// Unwraps a CSV record with its line: a malformed row is recorded (and `None` returned)
    /// or returned as an error, like any bad row.
    pub fn record(
        &mut self,
        path: &Path,
        rec: csv::Result<csv::StringRecord>,
    ) -> Result<Option<(csv::StringRecord, u64)>> {
        match rec {
            Ok(r) => {
                let line = r.position().map_or(0, |p| p.line());
                Ok(Some((r, line)))
            }
            Err(e) => {
                let line = e.position().map_or(0, |p| p.line());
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

/// Checks that timestamps increase within each sequence; returns the offending sample.
pub(crate) fn check_monotonic(
    samples: &mut Vec<Sample>,
    path: &Path,
    errors: &mut RowErrors,
    allow_equal: bool,
) -> Result<()> {
    let mut last: std::collections::HashMap<u32, (f64, u64)> = Default::default();
    let mut keep = Vec::with_capacity(samples.len());
    for s in samples.drain(..) {
        if let Some(&(t, line)) = last.get(&s.sequence_id) {
            if s.timestamp_s < t || (s.timestamp_s == t && !allow_equal) {
                errors.handle(
                    path,
                    s.line,
                    format!(
                        "timestamp_s {} is not after {} (line {line}): timestamps must increase",
                        s.timestamp_s, t
                    ),
                )?;
                continue;
            }
        }
        last.insert(s.sequence_id, (s.timestamp_s, s.line));
        keep.push(s);
    }
    *samples = keep;
    Ok(())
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
