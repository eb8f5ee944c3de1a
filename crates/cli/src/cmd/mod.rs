//! One module per subcommand.

pub mod choice;
pub mod drive;
pub mod eval;
pub mod experiment;
pub mod export;
pub mod inspect;
pub mod lanes;
pub mod lanes_opts;
pub mod movie;
pub mod predict;
pub mod prepare;
pub mod report;
pub mod saliency;
pub mod synth;
pub mod train;
pub mod world_opts;
