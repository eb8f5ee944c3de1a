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

    /// The names of `--arch`, each with its help.
    pub const CHOICES: &'static [(&'static str, &'static str)] = &[
        ("pilotnet", "NVIDIA's PilotNet (252,219 parameters)"),
        (
            "resnet18",
            "ResNet-18 with a 1-output head (11,177,025 parameters)",
        ),
    ];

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

/// What a study or a training run asks for: a [`Precision`], or `auto`, which
/// [`PrecisionChoice::resolve`]s to [`Precision::Bf16Mixed`] on CPUs with native bfloat16
/// arithmetic (AMX-BF16 or AVX-512 BF16, where oneDNN's bf16 kernels run ~2× faster than
/// fp32: measured 2.0× for a ResNet-18 and 1.9× for a PilotNet epoch on an AMX Xeon) and to
/// [`Precision::Fp32`] elsewhere (where bf16 would be emulated, and slower).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum PrecisionChoice {
    /// bf16-mixed where the CPU has native bfloat16 arithmetic, else fp32.
    #[default]
    #[serde(rename = "auto")]
    Auto,
    /// Always fp32.
    #[serde(rename = "fp32")]
    Fp32,
    /// Always bf16-mixed.
    #[serde(rename = "bf16-mixed")]
    Bf16Mixed,
}

impl PrecisionChoice {
    /// The names of `--precision`, each with its help.
    pub const CHOICES: &'static [(&'static str, &'static str)] = &[
        (
            "auto",
            "bf16-mixed on CPUs with native bfloat16 (AMX-BF16, AVX-512 BF16), else fp32",
        ),
        ("fp32", "fp32 throughout"),
        (
            "bf16-mixed",
            "bfloat16 convolutions and linear layers (AMX / AVX-512 BF16 CPUs, recent GPUs), fp32 \
             master weights, loss and optimiser",
        ),
    ];

    /// The arithmetic this choice means on this machine.
    pub fn resolve(self) -> Precision {
        match self {
            PrecisionChoice::Fp32 => Precision::Fp32,
            PrecisionChoice::Bf16Mixed => Precision::Bf16Mixed,
            PrecisionChoice::Auto if cpu_has_native_bf16() => Precision::Bf16Mixed,
            PrecisionChoice::Auto => Precision::Fp32,
        }
    }

    /// The name used on the command line and in configs (`auto`, `fp32`, `bf16-mixed`).
    pub fn as_str(self) -> &'static str {
        match self {
            PrecisionChoice::Auto => "auto",
            PrecisionChoice::Fp32 => "fp32",
            PrecisionChoice::Bf16Mixed => "bf16-mixed",
        }
    }
}

impl FromStr for PrecisionChoice {
    type Err = SpecError;

    /// `auto`, or a [`Precision`] name.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        if s.eq_ignore_ascii_case("auto") {
            return Ok(PrecisionChoice::Auto);
        }
        s.parse::<Precision>()
            .map(Self::from)
            .map_err(|_| SpecError::InvalidConfig {
                key: "precision".into(),
                value: s.into(),
                reason: "expected auto, fp32 or bf16-mixed".into(),
            })
    }
}

impl From<Precision> for PrecisionChoice {
    fn from(p: Precision) -> Self {
        match p {
            Precision::Fp32 => PrecisionChoice::Fp32,
            Precision::Bf16Mixed => PrecisionChoice::Bf16Mixed,
        }
    }
}

impl fmt::Display for PrecisionChoice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// Whether this machine's CPU has native bfloat16 arithmetic: the `amx_bf16` or
/// `avx512_bf16` flag in `/proc/cpuinfo` (Linux; `false` elsewhere, and where the file
/// cannot be read). Read once per process.
pub fn cpu_has_native_bf16() -> bool {
    static HAS: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *HAS.get_or_init(|| {
        std::fs::read_to_string("/proc/cpuinfo").is_ok_and(|t| cpuinfo_has_native_bf16(&t))
    })
}

/// [`cpu_has_native_bf16`] of the text of a `/proc/cpuinfo`.
fn cpuinfo_has_native_bf16(text: &str) -> bool {
    text.lines()
        .filter(|l| l.starts_with("flags"))
        .take(1)
        .any(|l| {
            l.split_whitespace()
                .any(|f| f == "amx_bf16" || f == "avx512_bf16")
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn auto_precision_reads_the_cpu_flags() {
        let amx = "processor\t: 0\nflags\t\t: fpu sse2 avx512f amx_bf16 amx_tile\n";
        let avx = "flags\t\t: fpu avx512f avx512_bf16\n";
        let old = "flags\t\t: fpu sse2 avx2 avx512f\nbugs\t\t: amx_bf16\n";
        assert!(cpuinfo_has_native_bf16(amx));
        assert!(cpuinfo_has_native_bf16(avx));
        assert!(!cpuinfo_has_native_bf16(old));
        assert!(!cpuinfo_has_native_bf16(""));
        assert_eq!(PrecisionChoice::Fp32.resolve(), Precision::Fp32);
        assert_eq!(PrecisionChoice::Bf16Mixed.resolve(), Precision::Bf16Mixed);
        let auto = PrecisionChoice::Auto.resolve();
        assert_eq!(auto == Precision::Bf16Mixed, cpu_has_native_bf16());
    }

    #[test]
    fn precision_choices_read_and_write_their_names() {
        #[derive(Serialize, Deserialize)]
        struct T {
            p: PrecisionChoice,
        }
        for c in [
            PrecisionChoice::Auto,
            PrecisionChoice::Fp32,
            PrecisionChoice::Bf16Mixed,
        ] {
            let text = serde_json::to_string(&T { p: c }).unwrap();
            assert_eq!(text, format!("{{\"p\":\"{c}\"}}"));
            assert_eq!(serde_json::from_str::<T>(&text).unwrap().p, c);
        }
        assert_eq!(PrecisionChoice::default(), PrecisionChoice::Auto);
        assert_eq!(
            "auto".parse::<PrecisionChoice>().unwrap(),
            PrecisionChoice::Auto
        );
        assert_eq!(
            "bf16-mixed".parse::<PrecisionChoice>().unwrap(),
            PrecisionChoice::Bf16Mixed
        );
        assert!("fp16".parse::<PrecisionChoice>().is_err());
    }
}
