//! Integrated Gradients over any differentiable function of a batch of images, with the
//! completeness check.
//!
//! For an input `x`, a baseline `x′` and a scalar function `f` (here the steering output in
//! degrees), the attribution of input element `j` is
//!
//! ```text
//! IG_j(x) = (x_j − x′_j) · ∫₀¹ ∂f(x′ + α (x − x′)) / ∂x_j dα
//!         ≈ (x_j − x′_j) · Σ_k w_k ∂f(x′ + α_k (x − x′)) / ∂x_j
//! ```
//!
//! with the points `α_k` and weights `w_k` of a [`Integration`](steerlab_spec::saliency::Integration) rule (Captum's conventions).
//! **Completeness**: `Σ_j IG_j(x) = f(x) − f(x′)` for the exact integral; the gap
//! `δ = Σ_j IG_j − (f(x) − f(x′))` measures the quadrature error ([`Completeness`]).
//!
//! The `n · steps` interpolation points of `n` images are evaluated `batch` at a time, in one
//! forward and one backward pass per batch (a batch may hold the points of several images).
//! Gradients are taken with respect to the interpolated inputs only
//! ([`tch::Tensor::f_run_backward`], like `torch.autograd.grad`): no gradient is computed for or
//! accumulated into any model variable.
//!
//! ## Reference
//!
//! M. Sundararajan, A. Taly, Q. Yan, "Axiomatic Attribution for Deep Networks", ICML 2017,
//! [arXiv:1703.01365](https://arxiv.org/abs/1703.01365).

use tch::{Kind, Tensor};

use serde::{Deserialize, Serialize};
use steerlab_spec::saliency::IgOptions;

use crate::error::{NnError, Result};

pub(crate) use steerlab_spec::saliency::check_batch;

/// How far the attributions of each image are from completeness.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Completeness {
    /// `f(x′)` per image: the function at the baseline (degrees for the steering models).
    pub f_baseline: Vec<f64>,
    /// `δ = Σ attributions − (f(x) − f(x′))` per image (degrees for the steering models).
    pub delta: Vec<f64>,
    /// `|δ| / |f(x) − f(x′)|` per image; `None` where `f(x) = f(x′)`.
    pub delta_rel: Vec<Option<f64>>,
}

impl Completeness {
    /// The gaps of `attributions` given `f(x)` and `f(x′)`; sums are taken in f64.
    ///
    /// # Shapes
    /// - `attributions`: `[N, …]`; `f_x`, `f_baseline`: N values each
    pub fn of(attributions: &Tensor, f_x: &[f64], f_baseline: &[f64]) -> Result<Self> {
        let n = attributions.size().first().copied().unwrap_or(0);
        let sums = attributions
            .to_kind(Kind::Double)
            .reshape([n, -1])
            .sum_dim_intlist(1, false, Kind::Double);
        let sums = Vec::<f64>::try_from(&sums)
            .map_err(|e| NnError::torch("reading attribution sums", e))?;
        if sums.len() != f_x.len() || f_x.len() != f_baseline.len() {
            return Err(NnError::InputShape {
                name: "completeness values".into(),
                expected: vec![n, n, n],
                found: vec![sums.len() as i64, f_x.len() as i64, f_baseline.len() as i64],
            });
        }
        let mut delta = Vec::with_capacity(sums.len());
        let mut delta_rel = Vec::with_capacity(sums.len());
        for ((s, fx), fb) in sums.iter().zip(f_x).zip(f_baseline) {
            let d = s - (fx - fb);
            delta.push(d);
            let gap = (fx - fb).abs();
            delta_rel.push((gap > 0.0).then(|| d.abs() / gap));
        }
        Ok(Self {
            f_baseline: f_baseline.to_vec(),
            delta,
            delta_rel,
        })
    }

    /// Mean of `|δ|` over the images (0 for none).
    pub fn mean_abs_delta(&self) -> f64 {
        mean(self.delta.iter().map(|d| d.abs()))
    }

    /// Mean of the relative gaps over the images where it is defined (`None` if nowhere).
    pub fn mean_delta_rel(&self) -> Option<f64> {
        let defined: Vec<f64> = self.delta_rel.iter().flatten().copied().collect();
        (!defined.is_empty()).then(|| mean(defined.into_iter()))
    }

