//! NVIDIA's PilotNet: five convolutions and four fully connected layers regressing the steering
//! command from one 66×200 YUV frame.
//!
//! Layer by layer as in Figure 4 of the paper (valid convolutions, no padding):
//!
//! ```text
//! input                 [N,  3, 66, 200]   YUV scaled to [-1, 1] by crate::model::normalize_batch
//! conv1 24@5×5 stride 2 [N, 24, 31,  98]
//! conv2 36@5×5 stride 2 [N, 36, 14,  47]
//! conv3 48@5×5 stride 2 [N, 48,  5,  22]
//! conv4 64@3×3 stride 1 [N, 64,  3,  20]
//! conv5 64@3×3 stride 1 [N, 64,  1,  18]
//! flatten               [N, 1152]
//! fc1 1152 → 100, fc2 100 → 50, fc3 50 → 10, fc4 10 → 1
//! ```
//!
//! The activation (ELU by default, ReLU as an option) follows every convolution and the first
//! three fully connected layers; the output is linear. 252,219 parameters. Optional dropout
//! (training only) is applied to the input of every fully connected layer.
//!
//! Variable names and layouts are PyTorch's (`conv1.weight` `[24, 3, 5, 5]`, `fc1.weight`
//! `[100, 1152]`, …), so a PyTorch module with attributes `conv1..conv5`, `fc1..fc4`
//! (`nn.Conv2d`, `nn.Linear`) loads the exported weights with `strict=True`.
//!
//! ## Reference
//!
//! M. Bojarski et al., "End to End Learning for Self-Driving Cars", 2016,
//! [arXiv:1604.07316](https://arxiv.org/abs/1604.07316).

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use tch::nn::{self, ModuleT};
use tch::{Kind, Tensor};

use crate::error::NnError;
use crate::model::{PYTORCH_KAIMING_UNIFORM, conv_in, linear_in, pytorch_bias_init};

/// Number of parameters of PilotNet (weights and biases).
pub const PILOTNET_PARAMETERS: i64 = 252_219;

/// Kernel size and stride of `conv1`..`conv5` (square kernels, valid convolutions), in order.
pub const PILOTNET_CONVS: [(i64, i64); 5] = [(5, 2), (5, 2), (5, 2), (3, 1), (3, 1)];

/// The non-linearity after the hidden layers.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Activation {
    /// Exponential linear unit, α = 1 (the default).
    #[default]
    Elu,
    /// Rectified linear unit.
    Relu,
}

impl Activation {
    /// The names of `--activation`, each with its help (none).
    pub const CHOICES: &'static [(&'static str, &'static str)] = &[("elu", ""), ("relu", "")];

    /// The name used on the command line and in configs (`elu`, `relu`).
    pub fn as_str(self) -> &'static str {
        match self {
            Activation::Elu => "elu",
            Activation::Relu => "relu",
        }
    }

    /// Applies the activation element-wise.
    ///
    /// # Shapes
    /// - `xs`: any shape; the output has the same shape.
    pub fn apply(self, xs: &Tensor) -> Tensor {
        match self {
            Activation::Elu => xs.elu(),
            Activation::Relu => xs.relu(),
        }
    }
}

impl fmt::Display for Activation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Activation {
    type Err = NnError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "elu" => Ok(Activation::Elu),
            "relu" => Ok(Activation::Relu),
            _ => Err(NnError::UnknownActivation { name: s.into() }),
        }
    }
}

/// Hyper-parameters of [`PilotNet`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PilotNetConfig {
    /// Activation after every convolution and the first three fully connected layers.
    pub activation: Activation,
    /// Dropout probability in [0, 1) before each fully connected layer, in training only
    /// (0 = none, the paper's network).
    pub dropout: f64,
}

impl Default for PilotNetConfig {
    fn default() -> Self {
        Self {
            activation: Activation::Elu,
            dropout: 0.0,
        }
    }
}

impl PilotNetConfig {
    /// Sets the activation.
    pub fn with_activation(mut self, activation: Activation) -> Self {
        self.activation = activation;
        self
    }

    /// Sets the dropout probability.
    pub fn with_dropout(mut self, dropout: f64) -> Self {
        self.dropout = dropout;
        self
    }

