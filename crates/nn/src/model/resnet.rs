//! ResNet-18 (BasicBlocks [2, 2, 2, 2] with batch norm) with a one-output regression head, on
//! the 3×66×200 PilotNet input.
//!
//! The layout and variable names are torchvision's (`torchvision.models.resnet.resnet18`;
//! the variables are created in the order of [`tch::vision::resnet::resnet18`], which this
//! module replaced): 7×7/2 stem `conv1` +
//! `bn1`, 3×3/2 max-pool, `layer1..layer4` of two `BasicBlock`s each (`layerL.B.conv1`,
//! `.bn1`, `.conv2`, `.bn2`, and `.downsample.0` / `.downsample.1` where the stride or width
//! changes), global average pool and `fc` (512 → outputs). On a 66×200 input the feature maps
//! are 33×100 after the stem, 17×50 after the pool, then 17×50, 9×25, 5×13 and 3×7.
//!
//! Initialisation is torchvision's (tch's differs and is overwritten): convolutions
//! Kaiming-normal with fan-out and the ReLU gain, batch-norm scales 1 and shifts 0, `fc` as
//! PyTorch's `nn.Linear` (uniform in ±1/√512).
//!
//! The forward pass is torchvision's, ReLUs and the residual addition in place, and can run
//! its convolutions and the head in bfloat16 (see [`crate::model::Precision`]).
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

use crate::model::{PYTORCH_KAIMING_UNIFORM, conv_in, linear_in, pytorch_bias_init};
use tch::Kind;
use tch::nn::{self, BatchNormConfig, ModuleT};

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
        let net = Net::new(vs, self.outputs);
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

/// A convolution without bias, as torchvision's (`conv_in` must be given the same stride and
/// padding).
fn conv(p: nn::Path, c_in: i64, c_out: i64, k: i64, stride: i64, padding: i64) -> nn::Conv2D {
    nn::conv2d(
        p,
        c_in,
        c_out,
        k,
        nn::ConvConfig {
            stride,
            padding,
            bias: false,
            ..Default::default()
        },
    )
}

/// torchvision's `BasicBlock`: two 3×3 convolutions with batch norm, and a 1×1 projection
/// (`downsample`) where the stride or width changes.
struct Block {
    conv1: nn::Conv2D,
    bn1: nn::BatchNorm,
    conv2: nn::Conv2D,
    bn2: nn::BatchNorm,
    downsample: Option<(nn::Conv2D, nn::BatchNorm)>,
    stride: i64,
}

impl Block {
    fn new(p: nn::Path, c_in: i64, c_out: i64, stride: i64) -> Self {
        let bn = |name: &str| nn::batch_norm2d(&p / name, c_out, Default::default());
        let conv1 = conv(&p / "conv1", c_in, c_out, 3, stride, 1);
        let bn1 = bn("bn1");
        let conv2 = conv(&p / "conv2", c_out, c_out, 3, 1, 1);
        let bn2 = bn("bn2");
        let downsample = (stride != 1 || c_in != c_out).then(|| {
            let d = &p / "downsample";
            let c = conv(&d / "0", c_in, c_out, 1, stride, 0);
            (c, nn::batch_norm2d(&d / "1", c_out, Default::default()))
        });
        Self {
            conv1,
            bn1,
            conv2,
            bn2,
            downsample,
            stride,
        }
    }

    fn forward(&self, xs: &Tensor, bn: BnMode, kind: Option<Kind>) -> Tensor {
        let ys = bn
            .apply(&self.bn1, &conv_in(&self.conv1, xs, self.stride, 1, kind))
            .relu_();
        let mut ys = bn.apply(&self.bn2, &conv_in(&self.conv2, &ys, 1, 1, kind));
        let identity = match &self.downsample {
            Some((c, b)) => bn.apply(b, &conv_in(c, xs, self.stride, 0, kind)),
            None => xs.shallow_clone(),
        };
        let _ = ys.g_add_(&identity);
        ys.relu_()
    }
}

/// How batch norm runs in a forward pass: batch statistics (`train`, updating the running ones
/// with `momentum`) or the running statistics.
#[derive(Debug, Clone, Copy)]
struct BnMode {
    train: bool,
    momentum: f64,
}

impl BnMode {
    /// tch's (and PyTorch's) default: momentum 0.1.
    fn of(train: bool) -> Self {
        Self {
            train,
            momentum: BatchNormConfig::default().momentum,
        }
    }

    /// `bn` applied to `xs`: the call tch's `BatchNorm::forward_t` makes (the layers are
    /// built with the default configuration), with this mode's momentum.
    fn apply(self, bn: &nn::BatchNorm, xs: &Tensor) -> Tensor {
        let c = BatchNormConfig::default();
        Tensor::batch_norm(
            xs,
            bn.ws.as_ref(),
            bn.bs.as_ref(),
            Some(&bn.running_mean),
            Some(&bn.running_var),
            self.train,
            self.momentum,
            c.eps,
            c.cudnn_enabled,
        )
    }
}

/// The layers of ResNet-18, created in tch's (and torchvision's) order.
struct Net {
    conv1: nn::Conv2D,
    bn1: nn::BatchNorm,
    blocks: Vec<Block>,
    fc: nn::Linear,
}

