//! Gradient saliency: the vanilla gradient and SmoothGrad, with Captum's semantics.
//!
//! - **Vanilla gradient** (Captum `Saliency`, `abs=True`): the attribution of input element
//!   `j` is `|∂f(x) / ∂x_j|`, the absolute gradient of the output (not gradient × input).
//! - **SmoothGrad** (Captum `NoiseTunnel(Saliency)`, `nt_type="smoothgrad"`): the mean of the
//!   vanilla attributions at `samples` noisy copies `x + ε`, `ε ~ N(0, σ²)` per element,
//!   unclipped. Here σ is given as a fraction of the input range ([-1, 1], width 2):
//!   `σ = stdev_fraction · 2`. The noise comes from a ChaCha8 generator keyed by the seed and
//!   the image's key (its dataset frame index, or its position in the batch), so an image gets
//!   the same noise whatever else is explained with it and however the points are batched.
//!
//! Points (images, or noisy samples of images) are evaluated `batch` at a time, one forward
//! and one backward pass per batch; gradients are taken with respect to the inputs only.
//!
//! ## Reference
//!
//! - K. Simonyan, A. Vedaldi, A. Zisserman, "Deep Inside Convolutional Networks: Visualising
//!   Image Classification Models and Saliency Maps", ICLR workshop 2014,
//!   [arXiv:1312.6034](https://arxiv.org/abs/1312.6034).
//! - D. Smilkov, N. Thorat, B. Kim, F. Viégas, M. Wattenberg, "SmoothGrad: removing noise by
//!   adding noise", 2017, [arXiv:1706.03825](https://arxiv.org/abs/1706.03825) (σ of 10–20 %
//!   of the input range; the default here is 15 %).

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use tch::Tensor;

use crate::error::{NnError, Result};
use steerlab_spec::saliency::{SmoothGradOptions, check_smoothgrad};

use crate::saliency::integrated_gradients::{
    check_batch, check_batch_shape, first_non_finite, weighted_gradients,
};

/// Width of the model's input range [-1, 1], the unit of SmoothGrad's σ fraction.
pub const INPUT_RANGE: f64 = 2.0;

/// The absolute gradients `|∇f(x)|` of every image; see the module docs.
///
/// Errors: an empty or non-float batch, `batch = 0`, a non-finite gradient (naming the image's
/// position, from 0), or a libtorch error.
///
/// # Shapes
/// - `xs`: `[N, …]`, float
/// - `f`: `[B, …] → [B]` or `[B, 1]`
/// - output: same shape as `xs`
pub fn vanilla_gradient<F>(f: F, xs: &Tensor, batch: usize) -> Result<Tensor>
where
    F: Fn(&Tensor) -> Tensor,
{
    check_batch_shape("inputs", xs)?;
    check_batch(batch)?;
    let n = xs.size()[0];
    let mut parts = Vec::new();
    let mut start = 0;
    while start < n {
        let len = (batch as i64).min(n - start);
        let points = xs
            .narrow(0, start, len)
            .detach()
            .copy()
            .set_requires_grad(true);
        let ones = Tensor::ones([len], (xs.kind(), xs.device()));
        parts.push(weighted_gradients(&f, &points, &ones)?.abs());
        start += len;
    }
    let grads = Tensor::cat(&parts, 0);
    if let Some(i) = first_non_finite(&grads)? {
        return Err(non_finite("gradient", i));
    }
    Ok(grads)
}

