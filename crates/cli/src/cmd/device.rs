//! `--device cpu|cuda|cuda:N`, shared by the neural subcommands: parsed by
//! [`steerlab_nn::device`].

pub use steerlab_nn::device::{device_line, device_name, parse_device};
