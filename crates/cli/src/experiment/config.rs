//! The experiment definition (`experiment.toml`): data sizes, architectures and the
//! hyper-parameters of pretraining and fine-tuning. Every field has a default; an unknown key
//! is an error naming the key, file and line.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use steerlab_lanes::LaneDetectorConfig;
use steerlab_nn::Arch;
use steerlab_nn::saliency::SaliencyConfig;

/// The whole experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExperimentConfig {
    /// Seed of model initialisation and data order.
    pub seed: u64,
    /// Architectures to run (the four strategies each).
    pub archs: Vec<Arch>,
    /// Right-hand (source) data.
    pub source: DataConfig,
    /// Left-hand (target) data.
    pub target: DataConfig,
    /// Pretraining hyper-parameters per architecture (strategies `source`, `source-flipped`).
    pub pretrain: PerArch,
    /// Fine-tuning hyper-parameters per architecture (`finetuned`, `finetuned-flipped`).
    pub finetune: PerArch,
    /// Frames per inference batch in evaluation.
    pub eval_batch: usize,
    /// Saliency and lane regions on the target test split (Table I's attention columns).
    pub attention: AttentionConfig,
}

/// The attention stage: which test images, how saliency is computed, how lanes are found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AttentionConfig {
    /// Test images sampled (seeded) for every PilotNet model (all of them if the split is
    /// smaller); 0 skips the attention stage.
    pub samples: usize,
    /// Images for every ResNet-18 model: a seeded subset of the PilotNet sample when smaller
    /// (ResNet-18's Integrated Gradients cost ~10× more per image; the default, 100, is the
    /// whole sample: 4 × 100 ResNet-18 maps took 4 min on 2 cores).
    pub resnet18_samples: usize,
    /// Seed of the samples.
    pub seed: u64,
    /// Saliency method and its parameters (default: Integrated Gradients, 50 Gauss–Legendre
    /// steps, black baseline).
    pub saliency: SaliencyConfig,
    /// Lane detection: Canny thresholds, ROI, line fitting.
    pub lanes: LaneDetectorConfig,
}

impl Default for AttentionConfig {
    fn default() -> Self {
        Self {
            samples: 100,
            resnet18_samples: 100,
            seed: 0,
            saliency: SaliencyConfig::default(),
            lanes: LaneDetectorConfig::default(),
        }
    }
}

/// One side's data: a prepared `.steer` file of the user's, or a simulated recording.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DataConfig {
    /// A prepared `.steer` file to use instead of the simulator (its stored splits are used).
    pub steer: Option<PathBuf>,
    /// Simulated frames before selection.
    pub frames: usize,
    /// Frame rate of the simulated recording.
    pub fps: f64,
    /// Simulator seed.
    pub sim_seed: u64,
    /// Frames kept by selection by steering variation (none: keep all).
    pub select: Option<usize>,
    /// Smallest gap between selected frames, seconds.
    pub min_gap_s: f64,
    /// Train / val / test shares.
    pub split: [f64; 3],
    /// Split block length, seconds.
    pub block_s: f64,
}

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

    fn with_epochs(mut self, pilotnet: u64, resnet18: u64) -> Self {
        self.pilotnet.epochs = pilotnet;
        self.resnet18.epochs = resnet18;
        self
    }

    fn with_batch(mut self, pilotnet: usize, resnet18: usize) -> Self {
        self.pilotnet.batch = pilotnet;
        self.resnet18.batch = resnet18;
        self
    }
}

impl Default for DataConfig {
    fn default() -> Self {
        Self {
            steer: None,
            frames: 3000,
            fps: 10.0,
            sim_seed: 1,
            select: None,
            min_gap_s: 0.1,
            split: [0.7, 0.15, 0.15],
            block_s: 15.0,
        }
    }
}

const PRETRAIN: Hyper = Hyper {
    lr: 1e-4,
    l2: 1e-3,
    batch: 128,
    epochs: 50,
};
const FINETUNE: Hyper = Hyper {
    lr: 1e-4,
    l2: 1e-4,
    batch: 128,
    epochs: 15,
};

impl Default for ExperimentConfig {
    /// The default scale: a 5-minute right-hand drive at 10 FPS, a 5-minute left-hand drive at
    /// 26 FPS with 1,500 frames selected; the paper's learning rates and L2, batch 32 (our data
    /// are 15–30× smaller than the paper's, so batch 128 would leave too few optimiser steps)
    /// and fewer epochs (PilotNet 15 + 15, ResNet-18 3 + 4), so that training takes about
    /// 11 minutes on 2 cores.
    fn default() -> Self {
        Self {
            seed: 1,
            archs: vec![Arch::PilotNet, Arch::ResNet18],
            source: DataConfig::default(),
            target: DataConfig {
                frames: 7800,
                fps: 26.0,
                sim_seed: 2,
                select: Some(1500),
                block_s: 10.0,
                ..DataConfig::default()
            },
            pretrain: PerArch {
                pilotnet: PRETRAIN,
                resnet18: PRETRAIN,
            }
            .with_epochs(15, 3)
            .with_batch(32, 32),
            finetune: PerArch {
                pilotnet: FINETUNE,
                resnet18: FINETUNE,
            }
            .with_epochs(15, 4)
            .with_batch(32, 32),
            eval_batch: 256,
            attention: AttentionConfig::default(),
        }
    }
}

impl ExperimentConfig {
    /// `--quick`: the same path on tiny data, one epoch per stage (a smoke test).
    pub fn quick() -> Self {
        let d = Self::default();
        Self {
            source: DataConfig {
                frames: 240,
                block_s: 4.0,
                ..d.source.clone()
            },
            target: DataConfig {
                frames: 520,
                select: Some(150),
                block_s: 1.5,
                ..d.target.clone()
            },
            pretrain: d.pretrain.with_epochs(1, 1).with_batch(32, 16),
            finetune: d.finetune.with_epochs(1, 1).with_batch(32, 16),
            attention: AttentionConfig {
                samples: 6,
                resnet18_samples: 2,
                ..AttentionConfig::default()
            },
            ..d
        }
    }

    /// `--paper`: the paper's sizes (45,000 right-hand frames at 10 FPS; 5 h 05 min of
    /// left-hand driving at 26 FPS with 30,000 selected; 50 + 15 epochs, batch 128).
    pub fn paper() -> Self {
        let d = Self::default();
        Self {
            source: DataConfig {
                frames: 45_000,
                block_s: 30.0,
                ..d.source.clone()
            },
            target: DataConfig {
                frames: (5 * 3600 + 5 * 60) * 26,
                select: Some(30_000),
                block_s: 30.0,
                ..d.target.clone()
            },
            pretrain: PerArch {
                pilotnet: PRETRAIN,
                resnet18: PRETRAIN,
            },
            finetune: PerArch {
                pilotnet: FINETUNE,
                resnet18: FINETUNE,
            },
            ..d
        }
    }

    /// Reads a TOML file over the defaults.
    pub fn read(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    }

    /// The full configuration as TOML (`--print-config`).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serialises")
    }
}
