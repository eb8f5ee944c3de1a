//! Errors of reading an experiment's configuration or result files.

use std::path::PathBuf;

use crate::config::ConfigError;

/// A file of the study that cannot be read, parsed or accepted. Each names the file, and the
/// line where one is known.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    /// The file cannot be read.
    #[error("reading {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// A TOML syntax or schema error (the message names the line, column and key).
    #[error("{}: {message}", path.display())]
    Toml {
        /// The file.
        path: PathBuf,
        /// The parser's message.
        message: String,
    },
    /// A JSON syntax or schema error.
    #[error("{}: line {line}, column {column}: {message}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message.
        message: String,
    },
    /// A configuration value out of its range.
    #[error("{}{}: {error}", path.display(), line.map_or(String::new(), |l| format!(":{l}")))]
    Invalid {
        /// The file.
        path: PathBuf,
        /// The line that sets the value, when the file sets it.
        line: Option<usize>,
        /// The key, value and reason.
        error: ConfigError,
    },
}

impl StudyError {
    /// A JSON error of `path`.
    pub fn json(path: impl Into<PathBuf>, e: &serde_json::Error) -> Self {
        StudyError::Json {
            path: path.into(),
            line: e.line(),
            column: e.column(),
            message: e.to_string(),
        }
    }
}
