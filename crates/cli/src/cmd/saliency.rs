//! `steerlab saliency`: where a steering model looks — saliency maps of dataset frames or of
//! given images, the mean map, and the Left / Center / Right shares of the paper's Table I.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, ValueHint};
use steerlab_data::{Split, SteerDataset};
use steerlab_lanes::LaneDetector;
use steerlab_nn::saliency::{Baseline, Integration, Method, SaliencyConfig};

use super::lanes_opts::{LaneArgs, TrustArgs};
use super::model_args::{DeviceArg, RunArgs};
use crate::progress::Ui;
use steerlab_experiment::attention::{self, Explainer};

/// Arguments of `steerlab saliency`.
#[derive(Args, Debug)]
pub struct SaliencyArgs {
    #[command(flatten)]
    run: RunArgs,
    /// Explain a seeded random sample of this dataset's split (.steer).
    #[arg(long, value_hint = ValueHint::FilePath, required_unless_present = "image", conflicts_with = "image")]
    data: Option<PathBuf>,
    /// Split of --data to sample from: train, val or test.
    #[arg(long, default_value = "test")]
    split: Split,
    /// Images to sample from the split (all of them if it has fewer).
    #[arg(long, default_value_t = 100)]
    samples: usize,
    /// Seed of the sample (and of SmoothGrad's noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Explain these images instead (raw camera frames, prepared like the run's data).
    #[arg(long, num_args = 1.., value_hint = ValueHint::FilePath)]
    image: Vec<PathBuf>,
    /// The --image files are already prepared 200×66 RGB frames.
    #[arg(long, requires = "image")]
    prepared: bool,
    /// Method: ig, gradient, smoothgrad or visualbackprop (PilotNet only).
    #[arg(long, default_value = "ig")]
    method: Method,
    /// Integrated Gradients: integration steps.
    #[arg(long, default_value_t = 50)]
    steps: usize,
    /// Integrated Gradients: baseline black, blur or uniform.
    #[arg(long, default_value = "black")]
    baseline: Baseline,
    /// Integrated Gradients: gauss-legendre, riemann-trapezoid, riemann-middle (or
    /// riemann-left, riemann-right).
    #[arg(long, default_value = "gauss-legendre")]
    integration: Integration,
    /// Points per forward/backward pass.
    #[arg(long, default_value_t = steerlab_nn::saliency::DEFAULT_BATCH)]
    batch: usize,
    /// SmoothGrad: noisy samples per image.
    #[arg(long, default_value_t = steerlab_nn::saliency::DEFAULT_SMOOTHGRAD_SAMPLES)]
    smoothgrad_samples: usize,
    /// SmoothGrad: noise σ as a fraction of the input range.
    #[arg(long, default_value_t = steerlab_nn::saliency::DEFAULT_SMOOTHGRAD_STDEV)]
    smoothgrad_stdev: f64,
    #[command(flatten)]
    lanes: LaneArgs,
    #[command(flatten)]
    trust: TrustArgs,
    #[command(flatten)]
    device: DeviceArg,
    /// Output folder.
    #[arg(long, value_hint = ValueHint::DirPath)]
    out: PathBuf,
}

impl SaliencyArgs {
    fn config(&self) -> SaliencyConfig {
        SaliencyConfig {
            method: self.method,
            steps: self.steps,
            integration: self.integration,
            baseline: self.baseline,
            batch: self.batch,
            smoothgrad_samples: self.smoothgrad_samples,
            smoothgrad_stdev: self.smoothgrad_stdev,
            seed: self.seed,
            ..SaliencyConfig::default()
        }
    }
}

/// Runs `steerlab saliency`.
pub fn run(a: SaliencyArgs, _ui: &Ui) -> Result<()> {
    let cfg = a.config();
    let policy = a.trust.policy()?;
    cfg.validate()?;
    let detector = LaneDetector::new(a.lanes.config(steerlab_lanes::DetectionMode::Fixed)?)?;
    let device = a.device.get()?;
    let (model, _) = a.run.load(device)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let explain = Explainer {
        model: &model,
        run: &a.run.model,
        cfg: &cfg,
        detector: &detector,
        policy: &policy,
    };
    match &a.data {
        Some(data) => dataset(&explain, &a, data)?,
        None => images(&explain, &a)?,
    }
    println!("wrote {}", a.out.display());
    Ok(())
}

/// A seeded sample of a dataset's split: the analysis files, the mean map and a summary.
fn dataset(explain: &Explainer, a: &SaliencyArgs, data: &Path) -> Result<()> {
    let t = Instant::now();
    let ds = SteerDataset::open(data).with_context(|| format!("reading {}", data.display()))?;
    steerlab_nn::eval::check_preprocessing(&a.run.model, &ds)?;
    let (frames, note) = attention::sample_split(&ds, data, a.split, a.samples, a.seed)?;
    if let Some(note) = note {
        eprintln!("{note}");
    }
    let report = explain.explain_sample(&ds, a.split, &frames, a.samples, &a.out)?;
    print!("{}", attention::summary(&report, t.elapsed().as_secs_f64()));
    Ok(())
}

/// The `--image` files: a map each, and a line each with the prediction and shares.
fn images(explain: &Explainer, a: &SaliencyArgs) -> Result<()> {
    let pre = steerlab_nn::eval::run_preprocessing(&a.run.model)?;
    let frames = steerlab_data::preprocess::load_frames(&a.image, a.prepared, &pre)?;
    let size = (pre.width, pre.height);
    let (model, cfg, detector) = (explain.model, explain.cfg, explain.detector);
    let explained = attention::explain_images(
        model,
        &a.run.model,
        &a.image,
        &frames,
        size,
        cfg,
        detector,
        &a.out,
    )?;
    for e in &explained {
        println!("{e}");
    }
    Ok(())
}
