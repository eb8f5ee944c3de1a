//! Domain-adaptation building blocks: the Deep CORAL loss, the gradient reversal layer and
//! domain classifier of DANN with its loss and λ schedule, the L2-SP penalty, and the
//! per-channel batch statistics AdaBN writes into batch-norm running statistics.
//!
//! Everything is plain tensor operations, so it works with autograd on any device and with
//! `f32` or `f64` tensors. `tests/adapt_pytorch.rs` checks every value and gradient against
//! PyTorch 2.15 (`tests/pytorch/adapt_reference.py`).
//!
//! ## References
//!
//! - B. Sun, K. Saenko, "Deep CORAL: Correlation Alignment for Deep Domain Adaptation", ECCV
//!   Workshops 2016, [arXiv:1607.01719](https://arxiv.org/abs/1607.01719).
//! - Y. Ganin et al., "Domain-Adversarial Training of Neural Networks", JMLR 17(59), 2016,
//!   [arXiv:1505.07818](https://arxiv.org/abs/1505.07818).
//! - X. Li, Y. Grandvalet, F. Davoine, "Explicit Inductive Bias for Transfer Learning with
//!   Convolutional Networks", ICML 2018, [arXiv:1802.01483](https://arxiv.org/abs/1802.01483).
//! - Y. Li, N. Wang, J. Shi, J. Liu, X. Hou, "Revisiting Batch Normalization For Practical
//!   Domain Adaptation", 2016, [arXiv:1603.04779](https://arxiv.org/abs/1603.04779).

use std::collections::HashMap;

use tch::{Kind, Reduction, Tensor, nn};

use steerlab_data::SteerDataset;

use crate::model::channels_last;
use crate::{NnError, Result, SteeringBatcher, SteeringModel};

/// An [`NnError::InvalidConfig`] for `key` = `value`.
fn invalid(key: &str, value: impl ToString, reason: &str) -> NnError {
    NnError::InvalidConfig {
        key: key.into(),
        value: value.to_string(),
        reason: reason.into(),
    }
}

/// Checks that a coefficient (`lambda`, `alpha`) is finite and not negative.
fn check_coefficient(key: &str, value: f64) -> Result<()> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(invalid(key, value, "expected a finite number ≥ 0"))
    }
}

/// The Deep CORAL loss between `source` features `[n_s, d]` and `target` features `[n_t, d]`:
/// `‖C_s − C_t‖²_F / (4 d²)`, where `C` is the covariance of the rows with the unbiased
/// `n − 1` denominator (Sun & Saenko, eq. 1–3). A scalar tensor, differentiable with respect
/// to both inputs (the kind follows PyTorch's type promotion of the two).
///
/// Errors ([`NnError::InvalidConfig`]) when either input is not 2-D, the two feature
/// dimensions differ, either batch has fewer than 2 rows, or the inputs are on different
/// devices.
pub fn coral_loss(source: &Tensor, target: &Tensor) -> Result<Tensor> {
    for (what, t) in [("source", source), ("target", target)] {
        let size = t.size();
        if size.len() != 2 {
            return Err(invalid(
                &format!("CORAL {what} features shape"),
                format!("{size:?}"),
                "expected [rows, features]",
            ));
        }
        if size[0] < 2 {
            return Err(invalid(
                &format!("CORAL {what} batch size"),
                size[0],
                "the unbiased covariance needs at least 2 rows",
            ));
        }
    }
    let (ds, dt) = (source.size()[1], target.size()[1]);
    if ds != dt {
        return Err(invalid(
            "CORAL feature dimension",
            format!("source {ds}, target {dt}"),
            "source and target features must have the same number of columns",
        ));
    }
    if source.device() != target.device() {
        return Err(invalid(
            "CORAL devices",
            format!("source {:?}, target {:?}", source.device(), target.device()),
            "source and target features must be on the same device",
        ));
    }
    let d = ds as f64;
    let diff = covariance(source) - covariance(target);
    Ok((&diff * &diff).sum(None::<Kind>) / (4.0 * d * d))
}

