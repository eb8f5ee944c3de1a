//! Adam over the model's tensors, with Keras-style L2 regularisation of the weights and a state
//! that can be saved and restored (tch 0.27's `nn::Optimizer` cannot export its moments).
//!
//! # Update
//!
//! For every trainable variable `w` with gradient `g` (after `loss.backward()`), at step `t`
//! (1, 2, …):
//!
//! ```text
//! g  ← g + 2λ·w            only for convolution and linear weights (L2 regularisation)
//! m  ← β₁·m + (1 − β₁)·g
//! v  ← β₂·v + (1 − β₂)·g²
//! w  ← w − lr/(1 − β₁ᵗ) · m / (√v / √(1 − β₂ᵗ) + ε)
//! ```
//!
//! which is `torch.optim.Adam` (same operation order; PyTorch defaults β₁ = 0.9, β₂ = 0.999,
//! ε = 1e-8, no weight decay).
//!
//! # L2 regularisation λ
//!
//! "L2 regularisation λ" is the Keras `kernel_regularizer=l2(λ)` penalty `λ·Σw²` added to the
//! loss, summed over the **weights of convolution and linear layers only** (variables named
//! `*.weight` with two or more dimensions). Biases and batch-norm scales and shifts are not
//! regularised. Its gradient `2λ·w` is added to the weight's gradient before the Adam update,
//! exactly as if the penalty had been part of the loss; it is *not* AdamW's decoupled decay and
//! not tch's `wd` (which decays every variable). The penalty itself is not part of the reported
//! loss ([`Adam::l2_penalty`] computes it when wanted).
//!
//! The step count is one for the whole optimiser (PyTorch keeps one per parameter; they are
//! equal when every parameter gets a gradient at every step, as in these models). A variable
//! whose gradient is undefined at a step is skipped, as in PyTorch.
//!
//! ## Reference
//!
//! D. P. Kingma, J. Ba, "Adam: A Method for Stochastic Optimization", ICLR 2015,
//! [arXiv:1412.6980](https://arxiv.org/abs/1412.6980).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use tch::{Kind, Tensor, nn};

use crate::error::{NnError, Result};

/// Name of the step-count tensor in [`Adam::export_state`].
pub const STEP_TENSOR: &str = "adam.step";
/// Prefix of first-moment tensors: `adam.m.<variable name>`.
pub const M_PREFIX: &str = "adam.m.";
/// Prefix of second-moment tensors: `adam.v.<variable name>`.
pub const V_PREFIX: &str = "adam.v.";

/// Hyper-parameters of [`Adam`]. The defaults are the paper's pretraining values (lr 1e-4,
/// L2 1e-3) with PyTorch's β and ε; [`AdamConfig::finetune`] gives the fine-tuning values.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdamConfig {
    /// Learning rate (> 0).
    pub lr: f64,
    /// Decay of the first moment, in [0, 1).
    pub beta1: f64,
    /// Decay of the second moment, in [0, 1).
    pub beta2: f64,
    /// Added to the denominator (> 0).
    pub eps: f64,
    /// L2 regularisation λ ≥ 0 on convolution and linear weights (see the module docs).
    pub l2: f64,
}

impl Default for AdamConfig {
    fn default() -> Self {
        Self {
            lr: 1e-4,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            l2: 1e-3,
        }
    }
}

impl AdamConfig {
    /// The paper's fine-tuning values: lr 1e-4, L2 1e-4.
    pub fn finetune() -> Self {
        Self {
            l2: 1e-4,
            ..Self::default()
        }
    }

    /// Sets the learning rate.
    pub fn with_lr(mut self, lr: f64) -> Self {
        self.lr = lr;
        self
    }

    /// Sets the L2 regularisation λ.
    pub fn with_l2(mut self, l2: f64) -> Self {
        self.l2 = l2;
        self
    }

