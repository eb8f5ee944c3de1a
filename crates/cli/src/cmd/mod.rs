//! One module per subcommand.

pub mod export;
pub mod inspect;
pub mod prepare;
pub mod synth;
