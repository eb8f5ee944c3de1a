//! The presets (the default study, `--quick`, `--paper`) and the suites' changes to a
//! configuration (`--suite paper | full | shift`).

use steerlab_lanes::TrustPolicy;
use steerlab_spec::{Arch, PrecisionChoice};

use super::{
    AdaptConfig, AttentionConfig, BudgetConfig, BudgetSize, DataConfig, DriveConfig,
    ExperimentConfig, FindingsConfig, Hyper, PerArch, PrimaryDrive, Replicates, TestRoutes, Vary,
};
use crate::shift::AblationConfig;
use crate::strategy::Strategy;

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
    /// and fewer epochs (PilotNet 15 + 15, ResNet-18 3 + 4); 3 seeds, trained in bf16-mixed
    /// where the CPU has native bfloat16 (`precision = "auto"`): the whole study takes 26
    /// minutes on a 2-core AMX Xeon (41 at fp32).
    fn default() -> Self {
        Self {
            seeds: vec![1, 2, 3],
            replicates: Some(Replicates::All(3)),
            vary: Vary::Auto,
            threads_per_job: 1,
            archs: vec![Arch::PilotNet, Arch::ResNet18],
            source: DataConfig::default(),
            target: DataConfig {
                frames: 7800,
                fps: 26.0,
                sim_seed: 2,
                select: Some(1500),
                block_s: 10.0,
                split: [0.85, 0.15, 0.0],
                test_routes: Some(TestRoutes::consecutive(1001, 20, 20.0)),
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
            precision: PrecisionChoice::Auto,
            drive: DriveConfig::default(),
            // What the default study's 6-minute share affords on a 2-core CPU at fp32: AdaBN
            // for ResNet-18 (no training; a label-free adaptation against mirroring), about 4
            // minutes. The from-scratch baselines cost 1.7–1.8 source pretrainings each and
            // every budget run a fine-tuning, per seed (measured): `--suite full` runs them.
            adapt: AdaptConfig {
                resnet18: vec![Strategy::AdaBn],
                ..AdaptConfig::default()
            },
            budget: BudgetConfig::default(),
            ablation: AblationConfig::default(),
            findings: FindingsConfig::default(),
        }
    }
}

impl ExperimentConfig {
    /// `--quick`: the same path on tiny data, two seeds, one epoch per stage (a smoke test,
    /// and the one fixture of every test that compares runs).
    pub fn quick() -> Self {
        let d = Self::default();
        Self {
            replicates: Some(Replicates::All(2)),
            source: DataConfig {
                frames: 160,
                block_s: 4.0,
                ..d.source.clone()
            },
            target: DataConfig {
                frames: 400,
                select: Some(100),
                block_s: 1.5,
                test_routes: Some(TestRoutes::consecutive(1001, 5, 4.0)),
                ..d.target.clone()
            },
            pretrain: d.pretrain.with_epochs(1, 1).with_batch(32, 16),
            finetune: d.finetune.with_epochs(1, 1).with_batch(32, 16),
            attention: AttentionConfig {
                samples: 6,
                resnet18_samples: 2,
                // A smoke test of the share comparisons on 2–6 images per model (the default
                // draws no finding from fewer than 30): its numbers are not findings.
                trust: TrustPolicy {
                    min_frames: 2,
                    ..TrustPolicy::default()
                },
                ..AttentionConfig::default()
            },
            drive: DriveConfig {
                routes: vec![1001, 1002],
                km_per_route: 0.05,
                // The primary pair a little farther, with one recovery start per route: the
                // path of the default study at the smallest size.
                primary: PrimaryDrive {
                    pilotnet_km_per_route: 0.08,
                    resnet18_km_per_route: 0.05,
                    pilotnet_recovery_trials: 1,
                    resnet18_recovery_trials: 1,
                },
                ..DriveConfig::default()
            },
            adapt: AdaptConfig {
                pilotnet: vec![
                    Strategy::Joint,
                    Strategy::Coral,
                    Strategy::Dann,
                    Strategy::L2Sp,
                ],
                resnet18: vec![Strategy::AdaBn],
                ..d.adapt.clone()
            },
            budget: BudgetConfig {
                sizes: vec![BudgetSize::Frames(20), BudgetSize::Frames(60)],
                strategies: vec![Strategy::FinetunedFlipped],
                ..d.budget.clone()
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
                test_routes: Some(TestRoutes::consecutive(1001, 30, 60.0)),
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

    /// `--suite paper`: the paper's four strategies only (no baselines, no budget curve, no
    /// ablation).
    pub fn without_extras(&mut self) {
        self.adapt.pilotnet.clear();
        self.adapt.resnet18.clear();
        self.budget.sizes.clear();
        self.ablation.strategies.clear();
    }

    /// `--suite shift`: the side × look ablation of the plain, mirrored and mirrored
    /// fine-tuned models ([`AblationConfig::SHIFT`]), on top of the study as configured.
    pub fn with_shift(&mut self) {
        self.ablation.strategies = AblationConfig::SHIFT.to_vec();
    }

    /// `--suite full`: every domain-adaptation baseline for both architectures
    /// ([`AdaptConfig::full`]) and the budget curve of the four label-using strategies
    /// (fine-tuned, fine-tuned flipped, joint, L2-SP) for both architectures at 50, 150, 500
    /// and all frames, compared as fine-tuned flipped against CORAL; and the side × look
    /// ablation ([`ExperimentConfig::with_shift`]).
    pub fn with_every_extra(&mut self) {
        self.with_shift();
        let full = AdaptConfig::full();
        self.adapt.pilotnet = full.pilotnet;
        self.adapt.resnet18 = full.resnet18;
        self.budget.sizes = vec![
            BudgetSize::Frames(50),
            BudgetSize::Frames(150),
            BudgetSize::Frames(500),
            BudgetSize::ALL,
        ];
        self.budget.strategies = vec![
            Strategy::Finetuned,
            Strategy::FinetunedFlipped,
            Strategy::Joint,
            Strategy::L2Sp,
        ];
        self.budget.archs = Arch::ALL.to_vec();
        self.budget.compare = [Strategy::FinetunedFlipped, Strategy::Coral];
    }
}