/// SmoothGrad of every image: the mean of `|∇f(x + ε)|` over noisy samples; see the module
/// docs. `keys[i]` keys the noise of image `i` (e.g. its frame index).
///
/// Errors as [`vanilla_gradient`], plus bad options or `keys` of the wrong length.
///
/// # Shapes
/// - `xs`: `[N, …]`, float; `keys`: N values
/// - output: same shape as `xs`
pub fn smoothgrad<F>(f: F, xs: &Tensor, keys: &[u64], opts: &SmoothGradOptions) -> Result<Tensor>
where
    F: Fn(&Tensor) -> Tensor,
{
    check_batch_shape("inputs", xs)?;
    check_batch(opts.batch)?;
    check_smoothgrad(opts.samples, opts.stdev_fraction)?;
    let size = xs.size();
    let n = size[0] as usize;
    if keys.len() != n {
        return Err(NnError::InputShape {
            name: "smoothgrad image keys".into(),
            expected: vec![n as i64],
            found: vec![keys.len() as i64],
        });
    }
    let per_image: usize = size[1..].iter().product::<i64>() as usize;
    let sigma = opts.stdev_fraction * INPUT_RANGE;
    let xs = xs.detach();
    let mut sums = xs.zeros_like();
    let total = n * opts.samples;
    let mut rng: Option<(usize, ChaCha8Rng)> = None;
    let mut start = 0;
    while start < total {
        let end = (start + opts.batch).min(total);
        let mut noise = vec![0f32; (end - start) * per_image];
        for (p, chunk) in (start..end).zip(noise.chunks_mut(per_image)) {
            let i = p / opts.samples;
            if rng.as_ref().is_none_or(|(j, _)| *j != i) {
                rng = Some((i, noise_rng(opts.seed, keys[i])));
            }
            if let Some((_, r)) = rng.as_mut() {
                fill_normal(r, sigma, chunk);
            }
        }
        let image: Vec<i64> = (start..end).map(|p| (p / opts.samples) as i64).collect();
        let image = Tensor::from_slice(&image).to_device(xs.device());
        let mut shape = size.clone();
        shape[0] = (end - start) as i64;
        let noise = Tensor::from_slice(&noise)
            .to_device(xs.device())
            .to_kind(xs.kind())
            .reshape(shape.as_slice());
        let points = (xs.index_select(0, &image) + noise).set_requires_grad(true);
        let ones = Tensor::ones([shape[0]], (xs.kind(), xs.device()));
        let grads = weighted_gradients(&f, &points, &ones)?.abs();
        let _ = tch::no_grad(|| sums.f_index_add_(0, &image, &grads))
            .map_err(|e| NnError::torch("accumulating SmoothGrad gradients", e))?;
        start = end;
    }
    let mean = sums / opts.samples as f64;
    if let Some(i) = first_non_finite(&mean)? {
        return Err(non_finite("gradient", i));
    }
    Ok(mean)
}

fn non_finite(what: &str, image: usize) -> NnError {
    NnError::NonFiniteAttribution {
        method: "saliency".into(),
        image,
        what: what.into(),
    }
}

/// The noise generator of image `key` under `seed` (ChaCha8, 32-byte key
/// `seed ‖ key ‖ "smoothgr"`).
fn noise_rng(seed: u64, key: u64) -> ChaCha8Rng {
    let mut k = [0u8; 32];
    k[..8].copy_from_slice(&seed.to_le_bytes());
    k[8..16].copy_from_slice(&key.to_le_bytes());
    k[16..24].copy_from_slice(b"smoothgr");
    ChaCha8Rng::from_seed(k)
}

