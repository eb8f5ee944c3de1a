//! How a long job's events look on a terminal: the library that knows an event says which
//! progress bar moves and which lines are printed where ([`Show`]); the program draws it. So
//! every command's display is the same few lines of drawing code, and the words live beside
//! the events they describe.

/// One thing a progress display does for an event.
#[derive(Debug, Clone, PartialEq)]
pub enum Show {
    /// The bar `id` (made with `total` steps and `label` when it is new) moves to `position`,
    /// with `message` beside it when given.
    Bar {
        /// Which bar (several may show at once).
        id: &'static str,
        /// The label of a new bar.
        label: String,
        /// Its steps.
        total: u64,
        /// Steps done.
        position: u64,
        /// The text beside it, replacing the label.
        message: Option<String>,
    },
    /// The bar `id` moves one step.
    Step(&'static str),
    /// The bar `id` is done: it disappears.
    Clear(&'static str),
    /// A line on stderr, unless quiet.
    Log(String),
    /// A line on stdout, unless quiet.
    Info(String),
    /// A line on stdout, always.
    Out(String),
}

/// An event that says how it looks on a terminal.
pub trait Progress {
    /// What a display does for this event, in order (often nothing).
    fn show(&self) -> Vec<Show>;
}