    /// Checks the ranges given on the fields.
    pub fn validate(&self) -> Result<()> {
        let bad = |key: &str, value: f64, reason: &str| {
            Err(NnError::InvalidConfig {
                key: key.into(),
                value: value.to_string(),
                reason: reason.into(),
            })
        };
        if !(self.lr.is_finite() && self.lr > 0.0) {
            return bad("lr", self.lr, "must be > 0");
        }
        for (k, b) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(0.0..1.0).contains(&b) {
                return bad(k, b, "must be in [0, 1)");
            }
        }
        if !(self.eps.is_finite() && self.eps > 0.0) {
            return bad("eps", self.eps, "must be > 0");
        }
        if !(self.l2.is_finite() && self.l2 >= 0.0) {
            return bad("l2", self.l2, "must be ≥ 0");
        }
        Ok(())
    }
}

/// Whether variable `name` of shape `shape` is L2-regularised: a convolution or linear weight
/// (`*.weight` with ≥ 2 dimensions; batch-norm weights are 1-D).
pub fn is_regularised(name: &str, shape: &[i64]) -> bool {
    (name == "weight" || name.ends_with(".weight")) && shape.len() >= 2
}

#[derive(Debug)]
struct Param {
    name: String,
    var: Tensor,
    m: Tensor,
    v: Tensor,
    l2: bool,
    /// L2-SP: the value the penalty pulls this weight towards (zero when absent).
    anchor: Option<Tensor>,
}

/// Adam with L2-regularised weights; see the module docs.
#[derive(Debug)]
pub struct Adam {
    config: AdamConfig,
    step: i64,
    params: Vec<Param>,
}

