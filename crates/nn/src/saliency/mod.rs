//! Saliency maps of the steering models: Integrated Gradients (the paper's method), the vanilla
//! gradient, SmoothGrad and VisualBackProp, per-image maps normalised to sum 1, the mean map
//! over images, and `.npy` output.
//!
//! # Conventions
//!
//! - **What is explained.** `f(x)` is the steering prediction in **degrees** (steering-wheel
//!   degrees, positive = left): the network output × [`SteeringModel::target_scale_deg`],
//!   evaluated in evaluation mode (`forward_t(.., false)`: no dropout, batch-norm running
//!   statistics). Attributions are therefore in degrees too.
//! - **With respect to what.** The model input `x`: the prepared planar YUV frame scaled to
//!   [-1, 1] by [`crate::model::normalize_batch`] (`x = byte / 127.5 − 1`), shape
//!   `[3, 66, 200]`, Y plane first.
//! - **Baselines** of Integrated Gradients ([`Baseline`]): `black` (default) is the model input
//!   of an all-black RGB frame, RGB (0, 0, 0) → YUV (0, 128, 128) → (−1, 0.00392, 0.00392);
//!   `uniform` is mid-grey RGB (128, 128, 128) → 0.00392 in every plane; `blur` is the input
//!   Gaussian-blurred per channel with σ = [`SaliencyConfig::blur_sigma_px`] (default 5 px).
//! - **Methods** ([`Method`]): `ig` — Integrated Gradients with Captum's conventions (50
//!   steps, Gauss–Legendre by default; [`integrated_gradients()`]); `gradient` — the absolute
//!   gradient `|∇f(x)|` (Captum `Saliency`); `smoothgrad` — the mean absolute gradient over 25
//!   noisy copies with σ = 15 % of the input range (Captum `NoiseTunnel` over `Saliency`);
//!   `visualbackprop` — PilotNet only ([`visualbackprop()`]).
//! - **Maps.** A pixel's raw saliency is `Σ_c |attribution_c|` over the three planes (for
//!   VisualBackProp, its mask value), a `[66, 200]` map; each image's map is divided by its
//!   sum so it sums to 1 ([`Explanation::saliency_mass`] keeps the sum). An image whose raw
//!   map is all zero (e.g. a model whose output does not depend on the input) cannot be
//!   normalised: its map stays all zero and its position is listed in
//!   [`Explanation::zero_maps`]; [`mean_map`] leaves such maps out, so the mean map of the
//!   others sums to 1 and each of them counts equally.
//! - **Completeness** (IG only, [`Completeness`]): per image
//!   `δ = Σ attributions − (f(x) − f(x′))` in degrees and `|δ| / |f(x) − f(x′)|`.
//!
//! Every method evaluates its points (IG's interpolation points, SmoothGrad's noisy copies,
//! images) [`SaliencyConfig::batch`] at a time, one forward and one backward pass per batch,
//! on the model's device. Gradients are taken with respect to the input only (like
//! `torch.autograd.grad`): no model variable gets or accumulates a gradient.
//!
//! # Performance
//!
//! Measured with `cargo run --release -p steerlab-nn --example saliency_timing` on a 2-core
//! CPU (libtorch 2 threads, randomly initialised models, 50 Gauss–Legendre steps, batch 50):
//! PilotNet IG about 0.12 s per map (100 maps in 11.6 s), gradient 5 ms, SmoothGrad (25
//! samples) 0.1 s, VisualBackProp 3 ms; ResNet-18 IG about 1.3 s per map. On a machine
//! whose cores are shared with other work, libtorch's OpenMP threads busy-wait and can run
//! 4–7× slower; `OMP_WAIT_POLICY=PASSIVE` in the environment (read when libtorch loads)
//! avoids that.
//!
//! ## Reference
//!
//! - M. Sundararajan, A. Taly, Q. Yan, "Axiomatic Attribution for Deep Networks", ICML 2017,
//!   [arXiv:1703.01365](https://arxiv.org/abs/1703.01365).
//! - N. Kokhlikyan et al., "Captum: A unified and generic model interpretability library for
//!   PyTorch", 2020, [arXiv:2009.07896](https://arxiv.org/abs/2009.07896).
//! - K. Simonyan, A. Vedaldi, A. Zisserman, "Deep Inside Convolutional Networks", 2014,
//!   [arXiv:1312.6034](https://arxiv.org/abs/1312.6034).
//! - D. Smilkov et al., "SmoothGrad: removing noise by adding noise", 2017,
//!   [arXiv:1706.03825](https://arxiv.org/abs/1706.03825).
//! - M. Bojarski et al., "VisualBackProp: efficient visualization of CNNs for autonomous
//!   driving", ICRA 2018, [arXiv:1611.05418](https://arxiv.org/abs/1611.05418).
//! - M. Bojarski et al., "End to End Learning for Self-Driving Cars", 2016,
//!   [arXiv:1604.07316](https://arxiv.org/abs/1604.07316) (PilotNet).