    /// Creates the variables of a PilotNet under `vs` (use the var store's root to get the
    /// PyTorch names `conv1.weight`, …) with PyTorch's default initialisation of `nn.Conv2d` and
    /// `nn.Linear` (weights and biases uniform in ±1/√fan_in).
    pub fn init(&self, vs: &nn::Path) -> PilotNet {
        let conv = |name: &str, c_in, c_out, k, stride| {
            nn::conv2d(
                vs / name,
                c_in,
                c_out,
                k,
                nn::ConvConfig {
                    stride,
                    ws_init: PYTORCH_KAIMING_UNIFORM,
                    bs_init: pytorch_bias_init(c_in * k * k),
                    ..Default::default()
                },
            )
        };
        let linear = |name: &str, d_in, d_out| {
            let cfg = nn::LinearConfig {
                ws_init: PYTORCH_KAIMING_UNIFORM,
                bs_init: Some(pytorch_bias_init(d_in)),
                bias: true,
            };
            nn::linear(vs / name, d_in, d_out, cfg)
        };
        PilotNet {
            conv1: conv("conv1", 3, 24, PILOTNET_CONVS[0].0, PILOTNET_CONVS[0].1),
            conv2: conv("conv2", 24, 36, PILOTNET_CONVS[1].0, PILOTNET_CONVS[1].1),
            conv3: conv("conv3", 36, 48, PILOTNET_CONVS[2].0, PILOTNET_CONVS[2].1),
            conv4: conv("conv4", 48, 64, PILOTNET_CONVS[3].0, PILOTNET_CONVS[3].1),
            conv5: conv("conv5", 64, 64, PILOTNET_CONVS[4].0, PILOTNET_CONVS[4].1),
            fc1: linear("fc1", 1152, 100),
            fc2: linear("fc2", 100, 50),
            fc3: linear("fc3", 50, 10),
            fc4: linear("fc4", 10, 1),
            config: *self,
        }
    }
}

/// NVIDIA's PilotNet; see the module docs.
#[derive(Debug)]
pub struct PilotNet {
    conv1: nn::Conv2D,
    conv2: nn::Conv2D,
    conv3: nn::Conv2D,
    conv4: nn::Conv2D,
    conv5: nn::Conv2D,
    fc1: nn::Linear,
    fc2: nn::Linear,
    fc3: nn::Linear,
    fc4: nn::Linear,
    config: PilotNetConfig,
}

impl PilotNet {
    /// The configuration the network was built from.
    pub fn config(&self) -> &PilotNetConfig {
        &self.config
    }

    /// The post-activation outputs of `conv1`..`conv5`, shallowest first (what VisualBackProp
    /// averages). Convolutions have no dropout, so this is the same in training and evaluation.
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float, scaled to [-1, 1]
    /// - output: `[N, 24, 31, 98]`, `[N, 36, 14, 47]`, `[N, 48, 5, 22]`, `[N, 64, 3, 20]`,
    ///   `[N, 64, 1, 18]`
    pub fn feature_maps(&self, xs: &Tensor) -> [Tensor; 5] {
        self.feature_maps_in(xs, None)
    }

    /// [`PilotNet::feature_maps`] with the convolutions computed in `kind` (`None`: fp32).
    fn feature_maps_in(&self, xs: &Tensor, kind: Option<Kind>) -> [Tensor; 5] {
        let act = |t: &Tensor, i: usize, conv: &nn::Conv2D| {
            let stride = PILOTNET_CONVS[i].1;
            self.config
                .activation
                .apply(&conv_in(conv, t, stride, 0, kind))
        };
        let c1 = act(xs, 0, &self.conv1); // [N, 24, 31, 98]
        let c2 = act(&c1, 1, &self.conv2); // [N, 36, 14, 47]
        let c3 = act(&c2, 2, &self.conv3); // [N, 48, 5, 22]
        let c4 = act(&c3, 3, &self.conv4); // [N, 64, 3, 20]
        let c5 = act(&c4, 4, &self.conv5); // [N, 64, 1, 18]
        [c1, c2, c3, c4, c5]
    }

    /// The network output with the layers computed in `kind` (`None`: fp32); see
    /// [`crate::model::Precision`].
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float, scaled to [-1, 1]
    /// - output: `[batch_size, 1]`, in `kind` (or fp32)
    pub fn forward_in(&self, xs: &Tensor, train: bool, kind: Option<Kind>) -> Tensor {
        self.forward_features_in(xs, train, kind).1
    }

    /// [`PilotNet::forward_in`] that also returns the flattened convolutional features the
    /// fully connected head reads (what CORAL and DANN align).
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float, scaled to [-1, 1]
    /// - output: features `[batch_size, 1152]` and the network output `[batch_size, 1]`, in
    ///   `kind` (or fp32)
    pub fn forward_features_in(
        &self,
        xs: &Tensor,
        train: bool,
        kind: Option<Kind>,
    ) -> (Tensor, Tensor) {
        let [_, _, _, _, x] = self.feature_maps_in(xs, kind); // x: conv5, [N, 64, 1, 18]
        let features = x.flatten(1, -1); // [N, 1152]
        let out = self.head_in(&features, train, kind);
        (features, out)
    }

    /// The fully connected head on the flattened convolutional features.
    ///
    /// # Shapes
    /// - `features`: `[batch_size, 1152]`
    /// - output: `[batch_size, 1]`, in `kind` (or fp32)
    pub(crate) fn head_in(&self, features: &Tensor, train: bool, kind: Option<Kind>) -> Tensor {
        let act = |t: Tensor| self.config.activation.apply(&t);
        let drop = |t: &Tensor| {
            if self.config.dropout > 0.0 {
                t.dropout(self.config.dropout, train)
            } else {
                t.shallow_clone()
            }
        };
        let fc = |t: &Tensor, l: &nn::Linear| linear_in(l, &drop(t), kind);
        let x = act(fc(features, &self.fc1)); // [N, 100]
        let x = act(fc(&x, &self.fc2)); // [N, 50]
        let x = act(fc(&x, &self.fc3)); // [N, 10]
        fc(&x, &self.fc4) // [N, 1]
    }
}

