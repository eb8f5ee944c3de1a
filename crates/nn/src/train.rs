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
//! ## Reference
//!
//! - M. Bojarski et al., "End to End Learning for Self-Driving Cars", 2016,
//!   [arXiv:1604.07316](https://arxiv.org/abs/1604.07316).
//! - D. P. Kingma, J. Ba, "Adam: A Method for Stochastic Optimization", ICLR 2015,
//!   [arXiv:1412.6980](https://arxiv.org/abs/1412.6980).

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use steerlab_data::{Split, SteerDataset};
use tch::{Device, Kind};

use crate::adapt::{DomainClassifier, coral_loss, dann_lambda, domain_loss, grad_reverse};
use crate::checkpoint::{
    TRAINING_ONLY_PREFIX, TrainState, import_safetensors, load_checkpoint, load_checkpoint_with,
    save_checkpoint, save_checkpoint_with,
};
use crate::data::{BatchItem, SteeringBatcher};
use crate::error::{NnError, Result};
use crate::memory::guard;
use crate::model::{
    Arch, DEFAULT_TARGET_SCALE_DEG, ModelConfig, PilotNetConfig, Precision, SteeringModel,
};
use crate::optim::{Adam, AdamConfig};
use crate::safetensors::write_bytes_atomic;

/// File names inside a run folder, and the headers of its CSV files (one schema for the
/// writers here and the report that reads them).
pub use steerlab_spec::run::{METRICS_HEADER, TIMINGS_HEADER, files};

/// The RNG scheme recorded in checkpoints (see the module docs).
const RNG_SCHEME: &str = "chacha8 key = le64(seed) | le64(epoch) | le64(purpose) | le64(batch)";
const PURPOSE_ORDER: u64 = 0;
const PURPOSE_AUGMENT: u64 = 1;
const PURPOSE_TORCH: u64 = 2;
const PURPOSE_TARGET_ORDER: u64 = 3;
const PURPOSE_CLASSIFIER: u64 = 4;

/// Hyper-parameters of a training run. The defaults are the paper's pretraining values (Adam
/// lr 1e-4, L2 1e-3, batch 128, 50 epochs); [`TrainConfig::finetune_defaults`] gives the
/// fine-tuning ones.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    /// The architecture.
    pub arch: Arch,
    /// PilotNet options (ignored for ResNet-18).
    pub pilotnet: PilotNetConfig,
    /// Degrees of steering per unit of network output (> 0); see
    /// [`ModelConfig::target_scale_deg`]. A run started from other weights takes theirs.
    pub target_scale_deg: f64,
    /// Adam learning rate (> 0).
    pub lr: f64,
    /// L2 regularisation λ ≥ 0 of the conv and linear weights (Keras `kernel_regularizer`,
    /// see [`crate::optim`]).
    pub l2: f64,
    /// Frames per batch (≥ 1).
    pub batch_size: usize,
    /// Epochs (≥ 1).
    pub epochs: u64,
    /// Seed of every random choice (initialisation, data order, augmentation, dropout);
    /// below 2^63 (TOML integers are signed).
    pub seed: u64,
    /// Train on the mirrored dataset: every frame flipped left–right, steering negated.
    pub flip: bool,
    /// Mirror a random half of each batch (augmentation).
    pub augment_flip: bool,
    /// Arithmetic of the training steps' forward and backward passes ([`Precision`]); the
    /// weights, Adam and every evaluation (validation, test, saliency) stay fp32.
    pub precision: Precision,
    /// Domain adaptation with a target dataset ([`train_adapted`]); absent: one dataset.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub adapt: Option<AdaptConfig>,
    /// L2-SP: the L2 penalty `l2·Σ(w − w₀)²` pulls every regularised weight towards its
    /// starting value `w₀` (needs an [`Init`]) instead of towards zero.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub l2_sp: bool,
    /// Batches per epoch, drawn from the stream of shuffles of the train split (see the module
    /// docs); absent: one pass over the split (an adapted run: ⌈n / b⌉ batches of the stream).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub batches_per_epoch: Option<u64>,
}

/// Which domain-adaptation method a run with a target dataset trains with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AdaptMethod {
    /// Joint training: every batch mixes labelled source and target frames.
    Joint,
    /// Deep CORAL (Sun & Saenko 2016): source MSE + λ·CORAL(source, target features).
    Coral,
    /// DANN (Ganin et al. 2016): source MSE + a domain classifier's loss behind a gradient
    /// reversal layer of coefficient λ·(2 / (1 + e^(−10p)) − 1) at training progress p.
    Dann,
}

impl AdaptMethod {
    /// The name in configuration files.
    pub fn as_str(self) -> &'static str {
        match self {
            AdaptMethod::Joint => "joint",
            AdaptMethod::Coral => "coral",
            AdaptMethod::Dann => "dann",
        }
    }

    /// Whether the method reads the target frames' steering labels (only `joint`).
    pub fn uses_target_labels(self) -> bool {
        self == AdaptMethod::Joint
    }
}

/// Settings of [`TrainConfig::adapt`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AdaptConfig {
    /// The method.
    pub method: AdaptMethod,
    /// CORAL's weight, or DANN's largest reversal coefficient; finite, ≥ 0 (joint: unused).
    pub lambda: f64,
    /// Hidden width of DANN's domain classifier (≥ 1).
    pub hidden: i64,
    /// Joint: the share of each batch drawn from the target train split, in (0, 1); the batch
    /// takes `round(batch_size · share)` target frames (at least 1, and at least 1 source).
    pub target_share: f64,
}

impl AdaptConfig {
    /// `method` with the references' defaults: λ = 1 (Deep CORAL's and TLlib's trade-off),
    /// a 256-wide classifier ([`crate::adapt::DomainClassifier::DEFAULT_HIDDEN`]), half of
    /// each joint batch from the target side.
    pub fn new(method: AdaptMethod) -> Self {
        Self {
            method,
            lambda: 1.0,
            hidden: crate::adapt::DomainClassifier::DEFAULT_HIDDEN,
            target_share: 0.5,
        }
    }

    /// Target frames in a batch of `batch_size`: the whole batch size for CORAL and DANN
    /// (equal batches per domain), `round(batch_size · target_share)` in `1..batch_size` for
    /// joint training.
    pub fn target_per_batch(&self, batch_size: usize) -> usize {
        match self.method {
            AdaptMethod::Joint => ((batch_size as f64 * self.target_share).round() as usize)
                .clamp(1, batch_size.saturating_sub(1).max(1)),
            AdaptMethod::Coral | AdaptMethod::Dann => batch_size,
        }
    }

    /// Source frames in a batch of `batch_size`.
    pub fn source_per_batch(&self, batch_size: usize) -> usize {
        match self.method {
            AdaptMethod::Joint => batch_size - self.target_per_batch(batch_size),
            AdaptMethod::Coral | AdaptMethod::Dann => batch_size,
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        let adam = AdamConfig::default();
        Self {
            arch: Arch::PilotNet,
            pilotnet: PilotNetConfig::default(),
            target_scale_deg: DEFAULT_TARGET_SCALE_DEG,
            lr: adam.lr,
            l2: adam.l2,
            batch_size: 128,
            epochs: 50,
            seed: 1,
            flip: false,
            augment_flip: false,
            precision: Precision::Fp32,
            adapt: None,
            l2_sp: false,
            batches_per_epoch: None,
        }
    }
}

impl TrainConfig {
    /// The default configuration of `arch`.
    pub fn new(arch: Arch) -> Self {
        Self {
            arch,
            ..Self::default()
        }
    }

