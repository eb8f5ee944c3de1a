//! The per-frame sidecar files the simulator writes beside a dataset, read back by the lane
//! evaluation and the tests: each frame's road conditions ([`conditions`]: `conditions.csv` in
//! a folder, `NAME.conditions.csv` beside a `.steer` file) and the recovery views of a `.steer`
//! file ([`recovery`]: `NAME.recovery.csv`). The ground-truth lanes of a folder dataset
//! (`lanes.csv`) are in [`crate::lanes`].

pub mod conditions;
pub mod recovery;

use std::path::PathBuf;

use crate::atomic::AtomicWriteError;

pub use conditions::{CONDITIONS_CSV, ConditionsCsv, conditions_sidecar, read_conditions_csv};
pub use recovery::{
    RECOVERY_CSV_HEADER, RecoveryRow, recovery_sidecar, remove_recovery_csv, write_recovery_csv,
};

/// Errors reading or writing a sidecar file; each names the file (and, for a bad row, the
/// line).
#[derive(Debug, thiserror::Error)]
pub enum SidecarError {
    /// An I/O error on a named file.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// A conditions CSV that cannot be read: a bad header, field count or value. (The text is
    /// the one the simulator has always given for it, naming the file `conditions.csv`.)
    #[error("invalid simulator setting `conditions.csv` = {}:{line}: {reason}", path.display())]
    Conditions {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// A file could not be written atomically.
    #[error(transparent)]
    Write(#[from] AtomicWriteError),
}

/// The [`SidecarError::Io`] of `path`, for `map_err`.
fn io_err(path: &std::path::Path) -> impl FnOnce(std::io::Error) -> SidecarError + '_ {
    move |source| SidecarError::Io {
        path: path.to_path_buf(),
        source,
    }
}
