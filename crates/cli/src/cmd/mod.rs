//! One module per subcommand.

pub mod choice;
pub mod drive;
pub mod eval;
pub mod experiment;
pub mod export;
pub mod inspect;
pub mod lanes;
pub mod lanes_opts;
pub mod model_args;
pub mod movie;
pub mod predict;
pub mod prepare;
pub mod report;
pub mod saliency;
pub mod synth;
pub mod train;
pub mod world_opts;

/// The error of a command that a signal stopped after it saved its work and printed how to
/// continue: `main` prints nothing more and exits 130 (SIGINT) or 143 (SIGTERM).
#[derive(Debug)]
pub struct Stopped;

impl std::fmt::Display for Stopped {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("stopped by a signal")
    }
}

impl std::error::Error for Stopped {}