    /// The paper's fine-tuning values (for a run started with [`Init`]): lr 1e-4, L2 1e-4,
    /// 15 epochs; the rest as [`TrainConfig::default`].
    pub fn finetune_defaults() -> Self {
        let adam = AdamConfig::finetune();
        Self {
            lr: adam.lr,
            l2: adam.l2,
            epochs: 15,
            ..Self::default()
        }
    }

    /// The defaults of a run that starts from another run's weights ([`Init`]:
    /// [`TrainConfig::finetune_defaults`]) or from scratch ([`TrainConfig::default`]).
    pub fn defaults_for(fine_tuning: bool) -> Self {
        if fine_tuning {
            Self::finetune_defaults()
        } else {
            Self::default()
        }
    }

    /// The model configuration.
    pub fn model_config(&self) -> ModelConfig {
        ModelConfig::new(self.arch)
            .with_pilotnet(self.pilotnet)
            .with_target_scale_deg(self.target_scale_deg)
    }

    /// The optimiser configuration (PyTorch's β and ε).
    pub fn adam_config(&self) -> AdamConfig {
        AdamConfig::default().with_lr(self.lr).with_l2(self.l2)
    }

    /// Checks every range given on the fields.
    pub fn validate(&self) -> Result<()> {
        let bad = |key: &str, value: String, reason: &str| {
            Err(NnError::InvalidConfig {
                key: key.into(),
                value,
                reason: reason.into(),
            })
        };
        if self.batch_size == 0 {
            return bad("batch_size", "0".into(), "must be at least 1 frame");
        }
        if self.epochs == 0 {
            return bad("epochs", "0".into(), "must be at least 1");
        }
        if self.seed > i64::MAX as u64 {
            return bad("seed", self.seed.to_string(), "must be below 2^63");
        }
        if self.batches_per_epoch == Some(0) {
            return bad("batches_per_epoch", "0".into(), "must be at least 1");
        }
        if let Some(a) = &self.adapt {
            if !(a.lambda.is_finite() && a.lambda >= 0.0) {
                return bad(
                    "adapt.lambda",
                    a.lambda.to_string(),
                    "must be a finite number ≥ 0",
                );
            }
            if a.hidden < 1 {
                return bad("adapt.hidden", a.hidden.to_string(), "must be at least 1");
            }
            if !(a.target_share > 0.0 && a.target_share < 1.0) {
                return bad(
                    "adapt.target_share",
                    a.target_share.to_string(),
                    "must lie strictly between 0 and 1",
                );
            }
            if a.method == AdaptMethod::Joint && self.batch_size < 2 {
                return bad(
                    "batch_size",
                    self.batch_size.to_string(),
                    "joint training needs at least 2 frames per batch (one of each domain)",
                );
            }
        }
        if self.l2_sp && self.l2 == 0.0 {
            tracing::warn!("l2_sp with l2 = 0: the penalty is off, as for plain fine-tuning");
        }
        self.model_config().validate()?;
        self.adam_config().validate()
    }
}

/// Where the weights of a new run come from (the architecture must match).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(tag = "kind", content = "path", rename_all = "lowercase")]
pub enum Init {
    /// Another run folder's `best` checkpoint (fine-tuning), or a checkpoint file itself.
    /// The model takes its target scale. A run of the other architecture is an
    /// [`NnError::ArchMismatch`].
    Run(PathBuf),
    /// A PyTorch-named safetensors weights file ([`import_safetensors`]); a head of another
    /// shape is re-initialised. A target scale recorded in the file by steerlab is adopted.
    Weights(PathBuf),
}

/// The dataset a run was trained on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DataRecord {
    /// The `.steer` file (absolute when it could be resolved).
    pub path: PathBuf,
    /// Its checksum ([`SteerDataset::checksum`]).
    pub checksum: String,
    /// Its number of frames.
    pub frames: u64,
}

/// Which epoch's weights a run's `best.safetensors` holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum BestCheckpoint {
    /// The epoch with the lowest validation MSE (the data has validation frames).
    #[default]
    LowestValMse,
    /// The latest completed epoch: the data has no validation frames, so every epoch's
    /// checkpoint is also the best (see the module docs).
    LastEpoch,
}

impl BestCheckpoint {
    fn is_lowest_val_mse(&self) -> bool {
        *self == BestCheckpoint::LowestValMse
    }
}

/// What `config.toml` holds: everything needed to reproduce the run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    /// The steerlab version that started the run.
    pub steerlab_version: String,
    /// How `best` is chosen; written only when it is not the default (`best = "last-epoch"`
    /// for data without validation frames), so runs with validation keep their files.
    #[serde(default, skip_serializing_if = "BestCheckpoint::is_lowest_val_mse")]
    pub best: BestCheckpoint,
    /// The training data.
    pub data: DataRecord,
    /// The target-domain data of an adapted run ([`train_adapted`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub target: Option<DataRecord>,
    /// Where the initial weights came from (absent: freshly initialised from the seed).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub init: Option<Init>,
    /// The resolved hyper-parameters.
    pub train: TrainConfig,
}

impl RunConfig {
    /// Reads `config.toml` of the run folder `run_dir`. An unknown key or a bad value is an
    /// [`NnError::ConfigFile`] naming the file, the line and the key.
    pub fn read(run_dir: impl AsRef<Path>) -> Result<Self> {
        let path = run_dir.as_ref().join(files::CONFIG);
        let text = std::fs::read_to_string(&path).map_err(|e| NnError::io(&path, e))?;
        let cfg: RunConfig = toml::from_str(&text).map_err(|e| NnError::ConfigFile {
            path: path.clone(),
            message: e.to_string(),
        })?;
        cfg.train.validate()?;
        Ok(cfg)
    }

    fn write(&self, run_dir: &Path) -> Result<()> {
        let path = run_dir.join(files::CONFIG);
        let text = toml::to_string(self).map_err(|e| NnError::ConfigFile {
            path: path.clone(),
            message: e.to_string(),
        })?;
        write_bytes_atomic(&path, text.as_bytes())
    }
}

/// How to run [`train`] and [`resume`].
#[derive(Debug, Clone, Copy)]
pub struct TrainOptions<'a> {
    /// Where the model and the batches live.
    pub device: Device,
    /// A cooperative stop request, checked before every batch: when set, `last` is saved with
    /// the position in the epoch and training returns with [`TrainSummary::stopped`].
    pub stop: Option<&'a AtomicBool>,
}

impl Default for TrainOptions<'_> {
    fn default() -> Self {
        Self {
            device: Device::Cpu,
            stop: None,
        }
    }
}

impl<'a> TrainOptions<'a> {
    /// Options for `device`, no stop flag.
    pub fn new(device: Device) -> Self {
        Self { device, stop: None }
    }

    /// Sets the stop flag.
    pub fn with_stop(mut self, stop: &'a AtomicBool) -> Self {
        self.stop = Some(stop);
        self
    }
}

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

