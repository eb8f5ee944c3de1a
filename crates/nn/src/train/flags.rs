//! Training errors in the words of `steerlab train`'s flags: the library names options and
//! fields (`batch_size`, the model's architecture), the user typed flags (`--batch 0`).

use std::path::PathBuf;

use super::Init;
use crate::{Arch, NnError};

impl NnError {
    /// The flag (and value) of `steerlab train` this error of training a run of `arch` came
    /// from, when there is one: `--batch 0`, `--arch pilotnet (the weights are …)`.
    pub fn train_flag(&self, arch: Arch) -> Option<String> {
        match self {
            NnError::ArchMismatch { found, .. } => Some(format!(
                "--arch {arch} (the weights are {found}: pass --arch {found})"
            )),
            NnError::InvalidConfig { key, value, .. } => match key.as_str() {
                "batch_size" => Some("--batch"),
                "epochs" => Some("--epochs"),
                "seed" => Some("--seed"),
                "lr" => Some("--lr"),
                "l2" => Some("--l2"),
                "pilotnet.dropout" => Some("--dropout"),
                // A target without a method: the library refuses it under `adapt`.
                "adapt" => Some("--adapt"),
                "adapt.lambda" => Some("--adapt-lambda"),
                "adapt.hidden" => Some("--dann-hidden"),
                "adapt.target_share" => Some("--target-share"),
                _ => None,
            }
            .map(|flag| format!("{flag} {value}")),
            _ => None,
        }
    }
}

impl Init {
    /// The start of `--init RUN` (another run's best weights) or else `--init-weights FILE`
    /// (PyTorch-named safetensors); `None` for neither.
    pub fn from_flags(run: Option<&PathBuf>, weights: Option<&PathBuf>) -> Option<Init> {
        match (run, weights) {
            (Some(r), _) => Some(Init::Run(r.clone())),
            (_, Some(w)) => Some(Init::Weights(w.clone())),
            _ => None,
        }
    }
}
