//! Input checks shared by the figure functions; each error names the output and argument.

use std::path::Path;

use crate::error::{ReportError, Result};

/// `Err(Empty)` if `len == 0`.
pub(crate) fn non_empty(out: &Path, arg: &str, len: usize) -> Result<()> {
    if len == 0 {
        return Err(ReportError::Empty {
            path: out.to_path_buf(),
            arg: arg.to_string(),
        });
    }
    Ok(())
}

/// `Err(NonFinite)` at the first NaN or infinite value.
pub(crate) fn finite(out: &Path, arg: &str, values: impl IntoIterator<Item = f64>) -> Result<()> {
    for (index, value) in values.into_iter().enumerate() {
        if !value.is_finite() {
            return Err(ReportError::NonFinite {
                path: out.to_path_buf(),
                arg: arg.to_string(),
                index,
                value,
            });
        }
    }
    Ok(())
}

/// `Err(LengthMismatch)` unless `got == expected`.
pub(crate) fn same_len(
    out: &Path,
    arg: &str,
    like: &str,
    expected: usize,
    got: usize,
) -> Result<()> {
    if got != expected {
        return Err(ReportError::LengthMismatch {
            path: out.to_path_buf(),
            arg: arg.to_string(),
            like: like.to_string(),
            expected,
            got,
        });
    }
    Ok(())
}

/// A [`ReportError::Invalid`] for `arg`.
pub(crate) fn invalid(out: &Path, arg: &str, reason: impl Into<String>) -> ReportError {
    ReportError::Invalid {
        path: out.to_path_buf(),
        arg: arg.to_string(),
        reason: reason.into(),
    }
}

/// (min, max) of finite values (callers check finiteness first).
pub(crate) fn min_max(values: impl IntoIterator<Item = f64>) -> (f64, f64) {
    values
        .into_iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            (lo.min(v), hi.max(v))
        })
}
