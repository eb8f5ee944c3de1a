//! Readers of driving recordings: each turns a recording into a list of [`Sample`]s, i.e.
//! (image, `steering_deg`, `timestamp_s`, sequence id), converting units and signs on read.
//!
//! | format | what it holds | steering conversion |
//! |---|---|---|
//! | [`Format::Csv`] (`labels.csv`) | generic folder: header with `frame` and a steering column whose name carries its unit | `steering_deg` as is; `steering_rad` × 180/π; `steering_norm` × `--norm-range-deg` |
//! | [`Format::SullyChen`] (`data.txt`) | `12.jpg 3.24` or `12.jpg 3.24,2018-07-01 17:09:44:912` | steering-wheel degrees, positive = right in that dataset, so negated |
//! | [`Format::Udacity`] (`driving_log.csv`) | no header: center,left,right,steering,throttle,brake,speed | normalised road-wheel angle, positive = right: `−v × norm_range_deg × steering_ratio` |
//! | [`Format::DonkeyCar`] (`manifest.json`) | DonkeyCar Tub v2 folders ([`donkeycar`]): catalogs of JSON records, `images/` | normalised `user/angle` (or `pilot/angle`), positive = right: `−v × norm_range_deg × steering_ratio`, both required |
//! | [`Format::Video`] | a video file (decoded by `ffmpeg`) + CSV log `timestamp_s,steering_deg` | as logged, linearly interpolated to frame times |
//! | [`Format::Frames`] | a folder of image frames, no label file (only [`read_unlabelled`]) | none: unlabelled, steering 0.0 |
//!
//! **Unlabelled recordings** ([`read_unlabelled`], `steerlab prepare --unlabelled`): a video
//! with no steering log, or a folder of image frames with no label file
//! ([`frames`]). Frames are timed by the video's frame rate, or for image frames at `i / fps`
//! in the natural order of their names; steering is 0.0 for every frame and
//! [`Recording::labelled`] is `false` (and so is the `.steer` file's
//! [`crate::steer::DatasetMeta::labelled`]).
//!
//! **Sequences.** Timestamps must increase within a sequence (drive). A generic CSV may say
//! which sequence each frame belongs to (`sequence_id`); label files without one (Udacity,
//! SullyChen, CSV without the column) often append several recording sessions, so where the
//! logged time goes back, or jumps forward by more than [`ReaderOptions::session_gap_s`]
//! (default [`SESSION_GAP_S`]), a new sequence starts; a repeated timestamp stays an error.
//! [`Recording::sequences`] lists them with their first frame and line. Splits,
//! `--min-gap-s` and `--fps` work per sequence.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};
use crate::lanes::FrameLanes;

pub mod csv_folder;
pub mod donkeycar;
pub mod frames;
mod rows;
mod sequences;
pub mod sullychen;
pub mod udacity;
pub mod video;

pub(crate) use rows::{check_deg, parse_angle};
pub(crate) use sequences::sequence_infos;

/// Largest plausible steering-wheel angle magnitude (3 turns); larger values almost always mean
/// a wrong unit (e.g. radians labelled as degrees the other way round, or raw CAN counts).
pub const MAX_ABS_STEERING_DEG: f64 = 1080.0;

/// Default of [`ReaderOptions::session_gap_s`]: the longest forward step, in seconds, between
/// two consecutive logged timestamps that still continues one recording session.
///
/// A label file that appends several sessions (Udacity's simulator appends to
/// `driving_log.csv` each time the user records; SullyChen's `data.txt` and a generic CSV can
/// be concatenations) jumps back in time, or far forward, between them. Frames inside a
/// session are at most a few tenths of a second apart even with dropped frames (the formats
/// record at 10–30 FPS), while stopping and restarting a recorder takes longer than a few
/// seconds; 5 s is far from both, so a stall of a second or two does not cut a drive in
/// two and a restart is not taken for part of the same drive. A sequence boundary only
/// restarts the split blocks and keeps `--min-gap-s` and `--fps` from reaching across it, so
/// either mistake costs little.
pub const SESSION_GAP_S: f64 = 5.0;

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
    /// DonkeyCar Tub v2 folders (`manifest.json`, catalogs, `images/`; [`donkeycar`]).
    #[serde(rename = "donkeycar")]
    DonkeyCar,
    /// Video file plus steering log.
    Video,
    /// A folder of image frames without labels: an unlabelled recording, read only by
    /// [`read_unlabelled`].
    Frames,
}

