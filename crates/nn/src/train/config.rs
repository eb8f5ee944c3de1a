//! A run's hyper-parameters ([`TrainConfig`]) and how a session runs ([`TrainOptions`]).

use std::sync::atomic::AtomicBool;

use serde::{Deserialize, Serialize};
use tch::Device;

use super::{AdaptConfig, AdaptMethod};
use crate::error::{NnError, Result};
use crate::model::{Arch, DEFAULT_TARGET_SCALE_DEG, ModelConfig, PilotNetConfig, Precision};
use crate::optim::AdamConfig;

// What the docs link to.
#[cfg(doc)]
use super::{Init, TrainSummary, resume, train, train_adapted};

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_the_papers_values() {
        let d = TrainConfig::default();
        assert_eq!((d.lr, d.l2, d.batch_size, d.epochs), (1e-4, 1e-3, 128, 50));
        assert_eq!((d.seed, d.flip, d.augment_flip), (1, false, false));
        let f = TrainConfig::finetune_defaults();
        assert_eq!((f.lr, f.l2, f.epochs), (1e-4, 1e-4, 15));
    }
}
