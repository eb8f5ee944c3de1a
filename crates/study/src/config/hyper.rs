//! Hyper-parameters of a training stage (`[pretrain.<arch>]`, `[finetune.<arch>]`).

use std::ops::Bound::{Excluded, Unbounded};

use serde::{Deserialize, Serialize};
use steerlab_spec::Arch;

use super::check::{ConfigError, in_range};

/// Hyper-parameters of one training stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Hyper {
    /// Adam learning rate.
    pub lr: f64,
    /// L2 regularisation of conv/linear weights.
    pub l2: f64,
    /// Batch size.
    pub batch: usize,
    /// Epochs.
    pub epochs: u64,
}

impl Hyper {
    /// Checks the values, every key under `table` (`pretrain.pilotnet`, …).
    pub fn validate(&self, table: &str) -> Result<(), ConfigError> {
        let key = |k: &str| format!("{table}.{k}");
        let positive = (Excluded(0.0), Unbounded);
        in_range(key("lr"), self.lr, positive, "must be a positive number")?;
        in_range(key("l2"), self.l2, 0.0.., "must be a non-negative number")?;
        in_range(key("batch"), self.batch, 1.., "must be at least 1 frame")?;
        in_range(key("epochs"), self.epochs, 1.., "must be at least 1")
    }
}

/// [`Hyper`] for each architecture.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerArch {
    /// PilotNet.
    pub pilotnet: Hyper,
    /// ResNet-18.
    pub resnet18: Hyper,
}

impl PerArch {
    /// The hyper-parameters of `arch`.
    pub fn get(&self, arch: Arch) -> Hyper {
        match arch {
            Arch::PilotNet => self.pilotnet,
            Arch::ResNet18 => self.resnet18,
        }
    }

    /// Checks both architectures' values (PilotNet's first), every key under `stage`
    /// (`pretrain`, `finetune`).
    pub fn validate(&self, stage: &str) -> Result<(), ConfigError> {
        for arch in [Arch::PilotNet, Arch::ResNet18] {
            self.get(arch).validate(&format!("{stage}.{arch}"))?;
        }
        Ok(())
    }

    pub(super) fn with_epochs(mut self, pilotnet: u64, resnet18: u64) -> Self {
        self.pilotnet.epochs = pilotnet;
        self.resnet18.epochs = resnet18;
        self
    }

    pub(super) fn with_batch(mut self, pilotnet: usize, resnet18: usize) -> Self {
        self.pilotnet.batch = pilotnet;
        self.resnet18.batch = resnet18;
        self
    }
}
