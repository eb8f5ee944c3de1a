//! The steering models, PilotNet and ResNet-18, behind one [`SteeringModel`], and the one place
//! where input frames are normalised ([`normalize_batch`]).
//!
//! Both architectures take the same input: a batch of prepared 66×200 YUV frames (`u8`, planar
//! `[N, 3, 66, 200]`) turned into floats in [-1, 1] by [`normalize_batch`]. Both output one value
//! per frame: the steering angle divided by [`ModelConfig::target_scale_deg`]. Training regresses
//! `steering_deg / target_scale_deg` (this keeps the targets near unit range, which suits
//! PyTorch's default initialisation), and every prediction is reported in degrees through
//! [`SteeringModel::predict_deg`] (output × scale). A mean squared error of the network output
//! times `target_scale_deg²` is the MSE in degrees². The scale is stored in checkpoints and
//! exported weight files.
//!
//! Steering angles are steering-wheel degrees, positive = left (as in `steerlab-data`).
//!
//! ## Reference
//!
//! - M. Bojarski et al., "End to End Learning for Self-Driving Cars", 2016,
//!   [arXiv:1604.07316](https://arxiv.org/abs/1604.07316) (PilotNet and its normalisation layer).
//! - K. He, X. Zhang, S. Ren, J. Sun, "Deep Residual Learning for Image Recognition", CVPR 2016,
//!   [arXiv:1512.03385](https://arxiv.org/abs/1512.03385) (ResNet-18).

pub mod pilotnet;
pub mod resnet;

use serde::{Deserialize, Serialize};
use tch::nn::{self, ModuleT};
use tch::{Device, Kind, Tensor};

use crate::error::{NnError, Result};
pub use pilotnet::{Activation, PilotNet, PilotNetConfig};
pub use resnet::{ResNet18, ResNet18Config};
pub use steerlab_spec::{Arch, Precision, PrecisionChoice};

/// Channels of a model input frame (Y, U, V).
pub const INPUT_CHANNELS: i64 = 3;
/// Height of a model input frame in pixels.
pub const INPUT_HEIGHT: i64 = 66;
/// Width of a model input frame in pixels.
pub const INPUT_WIDTH: i64 = 200;

/// Scales a batch of `u8` frames to floats in [-1, 1]: `x / 127.5 − 1`.
///
/// This is PilotNet's normalisation layer, done here, once, for both architectures: the
/// models take its output. 0 maps to −1, 255 to +1.
///
/// # Shapes
/// - `u8_nchw`: `[batch_size, 3, 66, 200]` (any shape works), kind `Uint8` (other kinds are
///   converted to float first)
/// - output: same shape, kind `Float`, on the input's device
///
/// ```
/// # use tch::{Kind, Tensor};
/// let x = Tensor::from_slice(&[0u8, 255, 51]).view([1, 1, 1, 3]);
/// let y = steerlab_nn::model::normalize_batch(&x);
/// assert_eq!(Vec::<f32>::try_from(y.flatten(0, -1)).unwrap(), [-1.0, 1.0, -0.6]);
/// ```
pub fn normalize_batch(u8_nchw: &Tensor) -> Tensor {
    // In place on the new float tensor: one allocation instead of three (the same two
    // operations, so the same values).
    let mut x = if u8_nchw.kind() == Kind::Float {
        u8_nchw.copy()
    } else {
        u8_nchw.to_kind(Kind::Float)
    };
    let _ = x.g_div_scalar_(127.5);
    let _ = x.g_sub_scalar_(1.0);
    x
}

/// The reduced kind the layers compute in under `precision`, if any.
pub fn compute_kind(precision: Precision) -> Option<Kind> {
    match precision {
        Precision::Fp32 => None,
        Precision::Bf16Mixed => Some(Kind::BFloat16),
    }
}

/// `t` in `kind` (a differentiable cast; shared when it already is).
fn cast(t: &Tensor, kind: Kind) -> Tensor {
    if t.kind() == kind {
        t.shallow_clone()
    } else {
        t.to_kind(kind)
    }
}