impl ModuleT for PilotNet {
    /// The network output (the scaled steering target, see
    /// [`crate::model::ModelConfig::target_scale_deg`]).
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float, scaled to [-1, 1]
    /// - output: `[batch_size, 1]`
    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        self.forward_in(xs, train, None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    fn net(config: PilotNetConfig) -> (nn::VarStore, PilotNet) {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = config.init(&vs.root());
        (vs, net)
    }

    #[test]
    fn pilotnet_has_252219_parameters() {
        let (vs, _) = net(PilotNetConfig::default());
        let n: i64 = vs
            .trainable_variables()
            .iter()
            .map(Tensor::numel)
            .map(|n| n as i64)
            .sum();
        assert_eq!(n, PILOTNET_PARAMETERS);
    }

    #[test]
    fn pilotnet_uses_pytorch_names_and_layouts() {
        let (vs, _) = net(PilotNetConfig::default());
        let vars = vs.variables();
        let expect: [(&str, &[i64]); 18] = [
            ("conv1.weight", &[24, 3, 5, 5]),
            ("conv1.bias", &[24]),
            ("conv2.weight", &[36, 24, 5, 5]),
            ("conv2.bias", &[36]),
            ("conv3.weight", &[48, 36, 5, 5]),
            ("conv3.bias", &[48]),
            ("conv4.weight", &[64, 48, 3, 3]),
            ("conv4.bias", &[64]),
            ("conv5.weight", &[64, 64, 3, 3]),
            ("conv5.bias", &[64]),
            ("fc1.weight", &[100, 1152]),
            ("fc1.bias", &[100]),
            ("fc2.weight", &[50, 100]),
            ("fc2.bias", &[50]),
            ("fc3.weight", &[10, 50]),
            ("fc3.bias", &[10]),
            ("fc4.weight", &[1, 10]),
            ("fc4.bias", &[1]),
        ];
        assert_eq!(vars.len(), expect.len());
        for (name, shape) in expect {
            assert_eq!(vars[name].size(), shape, "{name}");
        }
    }

    #[test]
    fn pilotnet_output_is_one_value_per_frame() {
        for activation in [Activation::Elu, Activation::Relu] {
            let (_vs, net) = net(PilotNetConfig::default().with_activation(activation));
            let xs = Tensor::rand([3, 3, 66, 200], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
            assert_eq!(net.forward_t(&xs, false).size(), [3, 1]);
            assert_eq!(net.forward_t(&xs, true).size(), [3, 1]);
        }
    }

    #[test]
    fn pilotnet_dropout_acts_in_training_only() {
        let (_vs, net) = net(PilotNetConfig::default().with_dropout(0.5));
        let xs = Tensor::rand([4, 3, 66, 200], (Kind::Float, Device::Cpu));
        let eval1 = net.forward_t(&xs, false);
        let eval2 = net.forward_t(&xs, false);
        assert!(eval1.equal(&eval2));
        let train = net.forward_t(&xs, true);
        assert!(!train.equal(&eval1));
    }

    #[test]
    fn pilotnet_initialisation_is_pytorchs() {
        let (vs, _) = net(PilotNetConfig::default());
        let vars = vs.variables();
        for (name, fan_in) in [
            ("conv1", 3 * 25),
            ("conv4", 48 * 9),
            ("fc1", 1152),
            ("fc4", 10),
        ] {
            let bound = 1.0 / (fan_in as f64).sqrt();
            for t in ["weight", "bias"] {
                let v = &vars[&format!("{name}.{t}")];
                let max = v.abs().max().double_value(&[]);
                assert!(max <= bound, "{name}.{t}: {max} vs {bound}");
                // The largest of n uniform draws on (−b, b) is below b/2 with probability
                // 2^−n: checked only where that cannot happen by chance (fc4.bias has one
                // value, and tests running in parallel share libtorch's generator).
                if v.numel() >= 10 {
                    assert!(max > 0.5 * bound, "{name}.{t}: {max} vs {bound}");
                }
            }
        }
    }

    #[test]
    fn activation_parses_and_prints() {
        assert_eq!("elu".parse::<Activation>().unwrap(), Activation::Elu);
        assert_eq!("ReLU".parse::<Activation>().unwrap(), Activation::Relu);
        assert_eq!(Activation::Relu.to_string(), "relu");
        let e = "tanh".parse::<Activation>().unwrap_err().to_string();
        assert!(e.contains("tanh") && e.contains("relu"), "{e}");
        assert_eq!(serde_json::to_string(&Activation::Elu).unwrap(), "\"elu\"");
    }
}
