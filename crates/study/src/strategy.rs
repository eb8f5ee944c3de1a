//! The training strategies of the study, as one type: each knows its training recipe (which
//! data it trains on, whether mirrored, which run it starts from, which method) and its
//! description in Fig. 1. Adding a strategy is one variant, its name and its
//! [`Strategy::recipe`].
//!
//! Besides the paper's four ([`Strategy::PAPER`]) there are the field's domain-adaptation
//! baselines ([`Strategy::BEYOND_PAPER`]): joint training, Deep CORAL, DANN, AdaBN and L2-SP
//! fine-tuning.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use steerlab_spec::AdaptMethod;

/// A training strategy. The names (`source`, `source-flipped`, `finetuned`,
/// `finetuned-flipped`) are those of `results.json`, `table.csv` and the run folders.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Strategy {
    /// Trained on the right-hand (source) data as recorded.
    #[serde(rename = "source")]
    Source,
    /// Trained on the mirrored source data: every image flipped, steering negated.
    #[serde(rename = "source-flipped")]
    SourceFlipped,
    /// [`Strategy::Source`], then fine-tuned on the left-hand (target) train split.
    #[serde(rename = "finetuned")]
    Finetuned,
    /// [`Strategy::SourceFlipped`], then fine-tuned on the target train split.
    #[serde(rename = "finetuned-flipped")]
    FinetunedFlipped,
    /// From scratch on the source train split and the labelled target train split together,
    /// mixed in every batch.
    #[serde(rename = "joint")]
    Joint,
    /// From scratch: source MSE + λ·CORAL of source and (unlabelled) target features.
    #[serde(rename = "coral")]
    Coral,
    /// From scratch: source MSE + a domain classifier behind gradient reversal (DANN); the
    /// target frames unlabelled.
    #[serde(rename = "dann")]
    Dann,
    /// [`Strategy::Source`] with its batch-norm statistics re-estimated on unlabelled target
    /// frames (ResNet-18 only).
    #[serde(rename = "adabn")]
    AdaBn,
    /// [`Strategy::Source`] fine-tuned on the target train split with the L2 penalty pulling
    /// towards the pretrained weights (L2-SP).
    #[serde(rename = "l2-sp")]
    L2Sp,
}

/// How a strategy's run learns from its data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Method {
    /// Supervised steering MSE on one dataset (the paper's strategies).
    Supervised,
    /// From scratch on the source with the target frames by a domain-adaptation method:
    /// joint training on source and target labels, Deep CORAL or DANN (target unlabelled).
    Adapt(AdaptMethod),
    /// AdaBN: no training, batch-norm statistics from unlabelled target frames.
    AdaBn,
    /// Supervised fine-tuning with the L2-SP penalty.
    L2Sp,
}

impl Method {
    /// Whether the run reads target steering labels.
    pub fn uses_target_labels(self) -> bool {
        match self {
            Method::Adapt(m) => m.uses_target_labels(),
            Method::AdaBn => false,
            Method::Supervised | Method::L2Sp => true,
        }
    }
}

/// Which training stage a run is: its hyper-parameters come from the config's `pretrain` or
/// `finetune` table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stage {
    /// Training from a fresh initialisation.
    Pretrain,
    /// Training from another run's best weights.
    Finetune,
}

/// The side of the study a run trains on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Side {
    /// Right-hand driving (the source domain).
    Source,
    /// Left-hand driving (the target domain): its train split; every model is evaluated on
    /// its test split.
    Target,
}

impl Side {
    /// `source` or `target`: the names of the config tables and data files.
    pub fn as_str(self) -> &'static str {
        match self {
            Side::Source => "source",
            Side::Target => "target",
        }
    }
}

/// How a strategy's run is trained.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Recipe {
    /// Pretraining or fine-tuning (which hyper-parameters).
    pub stage: Stage,
    /// The data trained on.
    pub data: Side,
    /// Whether every training frame is mirrored (image flipped, steering negated).
    pub mirror: bool,
    /// The run (of the same architecture) whose best weights it starts from.
    pub init: Option<Strategy>,
    /// How it learns.
    pub method: Method,
}

impl Strategy {
    /// The paper's four strategies, in its order (a run's `init` comes before it).
    pub const PAPER: [Strategy; 4] = [
        Strategy::Source,
        Strategy::SourceFlipped,
        Strategy::Finetuned,
        Strategy::FinetunedFlipped,
    ];

    /// The domain-adaptation baselines beyond the paper.
    pub const BEYOND_PAPER: [Strategy; 5] = [
        Strategy::Joint,
        Strategy::Coral,
        Strategy::Dann,
        Strategy::AdaBn,
        Strategy::L2Sp,
    ];

    /// Every strategy: the paper's, then the baselines (a run's `init` comes before it).
    pub const ALL: [Strategy; 9] = [
        Strategy::Source,
        Strategy::SourceFlipped,
        Strategy::Finetuned,
        Strategy::FinetunedFlipped,
        Strategy::Joint,
        Strategy::Coral,
        Strategy::Dann,
        Strategy::AdaBn,
        Strategy::L2Sp,
    ];

    /// Whether it is one of the paper's four.
    pub fn is_papers(self) -> bool {
        Strategy::PAPER.contains(&self)
    }

    /// Whether it applies to `arch`: AdaBN needs batch norm, which PilotNet has not.
    pub fn check_arch(self, arch: steerlab_spec::Arch) -> Result<(), String> {
        if self == Strategy::AdaBn && arch == steerlab_spec::Arch::PilotNet {
            return Err(
                "adabn re-estimates batch-norm statistics, and PilotNet has no batch norm \
                 (it would be the source model unchanged): use it with resnet18"
                    .into(),
            );
        }
        Ok(())
    }

