//! Runs the steerlab study defined by a [`steerlab_study::ExperimentConfig`] as a graph of jobs
//! ([`steerlab_study::jobs`]): (1) the source and target data and the held-out test routes,
//! simulated, or the user's `.steer` files; (2) every run of the plan
//! ([`steerlab_study::plan()`]) for every seed: per architecture, pretraining on the source and
//! on the mirrored source, then fine-tuning each on the target's train split; (3) every model
//! evaluated on the same test set; (4) saliency of every model on a seeded sample of test
//! images, Left / Center / Right shares with and without the ROI; (5) the report job:
//! `results.json`, `table.md`, `table.csv`, `timings.json`, Figs. 3, 4, 7, 8 and the report.
//! With `[ablation]` ([`steerlab_study::shift`]), (6) the chosen models are evaluated and
//! driven in the four worlds of (driving side, look): Table A ([`shift`]).
//!
//! [`run_local`] runs the graph on this machine ([`scheduler`]), [`slurm`] submits it to a
//! cluster, [`run_job`] runs one job (`steerlab experiment run-job`). Finished jobs are kept
//! (a done-marker per job, [`steerlab_study::markers`]), so an interrupted experiment continues
//! where it stopped. Progress is reported through [`Event`]s to a callback; nothing is printed.
//! Timings go to `timings.json`, never into `results.json`.

//!
//! Errors are [`Error`]s: the lower crates' errors, and context saying what was being done
//! ([`error`]).

pub mod attention;
mod attention_text;
pub mod drive;
mod drive_outputs;
mod dry_run;
pub mod error;
mod event_text;
pub mod job;
mod jobs;
pub mod lockstep;
pub mod movie;
mod movie_frames;
pub mod replicate_budget;
pub mod replicate_progress;
pub mod report_inputs;
mod results_text;
pub mod route_seeds;
pub mod scheduler;
pub mod slurm;
pub mod workers;

use std::path::Path;

pub use dry_run::dry_run;
pub use error::{Error, Result};
pub use event_text::jobs_message;
pub use job::run_job;
pub use jobs::shift;
pub use results_text::results_summary;
pub use scheduler::{Executor, Launch, default_jobs, launch, run_local, status};
use steerlab_nn::train::TrainEvent;
use steerlab_study::Side;

/// What the experiment is doing, for a progress display.
#[derive(Debug)]
pub enum Event<'a> {
    /// A side's dataset is ready.
    Data {
        /// Which side.
        side: Side,
        /// The `.steer` file.
        path: &'a Path,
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
    /// A model's attention analysis starts.
    Attention {
        /// `<arch>-<strategy>`.
        name: &'a str,
        /// The saliency method.
        method: &'a str,
        /// Images analysed.
        images: usize,
    },
    /// Something the user should know that is not an error.
    Note(&'a str),
    /// A job starts.
    JobStarted {
        /// Its id.
        id: &'a str,
    },
    /// A job finished.
    JobFinished {
        /// Its id.
        id: &'a str,
        /// Its wall time, seconds.
        seconds: f64,
    },
    /// The graph's progress (at most every 2 s).
    Jobs {
        /// Jobs done.
        done: usize,
        /// Jobs running.
        running: usize,
        /// Jobs waiting.
        waiting: usize,
        /// Seconds left, from the measured times of finished jobs of the same kind (`None`
        /// until every kind left has one).
        eta_s: Option<f64>,
        /// Per architecture: replicates done and what the primary questions could detect with
        /// them (empty on Slurm).
        replicates: &'a [replicate_progress::ReplicateProgress],
    },
}
