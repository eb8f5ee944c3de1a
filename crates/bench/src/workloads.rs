//! The timed workloads of the steerlab side. Each is set up once (models, batches, inputs in
//! memory) and then runs one fixed amount of work per measurement; `bench/peer/peer.py` has the
//! same workloads, name for name, computing the same thing with PyTorch, Captum and OpenCV.
//!
//! | workload | one measurement |
//! |---|---|
//! | `pilotnet_train` (= `pilotnet_train_nchw`), `resnet18_train` | `steps` Adam steps (forward, MSE, backward, L2, update) on batches already normalised in memory |
//! | `pilotnet_train_bf16`, `resnet18_train_bf16` | the same at [`Precision::Bf16Mixed`] (peer: CPU autocast bf16) |
//! | `pilotnet_epoch` (= `pilotnet_epoch_nchw`) | `steps` steps of a shuffled epoch over `frames.steer`, batches read from the mmap by [`SteeringBatcher`] |
//! | `pilotnet_infer`, `resnet18_infer` | `batches` no-grad evaluation forwards |
//! | `pilotnet_ig`, `resnet18_ig` | one [`saliency::explain`] call: Integrated Gradients of `images` frames, 50 Gauss–Legendre steps, black baseline, `batch` points per pass |
//! | `prepare` | decode + crop + resize + YUV of the fixture JPEGs, repeated to `frames`, over `threads` rayon workers |
//! | `canny_small`, `canny_full` | Canny of `frames` luma planes (200×66 / 1920×1200), over `threads` workers |
//! | `lanes` | lane detection, regions and shares (with and without ROI) of `frames` prepared frames |
//!
//! The model workloads (train, infer, IG) run on the device of the `"device"` parameter
//! (`cpu`, the default, `cuda` or `cuda:N`); the others run on the CPU only.

use std::path::Path;

use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use serde_json::Value;
use steerlab_data::{PreprocessConfig, Preprocessor, SteerDataset};
use steerlab_lanes::{CannyOptions, FrameRegions, LaneDetector, LaneDetectorConfig};
use steerlab_nn::saliency::{self, Method, SaliencyConfig};
use steerlab_nn::{Adam, AdamConfig, Arch, Precision, SteeringBatcher, SteeringModel};
use tch::{Device, Reduction, Tensor};

use crate::fixtures;

/// One benchmark workload, ready to run.
pub trait Workload {
    /// Runs one measurement's worth of work.
    fn run(&mut self) -> Result<()>;
    /// Items (images, maps, frames) one run processes.
    fn items(&self) -> usize;
    /// Where it runs (the server waits for a GPU's queued work before it stops the clock).
    fn device(&self) -> Device {
        Device::Cpu
    }
}

/// The `"device"` parameter: `cpu` (default), `cuda` or `cuda:N`.
fn device_param(params: &Value) -> Result<Device> {
    let d = match params["device"].as_str().unwrap_or("cpu") {
        "cpu" => Device::Cpu,
        "cuda" => Device::Cuda(0),
        other => match other.strip_prefix("cuda:").map(str::parse::<usize>) {
            Some(Ok(n)) => Device::Cuda(n),
            _ => bail!("device {other:?}: expected cpu, cuda or cuda:N"),
        },
    };
    if let Device::Cuda(n) = d
        && n >= tch::Cuda::device_count().max(0) as usize
    {
        bail!("device cuda:{n}: {}", steerlab_nn::backend::cuda_status());
    }
    Ok(d)
}

fn param(params: &Value, key: &str, default: usize) -> usize {
    params[key].as_u64().map_or(default, |v| v as usize)
}

