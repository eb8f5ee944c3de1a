//! The experiment's error: the lower crates' errors, I/O and JSON errors, messages, and
//! context ("what was being done") wrapped around any of them.
//!
//! An error's text is its chain, as the command line prints it
//! ([`steerlab_spec::error::chain_text`]): a [`Error::Context`] shows its context and has the
//! wrapped error as its [`source`](std::error::Error::source); every other variant shows the
//! error it wraps and has that error's source as its own (`transparent`). [`ResultExt`] gives
//! results and options `.context(…)` and `.with_context(…)`.

use std::fmt::Display;

/// `Result` with [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong in the experiment.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The data crate's error (a `.steer` file, a selection, a split).
    #[error(transparent)]
    Data(Box<steerlab_data::DataError>),
    /// A file written atomically that could not be (its path, the step and the I/O error).
    #[error(transparent)]
    AtomicWrite(#[from] steerlab_data::atomic::AtomicWriteError),
    /// The nn crate's error (a model, a checkpoint, training, saliency).
    #[error(transparent)]
    Nn(Box<steerlab_nn::NnError>),
    /// The study crate's error (the configuration, the folder's files).
    #[error(transparent)]
    Study(Box<steerlab_study::StudyError>),
    /// The lanes crate's error (lane detection and its figures).
    #[error(transparent)]
    Lanes(Box<steerlab_lanes::LanesError>),
    /// The simulator's error (a route, a drive).
    #[error(transparent)]
    Sim(Box<steerlab_sim::SimError>),
    /// The vocabulary's error (a setting out of its range).
    #[error(transparent)]
    Spec(Box<steerlab_spec::error::SpecError>),
    /// The report crate's typed error (a figure, a movie).
    #[error(transparent)]
    Report(Box<steerlab_report::ReportError>),
    /// An I/O error.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// A JSON error (writing or reading a file of the folder).
    #[error(transparent)]
    Json(#[from] serde_json::Error),
    /// A message: what is wrong, in words.
    #[error("{0}")]
    Msg(String),
    /// What was being done when `source` happened.
    #[error("{context}")]
    Context {
        /// What was being done (`reading DIR/x.json`).
        context: String,
        /// What went wrong.
        #[source]
        source: Box<Error>,
    },
}

/// `From` for the lower crates' errors, boxed (they are large; an `Error` stays small).
macro_rules! from_boxed {
    ($($variant:ident: $ty:ty),* $(,)?) => {
        $(impl From<$ty> for Error {
            fn from(e: $ty) -> Self {
                Error::$variant(Box::new(e))
            }
        })*
    };
}

from_boxed!(
    Data: steerlab_data::DataError,
    Nn: steerlab_nn::NnError,
    Study: steerlab_study::StudyError,
    Lanes: steerlab_lanes::LanesError,
    Sim: steerlab_sim::SimError,
    Spec: steerlab_spec::error::SpecError,
    Report: steerlab_report::ReportError,
);

impl Error {
    /// An error that is a message.
    pub fn msg(text: impl Into<String>) -> Self {
        Error::Msg(text.into())
    }

    /// This error with `context` (what was being done) around it.
    pub fn context(self, context: impl Display) -> Self {
        Error::Context {
            context: context.to_string(),
            source: Box::new(self),
        }
    }
}

/// The error and its causes joined by ": ", every one of them (as anyhow's `{:#}` prints
/// them): what a failure marker records.
pub fn alternate_text(e: &(dyn std::error::Error + 'static)) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(": ");
        text.push_str(&c.to_string());
        cause = c.source();
    }
    text
}

/// `.context(…)` and `.with_context(…)` on results whose error converts into an [`Error`],
/// and on options (`None` becomes the context as a message).
pub trait ResultExt<T> {
    /// The error wrapped in `context`.
    fn context(self, context: impl Display) -> Result<T>;
    /// The error wrapped in the context `f` gives (called only on an error).
    fn with_context<C: Display>(self, f: impl FnOnce() -> C) -> Result<T>;
}

impl<T, E: Into<Error>> ResultExt<T> for std::result::Result<T, E> {
    fn context(self, context: impl Display) -> Result<T> {
        self.map_err(|e| e.into().context(context))
    }

    fn with_context<C: Display>(self, f: impl FnOnce() -> C) -> Result<T> {
        self.map_err(|e| e.into().context(f()))
    }
}

impl<T> ResultExt<T> for Option<T> {
    fn context(self, context: impl Display) -> Result<T> {
        self.ok_or_else(|| Error::msg(context.to_string()))
    }

    fn with_context<C: Display>(self, f: impl FnOnce() -> C) -> Result<T> {
        self.ok_or_else(|| Error::msg(f().to_string()))
    }
}

/// Returns early with an [`Error::Msg`] of the `format!` arguments.
macro_rules! bail {
    ($($arg:tt)*) => {
        return Err($crate::error::Error::msg(format!($($arg)*)))
    };
}
pub(crate) use bail;

#[cfg(test)]
mod tests {
    use super::*;
    use steerlab_spec::error::chain_text;

    #[test]
    fn a_context_shows_itself_and_has_the_wrapped_error_as_its_source() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "no such file");
        let r: std::result::Result<(), _> = Err(io);
        let e = r
            .context("reading a.json")
            .with_context(|| "job report")
            .unwrap_err();
        assert_eq!(e.to_string(), "job report");
        assert_eq!(chain_text(&e), "job report: reading a.json: no such file");
        assert_eq!(
            alternate_text(&e),
            "job report: reading a.json: no such file"
        );
        let none: Option<u8> = None;
        let e = none.context("no simulator settings").unwrap_err();
        assert_eq!(chain_text(&e), "no simulator settings");
        assert!(std::error::Error::source(&e).is_none());
    }

    #[test]
    fn a_wrapped_error_is_transparent_and_every_cause_is_kept_in_the_alternate_text() {
        // A data error prints its source in its own message.
        let io = steerlab_data::DataError::Io {
            path: "x.steer".into(),
            source: std::io::Error::other("denied"),
        };
        let e = Error::from(io).context("writing");
        assert_eq!(chain_text(&e), "writing: x.steer: denied");
        assert_eq!(alternate_text(&e), "writing: x.steer: denied: denied");
    }
}
