//! Runs the steerlab study defined by a [`steerlab_study::ExperimentConfig`]: (1) the source and
//! target data, simulated or the user's `.steer` files; (2) every run of the plan
//! ([`steerlab_study::plan()`]): per architecture, pretraining on the source and on the
//! mirrored source, then fine-tuning each on the target's train split; (3) every model
//! evaluated on the same target test split; (4) the attention stage: saliency of every model
//! on one seeded sample of target test images, Left / Center / Right shares with and without
//! the ROI, Figs. 3, 4, 7, 8; (5) `results.json`, `table.md`, `table.csv`, `timings.json`.
//!
//! The data, each finished training run and each matching attention analysis are kept and
//! reused, so an interrupted experiment continues where it stopped (evaluation, which takes
//! seconds, is redone). Progress is reported through [`Event`]s to a callback; nothing is printed.
//! Timings go to `timings.json`, never into `results.json`.

pub mod attention;
mod dry_run;
mod runner;
mod stage;

use std::path::Path;

pub use dry_run::dry_run;
pub use runner::run;
use steerlab_nn::train::TrainEvent;
use steerlab_study::Side;

/// What the experiment is doing, for a progress display.
#[derive(Debug)]
pub enum Event<'a> {
    /// A side's dataset is ready (`cached`: it existed with the same specification).
    Data {
        /// Which side.
        side: Side,
        /// The `.steer` file.
        path: &'a Path,
        /// Whether it was reused.
        cached: bool,
    },
    /// Simulating a side: `frames` of `total` rendered.
    Simulating {
        /// Which side.
        side: Side,
        /// Frames rendered so far.
        frames: usize,
        /// Frames to render.
        total: usize,
    },
    /// A run is complete from an earlier session.
    RunSkipped {
        /// `<arch>-<strategy>`.
        name: &'a str,
    },
    /// A run starts (or resumes) training.
    RunStarted {
        /// `<arch>-<strategy>`.
        name: &'a str,
        /// Its epochs.
        epochs: u64,
        /// The data it trains on.
        data: Side,
    },
    /// A training event of the current run.
    Train(TrainEvent),
    /// A model's attention analysis starts (`reused`: a saved one matches and is kept).
    Attention {
        /// `<arch>-<strategy>`.
        name: &'a str,
        /// The saliency method.
        method: &'a str,
        /// Images analysed.
        images: usize,
        /// Whether the saved analysis was reused.
        reused: bool,
    },
    /// Something the user should know that is not an error.
    Note(&'a str),
    /// Seconds per stage, at the end.
    Timings(&'a [(String, f64)]),
}
