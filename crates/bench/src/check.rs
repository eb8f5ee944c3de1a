//! steerlab's correctness outputs, written to `WORK/check/` for `bench/peer/compare.py` to
//! compare with PyTorch, Captum and OpenCV on the same inputs:
//!
//! ```text
//! <arch>.outputs.npy        eval-mode outputs (network units) of the first `batch` frames: [B, 1]
//! <arch>.train.json         {"losses": [MSE of each of `steps` Adam steps, before the update]}
//! <arch>.trained.safetensors the weights after those steps (export_safetensors)
//! <arch>.train_bf16.json    {"losses": …} of the same steps from the same weights at bf16-mixed
//! <arch>.ig.npy             IG attributions (degrees) of the first `ig_images` frames: [K, 3, 66, 200]
//! <arch>.ig.json            {"f_x", "f_baseline", "delta"} per image (degrees)
//! canny_small.u8            Canny edges (0/255) of the first 16 frames' Y planes: [16, 66, 200]
//! canny_full.u8             Canny edges of the fixture luma planes: [J, 1200, 1920]
//! prepared.u8               prepared YUV of the fixture JPEGs: [J, 3, 66, 200]
//! decoded0.rgb              the first JPEG decoded by steerlab: [1200, 1920, 3] u8
//! resized0.rgb              its crop + resize, before YUV: [66, 200, 3] u8
//! ```
//!
//! Training batches are frames `k·batch … (k+1)·batch − 1` (step k, wrapping), Adam with the
//! defaults (lr 1e-4, Keras-style L2 1e-3 on conv/linear weights, PyTorch's β and ε).

use std::path::Path;

use anyhow::{Context, Result};
use steerlab_data::{PreprocessConfig, Preprocessor, SteerDataset};
use steerlab_lanes::CannyOptions;
use steerlab_nn::saliency::npy::write_npy;
use steerlab_nn::saliency::{self, Method, SaliencyConfig};
use steerlab_nn::{Adam, AdamConfig, Arch, Precision, export_safetensors};
use tch::Tensor;

use crate::fixtures::{self, write_file};
use crate::workloads::{fixed_batches, train_step};

/// Writes every output (see the module docs).
pub fn run(work: &Path, steps: usize, batch: usize, ig_images: usize) -> Result<()> {
    let out = work.join("check");
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let ds = fixtures::open_frames(work)?;
    for arch in Arch::ALL {
        model_outputs(work, &out, &ds, arch, steps, batch, ig_images)?;
    }
    canny_outputs(work, &out, &ds)?;
    prepare_outputs(work, &out)
}

/// One architecture's outputs: the initial weights' outputs (evaluation mode), IG of the first
/// images, `steps` Adam steps at bf16-mixed on a fresh copy, then at fp32, and the trained
/// weights.
fn model_outputs(
    work: &Path,
    out: &Path,
    ds: &SteerDataset,
    arch: Arch,
    steps: usize,
    batch: usize,
    ig_images: usize,
) -> Result<()> {
    let model = fixtures::initial_model(work, arch)?;
    let (xs, _) = fixed_batches(ds, &model, 1, batch)?.remove(0);
    let y = tch::no_grad(|| model.forward_t(&xs, false));
    write_tensor_npy(&out.join(format!("{arch}.outputs.npy")), &y)?;
    ig_outputs(out, ds, &model, arch, ig_images)?;
    let steps_at = |model: &steerlab_nn::SteeringModel, precision, file: String| {
        let mut adam = Adam::new(model.var_store(), AdamConfig::default())?;
        let losses: Vec<f64> = fixed_batches(ds, model, steps, batch)?
            .iter()
            .map(|(xs, t)| train_step(model, &mut adam, xs, t, precision))
            .collect();
        let json = serde_json::json!({ "losses": losses });
        write_file(
            &out.join(file),
            serde_json::to_string_pretty(&json)?.as_bytes(),
        )
    };
    let bf16 = fixtures::initial_model(work, arch)?;
    steps_at(
        &bf16,
        Precision::Bf16Mixed,
        format!("{arch}.train_bf16.json"),
    )?;
    steps_at(&model, Precision::Fp32, format!("{arch}.train.json"))?;
    export_safetensors(&model, out.join(format!("{arch}.trained.safetensors")))?;
    Ok(())
}

/// IG of the first `ig_images` images with `model`'s weights: attributions and completeness.
fn ig_outputs(
    out: &Path,
    ds: &SteerDataset,
    model: &steerlab_nn::SteeringModel,
    arch: Arch,
    ig_images: usize,
) -> Result<()> {
    let k = ig_images.min(ds.len());
    let mut raw = Vec::new();
    for i in 0..k {
        raw.extend_from_slice(ds.image(i));
    }
    let images = Tensor::from_slice(&raw).view([k as i64, 3, 66, 200]);
    let e = saliency::explain(
        model,
        &images,
        &SaliencyConfig::new(Method::IntegratedGradients),
    )?;
    let attributions = e.attributions.as_ref().context("IG gave no attributions")?;
    write_tensor_npy(&out.join(format!("{arch}.ig.npy")), attributions)?;
    let c = e.completeness.as_ref().context("IG gave no completeness")?;
    let ig = serde_json::json!({"f_x": e.f_x, "f_baseline": c.f_baseline, "delta": c.delta});
    write_file(
        &out.join(format!("{arch}.ig.json")),
        serde_json::to_string_pretty(&ig)?.as_bytes(),
    )
}

/// Canny on the prepared grid and on full frames.
fn canny_outputs(work: &Path, out: &Path, ds: &SteerDataset) -> Result<()> {
    let opts = CannyOptions::default();
    let plane = 200 * 66;
    let mut edges = Vec::new();
    for i in 0..ds.len().min(16) {
        edges.extend_from_slice(
            steerlab_lanes::canny_luma(&ds.image(i)[..plane], 200, 66, &opts)?.as_raw(),
        );
    }
    write_file(&out.join("canny_small.u8"), &edges)?;
    let full = std::fs::read(work.join("luma_full.u8")).context("reading luma_full.u8")?;
    let mut edges = Vec::new();
    for luma in full.chunks_exact(1920 * 1200) {
        edges.extend_from_slice(steerlab_lanes::canny_luma(luma, 1920, 1200, &opts)?.as_raw());
    }
    write_file(&out.join("canny_full.u8"), &edges)
}

/// prepare: JPEG → crop → resize → YUV.
fn prepare_outputs(work: &Path, out: &Path) -> Result<()> {
    let cfg = PreprocessConfig::default();
    let mut pre = Preprocessor::new();
    let mut prepared = Vec::new();
    for (i, jpeg) in fixtures::read_jpegs(work)?.iter().enumerate() {
        let rgb = fixtures::decode_jpeg_bytes(jpeg)?;
        prepared.extend(pre.prepare(&rgb, &cfg));
        if i == 0 {
            write_file(&out.join("decoded0.rgb"), rgb.as_raw())?;
            write_file(
                &out.join("resized0.rgb"),
                pre.crop_resize(&rgb, &cfg).as_raw(),
            )?;
        }
    }
    write_file(&out.join("prepared.u8"), &prepared)
}

fn write_tensor_npy(path: &Path, t: &Tensor) -> Result<()> {
    let shape: Vec<usize> = t.size().iter().map(|&d| d as usize).collect();
    let v = Vec::<f32>::try_from(t.to_kind(tch::Kind::Float).flatten(0, -1))
        .context("reading a tensor")?;
    write_npy(path, &v, &shape).with_context(|| format!("writing {}", path.display()))
}