/// Trains a new run in `run_dir` (created if needed; it must not hold a run already) on `data`
/// with `cfg`, starting from `init` when given; see the module docs. `progress` receives
/// [`TrainEvent`]s.
///
/// A dataset without validation frames trains with `best` = `last` (see the module docs).
/// Temporary files a killed session left in `run_dir` are removed first, as [`resume`] does.
///
/// Errors: an invalid `cfg`, an existing run in `run_dir`, an empty train split
/// ([`NnError::EmptySplit`]), frames that are not 3×66×200, an `init` of the other architecture
/// ([`NnError::ArchMismatch`]) or otherwise unreadable, a NaN or infinite loss
/// ([`NnError::NonFiniteLoss`]), I/O errors.
pub fn train(
    cfg: &TrainConfig,
    data: &SteerDataset,
    run_dir: impl AsRef<Path>,
    init: Option<Init>,
    opts: &TrainOptions<'_>,
    progress: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary> {
    train_adapted(cfg, data, None, run_dir, init, opts, progress)
}

/// [`train`] with a second, target-domain dataset `target`, used as [`TrainConfig::adapt`]
/// says (see the module docs): `target` is required exactly when `cfg.adapt` is set. CORAL and
/// DANN read only the target frames' images (train split); joint training also their labels.
///
/// Errors, besides [`train`]'s: `target` given without `cfg.adapt` or missing with it, an
/// empty target train split, [`TrainConfig::l2_sp`] without an `init`.
pub fn train_adapted(
    cfg: &TrainConfig,
    data: &SteerDataset,
    target: Option<&SteerDataset>,
    run_dir: impl AsRef<Path>,
    init: Option<Init>,
    opts: &TrainOptions<'_>,
    progress: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary> {
    let run_dir = run_dir.as_ref();
    cfg.validate()?;
    if cfg.l2_sp && init.is_none() {
        return Err(NnError::InvalidConfig {
            key: "l2_sp".into(),
            value: "true".into(),
            reason: "L2-SP pulls towards the starting weights: give the run to start from (init)"
                .into(),
        });
    }
    let splits = Splits::of(data)?;
    let target_side = TargetSide::of(cfg, target)?;
    check_labels(data, cfg, target)?;
    for name in [files::CONFIG, files::LAST] {
        if run_dir.join(name).exists() {
            return Err(NnError::RunFolder {
                path: run_dir.into(),
                reason: format!("already holds a run ({name}); resume it or choose another folder"),
            });
        }
    }
    std::fs::create_dir_all(run_dir).map_err(|e| NnError::io(run_dir, e))?;
    // A session killed while writing this run's `config.toml` left its temporary.
    remove_stale_temporaries(run_dir)?;

    let model = initial_model(cfg, init.as_ref(), opts.device)?;
    let mut resolved = *cfg;
    resolved.target_scale_deg = model.target_scale_deg();
    let has_val = !splits.val.is_empty()
        || target_side
            .as_ref()
            .is_some_and(|t| t.validates && !t.val.is_empty());
    let run_cfg = RunConfig {
        steerlab_version: env!("CARGO_PKG_VERSION").into(),
        best: if has_val {
            BestCheckpoint::LowestValMse
        } else {
            BestCheckpoint::LastEpoch
        },
        data: DataRecord::of(data),
        target: target.map(DataRecord::of),
        init,
        train: resolved,
    };
    run_cfg.write(run_dir)?;
    write_provenance(run_dir, "train", opts.device)?;
    start(
        resolved,
        data,
        splits,
        target_side,
        run_dir,
        model,
        opts,
        progress,
    )
}

impl DataRecord {
    /// The record of `data` (its path made absolute when it can be).
    fn of(data: &SteerDataset) -> Self {
        let path = std::fs::canonicalize(data.path()).unwrap_or_else(|_| data.path().into());
        Self {
            path,
            checksum: data.checksum(),
            frames: data.len() as u64,
        }
    }
}

/// The weights a run starts from: initialised from the seed, then `init` loaded (see
/// [`Init`]). libtorch's generator is seeded first, so this is the same every time.
fn initial_model(cfg: &TrainConfig, init: Option<&Init>, device: Device) -> Result<SteeringModel> {
    tch::manual_seed(cfg.seed as i64);
    let mut model = cfg.model_config().init(device)?;
    match init {
        None => {}
        Some(Init::Run(p)) => {
            let ckpt = if p.is_dir() {
                p.join(files::BEST)
            } else {
                p.clone()
            };
            let meta = load_checkpoint(&ckpt, &mut model, None)?;
            tracing::info!(checkpoint = %ckpt.display(), epoch = meta.state.epoch, "initialised from a run");
        }
        Some(Init::Weights(p)) => {
            let report = import_safetensors(&mut model, p)?;
            if let Some(scale) = report.target_scale_deg {
                model.set_target_scale_deg(scale);
            }
            tracing::info!(
                weights = %p.display(),
                loaded = report.loaded.len(),
                reinitialised = ?report.reinitialised,
                "initialised from a weights file"
            );
        }
    }
    Ok(model)
}

/// The run's Adam over `model` (at its starting weights: L2-SP anchors there) and, for DANN,
/// the domain classifier it also trains.
fn optimiser(
    cfg: &TrainConfig,
    model: &SteeringModel,
    device: Device,
) -> Result<(Adam, Option<Classifier>)> {
    let mut adam = Adam::new(model.var_store(), cfg.adam_config())?;
    if cfg.l2_sp {
        adam.anchor_to(&model.named_variables())?;
    }
    let classifier = Classifier::new(cfg, model, device)?;
    if let Some(c) = &classifier {
        adam.add_var_store(&c.vs)?;
    }
    Ok((adam, classifier))
}

/// Trains `model` (fresh from [`initial_model`]) from epoch 1.
#[allow(clippy::too_many_arguments)]
fn start<'a>(
    resolved: TrainConfig,
    data: &'a SteerDataset,
    splits: Splits,
    target: Option<TargetSide<'a>>,
    run_dir: &'a Path,
    model: SteeringModel,
    opts: &TrainOptions<'_>,
    progress: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary> {
    let (adam, classifier) = optimiser(&resolved, &model, opts.device)?;
    let state = TrainState {
        seed: resolved.seed,
        rng_state: serde_json::to_value(Progress::new()).expect("plain struct"),
        ..TrainState::default()
    };
    let mut run = Run {
        cfg: resolved,
        data,
        splits,
        target,
        classifier,
        run_dir,
        model,
        adam,
        state,
        progress: Progress::new(),
        metrics_rows: Vec::new(),
        timings_rows: Vec::new(),
    };
    run.train_epochs(opts, progress)
}

/// The `config.toml` of the run folder `run_dir`, or [`NnError::RunFolder`] when it has none.
fn read_run_folder(run_dir: &Path) -> Result<RunConfig> {
    if !run_dir.join(files::CONFIG).exists() {
        return Err(NnError::RunFolder {
            path: run_dir.into(),
            reason: format!("no {} here: not a run folder", files::CONFIG),
        });
    }
    RunConfig::read(run_dir)
}

/// Checks that `found` is the data `rec` of the run's `config` names (by checksum).
fn same_data(config: &Path, rec: &DataRecord, found: &SteerDataset) -> Result<()> {
    let checksum = found.checksum();
    if checksum == rec.checksum {
        return Ok(());
    }
    Err(NnError::DataMismatch {
        config: config.into(),
        expected_path: rec.path.display().to_string(),
        expected_checksum: rec.checksum.clone(),
        found_path: found.path().display().to_string(),
        found_checksum: checksum,
    })
}

/// [`resume_adapted`] of the run folder `run_dir` with the files its `config.toml` names:
/// the training data, or `data` where given (the same file moved: its checksum must match),
/// and an adapted run's target, or `target` where given. A file that cannot be opened is
/// [`NnError::Dataset`], naming it.
pub fn resume_folder(
    run_dir: impl AsRef<Path>,
    data: Option<&Path>,
    target: Option<&Path>,
    opts: &TrainOptions<'_>,
    progress: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary> {
    let run_dir = run_dir.as_ref();
    let cfg = read_run_folder(run_dir)?;
    let open = |p: &Path| {
        SteerDataset::open(p).map_err(|source| NnError::Dataset {
            path: p.into(),
            source: Box::new(source),
        })
    };
    let data = open(data.unwrap_or(&cfg.data.path))?;
    let target = match (target, &cfg.target) {
        (Some(p), _) => Some(open(p)?),
        (None, Some(t)) => Some(open(&t.path)?),
        (None, None) => None,
    };
    resume_read(run_dir, cfg, &data, target.as_ref(), opts, progress)
}

/// Continues the run in `run_dir` from its `last` checkpoint on `data` (the same file: its
/// checksum must match the one in `config.toml`), to the same weights and `metrics.csv` as an
/// uninterrupted run (bit-exact on the CPU with the same thread count). A finished run returns
/// at once; a run stopped before its first checkpoint starts over from its `config.toml`.
/// Temporary files a killed session left behind are removed first.
///
/// Errors: no run in `run_dir`, an unreadable `config.toml` (unknown key, bad value), other
/// data ([`NnError::DataMismatch`]), a damaged checkpoint, and the errors of [`train`].
pub fn resume(
    run_dir: impl AsRef<Path>,
    data: &SteerDataset,
    opts: &TrainOptions<'_>,
    progress: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary> {
    resume_adapted(run_dir, data, None, opts, progress)
}

/// [`resume`] of a run started by [`train_adapted`]: `target` must be the same target file
/// (its checksum is checked against `config.toml`'s), and is required exactly when the run
/// has one.
pub fn resume_adapted(
    run_dir: impl AsRef<Path>,
    data: &SteerDataset,
    target: Option<&SteerDataset>,
    opts: &TrainOptions<'_>,
    progress: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary> {
    let run_dir = run_dir.as_ref();
    let run_cfg = read_run_folder(run_dir)?;
    resume_read(run_dir, run_cfg, data, target, opts, progress)
}

/// [`resume_adapted`] with the run's `config.toml` already read.
fn resume_read(
    run_dir: &Path,
    run_cfg: RunConfig,
    data: &SteerDataset,
    target: Option<&SteerDataset>,
    opts: &TrainOptions<'_>,
    progress: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary> {
    let config_path = run_dir.join(files::CONFIG);
    remove_stale_temporaries(run_dir)?;
    same_data(&config_path, &run_cfg.data, data)?;
    if let (Some(t), Some(rec)) = (target, &run_cfg.target) {
        same_data(&config_path, rec, t)?;
    }
    let cfg = run_cfg.train;
    let splits = Splits::of(data)?;
    let target_side = TargetSide::of(&cfg, target)?;
    let last = run_dir.join(files::LAST);
    if !last.exists() {
        // Stopped before the first checkpoint (killed during epoch 1): nothing was saved
        // but the configuration, so the run starts over from it, to the same bits.
        tracing::info!(run = %run_dir.display(), "no checkpoint yet: starting the run over");
        write_provenance(run_dir, "resume", opts.device)?;
        let model = initial_model(&cfg, run_cfg.init.as_ref(), opts.device)?;
        return start(
            cfg,
            data,
            splits,
            target_side,
            run_dir,
            model,
            opts,
            progress,
        );
    }
    // L2-SP's anchors are the starting weights, rebuilt as the run began.
    let mut model = if cfg.l2_sp {
        initial_model(&cfg, run_cfg.init.as_ref(), opts.device)?
    } else {
        tch::manual_seed(cfg.seed as i64);
        cfg.model_config().init(opts.device)?
    };
    let (mut adam, classifier) = optimiser(&cfg, &model, opts.device)?;
    let extra = classifier.as_ref().map(Classifier::variables);
    let meta = load_checkpoint_with(&last, &mut model, Some(&mut adam), extra.as_deref())?;
    let progress_state: Progress =
        serde_json::from_value(meta.state.rng_state.clone()).map_err(|e| NnError::BadMetadata {
            path: last.clone(),
            key: "state.rng_state".into(),
            reason: e.to_string(),
        })?;
    let completed = meta.state.epoch as usize;
    let metrics_rows = read_rows(
        &run_dir.join(files::METRICS),
        METRICS_HEADER,
        completed,
        true,
    )?;
    let timings_rows = read_rows(
        &run_dir.join(files::TIMINGS),
        TIMINGS_HEADER,
        completed,
        false,
    )?;
    write_provenance(run_dir, "resume", opts.device)?;
    tracing::info!(
        run = %run_dir.display(),
        epoch = meta.state.epoch + 1,
        batch = meta.state.position,
        "resuming"
    );
    let mut run = Run {
        cfg,
        data,
        splits,
        target: target_side,
        classifier,
        run_dir,
        model,
        adam,
        state: meta.state,
        progress: progress_state,
        metrics_rows,
        timings_rows,
    };
    run.train_epochs(opts, progress)
}

/// The train and val indices of a dataset, checked: the train split must have frames, the
/// val split may be empty (see the module docs).
struct Splits {
    train: Vec<usize>,
    val: Vec<usize>,
}

impl Splits {
    fn of(data: &SteerDataset) -> Result<Self> {
        SteeringBatcher::check_dataset(data)?;
        let train = data.indices(Split::Train);
        if train.is_empty() {
            return Err(NnError::EmptySplit {
                path: data.path().into(),
                split: Split::Train.name().into(),
                frames: data.len(),
            });
        }
        Ok(Self {
            train,
            val: data.indices(Split::Val),
        })
    }
}

/// Refuses training on a file without steering labels (an unlabelled recording, e.g. prepared
/// with `--unlabelled`) where the labels would be read: the training data always, the target
/// data of joint training. CORAL and DANN read only the target's images.
fn check_labels(
    data: &SteerDataset,
    cfg: &TrainConfig,
    target: Option<&SteerDataset>,
) -> Result<()> {
    let refuse = |d: &SteerDataset, why: &str| NnError::InvalidConfig {
        key: "data".into(),
        value: d.path().display().to_string(),
        reason: format!(
            "has no steering labels (an unlabelled recording): {why}; unlabelled frames can only be the target of coral, dann or adabn"
        ),
    };
    if !data.is_labelled() {
        return Err(refuse(data, "training learns from its data's labels"));
    }
    if let (Some(a), Some(t)) = (cfg.adapt, target)
        && a.method.uses_target_labels()
        && !t.is_labelled()
    {
        return Err(refuse(t, "joint training reads the target labels"));
    }
    Ok(())
}

/// The target dataset of an adapted run and its train (and, for joint training, val) indices.
struct TargetSide<'a> {
    data: &'a SteerDataset,
    adapt: AdaptConfig,
    train: Vec<usize>,
    val: Vec<usize>,
    /// Whether its val frames count in the validation MSE (joint training only: the
    /// unsupervised methods select on the source's).
    validates: bool,
}

impl<'a> TargetSide<'a> {
    fn of(cfg: &TrainConfig, target: Option<&'a SteerDataset>) -> Result<Option<Self>> {
        let bad = |value: &str, reason: &str| NnError::InvalidConfig {
            key: "adapt".into(),
            value: value.into(),
            reason: reason.into(),
        };
        match (cfg.adapt, target) {
            (None, None) => Ok(None),
            (None, Some(t)) => Err(bad(
                "none",
                &format!(
                    "a target dataset ({}) was given but the run has no adaptation method",
                    t.path().display()
                ),
            )),
            (Some(a), None) => Err(bad(
                a.method.as_str(),
                "this method trains with a target dataset, and none was given",
            )),
            (Some(adapt), Some(data)) => {
                SteeringBatcher::check_dataset(data)?;
                let train = data.indices(Split::Train);
                if train.len() < 2 {
                    return Err(NnError::EmptySplit {
                        path: data.path().into(),
                        split: Split::Train.name().into(),
                        frames: data.len(),
                    });
                }
                let validates = adapt.method.uses_target_labels();
                Ok(Some(Self {
                    data,
                    adapt,
                    train,
                    val: if validates {
                        data.indices(Split::Val)
                    } else {
                        Vec::new()
                    },
                    validates,
                }))
            }
        }
    }
}

/// DANN's domain classifier, in its own variable store (names `domain.*`), trained by the
/// run's Adam.
struct Classifier {
    vs: tch::nn::VarStore,
    net: DomainClassifier,
}

impl Classifier {
    /// The classifier of a DANN run (`None` otherwise), initialised from the seed.
    fn new(cfg: &TrainConfig, model: &SteeringModel, device: Device) -> Result<Option<Self>> {
        let Some(a) = cfg.adapt.filter(|a| a.method == AdaptMethod::Dann) else {
            return Ok(None);
        };
        tch::manual_seed(derived_seed(cfg.seed, 0, PURPOSE_CLASSIFIER, 0));
        let vs = tch::nn::VarStore::new(device);
        let net = DomainClassifier::new(
            &(vs.root() / TRAINING_ONLY_PREFIX.trim_end_matches('.')),
            model.feature_dim(),
            a.hidden,
        )?;
        Ok(Some(Self { vs, net }))
    }

    /// Its variables by name, sorted.
    fn variables(&self) -> Vec<(String, tch::Tensor)> {
        let mut v: Vec<(String, tch::Tensor)> = self.vs.variables().into_iter().collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }
}

/// What the checkpoint's `rng_state` holds besides the scheme: the running sums of the epoch in
/// progress and the best epoch so far (f64 as IEEE bits, so they round-trip exactly).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Progress {
    scheme: String,
    epoch_loss_sum_bits: u64,
    epoch_frames: u64,
    best_val_mse_bits: Option<u64>,
    best_epoch: Option<u64>,
}

impl Progress {
    fn new() -> Self {
        Self {
            scheme: RNG_SCHEME.into(),
            epoch_loss_sum_bits: 0f64.to_bits(),
            epoch_frames: 0,
            best_val_mse_bits: None,
            best_epoch: None,
        }
    }

    fn best_val(&self) -> Option<f64> {
        self.best_val_mse_bits.map(f64::from_bits)
    }
}

struct Run<'a> {
    cfg: TrainConfig,
    data: &'a SteerDataset,
    splits: Splits,
    target: Option<TargetSide<'a>>,
    classifier: Option<Classifier>,
    run_dir: &'a Path,
    model: SteeringModel,
    adam: Adam,
    /// `epoch`: the epoch in progress (from 0); `position`: its batches trained.
    state: TrainState,
    progress: Progress,
    metrics_rows: Vec<String>,
    timings_rows: Vec<String>,
}

impl Run<'_> {
    fn save_last(&mut self) -> Result<()> {
        self.state.rng_state = serde_json::to_value(&self.progress).expect("plain struct");
        let extra = self
            .classifier
            .as_ref()
            .map(Classifier::variables)
            .unwrap_or_default();
        save_checkpoint_with(
            self.run_dir.join(files::LAST),
            &self.model,
            Some(&self.adam),
            &extra,
            &self.state,
        )
    }

    fn summary(&self, stopped: bool, epochs: Vec<EpochMetrics>) -> TrainSummary {
        TrainSummary {
            run_dir: self.run_dir.into(),
            stopped,
            epochs_completed: self.state.epoch,
            steps: self.state.step,
            best_epoch: self.progress.best_epoch,
            best_val_mse_deg2: self.progress.best_val(),
            epochs,
        }
    }

    /// The loss of one training batch (source `items`, plus the target side's batch of an
    /// adapted run): the tensor to differentiate, the value reported as the training loss (the
    /// steering MSE: of both domains for joint training, of the source for CORAL and DANN) and
    /// the frames it averages over.
    fn batch_loss(
        &self,
        batcher: &SteeringBatcher,
        items: &[BatchItem],
        epoch: u64,
        b: u64,
        batches: u64,
    ) -> Result<(tch::Tensor, f64, usize)> {
        let batch = batcher.batch(self.data, items)?;
        tch::manual_seed(derived_seed(self.cfg.seed, epoch, PURPOSE_TORCH, b));
        let target = self.model.target_from_deg(&batch.steering_deg);
        let mean = tch::Reduction::Mean;
        let Some(t) = &self.target else {
            let loss = self
                .model
                .forward_in(&batch.images, true, self.cfg.precision)
                .mse_loss(&target, mean);
            let value = loss.double_value(&[]);
            return Ok((loss, value, items.len()));
        };
        let k = t.adapt.target_per_batch(self.cfg.batch_size);
        let start = (epoch * batches + b) * k as u64;
        let t_idx = stream_items(&t.train, self.cfg.seed, PURPOSE_TARGET_ORDER, start, k);
        let t_batch = batcher.batch_indices(t.data, &t_idx, false)?;
        let xs = tch::Tensor::cat(&[&batch.images, &t_batch.images], 0);
        let (features, out) = self
            .model
            .forward_features_in(&xs, true, self.cfg.precision);
        let (ns, nt) = (items.len() as i64, k as i64);
        if t.adapt.method == AdaptMethod::Joint {
            let t_target = self.model.target_from_deg(&t_batch.steering_deg);
            let loss = out.mse_loss(&tch::Tensor::cat(&[&target, &t_target], 0), mean);
            let value = loss.double_value(&[]);
            return Ok((loss, value, items.len() + k));
        }
        // CORAL and DANN: the target batch's labels are never read.
        let task = out.narrow(0, 0, ns).mse_loss(&target, mean);
        let value = task.double_value(&[]);
        let (f_s, f_t) = (features.narrow(0, 0, ns), features.narrow(0, ns, nt));
        let align = match t.adapt.method {
            AdaptMethod::Coral => coral_loss(&f_s, &f_t)? * t.adapt.lambda,
            AdaptMethod::Dann | AdaptMethod::Joint => {
                let total_steps = (self.cfg.epochs * batches) as f64;
                let coeff = t.adapt.lambda * dann_lambda(self.state.step as f64 / total_steps);
                let c = self
                    .classifier
                    .as_ref()
                    .expect("a DANN run builds its classifier");
                let logits = c.net.logits(&grad_reverse(&features, coeff)?)?;
                domain_loss(&logits.narrow(0, 0, ns), &logits.narrow(0, ns, nt))?
            }
        };
        Ok((task + align, value, items.len()))
    }

    fn train_epochs(
        &mut self,
        opts: &TrainOptions<'_>,
        progress: &mut dyn FnMut(TrainEvent),
    ) -> Result<TrainSummary> {
        let bs = self.cfg.batch_size;
        let n_train = self.splits.train.len();
        // Adapted and fixed-step runs draw their batches from the stream (module docs).
        let stream = self.target.is_some() || self.cfg.batches_per_epoch.is_some();
        let src_bs = self
            .target
            .as_ref()
            .map_or(bs, |t| t.adapt.source_per_batch(bs));
        let batches = self
            .cfg
            .batches_per_epoch
            .unwrap_or(n_train.div_ceil(src_bs) as u64);
        let device = self.model.device();
        let batcher = SteeringBatcher::new(device);
        let scale2 = self.model.target_scale_deg().powi(2);
        let seed = self.cfg.seed;
        let mut done = Vec::new();
        if self.state.epoch >= self.cfg.epochs {
            return Ok(self.summary(false, done));
        }
        let val_frames = self.splits.val.len()
            + self
                .target
                .as_ref()
                .filter(|t| t.validates)
                .map_or(0, |t| t.val.len());
        let validate = val_frames > 0;
        if !validate {
            tracing::warn!(
                data = %self.data.path().display(),
                "the data has no validation frames: training without validation; `best` is \
                 the latest epoch's weights (best = last)"
            );
        }
        progress(TrainEvent::Started {
            epoch: self.state.epoch + 1,
            batch: self.state.position,
            epochs: self.cfg.epochs,
            batches_per_epoch: batches,
            train_frames: n_train,
            val_frames,
        });
        while self.state.epoch < self.cfg.epochs {
            let epoch = self.state.epoch;
            let order = if stream {
                Vec::new()
            } else {
                epoch_order(&self.splits.train, seed, epoch)
            };
            let started = Instant::now();
            let mut images = 0usize;
            let mut loss_sum = f64::from_bits(self.progress.epoch_loss_sum_bits);
            let mut frames = self.progress.epoch_frames;
            for b in self.state.position..batches {
                if opts.stop.is_some_and(|s| s.load(Ordering::Relaxed)) {
                    self.progress.epoch_loss_sum_bits = loss_sum.to_bits();
                    self.progress.epoch_frames = frames;
                    self.save_last()?;
                    tracing::info!(epoch = epoch + 1, batch = b, "stopped on request");
                    progress(TrainEvent::Stopped {
                        epoch: epoch + 1,
                        batch: b,
                    });
                    return Ok(self.summary(true, done));
                }
                let streamed;
                let chunk: &[usize] = if stream {
                    let start = (epoch * batches + b) * src_bs as u64;
                    streamed = stream_items(&self.splits.train, seed, PURPOSE_ORDER, start, src_bs);
                    &streamed
                } else {
                    let lo = b as usize * bs;
                    &order[lo..(lo + bs).min(n_train)]
                };
                let items = batch_items(chunk, &self.cfg, epoch, b);
                self.adam.zero_grad();
                let (loss, value, batch_frames) = guard(device, "training step", bs, || {
                    self.batch_loss(&batcher, &items, epoch, b, batches)
                })?;
                let value = poison(self.state.step + 1, value);
                let total = if self.target.is_some() {
                    loss.double_value(&[])
                } else {
                    value
                };
                let value = if total.is_finite() { value } else { total };
                if !value.is_finite() {
                    return Err(NnError::NonFiniteLoss {
                        what: "training loss".into(),
                        value,
                        epoch: epoch + 1,
                        step: self.state.step + 1,
                        batch: b + 1,
                    });
                }
                guard(device, "training step", bs, || {
                    loss.backward();
                    self.adam.step();
                    Ok(())
                })?;
                self.state.step += 1;
                self.state.position = b + 1;
                loss_sum += value * batch_frames as f64;
                frames += batch_frames as u64;
                images += batch_frames;
                tracing::debug!(
                    epoch = epoch + 1,
                    batch = b + 1,
                    step = self.state.step,
                    "batch trained"
                );
                let secs = started.elapsed().as_secs_f64();
                progress(TrainEvent::Batch {
                    epoch: epoch + 1,
                    batch: b + 1,
                    batches,
                    step: self.state.step,
                    loss_deg2: value * scale2,
                    epoch_loss_deg2: loss_sum / frames as f64 * scale2,
                    images_per_s: images as f64 / secs.max(1e-9),
                });
            }
            let train_secs = started.elapsed().as_secs_f64();
            let val = if validate {
                progress(TrainEvent::Validating {
                    epoch: epoch + 1,
                    frames: val_frames,
                });
                let mut sets = vec![(self.data, self.splits.val.as_slice())];
                if let Some(t) = self.target.as_ref().filter(|t| t.validates) {
                    sets.push((t.data, t.val.as_slice()));
                }
                let val = validation_mse(&self.model, &sets, bs, &batcher)?;
                if !val.is_finite() {
                    return Err(NnError::NonFiniteLoss {
                        what: "validation MSE".into(),
                        value: val,
                        epoch: epoch + 1,
                        step: self.state.step,
                        batch: batches,
                    });
                }
                Some(val)
            } else {
                None
            };
            let train_loss = loss_sum / frames.max(1) as f64 * scale2;
            let lr = self.adam.lr();
            // Without validation every epoch is the best so far.
            let best = match val {
                Some(v) => self.progress.best_val().is_none_or(|b| v < b),
                None => true,
            };
            // The state `last` and `best` hold once this epoch is complete.
            self.state.epoch = epoch + 1;
            self.state.position = 0;
            self.progress.epoch_loss_sum_bits = 0f64.to_bits();
            self.progress.epoch_frames = 0;
            if best {
                self.progress.best_val_mse_bits = val.map(f64::to_bits);
                self.progress.best_epoch = Some(epoch + 1);
                self.state.rng_state = serde_json::to_value(&self.progress).expect("plain struct");
                save_checkpoint(
                    self.run_dir.join(files::BEST),
                    &self.model,
                    None,
                    &self.state,
                )?;
            }
            let seconds = started.elapsed().as_secs_f64();
            let images_per_s = images as f64 / train_secs.max(1e-9);
            // An empty `val_mse_deg2` cell: no validation frames.
            let val_cell = val.map_or_else(String::new, |v| v.to_string());
            self.metrics_rows
                .push(format!("{},{train_loss},{val_cell},{lr}", epoch + 1));
            self.timings_rows
                .push(format!("{},{seconds:.3},{images_per_s:.1}", epoch + 1));
            write_rows(
                &self.run_dir.join(files::METRICS),
                METRICS_HEADER,
                &self.metrics_rows,
            )?;
            write_rows(
                &self.run_dir.join(files::TIMINGS),
                TIMINGS_HEADER,
                &self.timings_rows,
            )?;
            self.save_last()?;
            let m = EpochMetrics {
                epoch: epoch + 1,
                train_loss_deg2: train_loss,
                val_mse_deg2: val,
                lr,
                best,
                seconds,
                images_per_s,
            };
            tracing::info!(
                epoch = m.epoch,
                train_loss_deg2 = m.train_loss_deg2,
                val_mse_deg2 = m.val_mse_deg2,
                best = m.best,
                images_per_s = m.images_per_s,
                "epoch done"
            );
            progress(TrainEvent::EpochEnd(m));
            done.push(m);
        }
        Ok(self.summary(false, done))
    }
}

/// The validation MSE in degrees² of `model` on the frames `indices` of each dataset of
/// `sets`, pooled (evaluation mode, no gradients).
fn validation_mse(
    model: &SteeringModel,
    sets: &[(&SteerDataset, &[usize])],
    batch: usize,
    batcher: &SteeringBatcher,
) -> Result<f64> {
    let mut sum = 0.0;
    let mut count = 0;
    for (data, indices) in sets {
        for chunk in indices.chunks(batch) {
            let b = batcher.batch_indices(data, chunk, false)?;
            sum += guard(model.device(), "validation pass", batch, || {
                let pred = model.predict_deg(&b.images)?; // [n, 1] degrees
                Ok((pred - &b.steering_deg)
                    .square()
                    .sum(Kind::Double)
                    .double_value(&[]))
            })?;
        }
        count += indices.len();
    }
    Ok(sum / count as f64)
}

/// Positions `start..start + count` of the stream of `train`: the concatenation of its
/// shuffles, cycle `c` shuffled with the generator of `(seed, c, purpose, 0)`.
fn stream_items(train: &[usize], seed: u64, purpose: u64, start: u64, count: usize) -> Vec<usize> {
    let n = train.len() as u64;
    let mut out = Vec::with_capacity(count);
    let mut perm: Vec<usize> = Vec::new();
    let mut cycle = None;
    for pos in start..start + count as u64 {
        let c = pos / n;
        if cycle != Some(c) {
            perm = train.to_vec();
            shuffle(&mut rng_for(seed, c, purpose, 0), &mut perm);
            cycle = Some(c);
        }
        out.push(perm[(pos % n) as usize]);
    }
    out
}

/// The ChaCha8 generator of `(seed, epoch, purpose, batch)` (see the module docs).
fn rng_for(seed: u64, epoch: u64, purpose: u64, batch: u64) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    for (i, w) in [seed, epoch, purpose, batch].into_iter().enumerate() {
        key[i * 8..i * 8 + 8].copy_from_slice(&w.to_le_bytes());
    }
    ChaCha8Rng::from_seed(key)
}

/// A uniform integer in `0..n` (n ≥ 1): Lemire's multiply-and-reject, no bias.
fn below(rng: &mut ChaCha8Rng, n: usize) -> usize {
    let n = n as u64;
    let threshold = n.wrapping_neg() % n;
    loop {
        let m = rng.next_u64() as u128 * n as u128;
        if (m as u64) >= threshold {
            return (m >> 64) as usize;
        }
    }
}

/// Fisher–Yates shuffle of `xs` in place.
fn shuffle<T>(rng: &mut ChaCha8Rng, xs: &mut [T]) {
    for i in (1..xs.len()).rev() {
        xs.swap(i, below(rng, i + 1));
    }
}

/// The training order of `epoch` (from 0): a permutation of `train`.
pub(crate) fn epoch_order(train: &[usize], seed: u64, epoch: u64) -> Vec<usize> {
    let mut order = train.to_vec();
    shuffle(&mut rng_for(seed, epoch, PURPOSE_ORDER, 0), &mut order);
    order
}

/// The items of batch `batch` (from 0) of `epoch`: mirrored by `flip`, and with
/// `augment_flip` exactly ⌊n/2⌋ of them (a random choice) mirrored the other way.
fn batch_items(chunk: &[usize], cfg: &TrainConfig, epoch: u64, batch: u64) -> Vec<BatchItem> {
    let mut mirrored = vec![cfg.flip; chunk.len()];
    if cfg.augment_flip {
        let mut pos: Vec<usize> = (0..chunk.len()).collect();
        shuffle(
            &mut rng_for(cfg.seed, epoch, PURPOSE_AUGMENT, batch),
            &mut pos,
        );
        for &p in &pos[..chunk.len() / 2] {
            mirrored[p] = !cfg.flip;
        }
    }
    chunk
        .iter()
        .zip(mirrored)
        .map(|(&index, mirrored)| BatchItem { index, mirrored })
        .collect()
}

/// libtorch's seed for a batch (non-negative i64).
fn derived_seed(seed: u64, epoch: u64, purpose: u64, batch: u64) -> i64 {
    (rng_for(seed, epoch, purpose, batch).next_u64() >> 1) as i64
}

#[cfg(test)]
thread_local! {
    /// Test hook: the optimiser step (from 1) whose loss reads as NaN.
    static POISON_STEP: std::cell::Cell<Option<u64>> = const { std::cell::Cell::new(None) };
}

#[cfg(test)]
fn poison(step: u64, loss: f64) -> f64 {
    if POISON_STEP.with(|p| p.get()) == Some(step) {
        f64::NAN
    } else {
        loss
    }
}

#[cfg(not(test))]
#[inline(always)]
fn poison(_step: u64, loss: f64) -> f64 {
    loss
}

fn write_rows(path: &Path, header: &str, rows: &[String]) -> Result<()> {
    let mut text = String::with_capacity(64 * (rows.len() + 1));
    text.push_str(header);
    text.push('\n');
    for r in rows {
        text.push_str(r);
        text.push('\n');
    }
    write_bytes_atomic(path, text.as_bytes())
}

/// The first `keep` data rows of a CSV written by [`write_rows`] (rows past the checkpoint's
/// epoch are dropped: they come from an epoch whose `last` was not written). With `required`,
/// fewer rows than `keep` (or no file) is an error.
fn read_rows(path: &Path, header: &str, keep: usize, required: bool) -> Result<Vec<String>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound && (!required || keep == 0) => {
            return Ok(Vec::new());
        }
        Err(e) => return Err(NnError::io(path, e)),
    };
    let mut lines = text.lines();
    if lines.next() != Some(header) && required {
        return Err(NnError::RunFolder {
            path: path.into(),
            reason: format!("line 1: expected the header {header:?}"),
        });
    }
    let rows: Vec<String> = lines.take(keep).map(str::to_string).collect();
    if required && rows.len() < keep {
        return Err(NnError::RunFolder {
            path: path.into(),
            reason: format!(
                "has {} epoch rows, but the last checkpoint is after epoch {keep}",
                rows.len()
            ),
        });
    }
    Ok(rows)
}

