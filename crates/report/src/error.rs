//! The error type of steerlab-report.

use std::path::PathBuf;

/// Result of a figure function: the path of the written PNG, or why it was not written.
pub type Result<T, E = ReportError> = std::result::Result<T, E>;

/// Why a figure, a movie or the report could not be drawn or written. A figure's or movie's
/// error names the output file (except [`ReportError::Frame`]: a movie frame is composed in
/// memory, before any file); input errors also name the argument (e.g. `preds[1].values`) and
/// the offending value. The report's errors, from [`ReportError::Study`] on, name the result
/// file, folder or run they are about; their `source()` chains print (joined by ": ") as the
/// report's messages always have.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// An input that must hold data is empty.
    #[error("{}: argument `{arg}` is empty", path.display())]
    Empty {
        /// The figure that was to be written.
        path: PathBuf,
        /// The argument, e.g. `panels` or `preds[0].values`.
        arg: String,
    },
    /// Two inputs that must have the same length do not.
    #[error(
        "{}: argument `{arg}` has length {got}, expected {expected} (the length of `{like}`)",
        path.display()
    )]
    LengthMismatch {
        /// The figure that was to be written.
        path: PathBuf,
        /// The argument with the wrong length.
        arg: String,
        /// The argument whose length it must match.
        like: String,
        /// The expected length.
        expected: usize,
        /// The actual length.
        got: usize,
    },
    /// A value is NaN or infinite.
    #[error("{}: argument `{arg}` has a non-finite value {value} at index {index}", path.display())]
    NonFinite {
        /// The figure that was to be written.
        path: PathBuf,
        /// The argument holding the value.
        arg: String,
        /// Position of the value in the argument.
        index: usize,
        /// The value (NaN or ±inf).
        value: f64,
    },
    /// An argument is outside its valid range or inconsistent with another.
    #[error("{}: invalid argument `{arg}`: {reason}", path.display())]
    Invalid {
        /// The figure that was to be written.
        path: PathBuf,
        /// The argument.
        arg: String,
        /// What is wrong, with the bad value.
        reason: String,
    },
    /// The embedded font could not be registered (a corrupt build).
    #[error("{}: the embedded font {font} could not be loaded", path.display())]
    Font {
        /// The figure that was to be written.
        path: PathBuf,
        /// The font file name.
        font: &'static str,
    },
    /// plotters failed while drawing.
    #[error("{}: drawing failed: {source}", path.display())]
    Draw {
        /// The figure that was to be written.
        path: PathBuf,
        /// The plotters error.
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
    /// Creating the folder or writing / renaming the PNG failed.
    #[error("{}: {action}: {source}", path.display())]
    Io {
        /// The figure that was to be written.
        path: PathBuf,
        /// What was being done, e.g. "writing PNG".
        action: &'static str,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The PNG encoder failed.
    #[error("{}: encoding PNG: {source}", path.display())]
    Encode {
        /// The figure that was to be written.
        path: PathBuf,
        /// The encoder error.
        source: image::ImageError,
    },
    /// A movie frame handed to [`crate::movie::compose`] is inconsistent (no file yet).
    #[error("movie frame: invalid `{arg}`: {reason}")]
    Frame {
        /// The field of [`crate::movie::MovieFrame`] (or `scale`).
        arg: String,
        /// What is wrong, with the bad value.
        reason: String,
    },
    /// An external program (ffmpeg, ffprobe) is not on `PATH`.
    #[error("{tool} not found on PATH: install ffmpeg (apt install ffmpeg) to {action} {}", path.display())]
    ToolMissing {
        /// The movie that was to be written or read.
        path: PathBuf,
        /// The program, `ffmpeg` or `ffprobe`.
        tool: &'static str,
        /// `write` or `read`.
        action: &'static str,
    },
    /// An external program (ffmpeg, ffprobe) could not be started, died, or exited with an
    /// error.
    #[error("{}: {tool} {reason}{}", path.display(), stderr_tail(stderr))]
    Tool {
        /// The movie that was being written or read.
        path: PathBuf,
        /// The program, `ffmpeg` or `ffprobe`.
        tool: &'static str,
        /// What happened, e.g. `exited with exit status: 1`.
        reason: String,
        /// The end of the program's error output (may be empty).
        stderr: String,
    },
    /// An experiment folder's `results.json` could not be read.
    #[error(transparent)]
    Study(#[from] steerlab_study::StudyError),
    /// A result file (a run's `predictions.csv`, `metrics.csv`, `drive.csv`) could not be
    /// opened or its header read.
    #[error("reading {}", path.display())]
    ReadCsv {
        /// The file.
        path: PathBuf,
        /// The CSV reader's error.
        source: csv::Error,
    },
    /// A record of a result file could not be read.
    #[error("{}: line {line}", path.display())]
    CsvLine {
        /// The file.
        path: PathBuf,
        /// The line (1 is the header).
        line: usize,
        /// The CSV reader's error.
        source: csv::Error,
    },
    /// A result file lacks a column.
    #[error("{}: no column `{column}`", path.display())]
    NoColumn {
        /// The file.
        path: PathBuf,
        /// The column.
        column: String,
    },
    /// A cell of a result file is missing or not a number.
    #[error("{}: line {line}: bad {column}", path.display())]
    BadCell {
        /// The file.
        path: PathBuf,
        /// The line (1 is the header).
        line: usize,
        /// The column.
        column: String,
    },
    /// A result file has a header but no rows.
    #[error("{}: no {what}", path.display())]
    NoRows {
        /// The file.
        path: PathBuf,
        /// What it should hold: `predictions`, `frames`.
        what: &'static str,
    },
    /// A dataset named in `results.json` could not be opened.
    #[error("reading {}", path.display())]
    Data {
        /// The `.steer` file.
        path: PathBuf,
        /// Why it could not be opened.
        source: steerlab_data::DataError,
    },
    /// The test set has no frame in its test split.
    #[error("the test set has no test frame")]
    NoTestFrame,
    /// Two runs compared frame by frame were evaluated on different frames.
    #[error("{a} and {b} were evaluated on different frames")]
    DifferentFrames {
        /// The baseline run.
        a: String,
        /// The compared run.
        b: String,
    },
    /// A run's prediction is for a frame outside the test split.
    #[error("{run}: predictions.csv frame {frame} is not a test frame of the test set")]
    NotATestFrame {
        /// The run folder.
        run: String,
        /// The dataset frame index.
        frame: usize,
    },
    /// A prediction of the side × look ablation is for a frame outside its world's routes.
    #[error("{}: frame {frame} is not a test frame of {world}'s routes", path.display())]
    NotAWorldFrame {
        /// The `predictions.csv`.
        path: PathBuf,
        /// The dataset frame index.
        frame: usize,
        /// The world.
        world: steerlab_study::World,
    },
    /// `results.json` has ablation results of a world but no data of it.
    #[error("results.json lists no data of world {world}")]
    NoWorldData {
        /// The world.
        world: steerlab_study::World,
    },
    /// Two studies compared cell by cell were tested on different data.
    #[error("{} and {} were tested on different data ({a_checksum} vs {b_checksum})", a.display(), b.display())]
    DifferentData {
        /// Study A's folder.
        a: PathBuf,
        /// Study B's folder.
        b: PathBuf,
        /// A's test-set checksum.
        a_checksum: String,
        /// B's test-set checksum.
        b_checksum: String,
    },
    /// A study compared with another has a run whose predictions could not be read.
    #[error("{}: {unread}", dir.display())]
    Unread {
        /// The study's folder.
        dir: PathBuf,
        /// The run and why (as listed under "Missing").
        unread: String,
    },
    /// A run folder's absolute path could not be formed.
    #[error(transparent)]
    Absolute(std::io::Error),
    /// The simulator (given by the report's caller) failed.
    #[error("{action}")]
    Simulator {
        /// What it was doing: `rendering a target frame`, `simulating the target drive`.
        action: &'static str,
        /// The simulator's error.
        source: Box<dyn std::error::Error + Send + Sync + 'static>,
    },
    /// No training curve of an architecture could be read.
    #[error("no training run of {arch}: {unread}")]
    NoTrainingRun {
        /// The architecture.
        arch: steerlab_spec::Arch,
        /// Why each run was left out, `; `-separated.
        unread: String,
    },
    /// The folder given to [`crate::write_report`] does not exist.
    #[error("{}: not an experiment folder (no such folder)", dir.display())]
    NotAFolder {
        /// The folder.
        dir: PathBuf,
    },
    /// Not one figure of the report could be drawn.
    #[error("{}: nothing to report: {missing}", dir.display())]
    NothingToReport {
        /// The experiment folder.
        dir: PathBuf,
        /// What is missing, `; `-separated.
        missing: String,
    },
    /// A file or folder of the report could not be created, read or removed.
    #[error("{action} {}", path.display())]
    File {
        /// What was being done: `creating`, `copying`, `removing the stale`.
        action: &'static str,
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A file of the report (`findings.md`, `index.html`, a copied figure) could not be written.
    #[error(transparent)]
    Write(#[from] steerlab_data::atomic::AtomicWriteError),
}

/// An error and all its causes joined by ": " (anyhow's `{:#}`): how the report lists what is
/// missing.
pub(crate) fn full_chain(e: &(dyn std::error::Error + 'static)) -> String {
    std::iter::successors(Some(e), |e| e.source())
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join(": ")
}

/// `"; its output ended with: …"` for a non-empty error output, else nothing.
fn stderr_tail(stderr: &str) -> String {
    let s = stderr.trim();
    if s.is_empty() {
        String::new()
    } else {
        format!("; its output ended with:\n{s}")
    }
}