/// Covariance `[d, d]` of the rows of `x` `[n, d]`, `n − 1` denominator.
fn covariance(x: &Tensor) -> Tensor {
    let n = x.size()[0] as f64;
    let centred = x - x.mean_dim(0, true, None::<Kind>);
    centred.tr().mm(&centred) / (n - 1.0)
}

/// The gradient reversal layer of DANN (Ganin et al., section 5.2): the identity forward, and
/// backward the incoming gradient times `−lambda`.
///
/// tch has no custom autograd functions, so it is built from tensor operations:
/// `y = x.detach() + (a − a.detach())` with `a = −lambda · x`. Forward, `a − a.detach()` is
/// exactly 0, so `y` equals `x` bit for bit (for finite `x`; an infinite element gives NaN);
/// backward, only `a` carries a gradient, `−lambda`. `lambda = 0` blocks the gradient.
///
/// Errors ([`NnError::InvalidConfig`]) when `lambda` is negative or not finite.
pub fn grad_reverse(x: &Tensor, lambda: f64) -> Result<Tensor> {
    check_coefficient("gradient reversal lambda", lambda)?;
    let a = x * (-lambda);
    Ok(x.detach() + (&a - a.detach()))
}

/// DANN's schedule of the reversal coefficient over training (Ganin et al., section 5.2.2):
/// `2 / (1 + exp(−10 p)) − 1`, from 0 at `p = 0` through ≈ 0.9866 at `p = 0.5` to ≈ 0.99991 at `p = 1`
/// (it equals `tanh(5 p)`), where `progress` `p`
/// (training steps done / total) is clamped to `[0, 1]`. A NaN `progress` gives NaN.
pub fn dann_lambda(progress: f64) -> f64 {
    let p = progress.clamp(0.0, 1.0);
    2.0 / (1.0 + (-10.0 * p).exp()) - 1.0
}

/// The domain classifier of DANN: `features → hidden → ReLU → hidden → ReLU → 1 logit`
/// (source domain = 1, target = 0). Put [`grad_reverse`] between the feature extractor and
/// it, and train with [`domain_loss`].
///
/// It is TLlib's `DomainDiscriminator` without its batch-norm layers and final sigmoid: the
/// logit goes to a numerically stable BCE-with-logits loss, and without batch norm the output
/// of a row does not depend on the other rows of its batch (source and target rows can be
/// classified in separate calls). The hidden width is the caller's; [`Self::DEFAULT_HIDDEN`]
/// (256) suits PilotNet's 1152 flattened features. TLlib uses 1024 for ResNet-50's 2048.
/// Variables (PyTorch naming): `fc1`, `fc2`, `fc3`, each `weight` `[out, in]` and `bias`,
/// with tch's default `Linear` initialisation (the same as PyTorch's).
#[derive(Debug)]
pub struct DomainClassifier {
    fc1: nn::Linear,
    fc2: nn::Linear,
    fc3: nn::Linear,
    features: i64,
    hidden: i64,
}

impl DomainClassifier {
    /// The hidden width this crate uses unless told otherwise (the study's and the command
    /// line's too: [`steerlab_spec::adapt::DEFAULT_DANN_HIDDEN`]).
    pub const DEFAULT_HIDDEN: i64 = steerlab_spec::adapt::DEFAULT_DANN_HIDDEN;

    /// A classifier of `features`-wide inputs with `hidden`-wide hidden layers, its variables
    /// under `path`. Errors ([`NnError::InvalidConfig`]) when either width is not positive.
    pub fn new(path: &nn::Path, features: i64, hidden: i64) -> Result<Self> {
        if features < 1 {
            return Err(invalid(
                "domain classifier features",
                features,
                "expected ≥ 1",
            ));
        }
        if hidden < 1 {
            return Err(invalid("domain classifier hidden", hidden, "expected ≥ 1"));
        }
        let cfg = nn::LinearConfig::default();
        Ok(Self {
            fc1: nn::linear(path / "fc1", features, hidden, cfg),
            fc2: nn::linear(path / "fc2", hidden, hidden, cfg),
            fc3: nn::linear(path / "fc3", hidden, 1, cfg),
            features,
            hidden,
        })
    }

    /// Input width.
    pub fn features(&self) -> i64 {
        self.features
    }

