//! The domain-adaptation baselines of the study (`[adapt]`).

use std::ops::Bound::Excluded;

use serde::{Deserialize, Serialize};
use steerlab_spec::Arch;
use steerlab_spec::adapt::{DEFAULT_DANN_HIDDEN, DEFAULT_LAMBDA, DEFAULT_TARGET_SHARE};

use super::check::{ConfigError, ensure, in_range};
use crate::strategy::Strategy;

/// The domain-adaptation baselines of the study (`[adapt]`): which strategies beyond the
/// paper's four each architecture runs, and their hyper-parameters, chosen once from the
/// references and recorded here. They train with the stage tables' learning rate, L2, batch
/// and epochs (`joint`, `coral`, `dann` those of `pretrain`, `l2-sp` those of `finetune`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdaptConfig {
    /// Strategies beyond the paper's for PilotNet (`adabn` is refused: no batch norm).
    pub pilotnet: Vec<Strategy>,
    /// Strategies beyond the paper's for ResNet-18.
    pub resnet18: Vec<Strategy>,
    /// Weight λ of the CORAL loss, fixed; absent: set per run by Sun & Saenko's rule, the
    /// task and CORAL losses of about the same size at the end of training (a calibration
    /// run at λ = 1 measures both; the run then trains at their ratio). Their λ = 1 is that
    /// rule for AlexNet's class scores; on steerlab's features the term is orders of
    /// magnitude smaller (docs/adaptation.md).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub coral_lambda: Option<f64>,
    /// Largest coefficient λ of DANN's gradient reversal, reached by the schedule
    /// 2/(1 + e^(−10p)) − 1 (Ganin et al.: 1).
    pub dann_lambda: f64,
    /// Hidden width of DANN's domain classifier (two hidden layers; TLlib's design, 256 wide
    /// for PilotNet's 1,152 and ResNet-18's 512 features).
    pub dann_hidden: i64,
    /// Share of every `joint` batch drawn from the labelled target train split (TLlib's equal
    /// batches per domain: 0.5).
    pub joint_target_share: f64,
    /// L2-SP's coefficient α in the Keras form α·Σ(w − w₀)², fixed; absent: chosen per run
    /// from `l2_sp_alphas` on the target's validation split.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub l2_sp_alpha: Option<f64>,
    /// The α an `l2-sp` run chooses from when `l2_sp_alpha` is absent: one fine-tuning per α,
    /// the lowest best validation MSE on the target kept (L2-SP is supervised, so its
    /// labelled validation split may choose). Li et al. chose α by cross-validation too; no
    /// published value carries over to a normalised MSE with Adam. The default spans plain
    /// fine-tuning's L2 (1e-4) to a pull that keeps the source weights.
    #[serde(skip_serializing_if = "is_default_alphas")]
    pub l2_sp_alphas: Vec<f64>,
}

/// The default `l2_sp_alphas`.
pub const DEFAULT_L2_SP_ALPHAS: [f64; 4] = [1e-4, 1e-3, 1e-2, 1e-1];

fn is_default_alphas(v: &[f64]) -> bool {
    v == DEFAULT_L2_SP_ALPHAS
}

impl Default for AdaptConfig {
    /// No baselines (the paper's study); the references' hyper-parameters
    /// ([`steerlab_spec::adapt`]'s defaults).
    fn default() -> Self {
        Self {
            pilotnet: Vec::new(),
            resnet18: Vec::new(),
            coral_lambda: None,
            dann_lambda: DEFAULT_LAMBDA,
            dann_hidden: DEFAULT_DANN_HIDDEN,
            joint_target_share: DEFAULT_TARGET_SHARE,
            l2_sp_alpha: None,
            l2_sp_alphas: DEFAULT_L2_SP_ALPHAS.to_vec(),
        }
    }
}

impl AdaptConfig {
    /// The α an `l2-sp` run trains with: the fixed `l2_sp_alpha`, or every candidate of
    /// `l2_sp_alphas` (then the validation split chooses).
    pub fn l2_sp_candidates(&self) -> Vec<f64> {
        match self.l2_sp_alpha {
            Some(a) => vec![a],
            None => self.l2_sp_alphas.clone(),
        }
    }

    fn validate_alphas(&self) -> Result<(), ConfigError> {
        let key = "adapt.l2_sp_alphas";
        let list = format!("{:?}", self.l2_sp_alphas);
        ensure(
            !self.l2_sp_alphas.is_empty(),
            key,
            &list,
            "give at least one α (or a fixed l2_sp_alpha)",
        )?;
        for (i, &a) in self.l2_sp_alphas.iter().enumerate() {
            in_range(
                key,
                a,
                (Excluded(0.0), Excluded(f64::INFINITY)),
                "every α must be a finite number > 0",
            )?;
            ensure(
                !self.l2_sp_alphas[..i].contains(&a),
                key,
                &list,
                "lists an α twice",
            )?;
        }
        Ok(())
    }

    /// The baselines of `arch`.
    pub fn strategies(&self, arch: Arch) -> &[Strategy] {
        match arch {
            Arch::PilotNet => &self.pilotnet,
            Arch::ResNet18 => &self.resnet18,
        }
    }

    /// Every baseline for both architectures (`--suite full`): joint, CORAL, DANN and L2-SP
    /// for each, AdaBN for ResNet-18.
    pub fn full() -> Self {
        let all: Vec<Strategy> = Strategy::BEYOND_PAPER
            .into_iter()
            .filter(|s| *s != Strategy::AdaBn)
            .collect();
        let mut resnet18 = all.clone();
        resnet18.insert(3, Strategy::AdaBn);
        Self {
            pilotnet: all,
            resnet18,
            ..Self::default()
        }
    }

    /// Checks the lists (baselines only, each once, each fit for its architecture) and the
    /// baselines' settings; the first bad one is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        for arch in Arch::ALL {
            let list = self.strategies(arch);
            let key = format!("adapt.{arch}");
            for (i, s) in list.iter().enumerate() {
                ensure(
                    !s.is_papers(),
                    &key,
                    s,
                    "is one of the paper's four strategies, which every study runs; list only joint, coral, dann, adabn, l2-sp",
                )?;
                ensure(!list[..i].contains(s), &key, s, "is listed twice")?;
                s.check_arch(arch)
                    .map_err(|reason| ConfigError::new(&key, s, reason))?;
            }
        }
        for (key, v) in [
            ("adapt.coral_lambda", self.coral_lambda.unwrap_or(0.0)),
            ("adapt.dann_lambda", self.dann_lambda),
            ("adapt.l2_sp_alpha", self.l2_sp_alpha.unwrap_or(0.0)),
        ] {
            in_range(key, v, 0.0.., "must be a finite number ≥ 0")?;
        }
        self.validate_alphas()?;
        let hidden = "must be between 1 and 65536";
        in_range("adapt.dann_hidden", self.dann_hidden, 1..=65_536, hidden)?;
        in_range(
            "adapt.joint_target_share",
            self.joint_target_share,
            (Excluded(0.0), Excluded(1.0)),
            "must lie strictly between 0 and 1",
        )
    }
}
