//! The train jobs: a planned run trained (or resumed), or, for AdaBN, its source model's
//! batch-norm statistics re-estimated on the target.

use std::path::Path;

use steerlab_data::{Split, SteerDataset};
use steerlab_nn::train::{
    AdaptConfig, AdaptMethod, Init, RunConfig, TrainConfig, TrainOptions, files as run_files,
};
use steerlab_study::jobs::DataPaths;
use steerlab_study::{ExperimentConfig, Method, PlannedRun, Side, Stage};

use super::Ctx;
use crate::Event;
use crate::error::{Result, ResultExt, bail};

/// The train job of `planned`: its data (a budget run's subset of the target train split
/// instead of the target) and, for joint, CORAL and DANN, the target frames beside them;
/// AdaBN re-estimates instead of training ([`adabn_run`]).
pub(crate) fn run(
    ctx: &Ctx<'_>,
    planned: &PlannedRun,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    let paths = &ctx.paths;
    // A budget run reads its subset of the target train split instead of the target.
    let target_path = match planned.budget {
        Some(size) => DataPaths::budget(planned.seed, size),
        None => paths.target(planned.seed),
    };
    let data = ctx.open(match planned.data {
        Side::Source => paths.source(planned.seed),
        Side::Target => target_path.clone(),
    })?;
    let method = planned.strategy.recipe().method;
    if method == Method::AdaBn {
        return adabn_run(ctx.dir, planned, &data, ctx.device, on_event);
    }
    // Joint, CORAL and DANN train on the source side with the target frames too.
    let target = if planned.data == Side::Source && method != Method::Supervised {
        Some(ctx.open(&target_path)?)
    } else {
        None
    };
    let budget_batches = budget_batches(ctx, planned)?;
    let tc = train_config(ctx.cfg, planned, budget_batches);
    if method == Method::L2Sp && ctx.cfg.adapt.l2_sp_alpha.is_none() {
        return super::l2_sp::select(ctx, planned, &data, tc, on_event);
    }
    if let (Method::Adapt(AdaptMethod::Coral), None, Some(t)) =
        (method, ctx.cfg.adapt.coral_lambda, &target)
    {
        return super::coral::balance(ctx, planned, &data, t, tc, on_event);
    }
    let run = TrainJob {
        name: planned.seeded_name(),
        run_dir: ctx.dir.join(planned.dir()),
        tc,
        init: planned
            .init
            .as_ref()
            .map(|from| Init::Run(ctx.dir.join(from))),
        data: planned.data,
    };
    train_run(ctx, &run, &data, target.as_ref(), on_event)
}

/// One training of a train job: its name in events, its folder, configuration and start.
pub(super) struct TrainJob {
    /// `pilotnet-finetuned s1`, as events name it.
    pub name: String,
    /// The run folder.
    pub run_dir: std::path::PathBuf,
    /// Its training configuration.
    pub tc: TrainConfig,
    /// Where it starts from.
    pub init: Option<Init>,
    /// The side of the data it trains on.
    pub data: Side,
}

/// Every budget trains the steps of the whole target train split: the batches per epoch of a
/// budget run on target frames.
fn budget_batches(ctx: &Ctx<'_>, planned: &PlannedRun) -> Result<Option<u64>> {
    Ok(match (planned.budget, planned.data) {
        (Some(_), Side::Target) => {
            let full = ctx.open(ctx.paths.target(planned.seed))?;
            let frames = full.indices(Split::Train).len();
            Some(frames.div_ceil(planned.hyper.batch) as u64)
        }
        _ => None,
    })
}