impl Adam {
    /// An optimiser of the trainable variables of `vs` (those with `requires_grad`; batch-norm
    /// running statistics and frozen variables are left out), moments zero, step 0.
    pub fn new(vs: &nn::VarStore, config: AdamConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            step: 0,
            params: Self::params_of(vs),
        })
    }

    /// The trainable variables of `vs`, sorted by name, moments zero.
    fn params_of(vs: &nn::VarStore) -> Vec<Param> {
        let mut vars: Vec<(String, Tensor)> = vs
            .variables()
            .into_iter()
            .filter(|(_, t)| t.requires_grad())
            .collect();
        vars.sort_by(|a, b| a.0.cmp(&b.0));
        tch::no_grad(|| {
            vars.into_iter()
                .map(|(name, var)| Param {
                    l2: is_regularised(&name, &var.size()),
                    m: var.zeros_like(),
                    v: var.zeros_like(),
                    anchor: None,
                    name,
                    var,
                })
                .collect()
        })
    }

    /// Adds the trainable variables of another store (e.g. DANN's domain classifier), under
    /// their names there, which must not clash with the variables already optimised.
    pub fn add_var_store(&mut self, vs: &nn::VarStore) -> Result<()> {
        let added = Self::params_of(vs);
        if let Some(p) = added
            .iter()
            .find(|p| self.params.iter().any(|q| q.name == p.name))
        {
            return Err(NnError::OptimizerState {
                name: p.name.clone(),
                reason: "two optimised variables have this name".into(),
            });
        }
        self.params.extend(added);
        self.params.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(())
    }

    /// L2-SP (Li, Grandvalet & Davoine, ICML 2018): the L2 penalty of every regularised
    /// weight becomes `λ·Σ(w − w₀)²`, pulling it towards its value in `start` (the pretrained
    /// weights, by name) instead of towards zero; its gradient `2λ(w − w₀)` is added in
    /// [`Adam::step`] as the plain penalty's is. Every regularised weight must be in `start`
    /// with its shape.
    pub fn anchor_to(&mut self, start: &[(String, Tensor)]) -> Result<()> {
        let find = |name: &str| start.iter().find(|(n, _)| n == name).map(|(_, t)| t);
        for p in self.params.iter().filter(|p| p.l2) {
            let w0 = find(&p.name).ok_or_else(|| NnError::OptimizerState {
                name: p.name.clone(),
                reason: "L2-SP: the starting weights have no variable of this name".into(),
            })?;
            if w0.size() != p.var.size() {
                return Err(NnError::OptimizerState {
                    name: p.name.clone(),
                    reason: format!(
                        "L2-SP: shape {:?}, but its starting value has shape {:?}",
                        p.var.size(),
                        w0.size()
                    ),
                });
            }
        }
        tch::no_grad(|| {
            for p in self.params.iter_mut().filter(|p| p.l2) {
                let w0 = find(&p.name).expect("checked above");
                p.anchor = Some(
                    w0.detach()
                        .to_device(p.var.device())
                        .to_kind(p.var.kind())
                        .copy(),
                );
            }
        });
        Ok(())
    }

    /// The hyper-parameters.
    pub fn config(&self) -> &AdamConfig {
        &self.config
    }

    /// The learning rate.
    pub fn lr(&self) -> f64 {
        self.config.lr
    }

    /// Changes the learning rate (e.g. a schedule); takes effect at the next step.
    pub fn set_lr(&mut self, lr: f64) {
        self.config.lr = lr;
    }

    /// Steps taken so far.
    pub fn step_count(&self) -> i64 {
        self.step
    }

    /// Names of the optimised variables, sorted.
    pub fn variable_names(&self) -> Vec<&str> {
        self.params.iter().map(|p| p.name.as_str()).collect()
    }

    /// Names of the L2-regularised variables (convolution and linear weights), sorted.
    pub fn l2_variable_names(&self) -> Vec<&str> {
        self.params
            .iter()
            .filter(|p| p.l2)
            .map(|p| p.name.as_str())
            .collect()
    }

    /// The penalty `λ·Σw²` over the regularised weights (a scalar, for reporting; [`Adam::step`]
    /// adds its gradient itself).
    pub fn l2_penalty(&self) -> f64 {
        tch::no_grad(|| {
            self.params
                .iter()
                .filter(|p| p.l2)
                .map(|p| match &p.anchor {
                    None => p.var.square().sum(Kind::Double).double_value(&[]),
                    Some(w0) => (&p.var - w0).square().sum(Kind::Double).double_value(&[]),
                })
                .sum::<f64>()
                * self.config.l2
        })
    }

    /// Sets every gradient to zero (call before `backward()`).
    pub fn zero_grad(&mut self) {
        for p in &mut self.params {
            p.var.zero_grad();
        }
    }

    /// One Adam update of every variable from its current gradient (call after
    /// `loss.backward()`).
    pub fn step(&mut self) {
        self.step += 1;
        let AdamConfig {
            lr,
            beta1,
            beta2,
            eps,
            l2,
        } = self.config;
        let t = self.step as f64;
        let bias_correction1 = 1.0 - beta1.powf(t);
        let bias_correction2_sqrt = (1.0 - beta2.powf(t)).sqrt();
        let step_size = lr / bias_correction1;
        tch::no_grad(|| {
            for p in &mut self.params {
                let grad = p.var.grad();
                if !grad.defined() {
                    continue;
                }
                let g = match (&p.anchor, p.l2 && l2 > 0.0) {
                    (_, false) => grad,
                    (None, true) => grad + &p.var * (2.0 * l2),
                    (Some(w0), true) => grad + (&p.var - w0) * (2.0 * l2),
                };
                // torch.optim.Adam (_single_tensor_adam), op for op.
                let _ = p.m.lerp_(&g, 1.0 - beta1);
                let _ = p.v.g_mul_scalar_(beta2);
                let _ = p.v.g_add_(&(&g * &g * (1.0 - beta2)));
                let denom = p.v.sqrt() / bias_correction2_sqrt + eps;
                let _ = p.var.g_add_(&((&p.m / denom) * -step_size));
            }
        });
    }

    /// The names, shapes and kinds of the tensors [`Adam::export_state`] returns: the step
    /// (`adam.step`, an `Int64` scalar) and `adam.m.<name>`, `adam.v.<name>` per variable.
    pub fn state_spec(&self) -> Vec<(String, Vec<i64>, Kind)> {
        let mut spec = vec![(STEP_TENSOR.to_string(), Vec::new(), Kind::Int64)];
        for p in &self.params {
            let shape = p.var.size();
            spec.push((format!("{M_PREFIX}{}", p.name), shape.clone(), p.var.kind()));
            spec.push((format!("{V_PREFIX}{}", p.name), shape, p.var.kind()));
        }
        spec
    }

    /// The state as named tensors (copies): `adam.step`, `adam.m.<name>`, `adam.v.<name>`.
    pub fn export_state(&self) -> Vec<(String, Tensor)> {
        let mut out = vec![(STEP_TENSOR.to_string(), Tensor::from(self.step))];
        for p in &self.params {
            out.push((format!("{M_PREFIX}{}", p.name), p.m.copy()));
            out.push((format!("{V_PREFIX}{}", p.name), p.v.copy()));
        }
        out
    }

    /// Restores a state exported by [`Adam::export_state`] for the same variables. Every
    /// tensor of [`Adam::state_spec`] must be present with its shape; extra `adam.*` names are
    /// errors. Nothing changes unless all of it fits.
    pub fn import_state(&mut self, state: &BTreeMap<String, Tensor>) -> Result<()> {
        let bad = |name: &str, reason: String| NnError::OptimizerState {
            name: name.into(),
            reason,
        };
        for (name, shape, _) in self.state_spec() {
            let t = state
                .get(&name)
                .ok_or_else(|| bad(&name, format!("missing (expected shape {shape:?})")))?;
            if t.size() != shape {
                return Err(bad(
                    &name,
                    format!("has shape {:?}, expected {shape:?}", t.size()),
                ));
            }
        }
        let known: std::collections::HashSet<String> =
            self.state_spec().into_iter().map(|s| s.0).collect();
        if let Some(extra) = state
            .keys()
            .find(|k| k.starts_with("adam.") && !known.contains(*k))
        {
            return Err(bad(extra, "not a variable of this model".into()));
        }
        let step = state[STEP_TENSOR].int64_value(&[]);
        if step < 0 {
            return Err(bad(STEP_TENSOR, format!("negative step count {step}")));
        }
        tch::no_grad(|| {
            for p in &mut self.params {
                let device = p.var.device();
                let kind = p.var.kind();
                let m = state[&format!("{M_PREFIX}{}", p.name)]
                    .to_device(device)
                    .to_kind(kind);
                let v = state[&format!("{V_PREFIX}{}", p.name)]
                    .to_device(device)
                    .to_kind(kind);
                p.m.copy_(&m);
                p.v.copy_(&v);
            }
        });
        self.step = step;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, nn::Module};

    /// A 2 → 1 linear layer `fc` with weight [[0.5, -1.0]] and bias [0.1].
    fn tiny() -> (nn::VarStore, nn::Linear) {
        let vs = nn::VarStore::new(Device::Cpu);
        let fc = nn::linear(vs.root() / "fc", 2, 1, Default::default());
        tch::no_grad(|| {
            fc.ws
                .shallow_clone()
                .copy_(&Tensor::from_slice(&[0.5f32, -1.0]).view([1, 2]));
            fc.bs
                .as_ref()
                .unwrap()
                .shallow_clone()
                .copy_(&Tensor::from_slice(&[0.1f32]));
        });
        (vs, fc)
    }

    fn values(t: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(t.flatten(0, -1)).unwrap()
    }

    #[test]
    fn two_steps_match_pytorch_adam_with_l2_on_weights() {
        /* Equivalent python code (torch 2.15.0):
        import torch
        fc = torch.nn.Linear(2, 1)
        with torch.no_grad():
            fc.weight.copy_(torch.tensor([[0.5, -1.0]])); fc.bias.copy_(torch.tensor([0.1]))
        opt = torch.optim.Adam(fc.parameters(), lr=0.1)  # betas (0.9, 0.999), eps 1e-8
        x = torch.tensor([[1.0, 2.0], [-1.0, 0.5]]); y = torch.tensor([[1.0], [0.0]])
        lam = 0.05
        for _ in range(2):
            opt.zero_grad()
            loss = torch.nn.functional.mse_loss(fc(x), y)
            loss.backward()
            fc.weight.grad += 2 * lam * fc.weight.detach()   # Keras kernel_regularizer, weights only
            opt.step()
        print(fc.weight.tolist(), fc.bias.tolist())
        */
        // Hand computation of the first step: out = [-1.4, -0.9], residual r = out − y =
        // [-2.4, -0.9]; dL/dout = r (mean over 2 of 2r); dW = rᵀx = [-1.5, -5.25] + 2λw =
        // [-1.45, -5.35]; db = Σr = -3.3. Step 1 moves each value by lr·g/(|g| + ε) ≈ −0.1·sign(g).
        let (vs, fc) = tiny();
        let mut adam = Adam::new(&vs, AdamConfig::default().with_lr(0.1).with_l2(0.05)).unwrap();
        let x = Tensor::from_slice(&[1.0f32, 2.0, -1.0, 0.5]).view([2, 2]);
        let y = Tensor::from_slice(&[1.0f32, 0.0]).view([2, 1]);
        let mut after = Vec::new();
        for _ in 0..2 {
            adam.zero_grad();
            let loss = fc.forward(&x).mse_loss(&y, tch::Reduction::Mean);
            loss.backward();
            adam.step();
            after.push((values(&fc.ws), values(fc.bs.as_ref().unwrap())));
        }
        // Step 1 from the formulas: m̂ = g, v̂ = g², so Δ = −lr·g/(|g| + 1e-8).
        let close =
            |a: &[f32], b: &[f64]| a.iter().zip(b).all(|(x, y)| (*x as f64 - y).abs() < 1e-6);
        assert!(close(&after[0].0, &[0.6, -0.9]), "{:?}", after[0]);
        assert!(close(&after[0].1, &[0.2]), "{:?}", after[0]);
        // Step 2 by hand: w = [0.6, -0.9], b = 0.2: out = [-1.0, -0.85], r = [-2.0, -0.85],
        // dW = [-2.0 + 0.85, -4.0 - 0.425] = [-1.15, -4.425], + 2λw = [-1.09, -4.515];
        // db = -2.85. m = 0.9·m₁ + 0.1·g, v = 0.999·v₁ + 0.001·g², with m₁ = 0.1·g₁,
        // v₁ = 0.001·g₁²; Δ = −lr/(1−0.9²) · m / (√v/√(1−0.999²) + ε).
        let step2 = |g1: f64, g2: f64| {
            let m = 0.9 * 0.1 * g1 + 0.1 * g2;
            let v = 0.999 * 0.001 * g1 * g1 + 0.001 * g2 * g2;
            -0.1 / (1.0 - 0.81) * m / (v.sqrt() / (1.0f64 - 0.998001).sqrt() + 1e-8)
        };
        let w2 = [0.6 + step2(-1.45, -1.09), -0.9 + step2(-5.35, -4.515)];
        let b2 = [0.2 + step2(-3.3, -2.85)];
        assert!(close(&after[1].0, &w2), "{:?} vs {w2:?}", after[1]);
        assert!(close(&after[1].1, &b2), "{:?} vs {b2:?}", after[1]);
        // And the numbers the PyTorch code above prints.
        assert!(
            close(&after[1].0, &[0.698_278_78, -0.800_796_03]),
            "{:?}",
            after[1]
        );
        assert!(close(&after[1].1, &[0.299_352_88]), "{:?}", after[1]);
        assert_eq!(adam.step_count(), 2);
    }

    #[test]
    fn l2_acts_on_weights_only() {
        // Zero data gradient: only the L2 term 2λw moves anything.
        let (vs, fc) = tiny();
        let mut adam = Adam::new(&vs, AdamConfig::default().with_lr(0.01).with_l2(1.0)).unwrap();
        let x = Tensor::from_slice(&[1.0f32, 2.0]).view([1, 2]);
        adam.zero_grad();
        (fc.forward(&x) * 0.0).sum(Kind::Float).backward();
        adam.step();
        // w moves against sign(w) by lr; the bias stays.
        assert!(
            close_vec(&values(&fc.ws), &[0.49, -0.99]),
            "{:?}",
            values(&fc.ws)
        );
        assert_eq!(values(fc.bs.as_ref().unwrap()), [0.1]);
        assert_eq!(adam.l2_variable_names(), ["fc.weight"]);
    }

    fn close_vec(a: &[f32], b: &[f32]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
    }

    #[test]
    fn l2_skips_biases_and_batch_norm_of_resnet() {
        let vs = nn::VarStore::new(Device::Cpu);
        let _net = crate::model::ResNet18Config::default().init(&vs.root());
        let adam = Adam::new(&vs, AdamConfig::default()).unwrap();
        let l2 = adam.l2_variable_names();
        // 20 convolutions (17 + 3 downsample) and the fc layer.
        assert_eq!(l2.len(), 21, "{l2:?}");
        assert!(
            l2.iter()
                .all(|n| n.contains("conv") || n.contains("downsample.0") || *n == "fc.weight")
        );
        // Running statistics are not optimised; every trainable variable is.
        assert_eq!(adam.variable_names().len(), vs.trainable_variables().len());
        assert!(!adam.variable_names().iter().any(|n| n.contains("running")));
    }

    #[test]
    fn state_round_trips_and_is_checked() {
        let (vs, fc) = tiny();
        let mut adam = Adam::new(&vs, AdamConfig::default().with_lr(0.1)).unwrap();
        let x = Tensor::from_slice(&[1.0f32, 2.0]).view([1, 2]);
        adam.zero_grad();
        fc.forward(&x).sum(Kind::Float).backward();
        adam.step();
        let state: BTreeMap<_, _> = adam.export_state().into_iter().collect();
        assert_eq!(
            state.keys().collect::<Vec<_>>(),
            [
                "adam.m.fc.bias",
                "adam.m.fc.weight",
                "adam.step",
                "adam.v.fc.bias",
                "adam.v.fc.weight"
            ]
        );
        let (vs2, _fc2) = tiny();
        let mut other = Adam::new(&vs2, AdamConfig::default().with_lr(0.1)).unwrap();
        other.import_state(&state).unwrap();
        assert_eq!(other.step_count(), 1);
        for (a, b) in adam.export_state().iter().zip(other.export_state()) {
            assert!(a.1.equal(&b.1), "{}", a.0);
        }
        let mut bad: BTreeMap<_, _> = adam.export_state().into_iter().collect();
        bad.insert(
            "adam.m.fc.weight".into(),
            Tensor::zeros([2, 1], (Kind::Float, Device::Cpu)),
        );
        let e = other.import_state(&bad).unwrap_err().to_string();
        assert!(
            e.contains("adam.m.fc.weight") && e.contains("[2, 1]") && e.contains("[1, 2]"),
            "{e}"
        );
        let mut missing = state;
        missing.remove("adam.v.fc.bias");
        let e = other.import_state(&missing).unwrap_err().to_string();
        assert!(e.contains("adam.v.fc.bias"), "{e}");
    }

    #[test]
    fn invalid_hyper_parameters_are_refused() {
        let vs = nn::VarStore::new(Device::Cpu);
        assert!(Adam::new(&vs, AdamConfig::default().with_lr(0.0)).is_err());
        assert!(Adam::new(&vs, AdamConfig::default().with_l2(-1.0)).is_err());
    }
}
