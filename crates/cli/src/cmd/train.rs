//! `steerlab train`: pretrain, fine-tune or resume a steering model.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::{Args, ValueHint};
use steerlab_data::SteerDataset;
use steerlab_nn::train::{AdaptConfig, AdaptMethod, Init, TrainConfig, TrainOptions, TrainSummary};
use steerlab_nn::{Activation, Arch, PrecisionChoice};

use super::choice::{one_of, with_flag};
use super::model_args::DeviceArg;
use crate::progress::{Display, Ui};

/// Arguments of `steerlab train`.
#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Architecture.
    #[arg(long, value_parser = one_of::<Arch>(Arch::CHOICES), required_unless_present = "resume")]
    arch: Option<Arch>,
    /// Training data (.steer); its train and val splits are used.
    #[arg(long, value_hint = ValueHint::FilePath, required_unless_present = "resume")]
    data: Option<PathBuf>,
    /// Train on the mirrored data (every frame flipped, steering negated).
    #[arg(long)]
    flip: bool,
    /// Mirror a random half of every batch (augmentation).
    #[arg(long)]
    augment_flip: bool,
    /// Start from another run's best weights (fine-tuning: defaults become lr 1e-4, L2 1e-4,
    /// 15 epochs).
    #[arg(long, value_hint = ValueHint::DirPath, conflicts_with = "init_weights")]
    init: Option<PathBuf>,
    /// Start from PyTorch-named safetensors weights (a head of another shape is re-initialised).
    #[arg(long, value_hint = ValueHint::FilePath)]
    init_weights: Option<PathBuf>,
    /// Epochs (default 50, or 15 with --init).
    #[arg(long)]
    epochs: Option<u64>,
    /// Adam learning rate (default 1e-4).
    #[arg(long)]
    lr: Option<f64>,
    /// L2 regularisation of conv/linear weights (default 1e-3, or 1e-4 with --init).
    #[arg(long)]
    l2: Option<f64>,
    /// Batch size (default 128).
    #[arg(long)]
    batch: Option<usize>,
    /// Seed of initialisation, data order and augmentation.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// PilotNet activation.
    #[arg(long, value_parser = one_of::<Activation>(Activation::CHOICES), default_value = "elu")]
    activation: Activation,
    /// PilotNet dropout before the fully connected layers.
    #[arg(long, default_value_t = 0.0)]
    dropout: f64,
    /// Arithmetic of the training steps; evaluation is always fp32.
    #[arg(long, value_parser = one_of::<PrecisionChoice>(PrecisionChoice::CHOICES), default_value = "fp32")]
    precision: PrecisionChoice,
    #[command(flatten)]
    device: DeviceArg,
    /// Adapt to a second domain while training on --data (the source): joint training, Deep
    /// CORAL or DANN; needs --target.
    #[arg(
        long,
        value_parser = one_of::<AdaptMethod>(AdaptMethod::CHOICES),
        requires = "target",
        conflicts_with = "resume"
    )]
    adapt: Option<AdaptMethod>,
    /// The target-domain data (.steer) of --adapt; an unlabelled recording
    /// (`prepare --unlabelled`) serves coral and dann.
    #[arg(long, value_hint = ValueHint::FilePath)]
    target: Option<PathBuf>,
    /// CORAL's weight λ, or DANN's largest gradient-reversal coefficient (default 1).
    #[arg(long, requires = "adapt")]
    adapt_lambda: Option<f64>,
    /// Hidden width of DANN's domain classifier (default 256).
    #[arg(long, requires = "adapt")]
    dann_hidden: Option<i64>,
    /// Joint training: the share of every batch drawn from the target (default 0.5).
    #[arg(long, requires = "adapt")]
    target_share: Option<f64>,
    /// L2-SP fine-tuning: the L2 penalty (--l2) pulls the weights towards the --init run's
    /// instead of towards zero.
    #[arg(long, requires = "init")]
    l2_sp: bool,
    /// Continue the interrupted run in this folder (an adapted run reopens its target file,
    /// or --target).
    #[arg(long, value_hint = ValueHint::DirPath, conflicts_with_all = ["arch", "init", "init_weights"])]
    resume: Option<PathBuf>,
    /// The run folder to create.
    #[arg(long, value_hint = ValueHint::DirPath, required_unless_present = "resume")]
    out: Option<PathBuf>,
}