/// Builds workload `name` from the fixtures in `work`.
pub fn setup(work: &Path, name: &str, threads: usize, params: &Value) -> Result<Box<dyn Workload>> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .context("building the rayon pool")?;
    use Precision::{Bf16Mixed as Bf16, Fp32};
    let device = device_param(params)?;
    let model_workload = name.ends_with("_train")
        || name.ends_with("_train_nchw")
        || name.ends_with("_train_bf16")
        || name.ends_with("_infer")
        || name.ends_with("_ig");
    if device != Device::Cpu && !model_workload {
        bail!("workload {name} runs on the CPU only");
    }
    Ok(match name {
        // The same steerlab step, timed against the peer's channels-last and NCHW versions.
        "pilotnet_train" | "pilotnet_train_nchw" => {
            Box::new(Train::new(work, Arch::PilotNet, params, 128, Fp32)?)
        }
        "resnet18_train" => Box::new(Train::new(work, Arch::ResNet18, params, 32, Fp32)?),
        "pilotnet_train_bf16" => Box::new(Train::new(work, Arch::PilotNet, params, 128, Bf16)?),
        "resnet18_train_bf16" => Box::new(Train::new(work, Arch::ResNet18, params, 32, Bf16)?),
        "pilotnet_infer" => Box::new(Infer::new(work, Arch::PilotNet, params)?),
        "resnet18_infer" => Box::new(Infer::new(work, Arch::ResNet18, params)?),
        "pilotnet_ig" => Box::new(Ig::new(work, Arch::PilotNet, params, 20, 200)?),
        "resnet18_ig" => Box::new(Ig::new(work, Arch::ResNet18, params, 5, 50)?),
        "pilotnet_epoch" | "pilotnet_epoch_nchw" => Box::new(Epoch::new(work, params)?),
        "prepare" => {
            let jpegs = fixtures::read_jpegs(work)?;
            let frames = param(params, "frames", jpegs.len());
            Box::new(Prepare {
                jpegs,
                frames,
                pool,
                cfg: PreprocessConfig::default(),
            })
        }
        "canny_small" => {
            let ds = fixtures::open_frames(work)?;
            let n = 200 * 66;
            let lumas = (0..ds.len()).map(|i| ds.image(i)[..n].to_vec()).collect();
            Box::new(Canny {
                lumas,
                width: 200,
                height: 66,
                frames: param(params, "frames", 500),
                pool,
            })
        }
        "canny_full" => {
            let raw = std::fs::read(work.join("luma_full.u8")).context("reading luma_full.u8")?;
            let n = 1920 * 1200;
            let lumas = raw.chunks_exact(n).map(<[u8]>::to_vec).collect();
            Box::new(Canny {
                lumas,
                width: 1920,
                height: 1200,
                frames: param(params, "frames", 8),
                pool,
            })
        }
        "lanes" => Box::new(Lanes::new(work, params, pool)?),
        _ => bail!("unknown workload {name:?}"),
    })
}

/// `steps` normalised batches of `batch` consecutive frames (wrapping), with targets in network
/// units (steering / target scale): the batches the peer builds from `frames.u8`.
pub fn fixed_batches(
    ds: &SteerDataset,
    model: &SteeringModel,
    count: usize,
    batch: usize,
) -> Result<Vec<(Tensor, Tensor)>> {
    let batcher = SteeringBatcher::new(model.device());
    (0..count)
        .map(|k| {
            let idx: Vec<usize> = (0..batch).map(|j| (k * batch + j) % ds.len()).collect();
            let b = batcher.batch_indices(ds, &idx, false)?;
            Ok((b.images, model.target_from_deg(&b.steering_deg)))
        })
        .collect()
}

/// One training step: forward in training mode at `precision`, MSE, backward, Adam; returns
/// the loss.
pub fn train_step(
    model: &SteeringModel,
    adam: &mut Adam,
    xs: &Tensor,
    target: &Tensor,
    precision: Precision,
) -> f64 {
    adam.zero_grad();
    let loss = model
        .forward_in(xs, true, precision)
        .mse_loss(target, Reduction::Mean);
    loss.backward();
    adam.step();
    loss.double_value(&[])
}

struct Train {
    model: SteeringModel,
    adam: Adam,
    batches: Vec<(Tensor, Tensor)>,
    precision: Precision,
}

impl Train {
    fn new(
        work: &Path,
        arch: Arch,
        params: &Value,
        batch: usize,
        precision: Precision,
    ) -> Result<Self> {
        let ds = fixtures::open_frames(work)?;
        let model = fixtures::initial_model_on(work, arch, device_param(params)?)?;
        let adam = Adam::new(model.var_store(), AdamConfig::default())?;
        let steps = param(params, "steps", 5);
        let batch = param(params, "batch", batch);
        let batches = fixed_batches(&ds, &model, steps, batch)?;
        Ok(Self {
            model,
            adam,
            batches,
            precision,
        })
    }
}

