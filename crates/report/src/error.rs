//! The error type of steerlab-report.

use std::path::PathBuf;

/// Result of a figure function: the path of the written PNG, or why it was not written.
pub type Result<T, E = ReportError> = std::result::Result<T, E>;

/// Why a figure or a movie could not be drawn or written. Every variant names the output file
/// (except [`ReportError::Frame`]: a movie frame is composed in memory, before any file);
/// input errors also name the argument (e.g. `preds[1].values`) and the offending value.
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
