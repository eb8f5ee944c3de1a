//! What a run reports: the progress events of a session ([`TrainEvent`]), an epoch's metrics
//! ([`EpochMetrics`]) and a session's summary ([`TrainSummary`]).

use std::path::PathBuf;

// What the docs link to.
#[cfg(doc)]
use super::{resume, train};

/// One epoch's results (a row of `metrics.csv` and one of `timings.csv`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochMetrics {
    /// The epoch, from 1.
    pub epoch: u64,
    /// Mean training loss of the epoch, degrees² (see the module docs).
    pub train_loss_deg2: f64,
    /// Validation MSE, degrees²; `None` when the data has no validation frames.
    pub val_mse_deg2: Option<f64>,
    /// Learning rate.
    pub lr: f64,
    /// Whether this epoch is the best so far (lowest validation MSE, or every epoch without
    /// validation frames; `best` was written).
    pub best: bool,
    /// Wall time of the epoch in this session, seconds.
    pub seconds: f64,
    /// Training images per second in this session.
    pub images_per_s: f64,
}

/// Progress reported to the caller's callback (e.g. to draw a progress bar).
#[derive(Debug, Clone, PartialEq)]
pub enum TrainEvent {
    /// Training starts (or resumes) at `epoch` (from 1), after `batch` batches of it.
    Started {
        /// The first epoch to run, from 1.
        epoch: u64,
        /// Batches of that epoch already trained.
        batch: u64,
        /// Epochs in the run.
        epochs: u64,
        /// Batches per epoch.
        batches_per_epoch: u64,
        /// Frames in the train split.
        train_frames: usize,
        /// Frames in the val split.
        val_frames: usize,
    },
    /// A batch was trained.
    Batch {
        /// The epoch, from 1.
        epoch: u64,
        /// The batch of the epoch, from 1.
        batch: u64,
        /// Batches per epoch.
        batches: u64,
        /// Optimiser steps taken so far in the run.
        step: u64,
        /// The batch's loss, degrees².
        loss_deg2: f64,
        /// Mean training loss of the epoch so far, degrees².
        epoch_loss_deg2: f64,
        /// Training images per second in this epoch so far.
        images_per_s: f64,
    },
    /// Validation of `epoch` starts (not sent when the data has no validation frames).
    Validating {
        /// The epoch, from 1.
        epoch: u64,
        /// Frames to predict.
        frames: usize,
    },
    /// An epoch finished and its files were written.
    EpochEnd(EpochMetrics),
    /// Training stopped on request; `last` holds the position.
    Stopped {
        /// The epoch in progress, from 1.
        epoch: u64,
        /// Batches of it already trained.
        batch: u64,
    },
}

/// What a call of [`train`] or [`resume`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct TrainSummary {
    /// The run folder.
    pub run_dir: PathBuf,
    /// Training stopped on request before the last epoch ended (resume it with [`resume`]).
    pub stopped: bool,
    /// Epochs completed in the run.
    pub epochs_completed: u64,
    /// Optimiser steps taken in the run.
    pub steps: u64,
    /// The epoch with the lowest validation MSE (from 1; without validation frames the
    /// latest), if any completed.
    pub best_epoch: Option<u64>,
    /// That lowest validation MSE, degrees² (`None` without validation frames).
    pub best_val_mse_deg2: Option<f64>,
    /// The metrics of the epochs completed in this call.
    pub epochs: Vec<EpochMetrics>,
}
