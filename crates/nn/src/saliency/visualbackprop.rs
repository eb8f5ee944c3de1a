//! VisualBackProp for PilotNet: which input pixels feed the most active feature maps.
//!
//! For each image, in evaluation mode and without gradients:
//!
//! 1. the post-activation feature maps of `conv1`..`conv5` are averaged over their channels
//!    (`[1, h, w]` per layer) and each average is scaled to [0, 1] (min–max per image; a
//!    constant average becomes all ones, neutral in the products);
//! 2. from the deepest layer up, the running mask is scaled up to the size of the next
//!    shallower layer by a transposed convolution with that layer's kernel size and stride,
//!    all-ones weights and no bias (output padding makes up the rows and columns a strided
//!    convolution dropped), and multiplied point-wise with that layer's average;
//! 3. the mask after `conv1` is scaled up the same way to the 66×200 input and scaled to
//!    [0, 1].
//!
//! The per-layer [0, 1] scaling of step 1 is this implementation's addition: the paper's
//! networks use ReLU (non-negative averages), while PilotNet's default ELU can make an average
//! negative, and a product of negative averages would mark pixels as salient. For a ReLU
//! network whose averages reach 0 it only rescales each factor.
//!
//! ## Reference
//!
//! M. Bojarski, A. Choromanska, K. Choromanski, B. Firner, L. Jackel, U. Muller, K. Zieba,
//! "VisualBackProp: efficient visualization of CNNs for autonomous driving", ICRA 2018,
//! [arXiv:1611.05418](https://arxiv.org/abs/1611.05418).

use tch::{Kind, Tensor};

use crate::error::{NnError, Result};
use crate::model::pilotnet::PILOTNET_CONVS;
use crate::model::{Arch, INPUT_HEIGHT, INPUT_WIDTH, SteeringModel};
use crate::saliency::integrated_gradients::check_batch;

/// The VisualBackProp masks of a batch of images, each in [0, 1]; see the module docs.
///
/// Errors: a ResNet-18 model ([`NnError::UnsupportedMethod`]), a badly shaped input,
/// `batch = 0`, or a non-finite mask (naming the image's position, from 0).
///
/// # Shapes
/// - `xs`: `[N, 3, 66, 200]`, float in [-1, 1], on the model's device
/// - output: `[N, 66, 200]`, float in [0, 1]
pub fn visualbackprop(model: &SteeringModel, xs: &Tensor, batch: usize) -> Result<Tensor> {
    if model.arch() != Arch::PilotNet {
        return Err(unsupported(model.arch()));
    }
    SteeringModel::check_input(xs)?;
    check_batch(batch)?;
    let n = xs.size()[0];
    let mut parts = Vec::new();
    let mut start = 0;
    while start < n {
        let len = (batch as i64).min(n - start);
        let chunk = xs.narrow(0, start, len);
        let mask = tch::no_grad(|| -> Result<Tensor> {
            let maps = model
                .pilotnet_feature_maps(&chunk)
                .ok_or_else(|| unsupported(model.arch()))?;
            let averages: Vec<Tensor> = maps
                .iter()
                .map(|m| unit_range(&m.mean_dim(1, true, Kind::Float))) // [B, 1, h, w]
                .collect();
            let mut mask = averages[4].shallow_clone(); // [B, 1, 1, 18]
            for layer in (0..4).rev() {
                let target = averages[layer].size();
                mask = upscale(&mask, PILOTNET_CONVS[layer + 1], [target[2], target[3]])?
                    * &averages[layer];
            }
            let mask = upscale(&mask, PILOTNET_CONVS[0], [INPUT_HEIGHT, INPUT_WIDTH])?; // [B, 1, 66, 200]
            Ok(unit_range(&mask).squeeze_dim(1)) // [B, 66, 200]
        })?;
        parts.push(mask);
        start += len;
    }
    let masks = Tensor::cat(&parts, 0);
    let ok = Vec::<bool>::try_from(masks.isfinite().reshape([n, -1]).all_dim(1, false))
        .map_err(|e| NnError::torch("checking VisualBackProp masks", e))?;
    if let Some(i) = ok.iter().position(|ok| !ok) {
        return Err(NnError::NonFiniteAttribution {
            method: "visualbackprop".into(),
            image: i,
            what: "mask".into(),
        });
    }
    Ok(masks)
}