/// The convolution `c` (square `stride` and `padding`, as it was built) of `xs`, computed in
/// `kind` when given: input, weight and bias cast to it.
pub(crate) fn conv_in(
    c: &nn::Conv2D,
    xs: &Tensor,
    stride: i64,
    padding: i64,
    kind: Option<Kind>,
) -> Tensor {
    match kind {
        None => xs.apply(c),
        Some(k) => cast(xs, k).conv2d(
            &cast(&c.ws, k),
            c.bs.as_ref().map(|b| cast(b, k)),
            [stride, stride],
            [padding, padding],
            [1, 1],
            1,
        ),
    }
}

/// The linear layer `l` of `xs`, computed in `kind` when given.
pub(crate) fn linear_in(l: &nn::Linear, xs: &Tensor, kind: Option<Kind>) -> Tensor {
    match kind {
        None => xs.apply(l),
        Some(k) => cast(xs, k).linear(&cast(&l.ws, k), l.bs.as_ref().map(|b| cast(b, k))),
    }
}

/// Stores every 4-D variable (the convolution weights) in channels-last (NHWC) memory order,
/// in place: same shapes, same values, other strides. libtorch then runs the convolutions
/// through oneDNN's channels-last kernels and keeps the activations channels-last (the input
/// may stay NCHW; the first convolution converts it).
///
/// Measured on this project's 2-core Xeon (AMX, AVX-512), torch 2.15, b128: a PilotNet
/// training step ran 1.93× faster (466 → 899 img/s in PyTorch itself; ResNet-18 b32 57 → 61
/// img/s). Checkpoints and exports are unaffected: they copy through `contiguous()`, which
/// writes the usual NCHW order. Adam's moments follow the variables' strides (`zeros_like`).
fn to_channels_last(vs: &nn::VarStore) {
    tch::no_grad(|| {
        for (_, mut var) in vs.variables() {
            if var.dim() == 4 {
                var.set_data(&channels_last(&var));
            }
        }
    });
}

/// `xs` in channels-last (NHWC) memory order: the same `[N, C, H, W]` tensor, values and
/// shape, with strides `[H·W·C, 1, W·C, C]`; a shallow clone when it already is, else one
/// copy. Elementwise operations keep this order, so a `u8` batch converted before
/// normalising yields a channels-last float batch for a quarter of the copy.
///
/// The models convert their input with it ([`SteeringModel::forward_t`]): with an NCHW input,
/// libtorch's first convolution falls back to slower kernels (PyTorch b128 PilotNet training
/// step with channels-last weights: 742 img/s with NCHW inputs, 968 with channels-last ones).
///
/// # Shapes
/// - `xs`: `[N, C, H, W]`; other ranks are returned as they are
pub fn channels_last(xs: &Tensor) -> Tensor {
    if xs.dim() != 4 || is_channels_last(xs) {
        return xs.shallow_clone();
    }
    xs.permute([0, 2, 3, 1]).contiguous().permute([0, 3, 1, 2])
}

/// Whether the 4-D `xs` is stored in channels-last order (dimensions of size 1 match any
/// stride).
fn is_channels_last(xs: &Tensor) -> bool {
    let (size, stride) = (xs.size(), xs.stride());
    // NHWC order: C innermost, then W, H, N.
    let mut expect = 1;
    for d in [1, 3, 2, 0] {
        if size[d] != 1 && stride[d] != expect {
            return false;
        }
        expect *= size[d];
    }
    true
}
/// PyTorch's default weight initialisation of `nn.Linear` and `nn.Conv2d`
/// (`kaiming_uniform_(w, a=√5)`): uniform in ±1/√fan_in. (tch's own default uses the ReLU
/// gain, a bound √6 times wider.)
pub const PYTORCH_KAIMING_UNIFORM: nn::Init = nn::Init::Kaiming {
    dist: nn::init::NormalOrUniform::Uniform,
    fan: nn::init::FanInOut::FanIn,
    non_linearity: nn::init::NonLinearity::ExplicitGain(0.577_350_269_189_625_8), // √(1/3)
};

/// PyTorch's default bias initialisation of `nn.Linear` and `nn.Conv2d`: uniform in
/// ±1/√fan_in.
pub fn pytorch_bias_init(fan_in: i64) -> nn::Init {
    let bound = 1.0 / (fan_in as f64).sqrt();
    nn::Init::Uniform {
        lo: -bound,
        up: bound,
    }
}

/// Default of [`ModelConfig::target_scale_deg`].
pub const DEFAULT_TARGET_SCALE_DEG: f64 = 10.0;

