//! steerlab's vocabulary, without libtorch: the architectures ([`Arch`]), the arithmetic of
//! training ([`Precision`]), the domain-adaptation methods ([`AdaptMethod`]) and their
//! defaults, and the saliency settings ([`saliency::SaliencyConfig`]), with
//! their names in configs and files and the ranges of their values.
//!
//! `steerlab-nn` computes with them and re-exports every item, so `steerlab_nn::Arch` and
//! `steerlab_spec::Arch` are one type; crates that only read experiment configs and result
//! files (the study definition, the report) depend on this crate and build without libtorch.
#![deny(missing_docs)]

pub mod adapt;
pub mod error;
pub mod model;
pub mod quadrature;
pub mod run;
pub mod saliency;

pub use adapt::AdaptMethod;
pub use error::SpecError;
pub use model::{Arch, Precision, PrecisionChoice, cpu_has_native_bf16};
pub use saliency::SaliencyConfig;
