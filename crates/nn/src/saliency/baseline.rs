//! Baselines x′ of Integrated Gradients: the "absence of signal" each attribution is measured
//! against, in the model's input space (YUV scaled to [-1, 1] by
//! [`crate::model::normalize_batch`]).
//!
//! ```text
//! black    RGB (0, 0, 0)       → YUV (0, 128, 128)     → input (−1, 0.00392, 0.00392)
//! uniform  RGB (128, 128, 128) → YUV (128, 128, 128)   → input (0.00392, 0.00392, 0.00392)
//! blur     the input itself, Gaussian-blurred per channel (σ = blur_sigma_px, default 5 px)
//! ```
//!
//! The colours go through the dataset's own conversion
//! ([`steerlab_data::color::rgb_to_yuv`], full-range BT.601) and the model's normalisation, so
//! the black baseline is exactly the model input of an all-black prepared frame (the Y plane
//! at −1, the chroma planes at 128/127.5 − 1 ≈ 0.00392, not at −1). The blur baseline uses a
//! separable kernel of radius ⌈3σ⌉ normalised to sum 1 and edge replication at the borders.
//!
//! ## Reference
//!
//! - M. Sundararajan, A. Taly, Q. Yan, "Axiomatic Attribution for Deep Networks", ICML 2017,
//!   [arXiv:1703.01365](https://arxiv.org/abs/1703.01365) (black baseline).
//! - P. Sturmfels, S. Lundberg, S.-I. Lee, "Visualizing the Impact of Feature Attribution
//!   Baselines", Distill 2020, [doi:10.23915/distill.00022](https://doi.org/10.23915/distill.00022)
//!   (blurred and uniform baselines).

use steerlab_data::color::rgb_to_yuv;
use tch::Tensor;

use crate::error::{NnError, Result};
use crate::model::{INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH};

pub use steerlab_spec::saliency::{
    Baseline, DEFAULT_BLUR_SIGMA_PX, MAX_BLUR_SIGMA_PX, check_blur_sigma,
};