impl Workload for Train {
    fn run(&mut self) -> Result<()> {
        for (xs, target) in &self.batches {
            let loss = train_step(&self.model, &mut self.adam, xs, target, self.precision);
            if !loss.is_finite() {
                bail!("non-finite loss {loss}");
            }
        }
        Ok(())
    }
    fn items(&self) -> usize {
        self.batches.iter().map(|b| b.0.size()[0] as usize).sum()
    }
    fn device(&self) -> Device {
        self.model.device()
    }
}

struct Infer {
    model: SteeringModel,
    batches: Vec<Tensor>,
}

impl Infer {
    fn new(work: &Path, arch: Arch, params: &Value) -> Result<Self> {
        let ds = fixtures::open_frames(work)?;
        let model = fixtures::initial_model_on(work, arch, device_param(params)?)?;
        let count = param(params, "batches", 4);
        let batches = fixed_batches(&ds, &model, count, param(params, "batch", 128))?
            .into_iter()
            .map(|b| b.0)
            .collect();
        Ok(Self { model, batches })
    }
}

impl Workload for Infer {
    fn run(&mut self) -> Result<()> {
        for xs in &self.batches {
            let out = self.model.predict_deg(xs)?;
            std::hint::black_box(out.double_value(&[0, 0]));
        }
        Ok(())
    }
    fn items(&self) -> usize {
        self.batches.iter().map(|b| b.size()[0] as usize).sum()
    }
    fn device(&self) -> Device {
        self.model.device()
    }
}

struct Ig {
    model: SteeringModel,
    images: Tensor,
    cfg: SaliencyConfig,
}

impl Ig {
    fn new(work: &Path, arch: Arch, params: &Value, images: usize, batch: usize) -> Result<Self> {
        let ds = fixtures::open_frames(work)?;
        let model = fixtures::initial_model_on(work, arch, device_param(params)?)?;
        let n = param(params, "images", images).min(ds.len());
        let fb = ds.meta().frame_bytes();
        let mut raw = Vec::with_capacity(n * fb);
        for i in 0..n {
            raw.extend_from_slice(ds.image(i));
        }
        let images = Tensor::from_slice(&raw)
            .view([n as i64, 3, 66, 200])
            .to_device(model.device());
        let cfg = SaliencyConfig {
            batch: param(params, "batch", batch),
            ..SaliencyConfig::new(Method::IntegratedGradients)
        };
        Ok(Self { model, images, cfg })
    }
}

impl Workload for Ig {
    fn run(&mut self) -> Result<()> {
        let e = saliency::explain(&self.model, &self.images, &self.cfg)?;
        std::hint::black_box(e.maps.double_value(&[0, 0, 0]));
        Ok(())
    }
    fn items(&self) -> usize {
        self.images.size()[0] as usize
    }
    fn device(&self) -> Device {
        self.model.device()
    }
}

struct Epoch {
    model: SteeringModel,
    adam: Adam,
    ds: SteerDataset,
    order: Vec<usize>,
    pos: usize,
    steps: usize,
    batch: usize,
    rng: u64,
}

impl Epoch {
    fn new(work: &Path, params: &Value) -> Result<Self> {
        let ds = fixtures::open_frames(work)?;
        let model = fixtures::initial_model(work, Arch::PilotNet)?;
        let adam = Adam::new(model.var_store(), AdamConfig::default())?;
        let mut e = Self {
            model,
            adam,
            order: (0..ds.len()).collect(),
            ds,
            pos: 0,
            steps: param(params, "steps", 10),
            batch: param(params, "batch", 128),
            rng: 0x9E37_79B9_7F4A_7C15,
        };
        e.shuffle();
        Ok(e)
    }

    /// A new epoch order (xorshift Fisher–Yates; the order's quality does not matter here).
    fn shuffle(&mut self) {
        for i in (1..self.order.len()).rev() {
            self.rng ^= self.rng << 13;
            self.rng ^= self.rng >> 7;
            self.rng ^= self.rng << 17;
            self.order.swap(i, (self.rng % (i as u64 + 1)) as usize);
        }
        self.pos = 0;
    }
}