impl Format {
    /// The names of `--format`, each with its help.
    pub const CHOICES: &'static [(&'static str, &'static str)] = &[
        ("csv", "Generic CSV folder (labels.csv)"),
        ("sullychen", "SullyChen data.txt"),
        ("udacity", "Udacity driving_log.csv"),
        (
            "donkeycar",
            "DonkeyCar Tub v2 folder (manifest.json), or a folder of tubs",
        ),
        ("video", "Video file plus steering log"),
        (
            "frames",
            "Folder of image frames without labels (with --unlabelled)",
        ),
    ];
}

impl std::fmt::Display for Format {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Format::Csv => "csv",
            Format::SullyChen => "sullychen",
            Format::Udacity => "udacity",
            Format::DonkeyCar => "donkeycar",
            Format::Video => "video",
            Format::Frames => "frames",
        })
    }
}

impl std::str::FromStr for Format {
    type Err = DataError;

    /// The name [`Format`]'s `Display` prints: `csv`, `sullychen`, `udacity`, `donkeycar`,
    /// `video` or `frames`.
    fn from_str(s: &str) -> Result<Self> {
        [
            Format::Csv,
            Format::SullyChen,
            Format::Udacity,
            Format::DonkeyCar,
            Format::Video,
            Format::Frames,
        ]
        .into_iter()
        .find(|f| f.to_string() == s)
        .ok_or_else(|| {
            DataError::Invalid(format!(
                "unknown format {s:?} (expected csv, sullychen, udacity, donkeycar, video or \
                 frames)"
            ))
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

impl Camera {
    /// The names of `--camera`, each with its help (none).
    pub const CHOICES: &'static [(&'static str, &'static str)] =
        &[("center", ""), ("left", ""), ("right", ""), ("all", "")];
}

impl std::str::FromStr for Camera {
    type Err = DataError;

    /// `center`, `left`, `right` or `all`.
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "center" => Ok(Camera::Center),
            "left" => Ok(Camera::Left),
            "right" => Ok(Camera::Right),
            "all" => Ok(Camera::All),
            _ => Err(DataError::Invalid(format!(
                "unknown camera {s:?} (expected center, left, right or all)"
            ))),
        }
    }
}

/// Options of the readers; defaults as documented per field.
#[derive(Debug, Clone, PartialEq)]
pub struct ReaderOptions {
    /// Full-scale angle of normalised steering values, degrees (`steering_norm`; Udacity
    /// default 25, its simulator's maximum road-wheel angle).
    pub norm_range_deg: Option<f64>,
    /// Steering-wheel : road-wheel ratio used where a format logs road-wheel angles (Udacity:
    /// default [`udacity::STEERING_RATIO`]; DonkeyCar: required).
    pub steering_ratio: Option<f64>,
    /// DonkeyCar: whose angle is read, the human's (default) or the autopilot's.
    pub donkeycar_angle: donkeycar::DonkeyAngle,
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
    /// Recordings whose label file has no sequence ids (Udacity, SullyChen, generic CSV
    /// without `sequence_id`) and logs timestamps: a timestamp earlier than the previous
    /// frame's, or later by more than this many seconds, starts a new sequence
    /// ([`Recording::sequences`]); default [`SESSION_GAP_S`], > 0 (`inf`: only backward jumps).
    /// A repeated timestamp stays an error.
    pub session_gap_s: f64,
}

impl Default for ReaderOptions {
    fn default() -> Self {
        Self {
            norm_range_deg: None,
            steering_ratio: None,
            donkeycar_angle: donkeycar::DonkeyAngle::User,
            camera: Camera::Center,
            side_correction: 0.2,
            source_fps: None,
            steering_log: None,
            max_gap_s: 0.1,
            skip_bad: false,
            session_gap_s: SESSION_GAP_S,
        }
    }
}

impl ReaderOptions {
    /// Checks the ranges given on the fields the readers share.
    pub fn validate(&self) -> Result<()> {
        if self.session_gap_s.is_nan() || self.session_gap_s <= 0.0 {
            return Err(DataError::option(
                "reader.session_gap_s",
                self.session_gap_s,
                "must be a positive number of seconds",
            ));
        }
        Ok(())
    }
}

/// Why a sequence of a [`Recording`] starts where it does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SequenceStart {
    /// The first frame of the recording.
    First,
    /// The label file's `sequence_id` column.
    Column,
    /// The timestamp went back: a new recording session was appended.
    TimeWentBack {
        /// Timestamp of the previous frame, seconds.
        previous_s: f64,
        /// Line of the previous frame.
        previous_line: u64,
    },
    /// The timestamp jumped forward by more than [`ReaderOptions::session_gap_s`].
    Gap {
        /// Timestamp of the previous frame, seconds.
        previous_s: f64,
        /// Line of the previous frame.
        previous_line: u64,
    },
}

/// One sequence (drive, recording session) of a [`Recording`].
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceInfo {
    /// Its `sequence_id`.
    pub sequence_id: u32,
    /// Index of its first frame in [`Recording::samples`].
    pub first_sample: usize,
    /// Line of the label file that lists its first frame (1-based; 0 when none).
    pub line: u64,
    /// Its number of frames.
    pub samples: usize,
    /// Timestamps of its first and last frames, seconds.
    pub span_s: (f64, f64),
    /// Why it starts there.
    pub start: SequenceStart,
}

impl std::fmt::Display for SequenceInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "sequence {}: {} frames from frame {}",
            self.sequence_id, self.samples, self.first_sample
        )?;
        // Line 0: no label-file line lists the frame (image frames, DonkeyCar records).
        if self.line > 0 {
            write!(f, " (line {})", self.line)?;
        }
        write!(f, ", {:.3} s to {:.3} s", self.span_s.0, self.span_s.1)?;
        match self.start {
            SequenceStart::First | SequenceStart::Column => Ok(()),
            SequenceStart::TimeWentBack {
                previous_s,
                previous_line,
            } => write!(
                f,
                "; time went back from {previous_s:.3} s (line {previous_line}): a new session"
            ),
            SequenceStart::Gap {
                previous_s,
                previous_line,
            } => write!(
                f,
                "; {:.3} s after the previous frame (line {previous_line}): a new session",
                self.span_s.0 - previous_s
            ),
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
    /// Its sequences, in order of their first frame.
    pub sequences: Vec<SequenceInfo>,
    /// Rows skipped with `--skip-bad` (and video frames dropped for the gap).
    pub skipped: Vec<Skipped>,
    /// The video, for [`Format::Video`].
    pub video: Option<video::VideoInfo>,
    /// One-line description (format, path, conversion) for provenance.
    pub description: String,
    /// Whether the samples carry steering labels; `false` for an unlabelled recording
    /// ([`read_unlabelled`]), whose samples all have steering 0.0.
    pub labelled: bool,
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
            Some("manifest.json") => Ok(Format::DonkeyCar),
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
    if donkeycar::detect(input)? {
        found.push(("manifest.json".into(), Format::DonkeyCar));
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
                      driving_log.csv (Udacity), manifest.json (a DonkeyCar tub, or a folder \
                      of tubs) or a video file with a steering log; for a \
                      recording without steering labels (a video or a folder of image frames), \
                      pass --unlabelled"
                    .into(),
        }),
        _ => Err(DataError::Format {
            path: input.into(),
            message: format!(
                "ambiguous input, found {}; pass --format csv|sullychen|udacity|donkeycar|video",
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
    opts.validate()?;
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
        Format::DonkeyCar => donkeycar::read(input, opts)?,
        Format::Video => video::read(input, opts)?,
        Format::Frames => {
            return Err(DataError::Format {
                path: input.into(),
                message: "a folder of image frames has no steering labels; pass --unlabelled \
                          (and --fps F) to prepare it as an unlabelled recording"
                    .into(),
            });
        }
    };
    tracing::info!(
        format = %rec.format,
        samples = rec.samples.len(),
        sequences = rec.sequences.len(),
        skipped = rec.skipped.len(),
        "read recording"
    );
    Ok(rec)
}

/// Reads `input` as an unlabelled recording (see the module docs): a video file with no
/// steering log, a folder holding one video, or a folder of image frames timed at
/// `i / opts.source_fps` ([`frames`]). `format` may force [`Format::Video`] or
/// [`Format::Frames`]; the labelled formats are an error, and so is a steering log
/// (`opts.steering_log`). A label file in the folder is ignored (with a warning).
pub fn read_unlabelled(
    input: &Path,
    format: Option<Format>,
    opts: &ReaderOptions,
) -> Result<Recording> {
    opts.validate()?;
    if let Some(log) = &opts.steering_log {
        return Err(DataError::Invalid(format!(
            "{}: --steering-log {} gives steering labels, but the recording is read as \
             unlabelled (--unlabelled); drop one of the two",
            input.display(),
            log.display()
        )));
    }
    let rec = match format {
        Some(Format::Video) => video::read_unlabelled(input)?,
        Some(Format::Frames) => frames::read(input, opts)?,
        Some(f) => {
            return Err(DataError::Format {
                path: input.into(),
                message: format!(
                    "format {f} is read with its labels; an unlabelled recording (--unlabelled) \
                     is a video or a folder of image frames"
                ),
            });
        }
        None if input.is_file() => {
            if !is_video(input) {
                return Err(DataError::Format {
                    path: input.into(),
                    message: format!(
                        "not a video file (expected .{}); an unlabelled recording \
                         (--unlabelled) is a video or a folder of image frames",
                        VIDEO_EXTENSIONS.join(", .")
                    ),
                });
            }
            video::read_unlabelled(input)?
        }
        None => unlabelled_in_folder(input, opts)?,
    };
    tracing::info!(
        format = %rec.format,
        samples = rec.samples.len(),
        "read unlabelled recording"
    );
    Ok(rec)
}

/// [`read_unlabelled`] of a folder: its one video, or its image frames.
fn unlabelled_in_folder(input: &Path, opts: &ReaderOptions) -> Result<Recording> {
    if !input.is_dir() {
        return Err(DataError::io(
            input,
            std::io::Error::new(std::io::ErrorKind::NotFound, "no such file or folder"),
        ));
    }
    for name in ["labels.csv", "data.txt", "driving_log.csv"] {
        if input.join(name).is_file() {
            tracing::warn!(
                "{}: ignoring the label file {name}: the recording is read as unlabelled \
                 (--unlabelled)",
                input.display()
            );
        }
    }
    let videos = video::videos_in(input)?;
    let images = frames::images_in(input)?;
    match (videos.len(), images.len()) {
        (0, 0) => Err(DataError::Format {
            path: input.into(),
            message: format!(
                "no unlabelled recording found: expected a video file or image \
                     frames (.{}) in this folder",
                frames::IMAGE_EXTENSIONS.join(", .")
            ),
        }),
        (0, _) => frames::read(input, opts),
        (_, 0) => video::read_unlabelled(input),
        (v, i) => Err(DataError::Format {
            path: input.into(),
            message: format!(
                "ambiguous input: {v} video file(s) and {i} image frames; pass the \
                     video file as --input, or --format video|frames"
            ),
        }),
    }
}

#[cfg(test)]
mod from_str_tests {
    use super::{Camera, Format};

    #[test]
    fn format_and_camera_names_parse() {
        for f in [
            "csv",
            "sullychen",
            "udacity",
            "donkeycar",
            "video",
            "frames",
        ] {
            assert_eq!(f.parse::<Format>().unwrap().to_string(), f);
        }
        assert_eq!("all".parse::<Camera>().unwrap(), Camera::All);
        assert_eq!("center".parse::<Camera>().unwrap(), Camera::default());
        let e = "Csv".parse::<Format>().unwrap_err().to_string();
        assert!(e.contains("unknown format \"Csv\""), "{e}");
        assert!("middle".parse::<Camera>().is_err());
    }
}