fn unsupported(arch: Arch) -> NnError {
    NnError::UnsupportedMethod {
        method: "visualbackprop".into(),
        arch,
        reason: "it needs PilotNet's plain convolution stack; use ig, gradient or smoothgrad"
            .into(),
    }
}

/// Scales each image of `xs` to [0, 1] (min–max over all its elements); a constant image
/// becomes all ones.
///
/// # Shapes
/// - `xs`: `[B, 1, h, w]`; output: same
fn unit_range(xs: &Tensor) -> Tensor {
    let lo = xs.amin([1, 2, 3], true); // [B, 1, 1, 1]
    let hi = xs.amax([1, 2, 3], true);
    let range = &hi - &lo;
    let scaled = (xs - &lo) / range.clamp_min(f64::from(f32::MIN_POSITIVE));
    scaled.where_self(&range.gt(0.0), &xs.ones_like())
}

/// The transposed convolution that undoes a valid convolution of square kernel `k` and stride
/// `s` in size: all-ones `k×k` weights, output padding so that the output is `target`.
///
/// # Shapes
/// - `mask`: `[B, 1, h, w]`; output: `[B, 1, target[0], target[1]]`
fn upscale(mask: &Tensor, (k, s): (i64, i64), target: [i64; 2]) -> Result<Tensor> {
    let size = mask.size();
    let base = [(size[2] - 1) * s + k, (size[3] - 1) * s + k];
    let pad = [target[0] - base[0], target[1] - base[1]];
    if pad.iter().any(|&p| !(0..s.max(1)).contains(&p)) {
        return Err(NnError::InputShape {
            name: format!("VisualBackProp upscaling ({k}×{k}, stride {s}) of a mask"),
            expected: vec![size[0], 1, target[0], target[1]],
            found: vec![size[0], 1, base[0], base[1]],
        });
    }
    let ones = Tensor::ones([1, 1, k, k], (mask.kind(), mask.device()));
    Ok(mask.conv_transpose2d(&ones, None::<Tensor>, [s, s], [0, 0], pad, 1, [1, 1]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    #[test]
    fn upscaling_restores_each_layers_size() {
        // conv sizes: 66×200 → 31×98 → 14×47 → 5×22 → 3×20 → 1×18
        let sizes = [[66, 200], [31, 98], [14, 47], [5, 22], [3, 20], [1, 18]];
        for layer in 0..5 {
            let [h, w] = sizes[layer + 1];
            let m = Tensor::ones([2, 1, h, w], (Kind::Float, Device::Cpu));
            let up = upscale(&m, PILOTNET_CONVS[layer], sizes[layer]).unwrap();
            assert_eq!(up.size(), [2, 1, sizes[layer][0], sizes[layer][1]]);
        }
        // A target the deconvolution cannot reach is an error, not a panic.
        let m = Tensor::ones([1, 1, 1, 18], (Kind::Float, Device::Cpu));
        assert!(upscale(&m, (3, 1), [5, 20]).is_err());
    }

    #[test]
    fn deconvolution_spreads_a_point_over_its_receptive_field() {
        // One active unit of a 3×3 stride-1 layer lights the 3×3 input window it sees.
        let m = Tensor::zeros([1, 1, 1, 18], (Kind::Float, Device::Cpu));
        let _ = m.get(0).get(0).get(0).get(5).fill_(1.0);
        let up = upscale(&m, (3, 1), [3, 20]).unwrap();
        let v = Vec::<f32>::try_from(up.flatten(0, -1)).unwrap();
        for r in 0..3 {
            for c in 0..20 {
                let want = if (5..8).contains(&c) { 1.0 } else { 0.0 };
                assert_eq!(v[r * 20 + c], want, "row {r} col {c}");
            }
        }
    }

    #[test]
    fn unit_range_scales_each_image_and_keeps_constants_neutral() {
        let xs =
            Tensor::from_slice(&[-2.0f32, 0.0, 2.0, 6.0, 5.0, 5.0, 5.0, 5.0]).view([2, 1, 2, 2]);
        let v = Vec::<f32>::try_from(unit_range(&xs).flatten(0, -1)).unwrap();
        assert_eq!(v, [0.0, 0.25, 0.5, 1.0, 1.0, 1.0, 1.0, 1.0]);
    }
}