/// What a [`SteeringModel`] is built from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// The architecture.
    pub arch: Arch,
    /// PilotNet options (ignored for ResNet-18).
    pub pilotnet: PilotNetConfig,
    /// Degrees of steering per unit of network output (> 0): the network is trained on
    /// `steering_deg / target_scale_deg`, predictions are multiplied back. Default 10.
    pub target_scale_deg: f64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            arch: Arch::PilotNet,
            pilotnet: PilotNetConfig::default(),
            target_scale_deg: DEFAULT_TARGET_SCALE_DEG,
        }
    }
}

impl ModelConfig {
    /// The default configuration of `arch`.
    pub fn new(arch: Arch) -> Self {
        Self {
            arch,
            ..Self::default()
        }
    }

    /// Sets the PilotNet options.
    pub fn with_pilotnet(mut self, pilotnet: PilotNetConfig) -> Self {
        self.pilotnet = pilotnet;
        self
    }

    /// Sets the target scale (degrees per unit of network output).
    pub fn with_target_scale_deg(mut self, scale: f64) -> Self {
        self.target_scale_deg = scale;
        self
    }

    /// Checks the ranges: `target_scale_deg` finite and > 0, dropout in [0, 1).
    pub fn validate(&self) -> Result<()> {
        let s = self.target_scale_deg;
        if !(s.is_finite() && s > 0.0) {
            return Err(NnError::InvalidConfig {
                key: "target_scale_deg".into(),
                value: s.to_string(),
                reason: "must be a finite number of degrees > 0".into(),
            });
        }
        let p = self.pilotnet.dropout;
        if !(0.0..1.0).contains(&p) {
            return Err(NnError::InvalidConfig {
                key: "pilotnet.dropout".into(),
                value: p.to_string(),
                reason: "must be a probability in [0, 1)".into(),
            });
        }
        Ok(())
    }

    /// Creates a freshly initialised model on `device` (seed with [`tch::manual_seed`] first
    /// for reproducible weights).
    pub fn init(&self, device: Device) -> Result<SteeringModel> {
        self.validate()?;
        let vs = nn::VarStore::new(device);
        let net = match self.arch {
            Arch::PilotNet => Net::PilotNet(Box::new(self.pilotnet.init(&vs.root()))),
            Arch::ResNet18 => Net::ResNet18(Box::new(ResNet18Config::default().init(&vs.root()))),
        };
        to_channels_last(&vs);
        Ok(SteeringModel {
            vs,
            net,
            config: *self,
        })
    }
}

#[derive(Debug)]
enum Net {
    PilotNet(Box<PilotNet>),
    ResNet18(Box<ResNet18>),
}

/// A steering network of either architecture with its variables.
#[derive(Debug)]
pub struct SteeringModel {
    vs: nn::VarStore,
    net: Net,
    config: ModelConfig,
}

impl SteeringModel {
    /// The architecture.
    pub fn arch(&self) -> Arch {
        self.config.arch
    }

    /// The configuration the model was built from.
    pub fn config(&self) -> &ModelConfig {
        &self.config
    }

    /// Degrees of steering per unit of network output.
    pub fn target_scale_deg(&self) -> f64 {
        self.config.target_scale_deg
    }

    /// Adopts another target scale (a checkpoint's).
    pub(crate) fn set_target_scale_deg(&mut self, scale: f64) {
        self.config.target_scale_deg = scale;
    }

    /// The variables (PyTorch names: parameters and batch-norm running statistics).
    pub fn var_store(&self) -> &nn::VarStore {
        &self.vs
    }

    /// The variables, mutably (e.g. to freeze them).
    pub fn var_store_mut(&mut self) -> &mut nn::VarStore {
        &mut self.vs
    }

    /// The device the variables live on.
    pub fn device(&self) -> Device {
        self.vs.device()
    }

    /// All variables sorted by name (shallow clones sharing storage with the model).
    pub fn named_variables(&self) -> Vec<(String, Tensor)> {
        let mut v: Vec<_> = self.vs.variables().into_iter().collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    }

    /// Number of trainable parameters (252,219 for PilotNet, 11,177,025 for ResNet-18).
    pub fn parameter_count(&self) -> i64 {
        self.vs
            .trainable_variables()
            .iter()
            .map(|t| t.numel() as i64)
            .sum()
    }