/// The training configuration of a planned run. A budget run on target frames draws
/// `budget_batches` batches per epoch (those of the whole target train split), so every
/// budget trains for the same number of steps.
pub(super) fn train_config(
    cfg: &ExperimentConfig,
    planned: &PlannedRun,
    budget_batches: Option<u64>,
) -> TrainConfig {
    let base = match planned.stage {
        Stage::Finetune => TrainConfig::finetune_defaults(),
        Stage::Pretrain => TrainConfig::default(),
    };
    let a = &cfg.adapt;
    let adapt = |method| AdaptConfig {
        lambda: match method {
            // Balanced: the calibration run's λ until `coral::balance` sets it.
            AdaptMethod::Coral => a.coral_lambda.unwrap_or(super::coral::CALIBRATION_LAMBDA),
            AdaptMethod::Dann => a.dann_lambda,
            AdaptMethod::Joint => 0.0,
        },
        hidden: a.dann_hidden,
        target_share: a.joint_target_share,
        ..AdaptConfig::new(method)
    };
    let method = planned.strategy.recipe().method;
    let l2_sp = method == Method::L2Sp;
    TrainConfig {
        arch: planned.arch,
        lr: planned.hyper.lr,
        l2: match (l2_sp, a.l2_sp_alpha) {
            (true, Some(alpha)) => alpha,
            _ => planned.hyper.l2,
        },
        batch_size: planned.hyper.batch,
        epochs: planned.hyper.epochs,
        seed: planned.seed,
        flip: planned.flip,
        precision: cfg.precision.resolve(),
        adapt: match method {
            Method::Adapt(m) => Some(adapt(m)),
            Method::Supervised | Method::AdaBn | Method::L2Sp => None,
        },
        l2_sp,
        batches_per_epoch: budget_batches,
        ..base
    }
}

/// The AdaBN "run" of `planned`: its source model with every batch-norm layer's statistics
/// re-estimated on the target train frames (never their labels), written as the run's
/// `best.safetensors` with `adabn.json` (frames, passes, layers, the source run and the target
/// file's checksum) and `preprocessing.json` (the target's). No training, so no `metrics.csv`.
fn adabn_run(
    dir: &Path,
    planned: &PlannedRun,
    target: &SteerDataset,
    device: tch::Device,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    let name = planned.seeded_name();
    let run_dir = dir.join(planned.dir());
    let record = run_dir.join(ADABN_JSON);
    if record.exists() && run_dir.join(run_files::BEST).exists() {
        on_event(Event::RunSkipped { name: &name });
        return Ok(());
    }
    let from = planned
        .init
        .as_ref()
        .context("an AdaBN run starts from the source model")?;
    let source_best = dir.join(from).join(run_files::BEST);
    let (model, meta) = steerlab_nn::load_model(&source_best, device)
        .with_context(|| format!("loading {}", source_best.display()))?;
    let frames = target.indices(Split::Train);
    let report = steerlab_nn::adapt::adapt_batch_norm(&model, target, &frames)
        .with_context(|| format!("AdaBN of {name} on {}", target.path().display()))?;
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    steerlab_nn::save_checkpoint(run_dir.join(run_files::BEST), &model, None, &meta.state)?;
    // The frames it was adapted on say how its inputs are prepared (`steerlab predict`, the
    // Python companion).
    steerlab_nn::eval::RunPreprocessing::of(target).write(&run_dir)?;
    let json = serde_json::json!({
        "strategy": planned.strategy.to_string(),
        "source_run": from,
        "target": target.path().display().to_string(),
        "target_checksum": target.checksum(),
        "target_frames": report.frames,
        "passes": report.passes,
        "batch_norm_layers": report.layers,
    });
    steerlab_data::atomic::write_atomic(
        &record,
        serde_json::to_string_pretty(&json)
            .expect("plain JSON")
            .as_bytes(),
    )
    .with_context(|| format!("writing {}", record.display()))?;
    Ok(())
}

/// The record of an AdaBN run (`RUN/adabn.json`).
const ADABN_JSON: &str = "adabn.json";