    /// The name in files and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Strategy::Source => "source",
            Strategy::SourceFlipped => "source-flipped",
            Strategy::Finetuned => "finetuned",
            Strategy::FinetunedFlipped => "finetuned-flipped",
            Strategy::Joint => "joint",
            Strategy::Coral => "coral",
            Strategy::Dann => "dann",
            Strategy::AdaBn => "adabn",
            Strategy::L2Sp => "l2-sp",
        }
    }

    /// How the strategy's run is trained: the one place that defines it.
    pub fn recipe(self) -> Recipe {
        let pretrain = |mirror, method| Recipe {
            stage: Stage::Pretrain,
            data: Side::Source,
            mirror,
            init: None,
            method,
        };
        let finetune = |from, method| Recipe {
            stage: Stage::Finetune,
            data: Side::Target,
            mirror: false,
            init: Some(from),
            method,
        };
        match self {
            Strategy::Source => pretrain(false, Method::Supervised),
            Strategy::SourceFlipped => pretrain(true, Method::Supervised),
            Strategy::Finetuned => finetune(Strategy::Source, Method::Supervised),
            Strategy::FinetunedFlipped => finetune(Strategy::SourceFlipped, Method::Supervised),
            Strategy::Joint => pretrain(false, Method::Adapt(AdaptMethod::Joint)),
            Strategy::Coral => pretrain(false, Method::Adapt(AdaptMethod::Coral)),
            Strategy::Dann => pretrain(false, Method::Adapt(AdaptMethod::Dann)),
            Strategy::AdaBn => finetune(Strategy::Source, Method::AdaBn),
            Strategy::L2Sp => finetune(Strategy::Source, Method::L2Sp),
        }
    }

    /// Whether its run reads target steering labels (all but CORAL, DANN and AdaBN).
    pub fn uses_target_labels(self) -> bool {
        self.recipe().method.uses_target_labels()
    }

    /// Whether the run fine-tunes another one.
    pub fn finetunes(self) -> bool {
        self.recipe().stage == Stage::Finetune
    }

    /// The run it starts from, if any.
    pub fn starts_from(self) -> Option<Strategy> {
        self.recipe().init
    }

    /// Whether its right-hand (pretraining) data is mirrored, here or in the run it starts
    /// from.
    pub fn mirrors_source(self) -> bool {
        let r = self.recipe();
        (r.data == Side::Source && r.mirror) || r.init.is_some_and(Strategy::mirrors_source)
    }

    /// Fig. 1: the pretraining data.
    pub fn pretraining_data(self) -> &'static str {
        if self.mirrors_source() {
            if self.finetunes() {
                "right-hand (source), mirrored"
            } else {
                "right-hand (source), mirrored: image flipped, steering negated"
            }
        } else {
            "right-hand (source), as recorded"
        }
    }

    /// Fig. 1: the fine-tuning data, if it fine-tunes.
    pub fn finetuning_data(self) -> Option<&'static str> {
        match self {
            Strategy::AdaBn => {
                Some("left-hand train frames, unlabelled: batch-norm statistics only")
            }
            Strategy::L2Sp => {
                Some("left-hand (target) train split, L2 towards the pretrained weights")
            }
            _ => self.finetunes().then_some("left-hand (target) train split"),
        }
    }

    /// Fig. 1: how the target domain enters a from-scratch baseline (joint, CORAL, DANN).
    pub fn target_data(self) -> Option<&'static str> {
        match self {
            Strategy::Joint => Some("left-hand train split, labelled, mixed into every batch"),
            Strategy::Coral => Some("left-hand train frames, unlabelled: CORAL on the features"),
            Strategy::Dann => {
                Some("left-hand train frames, unlabelled: domain classifier, gradient reversal")
            }
            _ => None,
        }
    }
}

impl fmt::Display for Strategy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// An unknown strategy name.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error(
    "unknown strategy {0:?}: expected one of source, source-flipped, finetuned, \
     finetuned-flipped, joint, coral, dann, adabn, l2-sp"
)]
pub struct UnknownStrategy(pub String);

impl FromStr for Strategy {
    type Err = UnknownStrategy;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Strategy::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| UnknownStrategy(s.into()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_match_serde() {
        for s in Strategy::ALL {
            assert_eq!(s.as_str().parse::<Strategy>().unwrap(), s);
            assert_eq!(serde_json::to_string(&s).unwrap(), format!("\"{s}\""));
        }
        let e = "fine-tuned".parse::<Strategy>().unwrap_err().to_string();
        assert!(
            e.contains("l2-sp") && e.contains("finetuned-flipped"),
            "{e}"
        );
        assert_eq!(
            Strategy::ALL.len(),
            Strategy::PAPER.len() + Strategy::BEYOND_PAPER.len()
        );
        assert!(
            Strategy::AdaBn
                .check_arch(steerlab_spec::Arch::PilotNet)
                .is_err()
        );
        assert!(!Strategy::Coral.uses_target_labels() && Strategy::Joint.uses_target_labels());
    }

    #[test]
    fn every_run_starts_from_an_earlier_pretraining() {
        for (k, s) in Strategy::ALL.iter().enumerate() {
            if let Some(from) = s.starts_from() {
                let at = Strategy::ALL.iter().position(|x| *x == from).unwrap();
                assert!(at < k && !from.finetunes(), "{s} from {from}");
            }
        }
        assert!(Strategy::FinetunedFlipped.mirrors_source());
        assert!(!Strategy::Finetuned.mirrors_source());
        assert_eq!(Strategy::Source.finetuning_data(), None);
    }
}
