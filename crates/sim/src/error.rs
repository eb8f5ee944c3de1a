//! The simulator's error type.

use std::path::{Path, PathBuf};

use steerlab_data::DataError;
use steerlab_data::atomic::AtomicWriteError;
use steerlab_data::sidecars::SidecarError;

/// Errors of the simulator.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// A configuration value that cannot work.
    #[error("invalid simulator setting `{field}` = {value}: {reason}")]
    InvalidConfig {
        /// The field name.
        field: &'static str,
        /// The value given.
        value: String,
        /// What is allowed.
        reason: String,
    },
    /// An I/O error on a named file or folder.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// JPEG encoding failed.
    #[error("{}: JPEG encoding failed: {message}", path.display())]
    Jpeg {
        /// The frame being written.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
    /// An error from the data crate (packing `.steer`, preprocessing options).
    #[error(transparent)]
    Data(#[from] DataError),
    /// A file could not be written atomically.
    #[error(transparent)]
    Write(#[from] AtomicWriteError),
    /// A sidecar file (conditions, recovery views) could not be read or written.
    #[error(transparent)]
    Sidecar(#[from] SidecarError),
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SimError + '_ {
    move |source| SimError::Io {
        path: path.to_path_buf(),
        source,
    }
}
