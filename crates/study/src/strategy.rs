//! The training strategies of the study, as one type: each knows its training recipe (which
//! data it trains on, whether mirrored, which run it starts from) and its description in
//! Fig. 1. Adding a strategy is one variant, its name and its [`Strategy::recipe`].

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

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
}

impl Strategy {
    /// Every strategy, in the paper's order (a run's `init` comes before it).
    pub const ALL: [Strategy; 4] = [
        Strategy::Source,
        Strategy::SourceFlipped,
        Strategy::Finetuned,
        Strategy::FinetunedFlipped,
    ];

    /// The name in files and tables.
    pub fn as_str(self) -> &'static str {
        match self {
            Strategy::Source => "source",
            Strategy::SourceFlipped => "source-flipped",
            Strategy::Finetuned => "finetuned",
            Strategy::FinetunedFlipped => "finetuned-flipped",
        }
    }

    /// How the strategy's run is trained: the one place that defines it.
    pub fn recipe(self) -> Recipe {
        let pretrain = |mirror| Recipe {
            stage: Stage::Pretrain,
            data: Side::Source,
            mirror,
            init: None,
        };
        let finetune = |from| Recipe {
            stage: Stage::Finetune,
            data: Side::Target,
            mirror: false,
            init: Some(from),
        };
        match self {
            Strategy::Source => pretrain(false),
            Strategy::SourceFlipped => pretrain(true),
            Strategy::Finetuned => finetune(Strategy::Source),
            Strategy::FinetunedFlipped => finetune(Strategy::SourceFlipped),
        }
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
        self.finetunes().then_some("left-hand (target) train split")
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
    "unknown strategy {0:?}: expected one of source, source-flipped, finetuned, finetuned-flipped"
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
        assert!("fine-tuned".parse::<Strategy>().is_err());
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
