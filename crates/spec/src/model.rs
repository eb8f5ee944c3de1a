//! The network architectures and the arithmetic of training.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::error::SpecError;

/// The network architecture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum Arch {
    /// NVIDIA's PilotNet (`steerlab_nn::model::PilotNet`).
    #[default]
    #[serde(rename = "pilotnet")]
    PilotNet,
    /// ResNet-18 with a one-output head (`steerlab_nn::model::ResNet18`).
    #[serde(rename = "resnet18")]
    ResNet18,
}

impl Arch {
    /// Every architecture, in table order.
    pub const ALL: [Arch; 2] = [Arch::PilotNet, Arch::ResNet18];

    /// The name used on the command line, in configs and in files (`pilotnet`, `resnet18`).
    pub fn as_str(self) -> &'static str {
        match self {
            Arch::PilotNet => "pilotnet",
            Arch::ResNet18 => "resnet18",
        }
    }

    /// The name in tables and figures (`PilotNet`, `ResNet-18`).
    pub fn display_name(self) -> &'static str {
        match self {
            Arch::PilotNet => "PilotNet",
            Arch::ResNet18 => "ResNet-18",
        }
    }

    /// Names of the regression head's variables (re-initialised on import when their shape
    /// differs, e.g. from an ImageNet classifier).
    pub fn head_names(self) -> [&'static str; 2] {
        match self {
            Arch::PilotNet => ["fc4.weight", "fc4.bias"],
            Arch::ResNet18 => ["fc.weight", "fc.bias"],
        }
    }
}

impl fmt::Display for Arch {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Arch {
    type Err = SpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "pilotnet" => Ok(Arch::PilotNet),
            "resnet18" => Ok(Arch::ResNet18),
            _ => Err(SpecError::UnknownArch { name: s.into() }),
        }
    }
}

/// The arithmetic of the convolutions and fully connected layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum Precision {
    /// Everything in fp32 (the default).
    #[default]
    #[serde(rename = "fp32")]
    Fp32,
    /// Mixed precision: convolutions and linear layers take bfloat16 inputs and bfloat16
    /// copies of the weights (on CPUs with AMX / AVX-512 BF16, oneDNN's fast paths);
    /// activations, pooling and batch norm work on the bfloat16 activations (batch norm with
    /// fp32 parameters and statistics); the output, the loss, the gradients of the fp32
    /// master weights and Adam stay fp32. The casts are those of PyTorch's CPU autocast
    /// (`torch.autocast("cpu", torch.bfloat16)`), done in the forward pass.
    #[serde(rename = "bf16-mixed")]
    Bf16Mixed,
}

impl Precision {
    /// The name used on the command line and in configs (`fp32`, `bf16-mixed`).
    pub fn as_str(self) -> &'static str {
        match self {
            Precision::Fp32 => "fp32",
            Precision::Bf16Mixed => "bf16-mixed",
        }
    }
}

impl fmt::Display for Precision {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Precision {
    type Err = SpecError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "fp32" => Ok(Precision::Fp32),
            "bf16-mixed" => Ok(Precision::Bf16Mixed),
            _ => Err(SpecError::InvalidConfig {
                key: "precision".into(),
                value: s.into(),
                reason: "expected fp32 or bf16-mixed".into(),
            }),
        }
    }
}