    /// The network output in training units (steering / `target_scale_deg`); `train` enables
    /// dropout and batch statistics. Panics (inside libtorch) on a wrongly shaped input; see
    /// [`SteeringModel::check_input`].
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float in [-1, 1] ([`normalize_batch`]), on
    ///   [`SteeringModel::device`]
    /// - output: `[batch_size, 1]`
    pub fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        self.forward_in(xs, train, Precision::Fp32)
    }

    /// [`SteeringModel::forward_t`] at `precision`; the output is fp32 either way (what the
    /// training loop calls for `--precision`).
    ///
    /// # Shapes
    /// - as [`SteeringModel::forward_t`]
    pub fn forward_in(&self, xs: &Tensor, train: bool, precision: Precision) -> Tensor {
        let xs = &channels_last(xs);
        let kind = compute_kind(precision);
        let out = match &self.net {
            Net::PilotNet(n) => n.forward_in(xs, train, kind),
            Net::ResNet18(n) => n.forward_in(xs, train, kind),
        };
        cast(&out, Kind::Float)
    }

    /// [`SteeringModel::forward_in`] that also returns the features the regression head reads:
    /// PilotNet's flattened conv5 output (1,152 values), ResNet-18's globally pooled 512
    /// (what CORAL and DANN align; see [`crate::adapt`]). Both outputs are fp32.
    ///
    /// # Shapes
    /// - `xs`: as [`SteeringModel::forward_t`]
    /// - output: features `[batch_size, SteeringModel::feature_dim()]`, output `[batch_size, 1]`
    pub fn forward_features_in(
        &self,
        xs: &Tensor,
        train: bool,
        precision: Precision,
    ) -> (Tensor, Tensor) {
        let xs = &channels_last(xs);
        let kind = compute_kind(precision);
        let (features, out) = match &self.net {
            Net::PilotNet(n) => n.forward_features_in(xs, train, kind),
            Net::ResNet18(n) => n.forward_features_in(xs, train, kind),
        };
        (cast(&features, Kind::Float), cast(&out, Kind::Float))
    }

    /// The eval-mode fp32 output of the first `n` rows of `xs` (channels-last), each row's
    /// bits independent of the other rows: the features of the whole batch, then the
    /// regression head row by row (what [`crate::BatchPredictor`] runs).
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float, scaled to [-1, 1]; `n` ≤ batch_size
    /// - output: `[n, 1]`
    pub(crate) fn forward_rows(&self, xs: &Tensor, n: usize) -> Tensor {
        let per_row = |features: &Tensor, head: &dyn Fn(&Tensor) -> Tensor| {
            let rows: Vec<Tensor> = (0..n as i64)
                .map(|i| head(&features.narrow(0, i, 1)))
                .collect();
            Tensor::cat(&rows, 0)
        };
        tch::no_grad(|| match &self.net {
            Net::PilotNet(p) => {
                let (features, _) = p.forward_features_in(xs, false, None);
                per_row(&features, &|f| p.head_in(f, false, None))
            }
            Net::ResNet18(r) => per_row(&r.features_in(xs, None), &|f| r.head_in(f, None)),
        })
    }

    /// ResNet-18's [`ResNet18::recalibrate_batch_norm`]; `None` for PilotNet (no batch norm).
    pub(crate) fn resnet(&self) -> Option<&ResNet18> {
        match &self.net {
            Net::PilotNet(_) => None,
            Net::ResNet18(n) => Some(n),
        }
    }

    /// Width of the features of [`SteeringModel::forward_features_in`]: 1,152 (PilotNet) or
    /// 512 (ResNet-18).
    pub fn feature_dim(&self) -> i64 {
        match self.arch() {
            Arch::PilotNet => 1152,
            Arch::ResNet18 => 512,
        }
    }

    /// The post-activation feature maps of PilotNet's five convolutions, shallowest first
    /// ([`PilotNet::feature_maps`], for VisualBackProp); `None` for ResNet-18.
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float in [-1, 1]
    /// - output: `[N, 24, 31, 98]`, `[N, 36, 14, 47]`, `[N, 48, 5, 22]`, `[N, 64, 3, 20]`,
    ///   `[N, 64, 1, 18]`
    pub fn pilotnet_feature_maps(&self, xs: &Tensor) -> Option<[Tensor; 5]> {
        match &self.net {
            Net::PilotNet(n) => Some(n.feature_maps(xs)),
            Net::ResNet18(_) => None,
        }
    }

    /// Checks that `xs` is a float batch `[N, 3, 66, 200]` with N ≥ 1.
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`
    pub fn check_input(xs: &Tensor) -> Result<()> {
        let size = xs.size();
        let ok = size.len() == 4
            && size[0] >= 1
            && size[1..] == [INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH]
            && xs.is_floating_point();
        if ok {
            Ok(())
        } else {
            Err(NnError::InputShape {
                name: format!("images ({:?})", xs.kind()),
                expected: vec![-1, INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH],
                found: size,
            })
        }
    }

    /// Steering predictions in degrees (positive = left): evaluation mode, no gradients,
    /// output × `target_scale_deg`.
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, 66, 200]`, float in [-1, 1]
    /// - output: `[batch_size, 1]`, degrees
    pub fn predict_deg(&self, xs: &Tensor) -> Result<Tensor> {
        Self::check_input(xs)?;
        Ok(tch::no_grad(|| self.forward_t(xs, false)) * self.config.target_scale_deg)
    }

    /// The training target of steering angles: `steering_deg / target_scale_deg`.
    ///
    /// # Shapes
    /// - `steering_deg`: `[batch_size, 1]`, degrees
    /// - output: `[batch_size, 1]`, network units
    pub fn target_from_deg(&self, steering_deg: &Tensor) -> Tensor {
        steering_deg / self.config.target_scale_deg
    }

    /// Network outputs converted to degrees: `output × target_scale_deg`.
    ///
    /// # Shapes
    /// - `output`: any shape; the result has the same shape
    pub fn output_to_deg(&self, output: &Tensor) -> Tensor {
        output * self.config.target_scale_deg
    }
}