    /// Largest relative gap (`None` if defined nowhere).
    pub fn max_delta_rel(&self) -> Option<f64> {
        self.delta_rel.iter().flatten().copied().reduce(f64::max)
    }
}

fn mean(xs: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = xs.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 { 0.0 } else { s / n as f64 }
}

/// What [`integrated_gradients`] returns.
#[derive(Debug)]
pub struct IgOutput {
    /// The attributions, in units of `f` (degrees for the steering models).
    ///
    /// # Shapes
    /// `[N, …]`, the inputs' shape, kind and device.
    pub attributions: Tensor,
    /// `f(x)` per image.
    pub f_x: Vec<f64>,
    /// `f(x′)`, `δ` and `δ / |f(x) − f(x′)|` per image.
    pub completeness: Completeness,
}

/// Integrated Gradients of `f` at `inputs` against `baselines`; see the module docs.
///
/// `f` maps a batch of images to one scalar per image (`[B]` or `[B, 1]`) and must treat the
/// images of a batch independently (evaluation mode: no batch statistics, no dropout). Errors:
/// shapes that differ or are empty, bad options, a non-finite output or gradient (naming the
/// image's position in `inputs`, from 0), or a libtorch error (e.g. `f` not differentiable).
///
/// # Shapes
/// - `inputs`: `[N, …]`, float, N ≥ 1
/// - `baselines`: same shape as `inputs`
/// - `f`: `[B, …] → [B]` or `[B, 1]`
/// - `attributions`: same shape as `inputs`
pub fn integrated_gradients<F>(
    f: F,
    inputs: &Tensor,
    baselines: &Tensor,
    opts: &IgOptions,
) -> Result<IgOutput>
where
    F: Fn(&Tensor) -> Tensor,
{
    opts.validate()?;
    check_batch_shape("inputs", inputs)?;
    if baselines.size() != inputs.size() {
        return Err(NnError::InputShape {
            name: "baselines".into(),
            expected: inputs.size(),
            found: baselines.size(),
        });
    }
    let (alphas, weights) = opts.integration.points_and_weights(opts.steps)?;
    let n = inputs.size()[0] as usize;
    let steps = opts.steps;
    let device = inputs.device();
    let inputs = inputs.detach();
    let baselines = baselines.detach().to_kind(inputs.kind());
    let diff = &inputs - &baselines; // [N, …]
    let mut sum_grads = inputs.zeros_like(); // [N, …]: Σ_k w_k ∇f(x′ + α_k (x − x′))
    let mut point_shape = inputs.size();
    let total = n * steps;
    let mut start = 0;
    while start < total {
        let end = (start + opts.batch).min(total);
        let image: Vec<i64> = (start..end).map(|p| (p / steps) as i64).collect();
        let alpha: Vec<f32> = (start..end).map(|p| alphas[p % steps] as f32).collect();
        let weight: Vec<f32> = (start..end).map(|p| weights[p % steps] as f32).collect();
        let image = Tensor::from_slice(&image).to_device(device);
        point_shape[0] = (end - start) as i64;
        let mut scalar_shape = vec![1i64; point_shape.len()];
        scalar_shape[0] = -1;
        let alpha = Tensor::from_slice(&alpha)
            .to_device(device)
            .to_kind(inputs.kind())
            .reshape(scalar_shape.as_slice());
        let points = (baselines.index_select(0, &image) + alpha * diff.index_select(0, &image))
            .set_requires_grad(true); // [B, …]
        let weight = Tensor::from_slice(&weight)
            .to_device(device)
            .to_kind(inputs.kind());
        let grads = weighted_gradients(&f, &points, &weight)?; // [B, …]
        let _ = tch::no_grad(|| sum_grads.f_index_add_(0, &image, &grads))
            .map_err(|e| NnError::torch("accumulating IG gradients", e))?;
        start = end;
    }
    let first_bad = first_non_finite(&sum_grads)?;
    if let Some(i) = first_bad {
        return Err(NnError::NonFiniteAttribution {
            method: "ig".into(),
            image: i,
            what: "gradient".into(),
        });
    }
    let attributions = &diff * &sum_grads;
    let f_x = outputs(&f, &inputs, opts.batch, "model output")?;
    let f_baseline = outputs(&f, &baselines, opts.batch, "model output at the baseline")?;
    let completeness = Completeness::of(&attributions, &f_x, &f_baseline)?;
    Ok(IgOutput {
        attributions,
        f_x,
        completeness,
    })
}

