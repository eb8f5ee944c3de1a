//! Driving data for steerlab: readers for recordings, the paper's preprocessing, frame
//! selection by steering variation, mirroring, time-block splits and the packed `.steer` format,
//! and the per-frame sidecar files beside a dataset (road conditions, recovery views).
//!
//! Steering is always `steering_deg`: the steering-wheel angle in degrees, positive = turning
//! left (ISO 8855). Readers convert on read and say how.
#![deny(missing_docs)]

pub mod atomic;
pub mod color;
pub mod conditions;
pub mod crop;
mod csv_text;
pub mod error;
pub mod histogram;
pub mod lanes;
pub mod mirror;
pub mod prepare;
mod prepare_flags;
mod prepare_summary;
pub mod preprocess;
pub mod process;
pub mod progress;
pub mod readers;
pub mod resample;
pub mod select;
pub mod sidecars;
pub mod split;
pub mod steer;
pub mod stop;
mod summary;
#[cfg(any(test, feature = "test-util"))]
pub mod test_util;

pub use conditions::Conditions;
pub use error::{DataError, Result};
pub use lanes::FrameLanes;
pub use prepare_summary::PrepareSummary;
pub use preprocess::{PreprocessConfig, Preprocessor};
pub use split::{Split, SplitOptions};
pub use steer::{DatasetMeta, Frame, FrameRecord, SteerDataset, SteerWriter};
pub use summary::DatasetSummary;