/// Fills `out` with N(0, σ²) samples (Box–Muller on 24-bit uniforms).
fn fill_normal(rng: &mut ChaCha8Rng, sigma: f64, out: &mut [f32]) {
    const SCALE: f64 = 1.0 / (1u64 << 24) as f64;
    for pair in out.chunks_mut(2) {
        let bits = rng.next_u64();
        // u1 in (0, 1] (no log of 0), u2 in [0, 1).
        let u1 = ((bits >> 40) as f64 + 1.0) * SCALE;
        let u2 = ((bits >> 16) & 0xFF_FFFF) as f64 * SCALE;
        let r = sigma * (-2.0 * u1.ln()).sqrt();
        let t = std::f64::consts::TAU * u2;
        pair[0] = (r * t.cos()) as f32;
        if let Some(second) = pair.get_mut(1) {
            *second = (r * t.sin()) as f32;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    /// Sum of `xs` along every dimension but the first, as f64 per image.
    fn per_image_sum(xs: &Tensor) -> Vec<f64> {
        let n = xs.size()[0];
        Vec::<f64>::try_from(xs.to_kind(Kind::Double).reshape([n, -1]).sum_dim_intlist(
            1,
            false,
            Kind::Double,
        ))
        .unwrap()
    }

    fn cubic(z: &Tensor) -> Tensor {
        // f(z) = Σ z³ / 3, ∇f = z²
        (z * z * z / 3.0)
            .flatten(1, -1)
            .sum_dim_intlist(1, false, Kind::Float)
    }

    #[test]
    fn vanilla_gradient_is_the_absolute_gradient() {
        let xs = Tensor::randn([5, 3, 4, 6], (Kind::Float, Device::Cpu));
        let f = |z: &Tensor| {
            (z * -2.0)
                .flatten(1, -1)
                .sum_dim_intlist(1, false, Kind::Float)
        };
        for batch in [1, 2, 5, 8] {
            let g = vanilla_gradient(f, &xs, batch).unwrap();
            assert!(
                g.allclose(&(xs.ones_like() * 2.0), 1e-6, 1e-6, false),
                "batch {batch}"
            );
        }
        let g = vanilla_gradient(cubic, &xs, 3).unwrap();
        assert!(g.allclose(&(&xs * &xs), 1e-5, 1e-6, false));
    }

    #[test]
    fn smoothgrad_averages_noisy_gradients_reproducibly() {
        let xs = Tensor::zeros([2, 1, 50, 50], (Kind::Float, Device::Cpu));
        let opts = SmoothGradOptions {
            samples: 8,
            stdev_fraction: 0.25,
            batch: 3,
            seed: 7,
        };
        // ∇f = z², so E|∇f(0 + ε)| = σ² = (0.25 · 2)² = 0.25.
        let sg = smoothgrad(cubic, &xs, &[0, 1], &opts).unwrap();
        let means: Vec<f64> = per_image_sum(&sg).iter().map(|s| s / 2500.0).collect();
        for m in &means {
            assert!((m - 0.25).abs() < 0.02, "{means:?}");
        }
        // Same seed and keys, other batching: the same result; another seed: different.
        let again = smoothgrad(
            cubic,
            &xs,
            &[0, 1],
            &SmoothGradOptions { batch: 16, ..opts },
        )
        .unwrap();
        assert!(sg.allclose(&again, 1e-6, 1e-7, false));
        let other =
            smoothgrad(cubic, &xs, &[0, 1], &SmoothGradOptions { seed: 8, ..opts }).unwrap();
        assert!(!sg.allclose(&other, 1e-6, 1e-7, false));
        // An image's noise depends on its key only: image keyed 1 alone equals image 1 above.
        let alone = smoothgrad(cubic, &xs.narrow(0, 1, 1), &[1], &opts).unwrap();
        assert!(alone.allclose(&sg.narrow(0, 1, 1), 1e-6, 1e-7, false));
        // σ = 0 is the vanilla gradient.
        let x = Tensor::randn([2, 1, 5, 5], (Kind::Float, Device::Cpu));
        let zero = SmoothGradOptions {
            stdev_fraction: 0.0,
            ..opts
        };
        let sg0 = smoothgrad(cubic, &x, &[0, 1], &zero).unwrap();
        assert!(sg0.allclose(&vanilla_gradient(cubic, &x, 4).unwrap(), 1e-6, 1e-7, false));
    }

    #[test]
    fn smoothgrad_refuses_bad_options() {
        let xs = Tensor::zeros([2, 1, 5, 5], (Kind::Float, Device::Cpu));
        let ok = SmoothGradOptions {
            samples: 2,
            stdev_fraction: 0.1,
            batch: 2,
            seed: 0,
        };
        assert!(
            smoothgrad(cubic, &xs, &[0], &ok).is_err(),
            "wrong key count"
        );
        for bad in [
            SmoothGradOptions { samples: 0, ..ok },
            SmoothGradOptions {
                stdev_fraction: -0.1,
                ..ok
            },
            SmoothGradOptions {
                stdev_fraction: f64::NAN,
                ..ok
            },
            SmoothGradOptions { batch: 0, ..ok },
        ] {
            assert!(smoothgrad(cubic, &xs, &[0, 1], &bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn normal_samples_have_the_right_moments() {
        let mut rng = noise_rng(1, 2);
        let mut v = vec![0f32; 100_001];
        fill_normal(&mut rng, 0.3, &mut v);
        let n = v.len() as f64;
        let mean = v.iter().map(|&x| x as f64).sum::<f64>() / n;
        let var = v.iter().map(|&x| (x as f64 - mean).powi(2)).sum::<f64>() / n;
        assert!(mean.abs() < 0.005, "{mean}");
        assert!((var.sqrt() - 0.3).abs() < 0.005, "{}", var.sqrt());
    }
}