/// Checks a float batch `[N ≥ 1, …]`.
pub(crate) fn check_batch_shape(name: &str, xs: &Tensor) -> Result<()> {
    let size = xs.size();
    if size.is_empty() || size[0] < 1 || !xs.is_floating_point() {
        return Err(NnError::InputShape {
            name: format!("{name} ({:?})", xs.kind()),
            expected: vec![-1],
            found: size,
        });
    }
    Ok(())
}

/// `w_b ∇f(z_b)` for every point of a batch, in one forward and one backward pass.
///
/// # Shapes
/// - `points`: `[B, …]`, requires grad; `weight`: `[B]`
/// - output: `[B, …]`
pub(crate) fn weighted_gradients<F>(f: &F, points: &Tensor, weight: &Tensor) -> Result<Tensor>
where
    F: Fn(&Tensor) -> Tensor,
{
    let b = points.size()[0];
    tch::with_grad(|| {
        let out = f(points);
        if out.numel() != b as usize {
            return Err(NnError::InputShape {
                name: "function output".into(),
                expected: vec![b],
                found: out.size(),
            });
        }
        let objective = (out.reshape([b]).to_kind(weight.kind()) * weight).sum(weight.kind());
        let mut grads = Tensor::f_run_backward(&[objective], &[points], false, false)
            .map_err(|e| NnError::torch("computing input gradients", e))?;
        grads.pop().ok_or_else(|| NnError::InputShape {
            name: "input gradients".into(),
            expected: points.size(),
            found: vec![],
        })
    })
}

/// `f` of every image, `batch` at a time, without gradients; errors on a non-finite value.
pub(crate) fn outputs<F>(f: &F, xs: &Tensor, batch: usize, what: &str) -> Result<Vec<f64>>
where
    F: Fn(&Tensor) -> Tensor,
{
    let n = xs.size()[0];
    let mut values = Vec::with_capacity(n as usize);
    let mut start = 0;
    while start < n {
        let len = (batch as i64).min(n - start);
        let out = tch::no_grad(|| f(&xs.narrow(0, start, len)));
        if out.numel() != len as usize {
            return Err(NnError::InputShape {
                name: "function output".into(),
                expected: vec![len],
                found: out.size(),
            });
        }
        let v = Vec::<f64>::try_from(out.to_kind(Kind::Double).reshape([len]))
            .map_err(|e| NnError::torch("reading model outputs", e))?;
        values.extend(v);
        start += len;
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(NnError::NonFiniteAttribution {
            method: "saliency".into(),
            image: i,
            what: what.into(),
        });
    }
    Ok(values)
}

/// The first image (position along dim 0) with a NaN or infinite element, if any.
pub(crate) fn first_non_finite(xs: &Tensor) -> Result<Option<usize>> {
    let n = xs.size()[0];
    let ok = xs.isfinite().reshape([n, -1]).all_dim(1, false);
    let ok = Vec::<bool>::try_from(&ok).map_err(|e| NnError::torch("checking finiteness", e))?;
    Ok(ok.iter().position(|ok| !ok))
}

#[cfg(test)]
mod tests {
    use super::*;
    use steerlab_spec::saliency::Integration;
    use tch::Device;