    /// Hidden width.
    pub fn hidden(&self) -> i64 {
        self.hidden
    }

    /// Domain logits `[n, 1]` of features `[n, features]`. Errors ([`NnError::InputShape`])
    /// for any other shape.
    pub fn logits(&self, features: &Tensor) -> Result<Tensor> {
        let size = features.size();
        if size.len() != 2 || size[1] != self.features {
            return Err(NnError::InputShape {
                name: "domain classifier features".into(),
                expected: vec![-1, self.features],
                found: size,
            });
        }
        Ok(nn::Module::forward(self, features))
    }
}

impl nn::Module for DomainClassifier {
    /// Domain logits `[n, 1]`; panics (in libtorch) on a wrong shape, see
    /// [`DomainClassifier::logits`].
    fn forward(&self, xs: &Tensor) -> Tensor {
        xs.apply(&self.fc1)
            .relu()
            .apply(&self.fc2)
            .relu()
            .apply(&self.fc3)
    }
}

/// DANN's domain loss: binary cross-entropy with logits, label 1 for every source row and 0
/// for every target row, averaged over all `n_s + n_t` rows (PyTorch's
/// `binary_cross_entropy_with_logits` on the concatenation, `reduction="mean"`). Logits may
/// be `[n]` or `[n, 1]`. A scalar tensor, differentiable with respect to both.
///
/// TLlib's `DomainAdversarialLoss` takes `0.5 × (mean over source + mean over target)`,
/// which is the same number when `n_s = n_t` (the usual DANN batch) and weights the smaller
/// domain's rows more otherwise.
///
/// Errors ([`NnError::InputShape`]) when a logit tensor is not `[n]` or `[n, 1]`, or has no
/// rows.
pub fn domain_loss(logits_source: &Tensor, logits_target: &Tensor) -> Result<Tensor> {
    let flat = |name: &str, t: &Tensor| -> Result<Tensor> {
        let size = t.size();
        let ok = match size.as_slice() {
            [n] => *n > 0,
            [n, 1] => *n > 0,
            _ => false,
        };
        if !ok {
            return Err(NnError::InputShape {
                name: name.into(),
                expected: vec![-1, 1],
                found: size,
            });
        }
        Ok(t.reshape([-1]))
    };
    let s = flat("source domain logits", logits_source)?;
    let t = flat("target domain logits", logits_target)?;
    let logits = Tensor::cat(&[&s, &t], 0);
    let labels =
        Tensor::cat(&[s.ones_like().detach(), t.zeros_like().detach()], 0).to_kind(logits.kind());
    Ok(logits.binary_cross_entropy_with_logits::<Tensor>(&labels, None, None, Reduction::Mean))
}

/// The L2-SP penalty: `alpha · Σ_w ‖w − w0‖²` over every parameter `w` of `current`, `w0`
/// its value in `start` (the pre-trained starting point, taken as a constant). Keras-style
/// coefficient, as this crate's weight decay: no ½ factor, so the gradient is
/// `2 · alpha · (w − w0)`. A scalar tensor of the parameters' kind, on their device.
///
/// `current` is typically [`tch::nn::VarStore::variables`], filtered to the pre-trained
/// layers (L2-SP regularises those towards their start; the paper puts plain L2 on a new
/// head), and `start` a copy taken before fine-tuning, e.g.
/// `vs.variables().into_iter().map(|(k, v)| (k, v.detach().copy())).collect()`. Names are
/// summed in sorted order, so the result does not depend on the map's order.
///
/// Errors ([`NnError::InvalidConfig`]) when `alpha` is negative or not finite, `current` is
/// empty, a parameter has no entry in `start` (the message names it), or the shapes of a
/// parameter and its start differ.
pub fn l2_sp_penalty(
    current: &HashMap<String, Tensor>,
    start: &HashMap<String, Tensor>,
    alpha: f64,
) -> Result<Tensor> {
    check_coefficient("L2-SP alpha", alpha)?;
    let mut names: Vec<&String> = current.keys().collect();
    names.sort();
    let mut total: Option<Tensor> = None;
    for name in names {
        let w = &current[name];
        let w0 = start.get(name).ok_or_else(|| {
            invalid(
                "L2-SP parameter",
                format!("`{name}`"),
                "the starting weights have no parameter of this name",
            )
        })?;
        if w.size() != w0.size() {
            return Err(invalid(
                "L2-SP parameter",
                format!("`{name}`"),
                &format!(
                    "shape {:?}, but its starting value has shape {:?}",
                    w.size(),
                    w0.size()
                ),
            ));
        }
        let diff = w - w0.detach().to_device(w.device());
        let term = (&diff * &diff).sum(None::<Kind>);
        total = Some(match total {
            None => term,
            Some(t) => t + term,
        });
    }
    let total = total.ok_or_else(|| {
        invalid(
            "L2-SP parameters",
            "none",
            "expected at least one parameter",
        )
    })?;
    Ok(total * alpha)
}