impl ModuleT for SteeringModel {
    fn forward_t(&self, xs: &Tensor, train: bool) -> Tensor {
        SteeringModel::forward_t(self, xs, train)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channels_last_keeps_values_and_changes_strides() {
        let x = Tensor::arange(2 * 3 * 4 * 5, (Kind::Float, Device::Cpu)).view([2, 3, 4, 5]);
        assert!(!is_channels_last(&x));
        let y = channels_last(&x);
        assert_eq!(y.size(), [2, 3, 4, 5]);
        assert_eq!(y.stride(), [60, 1, 15, 3]);
        assert!(is_channels_last(&y));
        assert_eq!(y.double_value(&[1, 2, 3, 4]), x.double_value(&[1, 2, 3, 4]));
        assert!(y.equal(&x));
        // Already channels-last: shared, not copied.
        assert_eq!(channels_last(&y).data_ptr(), y.data_ptr());
    }

    #[test]
    fn bf16_mixed_is_close_to_fp32_and_trains_the_fp32_weights() {
        for arch in [Arch::PilotNet, Arch::ResNet18] {
            tch::manual_seed(5);
            let model = ModelConfig::new(arch).init(Device::Cpu).unwrap();
            let x = Tensor::rand([4, 3, 66, 200], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
            let a = tch::no_grad(|| model.forward_in(&x, false, Precision::Fp32));
            let b = tch::no_grad(|| model.forward_in(&x, false, Precision::Bf16Mixed));
            assert_eq!(b.kind(), Kind::Float, "{arch}: the output is fp32");
            let rel = (&a - &b).abs().max().double_value(&[]) / a.abs().max().double_value(&[]);
            // bfloat16 keeps 8 bits of mantissa: close, but not the fp32 result.
            assert!(rel > 0.0 && rel < 0.05, "{arch}: relative difference {rel}");
            let loss = model
                .forward_in(&x, true, Precision::Bf16Mixed)
                .square()
                .mean(Kind::Float);
            loss.backward();
            for v in model.var_store().trainable_variables() {
                assert_eq!(v.kind(), Kind::Float, "{arch}: fp32 master weights");
                let g = v.grad();
                assert!(g.defined(), "{arch}: no gradient");
                assert_eq!(g.kind(), Kind::Float, "{arch}: fp32 gradients");
            }
        }
        assert_eq!(
            "bf16-mixed".parse::<Precision>().unwrap(),
            Precision::Bf16Mixed
        );
        assert_eq!(Precision::Bf16Mixed.to_string(), "bf16-mixed");
        assert!("fp16".parse::<Precision>().is_err());
    }

    #[test]
    fn models_store_convolutions_channels_last_and_accept_either_layout() {
        for arch in [Arch::PilotNet, Arch::ResNet18] {
            tch::manual_seed(3);
            let model = ModelConfig::new(arch).init(Device::Cpu).unwrap();
            for (name, v) in model.named_variables() {
                if v.dim() == 4 {
                    assert!(
                        is_channels_last(&v),
                        "{arch} {name}: strides {:?}",
                        v.stride()
                    );
                }
            }
            let x = Tensor::rand([2, 3, 66, 200], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
            let a = model.predict_deg(&x).unwrap();
            let b = model.predict_deg(&channels_last(&x)).unwrap();
            let d = (a - b).abs().max().double_value(&[]);
            assert!(d < 1e-4, "{arch}: NCHW and NHWC inputs differ by {d} deg");
        }
    }

    #[test]
    fn arch_names_round_trip() {
        for arch in Arch::ALL {
            assert_eq!(arch.to_string().parse::<Arch>().unwrap(), arch);
            let json = serde_json::to_string(&arch).unwrap();
            assert_eq!(json, format!("\"{arch}\""));
            assert_eq!(serde_json::from_str::<Arch>(&json).unwrap(), arch);
        }
        assert_eq!(Arch::PilotNet.to_string(), "pilotnet");
        assert_eq!(Arch::ResNet18.to_string(), "resnet18");
        let e = "vgg".parse::<Arch>().unwrap_err().to_string();
        assert!(e.contains("vgg") && e.contains("resnet18"), "{e}");
    }

    #[test]
    fn normalize_batch_maps_bytes_to_unit_range() {
        let x = Tensor::from_slice(&[0u8, 127, 128, 255]).view([1, 1, 2, 2]);
        let y = normalize_batch(&x);
        assert_eq!(y.kind(), Kind::Float);
        assert_eq!(y.size(), [1, 1, 2, 2]);
        let v = Vec::<f32>::try_from(y.flatten(0, -1)).unwrap();
        let want = [-1.0, 127.0 / 127.5 - 1.0, 128.0 / 127.5 - 1.0, 1.0];
        for (a, b) in v.iter().zip(want) {
            assert!((a - b).abs() < 1e-7, "{a} vs {b}");
        }
    }

    #[test]
    fn steering_model_of_both_archs_outputs_one_value_per_frame() {
        for arch in Arch::ALL {
            tch::manual_seed(1);
            let model = ModelConfig::new(arch).init(Device::Cpu).unwrap();
            assert_eq!(model.arch(), arch);
            let u8s = Tensor::randint(256, [2, 3, 66, 200], (Kind::Uint8, Device::Cpu));
            let xs = normalize_batch(&u8s);
            let out = model.forward_t(&xs, false);
            assert_eq!(out.size(), [2, 1]);
            let deg = model.predict_deg(&xs).unwrap();
            assert!(deg.allclose(&(out * 10.0), 1e-5, 1e-5, false));
        }
    }

    #[test]
    fn check_input_names_expected_and_found_shapes() {
        let bad = Tensor::zeros([2, 3, 64, 200], (Kind::Float, Device::Cpu));
        let e = SteeringModel::check_input(&bad).unwrap_err().to_string();
        assert!(
            e.contains("[2, 3, 64, 200]") && e.contains("[-1, 3, 66, 200]"),
            "{e}"
        );
        let bytes = Tensor::zeros([2, 3, 66, 200], (Kind::Uint8, Device::Cpu));
        assert!(
            SteeringModel::check_input(&bytes).is_err(),
            "u8 input must be normalised first"
        );
    }

    #[test]
    fn invalid_configs_are_refused() {
        let e = ModelConfig::default()
            .with_target_scale_deg(0.0)
            .init(Device::Cpu)
            .unwrap_err();
        assert!(e.to_string().contains("target_scale_deg"), "{e}");
        let cfg = ModelConfig::default().with_pilotnet(PilotNetConfig::default().with_dropout(1.0));
        assert!(cfg.init(Device::Cpu).is_err());
    }
}