    fn linear(w: &Tensor, b: f64) -> impl Fn(&Tensor) -> Tensor + '_ {
        move |z: &Tensor| {
            (z * w)
                .flatten(1, -1)
                .sum_dim_intlist(1, false, Kind::Float)
                + b
        }
    }

    #[test]
    fn completeness_is_exact_for_a_linear_function() {
        tch::manual_seed(3);
        let w = Tensor::randn([1, 3, 66, 200], (Kind::Float, Device::Cpu));
        let xs = Tensor::rand([3, 3, 66, 200], (Kind::Float, Device::Cpu)) * 2.0 - 1.0;
        let x0 = Tensor::zeros_like(&xs) - 0.5;
        for integration in Integration::ALL {
            for (steps, batch) in [(2, 1), (7, 5), (50, 50), (4, 64)] {
                let opts = IgOptions {
                    steps,
                    integration,
                    batch,
                };
                let out = integrated_gradients(linear(&w, 0.7), &xs, &x0, &opts).unwrap();
                // Every rule except Captum's trapezoid (weights sum to 1 − 1/n) is exact.
                let scale = if integration == Integration::RiemannTrapezoid {
                    1.0 - 1.0 / steps as f64
                } else {
                    1.0
                };
                let want = (&xs - &x0) * &w * scale;
                assert!(out.attributions.allclose(&want, 1e-4, 1e-5, false));
                if scale == 1.0 {
                    for (i, r) in out.completeness.delta_rel.iter().enumerate() {
                        let r = r.unwrap();
                        assert!(r < 1e-4, "{integration} {steps} image {i}: {r}");
                    }
                }
            }
        }
    }

    #[test]
    fn integrated_gradients_of_a_quadratic_match_the_closed_form() {
        // f(z) = Σ z², IG_j = (x_j − x′_j)(x_j + x′_j) = x_j² − x′_j², exact for Gauss–Legendre
        // with ≥ 1 point (the integrand is linear in α).
        let xs = Tensor::rand([2, 3, 4, 5], (Kind::Float, Device::Cpu));
        let x0 = Tensor::rand([2, 3, 4, 5], (Kind::Float, Device::Cpu));
        let f = |z: &Tensor| {
            (z * z)
                .flatten(1, -1)
                .sum_dim_intlist(1, false, Kind::Float)
        };
        let opts = IgOptions {
            steps: 1,
            ..IgOptions::default()
        };
        let out = integrated_gradients(f, &xs, &x0, &opts).unwrap();
        let want = &xs * &xs - &x0 * &x0;
        assert!(out.attributions.allclose(&want, 1e-5, 1e-6, false));
        assert!(out.completeness.mean_abs_delta() < 1e-5);
    }

    #[test]
    fn non_finite_gradients_name_the_image() {
        // √z has an infinite derivative at 0: image 1 has a zero pixel, so with a zero
        // baseline that pixel is 0 on the whole path; images 0 and 2 stay positive.
        let xs = Tensor::rand([3, 1, 2, 2], (Kind::Float, Device::Cpu)) + 0.5;
        let _ = xs.get(1).get(0).get(1).get(1).fill_(0.0);
        let f = |z: &Tensor| {
            z.sqrt()
                .flatten(1, -1)
                .sum_dim_intlist(1, false, Kind::Float)
        };
        let e = integrated_gradients(f, &xs, &xs.zeros_like(), &IgOptions::default()).unwrap_err();
        assert!(
            matches!(e, NnError::NonFiniteAttribution { image: 1, .. }),
            "{e}"
        );
        assert!(e.to_string().contains("image 1"), "{e}");
    }

    #[test]
    fn bad_shapes_and_options_are_refused() {
        let xs = Tensor::rand([2, 3, 4, 5], (Kind::Float, Device::Cpu));
        let f = |z: &Tensor| z.flatten(1, -1).sum_dim_intlist(1, false, Kind::Float);
        let short = Tensor::rand([1, 3, 4, 5], (Kind::Float, Device::Cpu));
        assert!(integrated_gradients(f, &xs, &short, &IgOptions::default()).is_err());
        let zero_batch = IgOptions {
            batch: 0,
            ..IgOptions::default()
        };
        assert!(integrated_gradients(f, &xs, &xs, &zero_batch).is_err());
        let one_step_riemann = IgOptions {
            steps: 1,
            integration: Integration::RiemannMiddle,
            ..IgOptions::default()
        };
        assert!(one_step_riemann.validate().is_err());
        let bytes = Tensor::zeros([2, 3], (Kind::Uint8, Device::Cpu));
        assert!(integrated_gradients(f, &bytes, &bytes, &IgOptions::default()).is_err());
        // A function of the wrong output size.
        let g = |z: &Tensor| z.flatten(0, -1);
        assert!(
            integrated_gradients(g, &xs, &short.repeat([2, 1, 1, 1]), &IgOptions::default())
                .is_err()
        );
    }
}