/// Removes the temporary files a killed session left in `run_dir` (the names of
/// [`steerlab_data::atomic::temp_path`], `.NAME.tmp-PID-N`, and steerlab 0.1's `.NAME.tmp-PID`,
/// recognised by [`steerlab_data::atomic::temp_owner`]): they never replaced a file, so nothing
/// of the run is in them. Temporaries of this process are kept.
fn remove_stale_temporaries(run_dir: &Path) -> Result<()> {
    let removed =
        steerlab_data::atomic::remove_stale_temps(run_dir).map_err(|e| NnError::io(run_dir, e))?;
    for p in removed {
        tracing::info!(file = %p.display(), "removed a stale temporary file");
    }
    Ok(())
}

/// `cpu`, `cuda:N`, `mps`, `vulkan`.
pub fn device_name(device: Device) -> String {
    match device {
        Device::Cpu => "cpu".into(),
        Device::Cuda(n) => format!("cuda:{n}"),
        Device::Mps => "mps".into(),
        Device::Vulkan => "vulkan".into(),
    }
}

fn cpu_model() -> Option<String> {
    let info = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    info.lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())
}

/// Appends this session to `provenance.json` (atomically).
fn write_provenance(run_dir: &Path, kind: &str, device: Device) -> Result<()> {
    let path = run_dir.join(files::PROVENANCE);
    // An unreadable record is started afresh rather than blocking training.
    let mut provenance = steerlab_spec::run::Provenance::read(&path).unwrap_or_default();
    let host = std::fs::read_to_string("/etc/hostname")
        .ok()
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty());
    provenance.sessions.push(steerlab_spec::run::Session {
        kind: kind.to_string(),
        unix_time_s: SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .ok()
            .map(|d| d.as_secs()),
        host,
        cpu: cpu_model(),
        cpus: std::thread::available_parallelism()
            .ok()
            .map(|n| n.get() as u64),
        torch_threads: Some(i64::from(tch::get_num_threads())),
        device: Some(device_name(device)),
        gpu: crate::backend::gpu_description(device),
        deterministic: crate::backend::deterministic().then_some(true),
        steerlab_version: Some(env!("CARGO_PKG_VERSION").to_string()),
    });
    let text = provenance.to_json();
    write_bytes_atomic(&path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;
    use steerlab_data::test_util::TinySteer;

    /// `n` frames at 10 FPS in 0.5 s split blocks (train, val and test all present).
    fn dataset(n: usize) -> (tempfile::TempDir, SteerDataset) {
        TinySteer::new(n)
            .split([0.6, 0.2, 0.2], 0.5)
            .source("unit test")
            .open_in_temp_dir("d.steer")
    }

    #[test]
    fn epoch_order_is_a_seeded_permutation() {
        let train: Vec<usize> = (10..60).collect();
        let a = epoch_order(&train, 1, 0);
        assert_eq!(a, epoch_order(&train, 1, 0));
        assert_ne!(a, epoch_order(&train, 1, 1));
        assert_ne!(a, epoch_order(&train, 2, 0));
        assert_ne!(a, train);
        let mut sorted = a.clone();
        sorted.sort();
        assert_eq!(sorted, train);
    }

    #[test]
    fn augment_flip_mirrors_exactly_half_of_each_batch() {
        let chunk: Vec<usize> = (0..9).collect();
        let mut cfg = TrainConfig {
            augment_flip: true,
            ..TrainConfig::default()
        };
        let items = batch_items(&chunk, &cfg, 0, 0);
        assert_eq!(items.iter().filter(|i| i.mirrored).count(), 4);
        assert_eq!(items, batch_items(&chunk, &cfg, 0, 0));
        assert_ne!(items, batch_items(&chunk, &cfg, 0, 1));
        cfg.flip = true;
        let flipped = batch_items(&chunk, &cfg, 0, 0);
        assert_eq!(flipped.iter().filter(|i| i.mirrored).count(), 5);
        assert!(
            items
                .iter()
                .zip(&flipped)
                .all(|(a, b)| a.mirrored != b.mirrored)
        );
        cfg.augment_flip = false;
        assert!(batch_items(&chunk, &cfg, 3, 3).iter().all(|i| i.mirrored));
    }

    #[test]
    fn defaults_are_the_papers_values() {
        let d = TrainConfig::default();
        assert_eq!((d.lr, d.l2, d.batch_size, d.epochs), (1e-4, 1e-3, 128, 50));
        assert_eq!((d.seed, d.flip, d.augment_flip), (1, false, false));
        let f = TrainConfig::finetune_defaults();
        assert_eq!((f.lr, f.l2, f.epochs), (1e-4, 1e-4, 15));
    }

    #[test]
    fn run_config_round_trips_through_toml_and_refuses_unknown_keys() {
        let cfg = RunConfig {
            steerlab_version: "0.1.0".into(),
            best: BestCheckpoint::LowestValMse,
            data: DataRecord {
                path: "/data/a.steer".into(),
                checksum: "deadbeef".into(),
                frames: 12,
            },
            target: None,
            init: Some(Init::Run("/runs/src".into())),
            train: TrainConfig {
                lr: 3.3e-5,
                ..TrainConfig::new(Arch::ResNet18)
            },
        };
        let text = toml::to_string(&cfg).unwrap();
        assert!(text.contains("kind = \"run\""), "{text}");
        assert_eq!(toml::from_str::<RunConfig>(&text).unwrap(), cfg);
        let none = RunConfig { init: None, ..cfg };
        let text = toml::to_string(&none).unwrap();
        assert_eq!(toml::from_str::<RunConfig>(&text).unwrap(), none);
        // The default rule for `best` is not written (runs with validation keep their files).
        assert!(!text.contains("best ="), "{text}");
        let no_val = RunConfig {
            best: BestCheckpoint::LastEpoch,
            ..none.clone()
        };
        let t = toml::to_string(&no_val).unwrap();
        assert!(t.contains("best = \"last-epoch\""), "{t}");
        assert_eq!(toml::from_str::<RunConfig>(&t).unwrap(), no_val);
        let bad = text.replace("batch_size", "batchsize");
        let e = toml::from_str::<RunConfig>(&bad).unwrap_err().to_string();
        assert!(e.contains("batchsize") && e.contains("line"), "{e}");
    }

    #[test]
    fn nan_loss_stops_with_epoch_and_step_and_keeps_the_last_good_state() {
        let (_d, ds) = dataset(30);
        let run = tempfile::tempdir().unwrap();
        let cfg = TrainConfig {
            batch_size: 8,
            epochs: 3,
            ..TrainConfig::default()
        };
        let batches = Splits::of(&ds).unwrap().train.len().div_ceil(8) as u64;
        // The second batch of epoch 2.
        let bad_step = batches + 2;
        POISON_STEP.with(|p| p.set(Some(bad_step)));
        let result = train(
            &cfg,
            &ds,
            run.path(),
            None,
            &TrainOptions::default(),
            &mut |_| {},
        );
        POISON_STEP.with(|p| p.set(None));
        let e = result.unwrap_err();
        match &e {
            NnError::NonFiniteLoss {
                epoch, step, batch, ..
            } => assert_eq!((*epoch, *step, *batch), (2, bad_step, 2)),
            other => panic!("{other}"),
        }
        let msg = e.to_string();
        assert!(
            msg.contains("epoch 2") && msg.contains(&format!("step {bad_step}")),
            "{msg}"
        );
        // `last` and `best` are those of epoch 1.
        let last = crate::checkpoint::read_checkpoint_meta(run.path().join(files::LAST)).unwrap();
        assert_eq!((last.state.epoch, last.state.position), (1, 0));
        assert_eq!(last.state.step, batches);
        let best = crate::checkpoint::read_checkpoint_meta(run.path().join(files::BEST)).unwrap();
        assert_eq!(best.state.epoch, 1);
        let metrics = std::fs::read_to_string(run.path().join(files::METRICS)).unwrap();
        assert_eq!(metrics.lines().count(), 2, "{metrics}");
    }
}