impl Workload for Epoch {
    fn run(&mut self) -> Result<()> {
        let batcher = SteeringBatcher::new(Device::Cpu);
        for _ in 0..self.steps {
            if self.pos + self.batch > self.order.len() {
                self.shuffle();
            }
            let idx = &self.order[self.pos..self.pos + self.batch];
            self.pos += self.batch;
            let b = batcher.batch_indices(&self.ds, idx, false)?;
            let target = self.model.target_from_deg(&b.steering_deg);
            let loss = train_step(
                &self.model,
                &mut self.adam,
                &b.images,
                &target,
                Precision::Fp32,
            );
            if !loss.is_finite() {
                bail!("non-finite loss {loss}");
            }
        }
        Ok(())
    }
    fn items(&self) -> usize {
        self.steps * self.batch
    }
}

struct Prepare {
    jpegs: Vec<Vec<u8>>,
    frames: usize,
    pool: rayon::ThreadPool,
    cfg: PreprocessConfig,
}

impl Workload for Prepare {
    fn run(&mut self) -> Result<()> {
        let (jpegs, cfg) = (&self.jpegs, &self.cfg);
        self.pool.install(|| {
            (0..self.frames)
                .into_par_iter()
                .map_init(Preprocessor::new, |pre, i| {
                    let rgb = fixtures::decode_jpeg_bytes(&jpegs[i % jpegs.len()])?;
                    std::hint::black_box(pre.prepare(&rgb, cfg));
                    Ok(())
                })
                .collect::<Result<()>>()
        })
    }
    fn items(&self) -> usize {
        self.frames
    }
}

struct Canny {
    lumas: Vec<Vec<u8>>,
    width: u32,
    height: u32,
    frames: usize,
    pool: rayon::ThreadPool,
}

impl Workload for Canny {
    fn run(&mut self) -> Result<()> {
        let opts = CannyOptions::default();
        let (lumas, w, h) = (&self.lumas, self.width, self.height);
        self.pool.install(|| {
            (0..self.frames)
                .into_par_iter()
                .map(|i| {
                    let e = steerlab_lanes::canny_luma(&lumas[i % lumas.len()], w, h, &opts)?;
                    std::hint::black_box(e);
                    Ok(())
                })
                .collect::<Result<()>>()
        })
    }
    fn items(&self) -> usize {
        self.frames
    }
}

struct Lanes {
    frames: Vec<Vec<u8>>,
    maps: Vec<Vec<f32>>,
    count: usize,
    detector: LaneDetector,
    pool: rayon::ThreadPool,
}

impl Lanes {
    fn new(work: &Path, params: &Value, pool: rayon::ThreadPool) -> Result<Self> {
        let ds = fixtures::open_frames(work)?;
        let frames: Vec<Vec<u8>> = (0..ds.len()).map(|i| ds.image(i).to_vec()).collect();
        // A saliency-like map per frame (positive, sums to 1): the shares' cost does not
        // depend on the values.
        let maps = frames
            .iter()
            .map(|f| {
                let v: Vec<f32> = f[..200 * 66].iter().map(|&y| y as f32 + 1.0).collect();
                let s: f32 = v.iter().sum();
                v.into_iter().map(|x| x / s).collect()
            })
            .collect();
        Ok(Self {
            frames,
            maps,
            count: param(params, "frames", 2000),
            detector: LaneDetector::new(LaneDetectorConfig::default())?,
            pool,
        })
    }
}

impl Workload for Lanes {
    fn run(&mut self) -> Result<()> {
        let (frames, maps, det) = (&self.frames, &self.maps, &self.detector);
        self.pool.install(|| {
            (0..self.count)
                .into_par_iter()
                .map(|i| {
                    let k = i % frames.len();
                    let d = det.detect_yuv(&frames[k], 200, 66)?;
                    // Frames without both lines have no regions: counted like the CLI does
                    // (a fallback), the work done so far is what is timed.
                    if let Ok(r) = FrameRegions::new(200, 66, &d.ego_lanes(), &det.config().roi) {
                        let (a, b) = r.shares(&maps[k]);
                        std::hint::black_box((a.ok(), b.ok()));
                    }
                    Ok(())
                })
                .collect::<Result<()>>()
        })
    }
    fn items(&self) -> usize {
        self.count
    }
}