/// Frames per forward pass of [`adapt_batch_norm`]: a target set up to this size gets its
/// statistics from one pass (Li et al.'s AdaBN exactly).
pub const ADABN_CHUNK: usize = 512;

/// What [`adapt_batch_norm`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct AdaBnReport {
    /// Target frames whose statistics were taken.
    pub frames: usize,
    /// Forward passes (chunks of at most [`ADABN_CHUNK`] frames).
    pub passes: usize,
    /// Batch-norm layers re-estimated (running mean and variance each).
    pub layers: usize,
}

/// AdaBN (Li et al. 2016): replaces every batch-norm layer's running mean and variance of a
/// ResNet-18 `model` by the statistics of the target frames `indices` of `data` (read as
/// recorded, never their steering labels). Each layer sees the activations of the layers
/// before it in training mode, i.e. normalised by the target batch's own statistics, as in
/// the reference algorithm. Up to [`ADABN_CHUNK`] frames this is one pass and the statistics
/// are exact; a larger set runs in chunks and each statistic is the frame-weighted mean of the
/// chunks' (the unbiased per-chunk variance, as PyTorch's cumulative `momentum=None`
/// averaging does, weighted by chunk size). The learned weights are untouched.
///
/// Errors: [`NnError::InvalidConfig`] for PilotNet (it has no batch norm, so AdaBN would
/// leave it unchanged) or fewer than 2 frames; the batcher's errors for bad frames.
pub fn adapt_batch_norm(
    model: &SteeringModel,
    data: &SteerDataset,
    indices: &[usize],
) -> Result<AdaBnReport> {
    let net = model.resnet().ok_or_else(|| {
        invalid(
            "strategy",
            "adabn on pilotnet",
            "PilotNet has no batch-norm layers, so AdaBN would leave the model unchanged; use it with resnet18",
        )
    })?;
    if indices.len() < 2 {
        return Err(invalid(
            "AdaBN target frames",
            indices.len(),
            "expected at least 2 frames to estimate a variance",
        ));
    }
    let stats: Vec<(String, Tensor)> = {
        let mut v: Vec<(String, Tensor)> = model
            .var_store()
            .variables()
            .into_iter()
            .filter(|(name, _)| name.ends_with(".running_mean") || name.ends_with(".running_var"))
            .collect();
        v.sort_by(|a, b| a.0.cmp(&b.0));
        v
    };
    let batcher = SteeringBatcher::new(model.device());
    // Keep the last chunk at ≥ 2 frames (a variance needs two).
    let passes = indices.len().div_ceil(ADABN_CHUNK);
    let per = indices.len().div_ceil(passes);
    let mut sums: Vec<Tensor> = stats
        .iter()
        .map(|(_, t)| t.zeros_like().to_kind(Kind::Double))
        .collect();
    for chunk in indices.chunks(per) {
        let b = batcher.batch_indices(data, chunk, false)?;
        net.recalibrate_batch_norm(&channels_last(&b.images));
        tch::no_grad(|| {
            for (sum, (_, t)) in sums.iter_mut().zip(&stats) {
                let _ = sum.g_add_(&(t.to_kind(Kind::Double) * chunk.len() as f64));
            }
        });
    }
    tch::no_grad(|| {
        for (sum, (_, t)) in sums.iter().zip(&stats) {
            let mut t = t.shallow_clone();
            t.copy_(&(sum / indices.len() as f64).to_kind(t.kind()));
        }
    });
    Ok(AdaBnReport {
        frames: indices.len(),
        passes,
        layers: stats.len() / 2,
    })
}

