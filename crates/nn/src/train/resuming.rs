//! Resuming a run from its folder: [`resume`], [`resume_adapted`] and [`resume_folder`]
//! check the data against `config.toml` and continue from `last`, bit-exact.

use std::path::Path;

use steerlab_data::SteerDataset;
use tch::Device;

use super::adaptation::{Classifier, TargetSide};
use super::epoch::{Progress, Run};
use super::run_files::{read_epoch_rows, remove_stale_temporaries, write_provenance};
use super::start::{RunInputs, Splits, initial_model, optimiser, start};
use super::{DataRecord, Init, RunConfig, TrainEvent, TrainOptions, TrainSummary, files};
use crate::checkpoint::{CheckpointMeta, load_checkpoint_with, read_checkpoint_meta};
use crate::error::{NnError, Result};

// What the docs link to.
#[cfg(doc)]
use super::{train, train_adapted};

/// The `config.toml` of the run folder `run_dir`, or [`NnError::RunFolder`] when it has none.
fn read_run_folder(run_dir: &Path) -> Result<RunConfig> {
    if !run_dir.join(files::CONFIG).exists() {
        return Err(NnError::RunFolder {
            path: run_dir.into(),
            reason: format!("no {} here: not a run folder", files::CONFIG),
        });
    }
    RunConfig::read(run_dir)
}

/// Checks that `found` is the data `rec` of the run's `config` names (by checksum).
fn same_data(config: &Path, rec: &DataRecord, found: &SteerDataset) -> Result<()> {
    let checksum = found.checksum();
    if checksum == rec.checksum {
        return Ok(());
    }
    Err(NnError::DataMismatch {
        config: config.into(),
        expected_path: rec.path.display().to_string(),
        expected_checksum: rec.checksum.clone(),
        found_path: found.path().display().to_string(),
        found_checksum: checksum,
    })
}

