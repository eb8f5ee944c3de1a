//! The domain-adaptation methods of a run with a target dataset ([`AdaptMethod`]) and the
//! references' defaults for their settings, one set for the trainer, the command line and
//! the study's `[adapt]` table.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::SpecError;

/// CORAL's weight λ, or DANN's largest gradient-reversal coefficient: 1 (Sun & Saenko's
/// Deep CORAL and Ganin et al.'s DANN; TLlib's trade-off), CORAL and task losses of a
/// similar size.
pub const DEFAULT_LAMBDA: f64 = 1.0;

/// Hidden width of DANN's domain classifier (two hidden layers, TLlib's design): 256 suits
/// PilotNet's 1,152 and ResNet-18's 512 flattened features (TLlib uses 1024 for ResNet-50's
/// 2048).
pub const DEFAULT_DANN_HIDDEN: i64 = 256;

/// Joint training: the share of every batch drawn from the labelled target train split,
/// 0.5 (TLlib's equal batches per domain).
pub const DEFAULT_TARGET_SHARE: f64 = 0.5;

/// Which domain-adaptation method a run with a target dataset trains with. The names
/// (`joint`, `coral`, `dann`) are those of configuration files and `--adapt`.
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
    /// Every method, in the order of `--adapt`'s help.
    pub const ALL: [AdaptMethod; 3] = [AdaptMethod::Joint, AdaptMethod::Coral, AdaptMethod::Dann];

    /// The names of `--adapt`, each with its help (AdaBN needs no training: it is the study's
    /// `adabn` strategy).
    pub const CHOICES: &'static [(&'static str, &'static str)] = &[
        (
            "joint",
            "Joint training on the labelled source and target train splits (mixed batches)",
        ),
        (
            "coral",
            "Deep CORAL: source MSE + λ·CORAL of the conv features; target labels never read",
        ),
        (
            "dann",
            "DANN: a domain classifier behind gradient reversal; target labels never read",
        ),
    ];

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

impl fmt::Display for AdaptMethod {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for AdaptMethod {
    type Err = SpecError;

    /// Parses the name, exactly as written in configuration files.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        AdaptMethod::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| SpecError::UnknownOption {
                what: "adaptation method".into(),
                name: s.into(),
                expected: AdaptMethod::ALL.map(AdaptMethod::as_str).join(", "),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_match_serde() {
        for m in AdaptMethod::ALL {
            assert_eq!(m.as_str().parse::<AdaptMethod>().unwrap(), m);
            assert_eq!(serde_json::to_string(&m).unwrap(), format!("\"{m}\""));
        }
        assert_eq!(
            "mmd".parse::<AdaptMethod>().unwrap_err().to_string(),
            "unknown adaptation method \"mmd\": expected one of joint, coral, dann"
        );
        assert!(AdaptMethod::Joint.uses_target_labels());
        assert!(
            !AdaptMethod::Coral.uses_target_labels() && !AdaptMethod::Dann.uses_target_labels()
        );
    }
}
