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

/// An error and its causes (`source()` chain) joined by ": ", as anyhow's `{:#}` prints them,
/// leaving out a cause whose text the message already ends with: an error that prints its
/// source in its own message (an I/O error's, e.g.) would otherwise repeat it. What the
/// command line prints after `error: `.
pub fn chain_text(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = String::new();
    let mut cause = Some(e);
    while let Some(c) = cause {
        let t = c.to_string();
        if !text.ends_with(&t) {
            if !text.is_empty() {
                text.push_str(": ");
            }
            text.push_str(&t);
        }
        cause = c.source();
    }
    text
}

#[cfg(test)]
mod chain_text_tests {
    use super::chain_text;

    /// An error that prints its source in its own message, as the libraries' I/O errors do.
    #[derive(Debug)]
    struct Io(std::io::Error);
    impl std::fmt::Display for Io {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "out.json: {}", self.0)
        }
    }
    impl std::error::Error for Io {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(&self.0)
        }
    }

    /// A context message above a cause.
    #[derive(Debug)]
    struct Context(&'static str, Box<dyn std::error::Error + 'static>);
    impl std::fmt::Display for Context {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str(self.0)
        }
    }
    impl std::error::Error for Context {
        fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
            Some(self.1.as_ref())
        }
    }

    #[test]
    fn a_cause_the_message_already_ends_with_is_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "creating the temporary file");
        let e = Context("writing out.json", Box::new(Io(io)));
        assert_eq!(
            chain_text(&e),
            "writing out.json: out.json: creating the temporary file"
        );
        let plain = Context(
            "reading cfg.toml, line 2",
            Box::new(std::io::Error::other("bad value 3")),
        );
        assert_eq!(chain_text(&plain), "reading cfg.toml, line 2: bad value 3");
    }
}
