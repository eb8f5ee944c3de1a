//! The report of the steerlab study: Table I ([`table`]), the research questions answered with
//! their seed-paired intervals ([`findings`], [`interval`]; the pre-registered primary family:
//! [`primary`]), the browsable HTML report of an experiment folder
//! ([`write_report`], [`study`]), and the figures, rendered as PNG with [plotters] and an
//! embedded font. Everything here reads result files; nothing links libtorch or the simulator
//! (what the report needs of the simulator, its caller hands [`write_report_with`] as a
//! [`Simulator`]).
//!
//! Each figure function takes plain data (no steerlab types), writes one PNG and returns its
//! path:
//!
//! | function | figure of the paper |
//! |---|---|
//! | [`preprocessing_steps`] | Fig. 2: raw frame, sky crop, 200 × 66 input and its Y, U, V planes |
//! | [`saliency_grid`] | Fig. 7: mean saliency map per model over the mean frame, one colour scale |
//! | [`region_share_bars`] | Fig. 8: Left / Center / Right saliency share, without and with ROI |
//! | [`mse_bars`], [`mse_bars_with_sd`] | Fig. 5: test MSE per strategy and architecture (± sd over seeds) |
//! | [`scatter_fit`] | Fig. 6 (left): predicted vs true steering with the least-squares line |
//! | [`time_series`] | Fig. 6 (right): true and predicted steering over time, with a zoom |
//! | [`training_curves`] | training loss and validation MSE over pretraining then fine-tuning |
//! | [`histograms`] | steering-angle distributions of several datasets, overlaid |
//! | [`forest::forest_figure`] | the findings' forest plot: each contrast's difference and interval, primary first |
//!
//! Steering angles are steering-wheel degrees, positive = turning left (`steering_deg`, ISO
//! 8855), and MSE is in deg². Text is drawn with the DejaVu Sans font compiled into this crate
//! ([`font`]), never with system fonts, so a figure renders the same on every machine.
//! Figures are [`FIGURE_SIZE`] pixels (1200 × 800) unless a function says otherwise, on a white
//! background, with colour-blind-safe colours ([`palette`]).
//!
//! Inputs are checked before anything is drawn: an empty input, mismatched lengths, NaN or
//! infinite values give a [`ReportError`] that names the output file and the argument, and
//! never a panic. The PNG is written to a temporary file beside `out` and renamed, so a
//! failed call never leaves a half-written figure; missing parent folders are created.
//!
//! ## Reference
//!
//! - Paper: "Saliency-Guided Domain Adaptation for Left-Hand Driving in Autonomous Steering"
//!   (arXiv:2511.01223), Figs. 2 and 5–8.
//! - Colour map: inferno, S. van der Walt and N. Smith, matplotlib ([`colormap`]).
//! - Series colours: M. Okabe and K. Ito, "Color Universal Design" (2002) ([`palette`]).
#![deny(missing_docs)]

mod bars;
pub mod budget;
mod canvas;
pub mod colormap;
mod compare;
pub mod concordance;
pub mod drivefigs;
pub mod drivestats;
pub mod driving;
mod error;
pub mod findings;
pub mod font;
pub mod forest;
mod histogram;
pub mod interval;
pub mod movie;
pub mod palette;
mod preprocess;
mod preview;
pub mod primary;
mod saliency;
mod scatter;
mod series;
pub mod shift;
pub mod study;
pub mod table;
mod validate;
mod vector;

pub use bars::{
    RegionShares, ShareGroup, mse_bars, mse_bars_with_sd, region_share_bars, region_share_bars_size,
};
pub use error::{ReportError, Result};
pub use histogram::{Dataset, histograms};
pub use preprocess::{PreprocessSteps, RawFrame, preprocessing_steps};
pub use preview::dataset_preview;
pub use saliency::{
    ColourScale, SALIENCY_UPSCALE, SaliencyPanel, saliency_grid, saliency_grid_groups,
    saliency_grid_scaled, saliency_grid_size, saliency_grid_size_grouped,
};
pub use scatter::scatter_fit;
pub use series::{TrainingSeries, time_series, training_curves};
pub use study::{NoSimulator, RouteMap, SimError, Simulator, write_report, write_report_with};

/// Width and height in pixels of every figure except [`saliency_grid`] (see
/// [`saliency_grid_size`]) and [`region_share_bars`] with more than 4 models (see
/// [`region_share_bars_size`]).
pub const FIGURE_SIZE: (u32, u32) = (1200, 800);