/// Runs `steerlab train`.
pub fn run(a: TrainArgs, ui: &Ui) -> Result<()> {
    let device = a.device.get()?;
    if ui.verbose() {
        eprintln!("device: {}", a.device.line(device));
    }
    install_stop();
    let opts = TrainOptions {
        device,
        stop: Some(steerlab_data::stop::flag()),
    };
    let summary = if let Some(run) = &a.resume {
        let mut bar = Display::new(ui);
        steerlab_nn::train::resume_folder(
            run,
            a.data.as_deref(),
            a.target.as_deref(),
            &opts,
            &mut |e| bar.event(&e),
        )
        .with_context(|| format!("resuming {}", run.display()))?
    } else {
        let (Some(arch), Some(data_path), Some(out)) = (a.arch, a.data.clone(), a.out.clone())
        else {
            bail!("--arch, --data and --out are required (or --resume RUN)");
        };
        let init = Init::from_flags(a.init.as_ref(), a.init_weights.as_ref());
        let cfg = config(&a, arch);
        let data = open(&data_path)?;
        let target = a.target.as_deref().map(open).transpose()?;
        let mut bar = Display::new(ui);
        steerlab_nn::train::train_adapted(
            &cfg,
            &data,
            target.as_ref(),
            &out,
            init,
            &opts,
            &mut |e| bar.event(&e),
        )
        .map_err(|e| {
            let flag = e.train_flag(cfg.arch);
            with_flag(e, flag)
        })
        .with_context(|| format!("training {}", out.display()))?
    };
    report(&summary, ui);
    if summary.stopped {
        // Exit 130 / 143: `train && eval` must not go on with a half-trained model.
        return Err(super::Stopped.into());
    }
    Ok(())
}

/// The configuration of a new run: the defaults (of fine-tuning with `--init`) with the
/// flags given.
fn config(a: &TrainArgs, arch: Arch) -> TrainConfig {
    let base = TrainConfig::defaults_for(a.init.is_some());
    TrainConfig {
        arch,
        lr: a.lr.unwrap_or(base.lr),
        l2: a.l2.unwrap_or(base.l2),
        batch_size: a.batch.unwrap_or(base.batch_size),
        epochs: a.epochs.unwrap_or(base.epochs),
        seed: a.seed,
        flip: a.flip,
        augment_flip: a.augment_flip,
        precision: a.precision.resolve(),
        pilotnet: steerlab_nn::PilotNetConfig {
            activation: a.activation,
            dropout: a.dropout,
        },
        adapt: a.adapt.map(|m| {
            let d = AdaptConfig::new(m);
            AdaptConfig {
                lambda: a.adapt_lambda.unwrap_or(d.lambda),
                hidden: a.dann_hidden.unwrap_or(d.hidden),
                target_share: a.target_share.unwrap_or(d.target_share),
                ..d
            }
        }),
        l2_sp: a.l2_sp,
        ..base
    }
}

fn open(p: &std::path::Path) -> Result<SteerDataset> {
    SteerDataset::open(p).with_context(|| format!("reading {}", p.display()))
}

fn report(s: &TrainSummary, ui: &Ui) {
    if s.stopped {
        eprintln!("{}", s.interrupted_note());
    } else if ui.verbose() {
        println!("{s}");
    }
}

/// SIGINT (Ctrl-C) or SIGTERM asks the work to checkpoint and stop at its next step
/// boundary; a second signal exits at once ([`steerlab_data::stop`]). The program then exits
/// 130 or 143. Installed once per process; later calls do nothing.
pub fn install_stop() {
    if let Err(e) = steerlab_data::stop::install() {
        tracing::warn!("SIGINT / SIGTERM will not checkpoint: {e}");
    }
}