pub mod baseline;
pub mod gradient;
pub mod integrated_gradients;
pub mod npy;
pub mod visualbackprop;

use steerlab_data::SteerDataset;
use tch::{Device, Kind, Tensor};

use crate::data::{BatchItem, SteeringBatcher};
use crate::error::{NnError, Result};
use crate::memory::guard;
use crate::model::{INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH, SteeringModel, normalize_batch};

pub use baseline::BaselineOf;
pub use gradient::{smoothgrad, vanilla_gradient};
pub use integrated_gradients::{Completeness, IgOutput, integrated_gradients};
pub use npy::{read_npy, write_attributions_npy, write_map_npy, write_npy, write_npy_tensor};
pub use steerlab_spec::quadrature;
pub use steerlab_spec::saliency::{
    Baseline, DEFAULT_BATCH, DEFAULT_BLUR_SIGMA_PX, DEFAULT_SMOOTHGRAD_SAMPLES,
    DEFAULT_SMOOTHGRAD_STDEV, DEFAULT_STEPS, ExplanationSummary, IgOptions, Integration,
    MAX_BLUR_SIGMA_PX, MAX_STEPS, Method, SaliencyConfig, SmoothGradOptions,
};
pub use visualbackprop::visualbackprop;

/// Images read from a dataset at a time by [`explain_frames`] (bounds memory).
pub const FRAMES_PER_CHUNK: usize = 32;

/// The saliency of a batch of images.
#[derive(Debug)]
pub struct Explanation {
    /// The method that produced it.
    pub method: Method,
    /// The images' dataset frame indices ([`explain_frames`]), or `0..N` ([`explain`]).
    pub frames: Vec<usize>,
    /// Per-element attributions in degrees (IG: signed; gradient and SmoothGrad: absolute
    /// gradients, degrees per input unit); `None` for VisualBackProp.
    ///
    /// # Shapes
    /// `[N, 3, 66, 200]`, float, on the model's device.
    pub attributions: Option<Tensor>,
    /// Each image's saliency map normalised to sum 1 (all zero for the images in
    /// [`Explanation::zero_maps`]).
    ///
    /// # Shapes
    /// `[N, 66, 200]`, float, on the CPU.
    pub maps: Tensor,
    /// Each raw map's sum before normalisation (degrees for IG; for VisualBackProp, of the
    /// [0, 1] mask).
    pub saliency_mass: Vec<f64>,
    /// Positions (0..N) of the images whose raw map is all zero.
    pub zero_maps: Vec<usize>,
    /// `f(x)` per image: the steering prediction, degrees (positive = left).
    pub f_x: Vec<f64>,
    /// IG only: `f(x′)`, `δ` and `δ / |f(x) − f(x′)|` per image.
    pub completeness: Option<Completeness>,
}

impl Explanation {
    /// Number of images.
    pub fn len(&self) -> usize {
        self.f_x.len()
    }

    /// Whether there are no images (never, for an explanation made here).
    pub fn is_empty(&self) -> bool {
        self.f_x.is_empty()
    }

    /// The normalised map of image `i` (position 0..N), row-major `66 × 200` values.
    pub fn map(&self, i: usize) -> Result<Vec<f32>> {
        if i >= self.len() {
            return Err(NnError::InputShape {
                name: format!("saliency map {i}"),
                expected: vec![self.len() as i64],
                found: vec![i as i64],
            });
        }
        map_values(&self.maps.get(i as i64))
    }

