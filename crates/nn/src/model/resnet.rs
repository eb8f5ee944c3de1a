//! ResNet-18 (BasicBlocks [2, 2, 2, 2] with batch norm) with a one-output regression head, on
//! the 3×66×200 PilotNet input.
//!
//! Built by [`tch::vision::resnet::resnet18`], whose layout and variable names are
//! torchvision's (derived from `torchvision.models.resnet.resnet18`): 7×7/2 stem `conv1` +
//! `bn1`, 3×3/2 max-pool, `layer1..layer4` of two `BasicBlock`s each (`layerL.B.conv1`,
//! `.bn1`, `.conv2`, `.bn2`, and `.downsample.0` / `.downsample.1` where the stride or width
//! changes), global average pool and `fc` (512 → outputs). On a 66×200 input the feature maps
//! are 33×100 after the stem, 17×50 after the pool, then 17×50, 9×25, 5×13 and 3×7.
//!
//! Initialisation is torchvision's (tch's differs and is overwritten): convolutions
//! Kaiming-normal with fan-out and the ReLU gain, batch-norm scales 1 and shifts 0, `fc` as
//! PyTorch's `nn.Linear` (uniform in ±1/√512).
//!
//! Batch-norm layers use PyTorch's defaults (momentum 0.1, ε = 1e-5); in training mode they
//! normalise with batch statistics and update `running_mean` / `running_var`, in evaluation
//! mode they use the running statistics. tch does not keep torchvision's
//! `num_batches_tracked` counters; [`crate::checkpoint::export_safetensors`] writes them.
//!
//! ## Reference
//!
//! K. He, X. Zhang, S. Ren, J. Sun, "Deep Residual Learning for Image Recognition", CVPR 2016,
//! [arXiv:1512.03385](https://arxiv.org/abs/1512.03385).

use std::fmt;

use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::model::{PYTORCH_KAIMING_UNIFORM, pytorch_bias_init};
use tch::nn::{self, ModuleT};

/// Trainable parameters of ResNet-18 with a one-output head (batch-norm running statistics are
/// buffers, not parameters).
pub const RESNET18_PARAMETERS: i64 = 11_177_025;

/// Hyper-parameters of [`ResNet18`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResNet18Config {
    /// Outputs of the `fc` head (1 for steering).
    pub outputs: i64,
}

impl Default for ResNet18Config {
    fn default() -> Self {
        Self { outputs: 1 }
    }
}

impl ResNet18Config {
    /// Creates the variables of a ResNet-18 under `vs` (use the var store's root to get
    /// torchvision's `state_dict` names), initialised as torchvision does (see the module docs).
    pub fn init(&self, vs: &nn::Path) -> ResNet18 {
        let net = tch::vision::resnet::resnet18(vs, self.outputs);
        let get = |module: &[&str], name: &str| {
            let p = module.iter().fold(vs.clone(), |p, m| p.sub(m));
            p.get(name).expect("resnet18 created this variable")
        };
        let conv_init = nn::Init::Kaiming {
            dist: nn::init::NormalOrUniform::Normal,
            fan: nn::init::FanInOut::FanOut,
            non_linearity: nn::init::NonLinearity::ReLU,
        };
        tch::no_grad(|| {
            // torchvision: kaiming_normal_(w, mode="fan_out", nonlinearity="relu") for convs,
            // constant 1 / 0 for batch-norm scales / shifts.
            let init_conv = |m: &[&str]| conv_init.set(&mut get(m, "weight"));
            let init_bn = |m: &[&str]| {
                let _ = get(m, "weight").fill_(1.0);
                let _ = get(m, "bias").fill_(0.0);
            };
            init_conv(&["conv1"]);
            init_bn(&["bn1"]);
            for layer in 1..=4 {
                let l = format!("layer{layer}");
                for block in ["0", "1"] {
                    for (conv, bn) in [("conv1", "bn1"), ("conv2", "bn2")] {
                        init_conv(&[&l, block, conv]);
                        init_bn(&[&l, block, bn]);
                    }
                    if layer > 1 && block == "0" {
                        init_conv(&[&l, block, "downsample", "0"]);
                        init_bn(&[&l, block, "downsample", "1"]);
                    }
                }
            }
            PYTORCH_KAIMING_UNIFORM.set(&mut get(&["fc"], "weight"));
            pytorch_bias_init(512).set(&mut get(&["fc"], "bias"));
        });
        ResNet18 { net, config: *self }
    }
}