/// Trains `run`; `resume` (the job was started before with the same inputs and killed):
/// continues from its last checkpoint, else trains afresh (clearing what an older
/// configuration left in the run folder). A finished run's `last.safetensors` keeps only its
/// weights ([`steerlab_nn::train::drop_optimiser_state`]): the Adam moments (twice the
/// weights: 87 MB of a ResNet-18 run's 175 MB) serve only to resume an unfinished run, and a
/// study never extends a finished one (other epochs are another configuration, trained
/// afresh).
pub(super) fn train_run(
    ctx: &Ctx<'_>,
    run: &TrainJob,
    data: &SteerDataset,
    target: Option<&SteerDataset>,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    let opts = &TrainOptions {
        device: ctx.device,
        stop: Some(ctx.stop),
    };
    let (name, run_dir, tc, resume) = (&run.name, &run.run_dir, &run.tc, ctx.resume);
    let same = run_dir.join(run_files::CONFIG).exists()
        && RunConfig::read(run_dir).is_ok_and(|have| have.train == *tc);
    if !(resume && same) && run_dir.exists() {
        std::fs::remove_dir_all(run_dir)
            .with_context(|| format!("clearing {} for a new run", run_dir.display()))?;
    }
    if complete(run_dir, tc.epochs) {
        // (A job killed between its last epoch and the slimming slims it now.)
        drop_optimiser_state(run_dir, tc.epochs)?;
        on_event(Event::RunSkipped { name });
        return Ok(());
    }
    on_event(Event::RunStarted {
        name,
        epochs: tc.epochs,
        data: run.data,
    });
    let mut forward = |e| on_event(Event::Train(e));
    let summary = if run_dir.join(run_files::LAST).exists() {
        steerlab_nn::train::resume_adapted(run_dir, data, target, opts, &mut forward)
    } else {
        if run_dir.exists() {
            std::fs::remove_dir_all(run_dir)
                .with_context(|| format!("clearing the unfinished {}", run_dir.display()))?;
        }
        let init = run.init.clone();
        steerlab_nn::train::train_adapted(tc, data, target, run_dir, init, opts, &mut forward)
    }
    .with_context(|| format!("training {}", run_dir.display()))?;
    if summary.stopped {
        bail!("interrupted during {name}; run the same command again to continue");
    }
    drop_optimiser_state(run_dir, tc.epochs)
}

/// [`steerlab_nn::train::drop_optimiser_state`] of a complete run of `epochs` whose `last` has
/// them all. (A job killed after the last epoch's `metrics.csv` row and before its `last`
/// leaves the older `last` as it is.)
fn drop_optimiser_state(run_dir: &Path, epochs: u64) -> Result<()> {
    let last = run_dir.join(run_files::LAST);
    if !last.exists() || steerlab_nn::read_checkpoint_meta(&last)?.state.epoch < epochs {
        return Ok(());
    }
    steerlab_nn::train::drop_optimiser_state(run_dir)
        .with_context(|| format!("slimming the finished {}", run_dir.display()))
}

/// The start of a train job that trains candidates and keeps one (L2-SP's α, CORAL's λ):
/// the run's name, folder and `record` file, its folder cleared unless resuming; `None` (and
/// a skipped-run event) when the record and a complete run are already there.
pub(super) fn open_chosen_run(
    ctx: &Ctx<'_>,
    planned: &PlannedRun,
    record: &str,
    epochs: u64,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<Option<(String, std::path::PathBuf, std::path::PathBuf)>> {
    let name = planned.seeded_name();
    let run_dir = ctx.dir.join(planned.dir());
    let record = run_dir.join(record);
    if !ctx.resume && run_dir.exists() {
        std::fs::remove_dir_all(&run_dir)
            .with_context(|| format!("clearing {} for a new run", run_dir.display()))?;
    }
    if record.exists() && complete(&run_dir, epochs) {
        on_event(Event::RunSkipped { name: &name });
        return Ok(None);
    }
    Ok(Some((name, run_dir, record)))
}

/// Whether a run finished all `epochs` (metrics.csv has them and `best` exists).
pub(super) fn complete(run_dir: &Path, epochs: u64) -> bool {
    let m = run_dir.join(run_files::METRICS);
    let rows = std::fs::read_to_string(m).map_or(0, |s| s.lines().count().saturating_sub(1));
    rows as u64 >= epochs && run_dir.join(run_files::BEST).exists()
}