    /// The mean of the normalised maps ([`mean_map`]).
    ///
    /// # Shapes
    /// - output: `[66, 200]`, float, CPU, sums to 1
    pub fn mean_map(&self) -> Result<Tensor> {
        mean_map(&self.maps)
    }

    /// Averages for logs and result files.
    pub fn summary(&self) -> ExplanationSummary {
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
        let c = self.completeness.as_ref();
        ExplanationSummary {
            method: self.method,
            images: self.len(),
            zero_maps: self.zero_maps.len(),
            mean_f_x_deg: mean(&self.f_x),
            mean_f_baseline_deg: c.map(|c| mean(&c.f_baseline)),
            mean_abs_delta_deg: c.map(Completeness::mean_abs_delta),
            mean_delta_rel: c.and_then(Completeness::mean_delta_rel),
            max_delta_rel: c.and_then(Completeness::max_delta_rel),
        }
    }

    /// Joins explanations of consecutive chunks of images.
    fn concat(parts: Vec<Explanation>) -> Result<Explanation> {
        let first = parts.first().ok_or(NnError::EmptyBatch)?;
        let method = first.method;
        let has_attr = first.attributions.is_some();
        let has_c = first.completeness.is_some();
        let mut out = Explanation {
            method,
            frames: Vec::new(),
            attributions: None,
            maps: Tensor::zeros([0, INPUT_HEIGHT, INPUT_WIDTH], (Kind::Float, Device::Cpu)),
            saliency_mass: Vec::new(),
            zero_maps: Vec::new(),
            f_x: Vec::new(),
            completeness: has_c.then(|| Completeness {
                f_baseline: Vec::new(),
                delta: Vec::new(),
                delta_rel: Vec::new(),
            }),
        };
        let mut attrs = Vec::new();
        let mut maps = Vec::new();
        for p in parts {
            let offset = out.len();
            out.frames.extend(p.frames);
            out.saliency_mass.extend(p.saliency_mass);
            out.zero_maps.extend(p.zero_maps.iter().map(|z| z + offset));
            out.f_x.extend(p.f_x);
            if let (Some(c), Some(pc)) = (out.completeness.as_mut(), p.completeness) {
                c.f_baseline.extend(pc.f_baseline);
                c.delta.extend(pc.delta);
                c.delta_rel.extend(pc.delta_rel);
            }
            attrs.extend(p.attributions);
            maps.push(p.maps);
        }
        out.maps = Tensor::cat(&maps, 0);
        if has_attr {
            out.attributions = Some(Tensor::cat(&attrs, 0));
        }
        Ok(out)
    }
}

/// The saliency of a batch of prepared frames with `cfg`; see the module docs.
///
/// Errors: a bad configuration, images not `u8` `[N ≥ 1, 3, 66, 200]`, VisualBackProp on a
/// ResNet-18, a non-finite output or gradient ([`NnError::NonFiniteAttribution`] naming the
/// image's position, from 0).
///
/// # Shapes
/// - `images_u8`: `[N, 3, 66, 200]`, `Uint8`, planar YUV (any device; moved to the model's)
/// - result: see [`Explanation`]
pub fn explain(
    model: &SteeringModel,
    images_u8: &Tensor,
    cfg: &SaliencyConfig,
) -> Result<Explanation> {
    let size = images_u8.size();
    if images_u8.kind() != Kind::Uint8
        || size.len() != 4
        || size[0] < 1
        || size[1..] != [INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH]
    {
        return Err(NnError::InputShape {
            name: format!("images ({:?}, expected Uint8)", images_u8.kind()),
            expected: vec![-1, INPUT_CHANNELS, INPUT_HEIGHT, INPUT_WIDTH],
            found: size,
        });
    }
    let xs = normalize_batch(&images_u8.to_device(model.device()));
    let frames: Vec<usize> = (0..size[0] as usize).collect();
    guard(model.device(), "saliency pass", cfg.batch, || {
        explain_normalized(model, &xs, &frames, cfg)
    })
    .map_err(|e| relabel(e, cfg.method, None))
}