/// The baseline inputs of a [`Baseline`] (a trait, so `baseline.of(..)` reads as before the
/// vocabulary moved to `steerlab-spec`).
pub trait BaselineOf {
    /// The baselines of a batch of model inputs; `blur_sigma_px` is used by [`Baseline::Blur`]
    /// only (finite, in (0, [`MAX_BLUR_SIGMA_PX`]]).
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, H, W]`, float in [-1, 1] (H, W ≥ 1; 66×200 for the models)
    /// - output: same shape, kind and device
    fn of(self, xs: &Tensor, blur_sigma_px: f64) -> Result<Tensor>;
}

impl BaselineOf for Baseline {
    /// The baselines of a batch of model inputs; `blur_sigma_px` is used by [`Baseline::Blur`]
    /// only (finite, in (0, [`MAX_BLUR_SIGMA_PX`]]).
    ///
    /// # Shapes
    /// - `xs`: `[batch_size, 3, H, W]`, float in [-1, 1] (H, W ≥ 1; 66×200 for the models)
    /// - output: same shape, kind and device
    fn of(self, xs: &Tensor, blur_sigma_px: f64) -> Result<Tensor> {
        let size = xs.size();
        if size.len() != 4 || size[1] != INPUT_CHANNELS || !xs.is_floating_point() {
            return Err(NnError::InputShape {
                name: format!("baseline input ({:?})", xs.kind()),
                expected: vec![-1, INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH],
                found: size,
            });
        }
        let constant = |rgb: [u8; 3]| {
            let yuv = rgb_to_yuv(rgb).map(|c| c as f64 / 127.5 - 1.0);
            let plane = Tensor::from_slice(&yuv)
                .to_kind(xs.kind())
                .to_device(xs.device())
                .view([1, 3, 1, 1]);
            xs.zeros_like() + plane
        };
        match self {
            Baseline::Black => Ok(constant([0, 0, 0])),
            Baseline::Uniform => Ok(constant([128, 128, 128])),
            Baseline::Blur => gaussian_blur(xs, blur_sigma_px),
        }
    }
}

/// Per-channel separable Gaussian blur with edge replication; see the module docs.
///
/// # Shapes
/// - `xs`: `[batch_size, C, H, W]`, float
/// - output: same shape
fn gaussian_blur(xs: &Tensor, sigma_px: f64) -> Result<Tensor> {
    check_blur_sigma(sigma_px)?;
    let radius = (3.0 * sigma_px).ceil() as i64;
    let taps: Vec<f64> = (-radius..=radius)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma_px * sigma_px)).exp())
        .collect();
    let total: f64 = taps.iter().sum();
    let taps: Vec<f64> = taps.iter().map(|t| t / total).collect();
    let c = xs.size()[1];
    let k = Tensor::from_slice(&taps)
        .to_kind(xs.kind())
        .to_device(xs.device());
    let kh = k.view([1, 1, 1, -1]).repeat([c, 1, 1, 1]); // [C, 1, 1, 2r+1]
    let kv = k.view([1, 1, -1, 1]).repeat([c, 1, 1, 1]); // [C, 1, 2r+1, 1]
    let no_grad = tch::no_grad(|| {
        // Edge replication by `radius` at every border (valid for any radius, unlike
        // reflection).
        let padded = xs.pad([radius, radius, radius, radius], "replicate", None);
        let h = padded.conv2d(&kh, None::<Tensor>, [1, 1], [0, 0], [1, 1], c); // [N, C, H+2r, W]
        h.conv2d(&kv, None::<Tensor>, [1, 1], [0, 0], [1, 1], c) // [N, C, H, W]
    });
    Ok(no_grad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    fn values(t: &Tensor) -> Vec<f32> {
        Vec::<f32>::try_from(t.flatten(0, -1)).unwrap()
    }

    #[test]
    fn black_baseline_is_the_input_of_a_black_rgb_frame() {
        let xs = Tensor::rand([2, 3, 66, 200], (Kind::Float, Device::Cpu));
        let b = Baseline::Black.of(&xs, DEFAULT_BLUR_SIGMA_PX).unwrap();
        assert_eq!(b.size(), xs.size());
        let chroma = 128.0 / 127.5 - 1.0;
        for (c, want) in [(0, -1.0f32), (1, chroma), (2, chroma)] {
            let plane = values(&b.narrow(1, c, 1));
            assert!(plane.iter().all(|v| (v - want).abs() < 1e-7), "plane {c}");
        }
        assert!((chroma - 0.003_921_6).abs() < 1e-7);
        let u = Baseline::Uniform.of(&xs, DEFAULT_BLUR_SIGMA_PX).unwrap();
        assert!(values(&u).iter().all(|v| (v - chroma).abs() < 1e-7));
    }

    #[test]
    fn blur_baseline_keeps_constants_and_smooths_edges() {
        // A constant image stays constant (kernel sums to 1, edges replicated) …
        let flat = Tensor::full([1, 3, 66, 200], 0.3, (Kind::Float, Device::Cpu));
        let b = Baseline::Blur.of(&flat, 5.0).unwrap();
        assert!(b.allclose(&flat, 1e-6, 1e-6, false));
        // … a vertical step edge becomes a ramp whose value at the edge is the mean.
        let step = Tensor::cat(
            &[
                Tensor::full([1, 3, 66, 100], -1.0, (Kind::Float, Device::Cpu)),
                Tensor::full([1, 3, 66, 100], 1.0, (Kind::Float, Device::Cpu)),
            ],
            3,
        );
        let b = Baseline::Blur.of(&step, 5.0).unwrap();
        let row = values(&b.get(0).get(0).get(33));
        assert!(row[0] < -0.999 && row[199] > 0.999);
        assert!(
            row[99].abs() < 0.15 && row[99] < 0.0 && row[100] > 0.0,
            "{}",
            row[99]
        );
        assert!(row.windows(2).all(|p| p[0] <= p[1] + 1e-6), "monotone ramp");
        // Large σ (kernel wider than the image) still works.
        assert!(Baseline::Blur.of(&step, 60.0).is_ok());
        assert!(Baseline::Blur.of(&step, 0.0).is_err());
        assert!(Baseline::Blur.of(&step, f64::NAN).is_err());
    }

    #[test]
    fn baseline_names_round_trip() {
        for b in Baseline::ALL {
            assert_eq!(b.as_str().parse::<Baseline>().unwrap(), b);
            assert_eq!(serde_json::to_string(&b).unwrap(), format!("\"{b}\""));
        }
        let e = "white".parse::<Baseline>().unwrap_err().to_string();
        assert!(e.contains("white") && e.contains("uniform"), "{e}");
    }
}
