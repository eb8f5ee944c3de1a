//! The error type of `steerlab-data`: every variant names the file and, for text formats, the
//! line and the offending value.

use std::path::PathBuf;

/// Errors from reading, preparing and packing driving data.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// An I/O error on a named file.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A bad value in a text file (CSV, `data.txt`, lanes, time ranges).
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: u64,
        /// What is wrong, quoting the bad value.
        message: String,
    },
    /// An image that cannot be read or decoded.
    #[error("{}: {message}{}", path.display(), fmt_referenced_by(referenced_by))]
    Image {
        /// The image file.
        path: PathBuf,
        /// What went wrong.
        message: String,
        /// The label file and line that listed the image, when there is one.
        referenced_by: Option<(PathBuf, u64)>,
    },
    /// A packed `.steer` file that is not valid.
    #[error("{}: {message}", path.display())]
    Steer {
        /// The `.steer` file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
    /// An input folder or file whose format cannot be determined.
    #[error("{}: {message}", path.display())]
    Format {
        /// The input path.
        path: PathBuf,
        /// Why the format is unknown or ambiguous.
        message: String,
    },
    /// An option value that cannot work with this data.
    #[error("{0}")]
    Invalid(String),
    /// An option out of its range, or one this data cannot satisfy: `key` names the option
    /// as the library spells it (e.g. `select.count`, `split.block_s`), so a caller that took
    /// the value from a command-line flag or a configuration file can name that instead.
    #[error("{key} = {value}: {reason}")]
    InvalidOption {
        /// The option (`struct.field` of the options type, e.g. `select.min_gap_s`).
        key: String,
        /// The value given.
        value: String,
        /// What is wrong, or what would work.
        reason: String,
    },
    /// An external program (ffmpeg) failed or is missing.
    #[error("{program}: {message}")]
    External {
        /// The program name.
        program: String,
        /// What went wrong.
        message: String,
    },
}

fn fmt_referenced_by(r: &Option<(PathBuf, u64)>) -> String {
    match r {
        Some((p, line)) => format!(" (listed at {}:{line})", p.display()),
        None => String::new(),
    }
}

impl DataError {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        DataError::Io {
            path: path.into(),
            source,
        }
    }

    /// A parse error at `path:line`.
    pub fn parse(path: impl Into<PathBuf>, line: u64, message: impl Into<String>) -> Self {
        DataError::Parse {
            path: path.into(),
            line,
            message: message.into(),
        }
    }

    /// An [`DataError::InvalidOption`] of `key` = `value`.
    pub fn option(key: &str, value: impl std::fmt::Display, reason: impl Into<String>) -> Self {
        DataError::InvalidOption {
            key: key.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    /// A `.steer` format error.
    pub fn steer(path: impl Into<PathBuf>, message: impl Into<String>) -> Self {
        DataError::Steer {
            path: path.into(),
            message: message.into(),
        }
    }
}

impl From<crate::atomic::AtomicWriteError> for DataError {
    /// An [`DataError::Io`] on the destination, the failed step in the message.
    fn from(e: crate::atomic::AtomicWriteError) -> Self {
        let kind = e.source.kind();
        DataError::io(
            e.path,
            std::io::Error::new(kind, format!("{}: {}", e.action, e.source)),
        )
    }
}

/// Result alias of this crate.
pub type Result<T, E = DataError> = std::result::Result<T, E>;