/// AdaBN's statistics of `features` `[N, C]` or `[N, C, ...]` (e.g. NCHW): per-channel mean
/// and variance `[C]` over every dimension but the channel one (dimension 1).
///
/// The variance is the **unbiased** estimator (`m − 1` denominator, `m = numel / C`): that is
/// what PyTorch's `BatchNorm` accumulates into `running_var` (it normalises the batch itself
/// with the biased one), so these are the values to write into a batch-norm layer's running
/// mean and variance to adapt it to a target domain: exactly what `BatchNorm2d(C,
/// momentum=None)` holds after one training-mode pass over the batch. Computed with autograd
/// like the inputs; call it under [`tch::no_grad`] (or detach) when writing running stats.
///
/// Errors ([`NnError::InvalidConfig`]) when `features` has fewer than 2 dimensions or fewer
/// than 2 values per channel.
pub fn batch_norm_statistics(features: &Tensor) -> Result<(Tensor, Tensor)> {
    let size = features.size();
    if size.len() < 2 {
        return Err(invalid(
            "batch-norm statistics input shape",
            format!("{size:?}"),
            "expected [N, C] or [N, C, ...]",
        ));
    }
    let channels = size[1].max(1);
    let per_channel = size.iter().product::<i64>() / channels;
    if size[1] < 1 || per_channel < 2 {
        return Err(invalid(
            "batch-norm statistics input shape",
            format!("{size:?}"),
            "the unbiased variance needs at least 2 values per channel",
        ));
    }
    let dims: Vec<i64> = std::iter::once(0).chain(2..size.len() as i64).collect();
    let mean = features.mean_dim(dims.as_slice(), false, None::<Kind>);
    let var = features.var_dim(dims.as_slice(), true, false);
    Ok((mean, var))
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    fn randn(shape: &[i64]) -> Tensor {
        Tensor::randn(shape, (Kind::Double, Device::Cpu))
    }

    fn message(r: Result<Tensor>) -> String {
        match r {
            Ok(_) => panic!("expected an error"),
            Err(e) => e.to_string(),
        }
    }

    #[test]
    fn dann_lambda_schedule() {
        assert_eq!(dann_lambda(0.0), 0.0);
        // 2 / (1 + e^−10p) − 1 = tanh(5p): tanh(5) ≈ 0.99991 at the end, tanh(2.5) ≈ 0.9866 at
        // half-way.
        assert!((dann_lambda(1.0) - 5f64.tanh()).abs() < 1e-12);
        assert!((dann_lambda(0.5) - 0.986_614_298_151_430_3).abs() < 1e-12);
        assert_eq!(dann_lambda(-3.0), 0.0);
        assert_eq!(dann_lambda(7.0), dann_lambda(1.0));
        assert!(dann_lambda(0.5) > 0.98 && dann_lambda(0.1) < 0.47);
    }

    #[test]
    fn coral_rejects_bad_shapes() {
        let m = message(coral_loss(&randn(&[4, 3]), &randn(&[4, 5])));
        assert!(m.contains("source 3, target 5"), "{m}");
        let m = message(coral_loss(&randn(&[1, 3]), &randn(&[4, 3])));
        assert!(m.contains("CORAL source batch size = 1"), "{m}");
        let m = message(coral_loss(&randn(&[4, 3]), &randn(&[1, 3])));
        assert!(m.contains("CORAL target batch size = 1"), "{m}");
        let m = message(coral_loss(&randn(&[4, 3, 2]), &randn(&[4, 3])));
        assert!(m.contains("[4, 3, 2]"), "{m}");
    }

    #[test]
    fn coral_of_equal_covariance_is_zero() {
        let x = randn(&[8, 6]);
        let loss = coral_loss(&x, &(&x + 3.0)).unwrap().double_value(&[]);
        assert!(loss.abs() < 1e-12, "{loss}");
    }

    #[test]
    fn grad_reverse_validates_lambda() {
        let x = randn(&[3]);
        for bad in [-0.5, f64::NAN, f64::INFINITY] {
            let m = message(grad_reverse(&x, bad));
            assert!(m.contains(&format!("lambda = {bad}")), "{m}");
        }
    }

    #[test]
    fn grad_reverse_is_exact_identity_forward() {
        let x = randn(&[1000]).set_requires_grad(true);
        let y = grad_reverse(&x, 0.37).unwrap();
        assert!(y.equal(&x.detach()));
        y.sum(None::<Kind>).backward();
        assert!(x.grad().allclose(
            &Tensor::full([1000], -0.37, (Kind::Double, Device::Cpu)),
            0.0,
            0.0,
            false
        ));
    }

    #[test]
    fn l2_sp_errors() {
        let current: HashMap<String, Tensor> = [("fc1.weight".to_string(), randn(&[2, 2]))].into();
        let m = message(l2_sp_penalty(&current, &HashMap::new(), 0.1));
        assert!(m.contains("`fc1.weight`"), "{m}");
        let start: HashMap<String, Tensor> = [("fc1.weight".to_string(), randn(&[2, 3]))].into();
        let m = message(l2_sp_penalty(&current, &start, 0.1));
        assert!(m.contains("`fc1.weight`") && m.contains("[2, 3]"), "{m}");
        for bad in [-1.0, f64::NAN, f64::NEG_INFINITY] {
            let m = message(l2_sp_penalty(&current, &current, bad));
            assert!(m.contains(&format!("alpha = {bad}")), "{m}");
        }
        let m = message(l2_sp_penalty(&HashMap::new(), &current, 0.1));
        assert!(m.contains("at least one parameter"), "{m}");
        let same = l2_sp_penalty(&current, &current, 0.1).unwrap();
        assert_eq!(same.double_value(&[]), 0.0);
    }

    #[test]
    fn domain_loss_and_classifier_shapes() {
        let m = message(domain_loss(&randn(&[4, 2]), &randn(&[4, 1])));
        assert!(m.contains("source domain logits"), "{m}");
        let m = message(domain_loss(&randn(&[4]), &randn(&[0])));
        assert!(m.contains("target domain logits"), "{m}");
        // logit 0 everywhere: ln 2.
        let l = domain_loss(&randn(&[3]).zeros_like(), &randn(&[5, 1]).zeros_like()).unwrap();
        assert!((l.double_value(&[]) - std::f64::consts::LN_2).abs() < 1e-12);

        let vs = nn::VarStore::new(Device::Cpu);
        assert!(DomainClassifier::new(&vs.root(), 0, 4).is_err());
        assert!(DomainClassifier::new(&vs.root(), 4, 0).is_err());
        let clf = DomainClassifier::new(&vs.root(), 6, 4).unwrap();
        let out = clf.logits(&randn(&[5, 6]).to_kind(Kind::Float)).unwrap();
        assert_eq!(out.size(), [5, 1]);
        assert!(clf.logits(&randn(&[5, 7]).to_kind(Kind::Float)).is_err());
        let mut names: Vec<String> = vs.variables().into_keys().collect();
        names.sort();
        assert_eq!(
            names,
            [
                "fc1.bias",
                "fc1.weight",
                "fc2.bias",
                "fc2.weight",
                "fc3.bias",
                "fc3.weight"
            ]
        );
    }

    #[test]
    fn batch_norm_statistics_errors_and_values() {
        let m = batch_norm_statistics(&randn(&[4]))
            .err()
            .unwrap()
            .to_string();
        assert!(m.contains("[4]"), "{m}");
        let m = batch_norm_statistics(&randn(&[1, 3]))
            .err()
            .unwrap()
            .to_string();
        assert!(m.contains("at least 2 values"), "{m}");
        let x = Tensor::from_slice(&[1.0f64, 10.0, 3.0, 20.0]).reshape([2, 2]);
        let (mean, var) = batch_norm_statistics(&x).unwrap();
        assert_eq!(Vec::<f64>::try_from(&mean).unwrap(), [2.0, 15.0]);
        assert_eq!(Vec::<f64>::try_from(&var).unwrap(), [2.0, 50.0]);
    }
}
