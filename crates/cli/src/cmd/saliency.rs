//! `steerlab saliency`: where a steering model looks — saliency maps of dataset frames or of
//! given images, the mean map, and the Left / Center / Right shares of the paper's Table I.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueHint};
use steerlab_data::{Split, SteerDataset};
use steerlab_lanes::{LaneDetector, TrustPolicy};
use steerlab_nn::SteeringModel;
use steerlab_nn::saliency::{Baseline, Integration, Method, SaliencyConfig, sample_indices};

use super::device::parse_device;
use super::export::CheckpointArg;
use super::lanes_opts::{LaneArgs, TrustArgs};
use crate::progress::Ui;
use steerlab_experiment::attention::{self, SplitLanes, heatmap_png};

/// Arguments of `steerlab saliency`.
#[derive(Args, Debug)]
pub struct SaliencyArgs {
    /// The run folder.
    #[arg(long, value_hint = ValueHint::DirPath)]
    model: PathBuf,
    /// Checkpoint to explain.
    #[arg(long, value_enum, default_value = "best")]
    checkpoint: CheckpointArg,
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
    /// cpu, cuda or cuda:N.
    #[arg(long, env = "STEERLAB_DEVICE")]
    device: Option<String>,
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
    let detector = LaneDetector::new(a.lanes.config()?)?;
    let device = parse_device(a.device.as_deref())?;
    let ckpt = a.checkpoint.path(&a.model);
    let (model, _) = steerlab_nn::load_model(&ckpt, device)
        .with_context(|| format!("loading {}", ckpt.display()))?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let explain = Explain {
        model: &model,
        cfg: &cfg,
        detector: &detector,
    };
    match &a.data {
        Some(data) => explain.dataset(&a, data, &policy)?,
        None => explain.images(&a)?,
    }
    println!("wrote {}", a.out.display());
    Ok(())
}

/// What explains: the model, the saliency method and the lane detector.
struct Explain<'a> {
    model: &'a SteeringModel,
    cfg: &'a SaliencyConfig,
    detector: &'a LaneDetector,
}

impl Explain<'_> {
    /// A seeded sample of a dataset's split: the analysis files, the mean map and a summary.
    fn dataset(&self, a: &SaliencyArgs, data: &Path, policy: &TrustPolicy) -> Result<()> {
        let t = Instant::now();
        let ds = SteerDataset::open(data).with_context(|| format!("reading {}", data.display()))?;
        steerlab_nn::eval::check_preprocessing(&a.model, &ds)?;
        let split = ds.indices(a.split);
        if split.is_empty() {
            bail!(
                "{}: the {} split has no frames",
                data.display(),
                a.split.name()
            );
        }
        let (frames, clamped) = sample_indices(&split, a.samples, a.seed);
        if clamped {
            eprintln!(
                "note: the {} split has {} frames, fewer than --samples {}; using all of them",
                a.split.name(),
                split.len(),
                a.samples
            );
        }
        let lanes = SplitLanes::detect(self.detector, &ds, a.split)?;
        let att = attention::analyse(
            self.model,
            &a.model,
            &ds,
            a.split,
            &frames,
            a.samples,
            self.cfg,
            self.detector,
            &lanes,
            policy,
        )?;
        attention::write_files(&att, &a.out)?;
        let title = format!(
            "{} · {} · mean of {} images",
            run_name(&a.model),
            self.cfg.method,
            frames.len()
        );
        let png = a.out.join("mean_map.png");
        heatmap_png(&title, &att.mean_map, &att.mean_frame, &png)?;
        print_summary(&att.report, t.elapsed().as_secs_f64());
        Ok(())
    }

    /// The `--image` files: a map each, and a line each with the prediction and shares.
    fn images(&self, a: &SaliencyArgs) -> Result<()> {
        let pre = steerlab_nn::eval::run_preprocessing(&a.model)?;
        let frames = steerlab_data::preprocess::load_frames(&a.image, a.prepared, &pre)?;
        let explained = attention::explain_images(
            self.model,
            &a.model,
            &a.image,
            &frames,
            (pre.width, pre.height),
            self.cfg,
            self.detector,
            &a.out,
        )?;
        let fmt = |s: Option<steerlab_lanes::RegionShares>| {
            s.map_or("—".into(), |s| {
                format!("L {:.1} / C {:.1} / R {:.1} %", s.left, s.center, s.right)
            })
        };
        for e in &explained {
            println!(
                "{}\tf(x) {:.3} deg{}\tshares {}\tROI {}",
                e.image.display(),
                e.f_x_deg,
                match (e.f_baseline_deg, e.delta_deg) {
                    (Some(b), Some(d)) => format!("\tf(x') {b:.3}\tδ {d:.2e}"),
                    _ => String::new(),
                },
                fmt(e.shares),
                fmt(e.shares_roi)
            );
        }
        Ok(())
    }
}

/// The last component of a run folder, for titles.
pub fn run_name(run: &Path) -> String {
    run.file_name().map_or_else(
        || run.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

fn print_summary(r: &attention::AttentionReport, secs: f64) {
    println!(
        "{} images of {} ({} split), {} in {secs:.1} s ({:.2} maps/s)",
        r.samples,
        r.data,
        r.split,
        r.saliency.method,
        r.samples as f64 / secs.max(1e-9)
    );
    if let (Some(d), Some(rel)) = (r.summary.mean_abs_delta_deg, r.summary.mean_delta_rel) {
        println!(
            "completeness: mean |δ| {d:.2e} deg, mean |δ|/|f(x)−f(x′)| {:.3} % (max {:.3} %)",
            rel * 100.0,
            r.summary.max_delta_rel.unwrap_or(f64::NAN) * 100.0
        );
    }
    let l = &r.lanes;
    println!(
        "lane lines: both detected in {}/{} images; fallbacks left {} (previous {}, median {}, missing {}), right {} (previous {}, median {}, missing {})",
        l.both_detected,
        l.frames,
        l.left.not_detected(),
        l.left.previous_frame,
        l.left.dataset_median,
        l.left.missing,
        l.right.not_detected(),
        l.right.previous_frame,
        l.right.dataset_median,
        l.right.missing
    );
    for (name, s) in [("whole image", &r.shares), ("with ROI", &r.shares_roi)] {
        match s {
            Some(s) => println!(
                "shares {name:<12} Left {:5.1} ± {:4.1} %   Center {:5.1} ± {:4.1} %   Right {:5.1} ± {:4.1} %   ({} images)",
                s.mean.left,
                s.sd.left,
                s.mean.center,
                s.sd.center,
                s.mean.right,
                s.sd.right,
                s.count
            ),
            None => println!("shares {name:<12} — (no image has lane regions)"),
        }
    }
}