impl Net {
    fn new(p: &nn::Path, outputs: i64) -> Self {
        let conv1 = conv(p / "conv1", 3, 64, 7, 2, 3);
        let bn1 = nn::batch_norm2d(p / "bn1", 64, Default::default());
        let mut blocks = Vec::with_capacity(8);
        for (layer, c_in, c_out, stride) in [
            (1, 64, 64, 1),
            (2, 64, 128, 2),
            (3, 128, 256, 2),
            (4, 256, 512, 2),
        ] {
            let l = p / format!("layer{layer}");
            blocks.push(Block::new(&l / "0", c_in, c_out, stride));
            blocks.push(Block::new(&l / "1", c_out, c_out, 1));
        }
        let fc = nn::linear(p / "fc", 512, outputs, Default::default());
        Self {
            conv1,
            bn1,
            blocks,
            fc,
        }
    }
}

/// ResNet-18; see the module docs.
pub struct ResNet18 {
    net: Net,
    config: ResNet18Config,
}

impl ResNet18 {
    /// The configuration the network was built from.
    pub fn config(&self) -> &ResNet18Config {
        &self.config
    }

    /// The network output with the convolutions and the head computed in `kind` (`None`:
    /// the variables' own, fp32); batch norm takes the reduced-precision activations with its
    /// fp32 parameters and statistics, as under PyTorch's CPU autocast.
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float, scaled to [-1, 1]
    /// - output: `[batch_size, outputs]`, in `kind` (or fp32)
    pub fn forward_in(&self, xs: &Tensor, train: bool, kind: Option<Kind>) -> Tensor {
        self.forward_features_in(xs, train, kind).1
    }

    /// [`ResNet18::forward_in`] that also returns the pooled features the head reads (what
    /// CORAL and DANN align).
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float, scaled to [-1, 1]
    /// - output: features `[batch_size, 512]` and the network output `[batch_size, outputs]`
    pub fn forward_features_in(
        &self,
        xs: &Tensor,
        train: bool,
        kind: Option<Kind>,
    ) -> (Tensor, Tensor) {
        self.forward_bn(xs, BnMode::of(train), kind)
    }

    /// One forward pass in training mode that *replaces* every batch-norm layer's running
    /// statistics by those of this batch (momentum 1: mean, and variance with the unbiased
    /// `n − 1` denominator, as PyTorch keeps them): what AdaBN
    /// ([`crate::adapt::adapt_batch_norm`]) runs on target frames. No gradients are kept.
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float, scaled to [-1, 1]; batch_size ≥ 2
    pub fn recalibrate_batch_norm(&self, xs: &Tensor) {
        tch::no_grad(|| {
            let _ = self.forward_bn(
                xs,
                BnMode {
                    train: true,
                    momentum: 1.0,
                },
                None,
            );
        });
    }

    /// The pooled features (eval mode: running statistics) with the convolutions in `kind`.
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float, scaled to [-1, 1]
    /// - output: `[batch_size, 512]`
    pub(crate) fn features_in(&self, xs: &Tensor, kind: Option<Kind>) -> Tensor {
        self.features_bn(xs, BnMode::of(false), kind)
    }

    /// The regression head on pooled `features`, computed in `kind`.
    ///
    /// # Shapes
    /// - `features`: `[batch_size, 512]`
    /// - output: `[batch_size, outputs]`
    pub(crate) fn head_in(&self, features: &Tensor, kind: Option<Kind>) -> Tensor {
        linear_in(&self.net.fc, features, kind)
    }

    fn forward_bn(&self, xs: &Tensor, bn: BnMode, kind: Option<Kind>) -> (Tensor, Tensor) {
        let features = self.features_bn(xs, bn, kind);
        let out = self.head_in(&features, kind);
        (features, out)
    }

    fn features_bn(&self, xs: &Tensor, bn: BnMode, kind: Option<Kind>) -> Tensor {
        let n = &self.net;
        let mut x = bn
            .apply(&n.bn1, &conv_in(&n.conv1, xs, 2, 3, kind))
            .relu_()
            .max_pool2d([3, 3], [2, 2], [1, 1], [1, 1], false);
        for b in &n.blocks {
            x = b.forward(&x, bn, kind);
        }
        // The global average pool. Its CUDA backward (`adaptive_avg_pool2d`) has no
        // deterministic kernel, so under libtorch's deterministic mode on a GPU it is the same
        // mean computed as a reduction (whose backward is a broadcast); elsewhere the layer
        // torchvision uses, for bit-identical CPU results.
        if xs.device().is_cuda() && crate::backend::deterministic() {
            x.mean_dim([2i64, 3].as_slice(), false, None)
        } else {
            x.adaptive_avg_pool2d([1, 1]).flatten(1, -1)
        }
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
        self.forward_in(xs, train, None)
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
    fn resnet18_computes_what_tchs_resnet18_computes() {
        // The module this one replaced, on the same weights, in both modes.
        let (vs, net) = net();
        let theirs_vs = nn::VarStore::new(Device::Cpu);
        let theirs = tch::vision::resnet::resnet18(&theirs_vs.root(), 1);
        let ours = vs.variables();
        let mut copied = 0;
        tch::no_grad(|| {
            for (name, mut v) in theirs_vs.variables() {
                v.copy_(&ours[&name]);
                copied += 1;
            }
        });
        assert_eq!(copied, ours.len(), "same variables, same names");
        let xs = Tensor::rand([3, 3, 66, 200], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
        for train in [false, true] {
            let a = tch::no_grad(|| net.forward_t(&xs, train));
            let b = tch::no_grad(|| theirs.forward_t(&xs, train));
            let d = (&a - &b).abs().max().double_value(&[]);
            assert!(d < 1e-4, "train={train}: outputs differ by {d}");
        }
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
