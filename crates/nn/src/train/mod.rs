//! Training and fine-tuning of a [`SteeringModel`] on a `.steer` dataset: Adam on the MSE of
//! the steering angle, validation each epoch, atomic checkpoints, exact resumption.
//!
//! # What a run does
//!
//! [`train`] builds the model of [`TrainConfig`] (or starts from another run's `best` weights,
//! [`Init::Run`], or a safetensors file, [`Init::Weights`]), then for each epoch
//! 1. trains on the **train** split in batches of `batch_size` frames, in an order drawn for
//!    that epoch (below); the last batch of an epoch may be smaller. The loss is the MSE of the
//!    network output against `steering_deg / target_scale_deg`; Adam adds the Keras-style L2
//!    gradient of the conv and linear weights ([`crate::optim`]);
//! 2. computes the validation MSE in degrees² on the **val** split (evaluation mode, no
//!    gradients, frames as stored);
//! 3. writes, each atomically (temporary file + rename), in this order: `best.safetensors` if
//!    the validation MSE is the lowest so far, `metrics.csv`, `timings.csv`, then
//!    `last.safetensors` (weights, Adam moments, step, position, seed, RNG scheme).
//!
//! # Without validation frames
//!
//! A dataset whose val split is empty (e.g. one shorter than the split blocks need) trains all
//! the same, as Keras and Lightning do without validation data: a warning is logged once per
//! call, step 2 is skipped, and every epoch is "best" (`best` = `last` at each epoch's end, as
//! weights). The run says so: `config.toml` has `best = "last-epoch"` ([`BestCheckpoint`]),
//! the `val_mse_deg2` cells of `metrics.csv` are empty, [`EpochMetrics::val_mse_deg2`] and
//! [`TrainSummary::best_val_mse_deg2`] are `None`. A train split without frames is an error.
//!
//! # The run folder
//!
//! - `config.toml`: [`RunConfig`]: the resolved [`TrainConfig`], the data file and its
//!   checksum, the initialisation, the steerlab version. [`resume`] reads it back.
//! - `metrics.csv`: `epoch,train_loss_deg2,val_mse_deg2,lr`, one row per completed epoch
//!   (epochs count from 1), rewritten whole each epoch. `train_loss_deg2` is the mean over the
//!   epoch's frames of the batch losses as trained (weights changing during the epoch, L2
//!   penalty not included) × `target_scale_deg²`. No timings: the file is identical between
//!   reruns and between an interrupted-and-resumed run and an uninterrupted one.
//! - `timings.csv`: `epoch,seconds,images_per_s`: wall time of the epoch (training and
//!   validation) and training images per second. For an epoch that was resumed, only the part
//!   after resuming.
//! - `best.safetensors`, `last.safetensors`: [`crate::checkpoint`] files. `best` holds the
//!   weights of the epoch with the lowest validation MSE (no optimiser state).
//! - `provenance.json`: one entry per session (`train`, then each `resume`): date (seconds
//!   since the Unix epoch), host (`/etc/hostname`), CPU model (`/proc/cpuinfo`), libtorch
//!   threads, device.
//!
//! # Data order and randomness
//!
//! Every random choice comes from a ChaCha8 generator keyed by
//! `le64(seed) ‖ le64(epoch) ‖ le64(purpose) ‖ le64(batch)` (epoch and batch from 0): purpose 0
//! is the epoch's permutation of the train-split indices (Fisher–Yates with unbiased draws),
//! purpose 1 a batch's `augment_flip` choice (exactly ⌊n/2⌋ of its n frames mirrored, drawn
//! the same way), purpose 2 the seed of libtorch's generator for the batch (dropout). So a
//! resumed run needs only the epoch and the position in it, both in the checkpoint.
//! `flip` mirrors every frame (the paper's flipped U.S. data); with `augment_flip` too, the
//! chosen half of each batch is mirrored back.
//!
//! # Domain adaptation (a second, target dataset)
//!
//! [`train_adapted`] trains with a second dataset, the target domain's, as
//! [`TrainConfig::adapt`] says ([`AdaptMethod`]): `joint` mixes labelled target frames into
//! every batch (a fixed share, [`AdaptConfig::target_share`]); `coral` and `dann` add an
//! unsupervised alignment term on the features the head reads
//! ([`SteeringModel::forward_features_in`]) and never read a target label. Each step runs one
//! forward pass on the source batch and the target batch concatenated (batch norm sees both, as
//! in TLlib). An adapted epoch is ⌈n / b⌉ full batches drawn from a *stream*: the
//! concatenation of seeded shuffles of the train split (cycle *c* shuffled with key
//! `(seed, c, purpose, 0)`), position `(epoch · batches + batch) · b`; the target side is a
//! second stream over its train split (purpose 3), so resuming needs nothing but the step.
//! Checkpoints are chosen on the **source** validation split (`coral`, `dann`), or on the
//! source and target validation frames pooled (`joint`, which uses target labels anyway).
//! DANN's domain classifier and its Adam moments live in `last.safetensors` under
//! `domain.*` (not in `best`, which holds the steering model only).
//!
//! [`TrainConfig::batches_per_epoch`] draws a fixed number of batches per epoch from the
//! stream instead (the label budget: every subset size trains for the same number of steps),
//! and [`TrainConfig::l2_sp`] anchors the L2 penalty at the starting weights (L2-SP,
//! [`Adam::anchor_to`]).
//!
//! # Global state
//!
//! Training sets libtorch's global random generator ([`tch::manual_seed`]) from the seed before
//! creating the model and before every batch; it sets nothing else (the thread count is
//! libtorch's, recorded in `provenance.json`). On the CPU, a run is bit-for-bit reproducible for
//! a given seed and thread count, and so is a run that was stopped and resumed.
//!
//! # Stopping and errors
//!
//! A stop request ([`TrainOptions::stop`]) is checked before every batch: `last` is saved with
//! the position in the epoch and [`train`] returns with [`TrainSummary::stopped`]. A loss or
//! validation MSE that becomes NaN or infinite stops training with
//! [`NnError::NonFiniteLoss`] (epoch and step) before the bad step is applied; `last` and
//! `best` keep the last good state.
//!
//! Only batches become tensors: memory use depends on the batch size, not on the dataset.
//!
//! # The parts
//!
//! - `config`: [`TrainConfig`] and [`TrainOptions`];
//! - `run_config`: the run's `config.toml` ([`RunConfig`], [`Init`], [`DataRecord`],
//!   [`BestCheckpoint`]);
//! - `start` ([`train`], [`train_adapted`]) and `resuming` ([`resume`], [`resume_adapted`],
//!   [`resume_folder`]): a session's start;
//! - `epoch`: the epoch loop (train an epoch, validate, end the epoch);
//! - `adaptation`: the target side ([`AdaptMethod`], [`AdaptConfig`], target batches, DANN's
//!   domain classifier);
//! - `rng`: the seeded generators, shuffles and batch choices;
//! - `events`: what a run reports ([`TrainEvent`], [`EpochMetrics`], [`TrainSummary`]);
//! - `run_files`: `metrics.csv` / `timings.csv` rows, `provenance.json`, stale temporaries.
//!
//! ## Reference
//!
//! - M. Bojarski et al., "End to End Learning for Self-Driving Cars", 2016,
//!   [arXiv:1604.07316](https://arxiv.org/abs/1604.07316).
//! - D. P. Kingma, J. Ba, "Adam: A Method for Stochastic Optimization", ICLR 2015,
//!   [arXiv:1412.6980](https://arxiv.org/abs/1412.6980).

mod adaptation;
mod config;
mod epoch;
mod events;
mod flags;
mod resuming;
mod rng;
mod run_config;
mod run_files;
mod start;
mod text;

pub use adaptation::{AdaptConfig, AdaptMethod};
pub use config::{TrainConfig, TrainOptions};
pub use events::{EpochMetrics, TrainEvent, TrainSummary};
pub use resuming::{drop_optimiser_state, resume, resume_adapted, resume_folder};
pub use run_config::{BestCheckpoint, DataRecord, Init, RunConfig};
pub use run_files::device_name;
pub use start::{train, train_adapted};
pub use text::started_line;

/// File names inside a run folder, and the headers of its CSV files (one schema for the
/// writers here and the report that reads them).
pub use steerlab_spec::run::{ALIGN_HEADER, METRICS_HEADER, TIMINGS_HEADER, files};

// What the module docs link to.
#[cfg(doc)]
use crate::{error::NnError, model::SteeringModel, optim::Adam};
