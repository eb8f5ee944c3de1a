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

/// A `[pretrain]` or `[finetune]` table as written: any architecture or key may be left out.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PartialPerArch {
    pilotnet: Option<PartialHyper>,
    resnet18: Option<PartialHyper>,
}

/// A `[<stage>.<arch>]` table as written.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PartialHyper {
    lr: Option<f64>,
    l2: Option<f64>,
    batch: Option<usize>,
    epochs: Option<u64>,
}

impl PartialHyper {
    fn over(self, d: Hyper) -> Hyper {
        Hyper {
            lr: self.lr.unwrap_or(d.lr),
            l2: self.l2.unwrap_or(d.l2),
            batch: self.batch.unwrap_or(d.batch),
            epochs: self.epochs.unwrap_or(d.epochs),
        }
    }
}

fn partial_over<'de, D: serde::Deserializer<'de>>(
    d: D,
    base: PerArch,
) -> Result<PerArch, D::Error> {
    let p = PartialPerArch::deserialize(d)?;
    Ok(PerArch {
        pilotnet: p.pilotnet.map_or(base.pilotnet, |h| h.over(base.pilotnet)),
        resnet18: p.resnet18.map_or(base.resnet18, |h| h.over(base.resnet18)),
    })
}

/// `[pretrain]` with every key left out taken from the default study's.
pub(super) fn partial_pretrain<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<PerArch, D::Error> {
    partial_over(d, super::ExperimentConfig::default().pretrain)
}

/// `[finetune]` with every key left out taken from the default study's.
pub(super) fn partial_finetune<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<PerArch, D::Error> {
    partial_over(d, super::ExperimentConfig::default().finetune)
}

#[cfg(test)]
mod tests {
    use std::path::Path;

    use super::super::ExperimentConfig;

    #[test]
    fn a_stage_table_may_leave_keys_out_and_keeps_the_default_studys() {
        let p = Path::new("exp.toml");
        let cfg = ExperimentConfig::parse("[finetune.pilotnet]\nepochs = 5\n", p).unwrap();
        let d = ExperimentConfig::default();
        assert_eq!(cfg.finetune.pilotnet.epochs, 5);
        assert_eq!(cfg.finetune.pilotnet.lr, d.finetune.pilotnet.lr);
        assert_eq!(cfg.finetune.pilotnet.batch, d.finetune.pilotnet.batch);
        assert_eq!(cfg.finetune.resnet18, d.finetune.resnet18);
        assert_eq!(cfg.pretrain, d.pretrain);
        // An unknown key is still refused, naming it.
        let e = ExperimentConfig::parse("[pretrain.pilotnet]\nepoch = 5\n", p).unwrap_err();
        assert!(e.to_string().contains("epoch"), "{e}");
    }
}