/// The saliency of dataset frames `frames` (in that order) with `cfg`, read
/// [`FRAMES_PER_CHUNK`] at a time. SmoothGrad noise is keyed by the frame index, and a
/// non-finite output or gradient names the frame index.
///
/// Errors as [`explain`], plus an empty `frames`, an index out of range or frames that are not
/// 3×66×200.
pub fn explain_frames(
    model: &SteeringModel,
    dataset: &SteerDataset,
    frames: &[usize],
    cfg: &SaliencyConfig,
) -> Result<Explanation> {
    cfg.validate()?;
    SteeringBatcher::check_dataset(dataset)?;
    if frames.is_empty() {
        return Err(NnError::EmptyBatch);
    }
    if let Some(&index) = frames.iter().find(|&&i| i >= dataset.len()) {
        return Err(NnError::FrameIndex {
            path: dataset.path().into(),
            index,
            len: dataset.len(),
        });
    }
    let batcher = SteeringBatcher::new(model.device());
    let mut parts = Vec::new();
    for chunk in frames.chunks(FRAMES_PER_CHUNK) {
        let items: Vec<BatchItem> = chunk.iter().map(|&i| BatchItem::plain(i)).collect();
        let batch = batcher.batch(dataset, &items)?;
        let part = guard(model.device(), "saliency pass", cfg.batch, || {
            explain_normalized(model, &batch.images, chunk, cfg)
        })
        .map_err(|e| relabel(e, cfg.method, Some(chunk)))?;
        parts.push(part);
    }
    Explanation::concat(parts)
}

/// Gives a non-finite error the method's name and, for dataset frames, the frame index.
fn relabel(e: NnError, method: Method, frames: Option<&[usize]>) -> NnError {
    match e {
        NnError::NonFiniteAttribution { image, what, .. } => NnError::NonFiniteAttribution {
            method: method.as_str().into(),
            image: frames.and_then(|f| f.get(image).copied()).unwrap_or(image),
            what,
        },
        other => other,
    }
}

/// [`explain`] on model inputs; `frames` are the images' frame indices (SmoothGrad keys).
#[tracing::instrument(skip_all, fields(method = %cfg.method, images = frames.len()))]
fn explain_normalized(
    model: &SteeringModel,
    xs: &Tensor,
    frames: &[usize],
    cfg: &SaliencyConfig,
) -> Result<Explanation> {
    cfg.validate()?;
    SteeringModel::check_input(xs)?;
    let started = std::time::Instant::now();
    let scale = model.target_scale_deg();
    let f = |z: &Tensor| model.forward_t(z, false) * scale; // [B, 1], degrees
    let (attributions, f_x, completeness, raw) = match cfg.method {
        Method::IntegratedGradients => {
            let baselines = cfg.baseline.of(xs, cfg.blur_sigma_px)?;
            let out = integrated_gradients(f, xs, &baselines, &cfg.ig_options())?;
            let raw = attribution_maps(&out.attributions);
            (Some(out.attributions), out.f_x, Some(out.completeness), raw)
        }
        Method::Gradient => {
            let a = vanilla_gradient(f, xs, cfg.batch)?;
            let raw = attribution_maps(&a);
            let f_x = integrated_gradients::outputs(&f, xs, cfg.batch, "model output")?;
            (Some(a), f_x, None, raw)
        }
        Method::SmoothGrad => {
            let keys: Vec<u64> = frames.iter().map(|&i| i as u64).collect();
            let a = smoothgrad(f, xs, &keys, &cfg.smoothgrad_options())?;
            let raw = attribution_maps(&a);
            let f_x = integrated_gradients::outputs(&f, xs, cfg.batch, "model output")?;
            (Some(a), f_x, None, raw)
        }
        Method::VisualBackProp => {
            let masks = visualbackprop(model, xs, cfg.batch)?;
            let f_x = integrated_gradients::outputs(&f, xs, cfg.batch, "model output")?;
            (None, f_x, None, masks)
        }
    };
    let (maps, saliency_mass, zero_maps) = normalize_maps(&raw)?;
    tracing::debug!(
        seconds = started.elapsed().as_secs_f64(),
        zero_maps = zero_maps.len(),
        "saliency computed"
    );
    Ok(Explanation {
        method: cfg.method,
        frames: frames.to_vec(),
        attributions,
        maps,
        saliency_mass,
        zero_maps,
        f_x,
        completeness,
    })
}