/// [`resume_adapted`] of the run folder `run_dir` with the files its `config.toml` names:
/// the training data, or `data` where given (the same file moved: its checksum must match),
/// and an adapted run's target, or `target` where given. A file that cannot be opened is
/// [`NnError::Dataset`], naming it.
pub fn resume_folder(
    run_dir: impl AsRef<Path>,
    data: Option<&Path>,
    target: Option<&Path>,
    opts: &TrainOptions<'_>,
    progress: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary> {
    let run_dir = run_dir.as_ref();
    let cfg = read_run_folder(run_dir)?;
    let open = |p: &Path| {
        SteerDataset::open(p).map_err(|source| NnError::Dataset {
            path: p.into(),
            source: Box::new(source),
        })
    };
    let data = open(data.unwrap_or(&cfg.data.path))?;
    let target = match (target, &cfg.target) {
        (Some(p), _) => Some(open(p)?),
        (None, Some(t)) => Some(open(&t.path)?),
        (None, None) => None,
    };
    resume_read(run_dir, cfg, &data, target.as_ref(), opts, progress)
}

/// Continues the run in `run_dir` from its `last` checkpoint on `data` (the same file: its
/// checksum must match the one in `config.toml`), to the same weights and `metrics.csv` as an
/// uninterrupted run (bit-exact on the CPU with the same thread count). A finished run returns
/// at once; a run stopped before its first checkpoint starts over from its `config.toml`.
/// Temporary files a killed session left behind are removed first.
///
/// Errors: no run in `run_dir`, an unreadable `config.toml` (unknown key, bad value), other
/// data ([`NnError::DataMismatch`]), a damaged checkpoint, and the errors of [`train`].
pub fn resume(
    run_dir: impl AsRef<Path>,
    data: &SteerDataset,
    opts: &TrainOptions<'_>,
    progress: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary> {
    resume_adapted(run_dir, data, None, opts, progress)
}

/// [`resume`] of a run started by [`train_adapted`]: `target` must be the same target file
/// (its checksum is checked against `config.toml`'s), and is required exactly when the run
/// has one.
pub fn resume_adapted(
    run_dir: impl AsRef<Path>,
    data: &SteerDataset,
    target: Option<&SteerDataset>,
    opts: &TrainOptions<'_>,
    progress: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary> {
    let run_dir = run_dir.as_ref();
    let run_cfg = read_run_folder(run_dir)?;
    resume_read(run_dir, run_cfg, data, target, opts, progress)
}

/// [`resume_adapted`] with the run's `config.toml` already read.
fn resume_read(
    run_dir: &Path,
    run_cfg: RunConfig,
    data: &SteerDataset,
    target: Option<&SteerDataset>,
    opts: &TrainOptions<'_>,
    progress: &mut dyn FnMut(TrainEvent),
) -> Result<TrainSummary> {
    let config_path = run_dir.join(files::CONFIG);
    remove_stale_temporaries(run_dir)?;
    same_data(&config_path, &run_cfg.data, data)?;
    if let (Some(t), Some(rec)) = (target, &run_cfg.target) {
        same_data(&config_path, rec, t)?;
    }
    let cfg = run_cfg.train;
    let inputs = RunInputs {
        cfg,
        data,
        splits: Splits::of(data)?,
        target: TargetSide::of(&cfg, target)?,
        run_dir,
    };
    let init = run_cfg.init.as_ref();
    if !run_dir.join(files::LAST).exists() {
        finished_without_checkpoint(run_dir, inputs.cfg.epochs)?;
        // Stopped before the first checkpoint (killed during epoch 1): nothing was saved
        // but the configuration, so the run starts over from it, to the same bits.
        tracing::info!(run = %run_dir.display(), "no checkpoint yet: starting the run over");
        write_provenance(run_dir, "resume", opts.device)?;
        let model = initial_model(&cfg, init, opts.device)?;
        return start(inputs, model, opts, progress);
    }
    let meta = read_checkpoint_meta(run_dir.join(files::LAST))?;
    if meta.state.epoch >= inputs.cfg.epochs {
        // Finished: nothing to train (and a study's `last` holds no optimiser state to load).
        return finished_summary(run_dir, &meta);
    }
    restore(inputs, init, opts.device)?.train_epochs(opts, progress)
}

/// The summary of a run whose `last` checkpoint (`meta`) has every epoch.
fn finished_summary(run_dir: &Path, meta: &CheckpointMeta) -> Result<TrainSummary> {
    let progress = progress_of(run_dir, meta)?;
    Ok(TrainSummary {
        run_dir: run_dir.into(),
        stopped: false,
        epochs_completed: meta.state.epoch,
        steps: meta.state.step,
        best_epoch: progress.best_epoch,
        best_val_mse_deg2: progress.best_val(),
        epochs: Vec::new(),
    })
}

/// The trainer's running state kept in a `last` checkpoint's metadata.
fn progress_of(run_dir: &Path, meta: &CheckpointMeta) -> Result<Progress> {
    serde_json::from_value(meta.state.rng_state.clone()).map_err(|e| NnError::BadMetadata {
        path: run_dir.join(files::LAST),
        key: "state.rng_state".into(),
        reason: e.to_string(),
    })
}

/// Rewrites a finished run's `last.safetensors` with its weights and training state only,
/// dropping the Adam moments (twice the weights) and DANN's domain classifier, which serve
/// only to continue an unfinished run: `eval`/`export`/`drive --checkpoint last` still read
/// it, and a resume of the run still reports it finished. A study does this for every run
/// it finishes. A run that is not finished is refused (its `last` is what resumes it).
pub fn drop_optimiser_state(run_dir: impl AsRef<Path>) -> Result<()> {
    let run_dir = run_dir.as_ref();
    let cfg = read_run_folder(run_dir)?;
    let last = run_dir.join(files::LAST);
    let meta = read_checkpoint_meta(&last)?;
    if meta.state.epoch < cfg.train.epochs {
        return Err(NnError::RunFolder {
            path: last,
            reason: format!(
                "the run has {} of its {} epochs: its optimiser state is what resumes it",
                meta.state.epoch, cfg.train.epochs
            ),
        });
    }
    if meta.adam.is_none() {
        return Ok(());
    }
    let (model, meta) = crate::checkpoint::load_model(&last, Device::Cpu)?;
    crate::checkpoint::save_checkpoint(&last, &model, None, &meta.state)
}

/// The run of `inputs` (started from `init`) as its `last` checkpoint left it: the model, the
/// optimiser and DANN's classifier, the position, and the CSV rows of the epochs it completed.
/// Records the session in `provenance.json`.
fn restore<'a>(inputs: RunInputs<'a>, init: Option<&Init>, device: Device) -> Result<Run<'a>> {
    let (cfg, run_dir) = (inputs.cfg, inputs.run_dir);
    let last = run_dir.join(files::LAST);
    // L2-SP's anchors are the starting weights, rebuilt as the run began.
    let mut model = if cfg.l2_sp {
        initial_model(&cfg, init, device)?
    } else {
        tch::manual_seed(cfg.seed as i64);
        cfg.model_config().init(device)?
    };
    let (mut adam, classifier) = optimiser(&cfg, &model, device)?;
    let extra = classifier.as_ref().map(Classifier::variables);
    let meta = load_checkpoint_with(&last, &mut model, Some(&mut adam), extra.as_deref())?;
    let progress = progress_of(run_dir, &meta)?;
    let rows = read_epoch_rows(run_dir, meta.state.epoch as usize)?;
    write_provenance(run_dir, "resume", device)?;
    tracing::info!(
        run = %run_dir.display(),
        epoch = meta.state.epoch + 1,
        batch = meta.state.position,
        "resuming"
    );
    Ok(Run::new(inputs, model, adam, classifier).at(meta.state, progress, rows))
}

/// Refuses to start over a run whose `metrics.csv` already has all its `epochs` but which has
/// no `last.safetensors` (deleted by hand, say): starting over would replace the finished
/// run's `best`.
fn finished_without_checkpoint(run_dir: &Path, epochs: u64) -> Result<()> {
    let metrics = run_dir.join(files::METRICS);
    let done = std::fs::read_to_string(&metrics)
        .map_or(0, |s| s.lines().skip(1).filter(|l| !l.is_empty()).count());
    if (done as u64) < epochs || !run_dir.join(files::BEST).exists() {
        return Ok(());
    }
    Err(NnError::RunFolder {
        path: run_dir.join(files::LAST),
        reason: format!(
            "missing, but {} has all the run's epochs ({done}): this run is finished and there is \
             nothing to resume; to train it further, start a new run from it with `steerlab \
             train --init {}`",
            metrics.display(),
            run_dir.display()
        ),
    })
}