/// ResNet-18; see the module docs.
pub struct ResNet18 {
    net: nn::FuncT<'static>,
    config: ResNet18Config,
}

impl ResNet18 {
    /// The configuration the network was built from.
    pub fn config(&self) -> &ResNet18Config {
        &self.config
    }
}

impl fmt::Debug for ResNet18 {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ResNet18")
            .field("config", &self.config)
            .finish_non_exhaustive()
    }
}

impl ModuleT for ResNet18 {
    /// The network output; `train` selects batch statistics (and updates the running ones).
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float, scaled to [-1, 1]
    /// - output: `[batch_size, outputs]`
    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        self.net.forward_t(xs, train)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    fn net() -> (nn::VarStore, ResNet18) {
        tch::manual_seed(0);
        let vs = nn::VarStore::new(Device::Cpu);
        let net = ResNet18Config::default().init(&vs.root());
        (vs, net)
    }

    #[test]
    fn resnet18_has_11177025_trainable_parameters() {
        let (vs, _) = net();
        let n: i64 = vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel() as i64)
            .sum();
        assert_eq!(n, RESNET18_PARAMETERS);
    }

    #[test]
    fn resnet18_uses_torchvision_state_dict_names() {
        let (vs, _) = net();
        let vars = vs.variables();
        let expect: [(&str, &[i64]); 12] = [
            ("conv1.weight", &[64, 3, 7, 7]),
            ("bn1.weight", &[64]),
            ("bn1.bias", &[64]),
            ("bn1.running_mean", &[64]),
            ("bn1.running_var", &[64]),
            ("layer1.0.conv1.weight", &[64, 64, 3, 3]),
            ("layer1.1.bn2.running_var", &[64]),
            ("layer2.0.downsample.0.weight", &[128, 64, 1, 1]),
            ("layer2.0.downsample.1.running_mean", &[128]),
            ("layer4.1.conv2.weight", &[512, 512, 3, 3]),
            ("fc.weight", &[1, 512]),
            ("fc.bias", &[1]),
        ];
        for (name, shape) in expect {
            assert_eq!(
                vars.get(name).map(Tensor::size).as_deref(),
                Some(shape),
                "{name}"
            );
        }
        // torchvision's resnet18 state_dict has 122 entries: 102 here plus 20
        // `num_batches_tracked` counters (one per batch norm) that tch does not keep.
        assert_eq!(vars.len(), 102);
        assert_eq!(
            vars.keys().filter(|k| k.ends_with(".running_mean")).count(),
            20
        );
    }

    #[test]
    fn resnet18_initialisation_is_torchvisions() {
        let (vs, _) = net();
        let vars = vs.variables();
        assert!(vars["bn1.weight"].equal(&vars["bn1.weight"].ones_like()));
        assert!(vars["layer2.0.bn2.bias"].equal(&vars["layer2.0.bn2.bias"].zeros_like()));
        // fan_out of conv1 = 64·7·7: std √(2/3136).
        let std = vars["conv1.weight"].std(true).double_value(&[]);
        let want = (2.0f64 / 3136.0).sqrt();
        assert!((std / want - 1.0).abs() < 0.05, "{std} vs {want}");
        let fc = vars["fc.weight"].abs().max().double_value(&[]);
        assert!(fc <= 1.0 / 512f64.sqrt());
    }

    #[test]
    fn resnet18_output_shape_and_batch_norm_modes() {
        let (vs, net) = net();
        let xs = Tensor::rand([2, 3, 66, 200], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
        let mean = || vs.variables()["bn1.running_mean"].copy();
        let before = mean();
        let eval = tch::no_grad(|| net.forward_t(&xs, false));
        assert_eq!(eval.size(), [2, 1]);
        assert!(
            mean().equal(&before),
            "evaluation must not update running statistics"
        );
        let eval2 = tch::no_grad(|| net.forward_t(&xs, false));
        assert!(eval.equal(&eval2), "evaluation is deterministic");
        let train = tch::no_grad(|| net.forward_t(&xs, true));
        assert_eq!(train.size(), [2, 1]);
        assert!(
            !mean().equal(&before),
            "training updates running statistics"
        );
        assert!(
            !train.allclose(&eval, 1e-6, 1e-6, false),
            "batch vs running statistics"
        );
    }
}