/// Raw saliency maps of attributions: `Σ_c |attribution_c|` per pixel.
///
/// # Shapes
/// - `attributions`: `[N, C, H, W]`
/// - output: `[N, H, W]`
pub fn attribution_maps(attributions: &Tensor) -> Tensor {
    attributions
        .abs()
        .sum_dim_intlist(1, false, attributions.kind())
}

/// Normalises each raw map (non-negative) to sum 1: the maps (float, CPU), each raw map's
/// sum, and the positions of the all-zero maps (left all zero). Errors on a negative or
/// non-finite value.
///
/// # Shapes
/// - `raw`: `[N, H, W]`, float, ≥ 0
/// - maps: `[N, H, W]`, float, CPU
pub fn normalize_maps(raw: &Tensor) -> Result<(Tensor, Vec<f64>, Vec<usize>)> {
    let raw = raw.to_device(Device::Cpu).to_kind(Kind::Double);
    let size = raw.size();
    if size.len() != 3 || size[0] < 1 {
        return Err(NnError::InputShape {
            name: "raw saliency maps".into(),
            expected: vec![-1, INPUT_HEIGHT, INPUT_WIDTH],
            found: size,
        });
    }
    let n = size[0];
    let sums = raw.reshape([n, -1]).sum_dim_intlist(1, false, Kind::Double);
    let mins = raw.reshape([n, -1]).amin([1], false);
    let mass = Vec::<f64>::try_from(&sums).map_err(|e| NnError::torch("reading map sums", e))?;
    let mins = Vec::<f64>::try_from(&mins).map_err(|e| NnError::torch("reading map minima", e))?;
    for (i, (s, m)) in mass.iter().zip(&mins).enumerate() {
        if !s.is_finite() || *m < 0.0 {
            return Err(NnError::NonFiniteAttribution {
                method: "saliency".into(),
                image: i,
                what: "saliency map (negative or not finite)".into(),
            });
        }
    }
    let zero: Vec<usize> = (0..mass.len()).filter(|&i| mass[i] == 0.0).collect();
    let divisor = sums.clamp_min(f64::MIN_POSITIVE).view([n, 1, 1]);
    let maps = (raw / divisor).to_kind(Kind::Float);
    Ok((maps, mass, zero))
}

/// The mean saliency map: the mean of the normalised maps that are not all zero, each image
/// counting equally (so the mean sums to 1). Errors when every map is all zero
/// ([`NnError::NoSaliency`]) or the shape is wrong.
///
/// # Shapes
/// - `maps`: `[N, H, W]`, each summing to 1 or all zero
/// - output: `[H, W]`, float, CPU
pub fn mean_map(maps: &Tensor) -> Result<Tensor> {
    let size = maps.size();
    if size.len() != 3 || size[0] < 1 {
        return Err(NnError::InputShape {
            name: "saliency maps".into(),
            expected: vec![-1, INPUT_HEIGHT, INPUT_WIDTH],
            found: size,
        });
    }
    let maps = maps.to_device(Device::Cpu).to_kind(Kind::Double);
    let n = size[0];
    let sums = maps
        .reshape([n, -1])
        .sum_dim_intlist(1, false, Kind::Double);
    let keep = sums.gt(0.0).nonzero().view([-1]);
    let kept = keep.size()[0];
    if kept == 0 {
        return Err(NnError::NoSaliency { count: n as usize });
    }
    Ok(maps
        .index_select(0, &keep)
        .mean_dim(0, false, Kind::Double)
        .to_kind(Kind::Float))
}

/// The values of one map (or any tensor) as row-major `f32`, e.g. for rendering.
///
/// # Shapes
/// - `map`: `[66, 200]` (any shape); output: `numel` values
pub fn map_values(map: &Tensor) -> Result<Vec<f32>> {
    Vec::<f32>::try_from(
        map.to_device(Device::Cpu)
            .to_kind(Kind::Float)
            .contiguous()
            .view([-1]),
    )
    .map_err(|e| NnError::torch("reading a saliency map", e))
}

pub use steerlab_data::split::sample_indices;

#[cfg(test)]
mod tests;
