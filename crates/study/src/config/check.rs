//! What a bad value of the configuration is ([`ConfigError`]), the one check every section's
//! rules are written with ([`ensure`], [`in_range`]), and where the file sets a key
//! ([`line_of_key`]).

use std::fmt::Display;
use std::ops::RangeBounds;

/// A configuration value out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("`{key}` = {value}: {reason}")]
pub struct ConfigError {
    /// The dotted key, e.g. `pretrain.pilotnet.lr`.
    pub key: String,
    /// The value, as written back.
    pub value: String,
    /// What is wrong with it.
    pub reason: String,
}

impl ConfigError {
    /// The error of `key` = `value`: `reason`.
    pub fn new(key: impl Into<String>, value: impl ToString, reason: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// `Ok` when `ok`, else the error of `key` = `value`: `reason`.
pub(crate) fn ensure(
    ok: bool,
    key: impl Into<String>,
    value: impl ToString,
    reason: impl Into<String>,
) -> Result<(), ConfigError> {
    if ok {
        Ok(())
    } else {
        Err(ConfigError::new(key, value, reason))
    }
}

/// A number a range check accepts: finite (every integer; a float that is neither infinite
/// nor NaN), and ordered.
pub(crate) trait Number: PartialOrd + Display + Copy {
    /// Whether it is finite.
    fn is_finite_number(self) -> bool;
}

macro_rules! integers {
    ($($t:ty),*) => {$(
        impl Number for $t {
            fn is_finite_number(self) -> bool {
                true
            }
        }
    )*};
}
integers!(usize, u64, i64);

impl Number for f64 {
    fn is_finite_number(self) -> bool {
        self.is_finite()
    }
}

impl Number for f32 {
    fn is_finite_number(self) -> bool {
        self.is_finite()
    }
}

/// `Ok` when `value` is finite and in `range`, else the error of `key` = `value`: `reason`
/// (NaN is in no range).
pub(crate) fn in_range<T: Number>(
    key: impl Into<String>,
    value: T,
    range: impl RangeBounds<T>,
    reason: impl Into<String>,
) -> Result<(), ConfigError> {
    ensure(
        value.is_finite_number() && range.contains(&value),
        key,
        value,
        reason,
    )
}

/// The 1-based line of `text` that sets the last component of the dotted `key` inside its
/// table (`[pretrain.pilotnet]` then `lr = …`, or a dotted `pretrain.pilotnet.lr = …`), if any.
pub(crate) fn line_of_key(text: &str, key: &str) -> Option<usize> {
    let (table, leaf) = match key.rsplit_once('.') {
        Some((t, l)) => (t, l),
        None => ("", key),
    };
    let mut current = String::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.split(']').next()) {
            current = name.trim().trim_matches('[').to_string();
            continue;
        }
        let Some((k, _)) = line.split_once('=') else {
            continue;
        };
        let k = k.trim();
        let full = if current.is_empty() {
            k.to_string()
        } else {
            format!("{current}.{k}")
        };
        if full == key || (current == table && k == leaf) {
            return Some(i + 1);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ops::Bound::{Excluded, Included};

    #[test]
    fn a_range_check_refuses_nan_infinity_and_the_open_ends() {
        let open = (Excluded(0.0), Included(100.0));
        assert!(in_range("k", 100.0, open, "r").is_ok());
        for v in [0.0, 100.5, f64::NAN, f64::INFINITY] {
            let e = in_range("k", v, open, "r").unwrap_err();
            assert_eq!(e.to_string(), format!("`k` = {v}: r"));
        }
        assert!(in_range("k", f64::INFINITY, 0.0.., "r").is_err());
        assert!(in_range("k", 0usize, 1.., "r").is_err());
        assert_eq!(line_of_key("[a]\nb = 1\n", "a.b"), Some(2));
        assert_eq!(line_of_key("a.b = 1\n", "a.b"), Some(1));
        assert_eq!(line_of_key("c = 1\n", "a.b"), None);
    }
}
