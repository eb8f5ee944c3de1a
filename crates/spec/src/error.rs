//! The errors of parsing and validating the vocabulary.

/// A name that is not one of the known options, or a setting out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    /// An architecture name that is neither `pilotnet` nor `resnet18`.
    #[error("unknown architecture {name:?}: expected `pilotnet` or `resnet18`")]
    UnknownArch {
        /// The name given.
        name: String,
    },
    /// A name that is not one of a fixed set of options (a saliency method, baseline,
    /// integration rule).
    #[error("unknown {what} {name:?}: expected one of {expected}")]
    UnknownOption {
        /// What the name is for (e.g. `saliency method`).
        what: String,
        /// The name given.
        name: String,
        /// The accepted names, comma-separated.
        expected: String,
    },
    /// A configuration value out of its range.
    #[error("invalid {key} = {value}: {reason}")]
    InvalidConfig {
        /// The configuration key (e.g. `steps`).
        key: String,
        /// The value given.
        value: String,
        /// The accepted range.
        reason: String,
    },
}

/// `Result` with [`SpecError`].
pub type Result<T, E = SpecError> = std::result::Result<T, E>;
