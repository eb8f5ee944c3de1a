//! The error type of steerlab-report.

use std::path::PathBuf;

/// Result of a figure function: the path of the written PNG, or why it was not written.
pub type Result<T, E = ReportError> = std::result::Result<T, E>;

/// Why a figure could not be drawn. Every variant names the output file; input errors also
/// name the argument (e.g. `preds[1].values`) and the offending value.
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
}
