//! The experiment runner: data, the plan's runs, evaluation, the attention stage and the
//! result files.

use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use steerlab_data::atomic::write_atomic;
use steerlab_data::select::{SelectOptions, select_by_steering_variation};
use steerlab_data::steer::write_subset;
use steerlab_data::{PreprocessConfig, Split, SplitOptions, SteerDataset};
use steerlab_nn::train::{Init, RunConfig, TrainConfig, TrainOptions, files as run_files};
use steerlab_sim::Domain;
use steerlab_study::layout::{SCHEMA_VERSION, files};
use steerlab_study::{
    DataConfig, DataInfo, ExperimentConfig, PlannedRun, Results, Row, Side, Stage,
};

use crate::Event;

/// Seconds per stage, in order.
pub(crate) type Timings = Vec<(String, f64)>;

/// Runs (or continues) the experiment `cfg` in `dir` on `device`, reporting progress to
/// `on_event`. `stop`, once set (e.g. by Ctrl-C), makes the current run checkpoint and the
/// experiment return an error saying how to continue.
pub fn run(
    cfg: &ExperimentConfig,
    dir: &Path,
    device: tch::Device,
    stop: &'static AtomicBool,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<Results> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let mut timings: Timings = Vec::new();
    let t = Instant::now();
    let source_path = dataset(dir, Side::Source, &cfg.source, on_event)?;
    let target_path = dataset(dir, Side::Target, &cfg.target, on_event)?;
    timings.push(("data".into(), t.elapsed().as_secs_f64()));
    let source = SteerDataset::open(&source_path)
        .with_context(|| format!("reading {}", source_path.display()))?;
    let target = SteerDataset::open(&target_path)
        .with_context(|| format!("reading {}", target_path.display()))?;
    if target.indices(Split::Test).is_empty() {
        bail!(
            "{}: the target test split is empty; use more frames or a smaller target.block_s",
            target_path.display()
        );
    }
    let opts = TrainOptions {
        device,
        stop: Some(stop),
    };
    let mut rows = Vec::new();
    for planned in steerlab_study::plan(cfg) {
        let data = match planned.data {
            Side::Source => &source,
            Side::Target => &target,
        };
        let t = Instant::now();
        train_run(cfg, dir, &planned, data, &opts, on_event)?;
        timings.push((
            format!("train {}", planned.name()),
            t.elapsed().as_secs_f64(),
        ));
        let t = Instant::now();
        rows.push(evaluate_run(cfg, dir, &planned, &target, device)?);
        timings.push((
            format!("eval {}", planned.name()),
            t.elapsed().as_secs_f64(),
        ));
    }
    if cfg.attention.samples > 0 {
        crate::stage::run(cfg, dir, &target, &mut rows, device, on_event, &mut timings)?;
    }
    let results = Results {
        schema_version: SCHEMA_VERSION,
        steerlab_version: env!("CARGO_PKG_VERSION").into(),
        config: cfg.clone(),
        source: info(dir, &source),
        target: info(dir, &target),
        constant_baseline_mse_deg2: constant_baseline(&target),
        rows,
    };
    write_results(dir, &results, &timings)?;
    on_event(Event::Timings(&timings));
    Ok(results)
}

/// The training configuration of a planned run.
fn train_config(cfg: &ExperimentConfig, planned: &PlannedRun) -> TrainConfig {
    let base = match planned.stage {
        Stage::Finetune => TrainConfig::finetune_defaults(),
        Stage::Pretrain => TrainConfig::default(),
    };
    TrainConfig {
        arch: planned.arch,
        lr: planned.hyper.lr,
        l2: planned.hyper.l2,
        batch_size: planned.hyper.batch,
        epochs: planned.hyper.epochs,
        seed: planned.seed,
        flip: planned.flip,
        precision: cfg.precision,
        ..base
    }
}

/// Trains `planned` unless an earlier session finished it; resumes an interrupted one.
fn train_run(
    cfg: &ExperimentConfig,
    dir: &Path,
    planned: &PlannedRun,
    data: &SteerDataset,
    opts: &TrainOptions,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    let name = planned.name();
    let run_dir = dir.join(planned.dir());
    let tc = train_config(cfg, planned);
    if run_dir.join(run_files::CONFIG).exists() {
        // A run of another configuration must not be reused or resumed silently.
        let have =
            RunConfig::read(&run_dir).with_context(|| format!("reading {}", run_dir.display()))?;
        if have.train != tc {
            bail!(
                "{} was trained with other hyper-parameters than this experiment's \
                 ({:?} vs {:?}); remove it or use another --out",
                run_dir.display(),
                have.train,
                tc
            );
        }
    }
    if complete(&run_dir, tc.epochs) {
        on_event(Event::RunSkipped { name: &name });
        return Ok(());
    }
    on_event(Event::RunStarted {
        name: &name,
        epochs: tc.epochs,
        data: planned.data,
    });
    let mut forward = |e| on_event(Event::Train(e));
    let summary = if run_dir.join(run_files::LAST).exists() {
        steerlab_nn::train::resume(&run_dir, data, opts, &mut forward)
    } else {
        if run_dir.exists() {
            std::fs::remove_dir_all(&run_dir)
                .with_context(|| format!("clearing the unfinished {}", run_dir.display()))?;
        }
        let init = planned.init.as_ref().map(|from| Init::Run(dir.join(from)));
        steerlab_nn::train::train(&tc, data, &run_dir, init, opts, &mut forward)
    }
    .with_context(|| format!("training {}", run_dir.display()))?;
    if summary.stopped {
        bail!("interrupted during {name}; run the same command again to continue");
    }
    Ok(())
}

/// Evaluates the best checkpoint of `planned` on the target test split: `eval.json`,
/// `predictions.csv` and its Table I row (without the attention columns).
fn evaluate_run(
    cfg: &ExperimentConfig,
    dir: &Path,
    planned: &PlannedRun,
    target: &SteerDataset,
    device: tch::Device,
) -> Result<Row> {
    let run_dir = dir.join(planned.dir());
    let (model, _) = steerlab_nn::load_model(run_dir.join(run_files::BEST), device)
        .with_context(|| format!("loading {}", run_dir.display()))?;
    let rep = steerlab_nn::eval::evaluate(&model, target, Split::Test, cfg.eval_batch)
        .with_context(|| format!("evaluating {}", planned.name()))?;
    rep.write_json(run_dir.join(run_files::EVAL))?;
    rep.write_predictions_csv(run_dir.join(run_files::PREDICTIONS))?;
    Ok(Row {
        arch: planned.arch,
        strategy: planned.strategy,
        run: planned.dir(),
        count: rep.count,
        slope: rep.slope,
        pearson_r: rep.pearson_r,
        bias_deg: rep.bias_deg,
        mse_deg2: rep.mse_deg2,
        rmse_deg: rep.rmse_deg,
        mae_deg: rep.mae_deg,
        collapsed: rep.collapsed,
        saliency: None,
        saliency_roi: None,
        saliency_sd: None,
        saliency_roi_sd: None,
        saliency_images: None,
    })
}

/// `results.json`, `table.md`, `table.csv` and `timings.json`.
fn write_results(dir: &Path, results: &Results, timings: &Timings) -> Result<()> {
    write_atomic(&dir.join(files::RESULTS_JSON), results.to_json().as_bytes())?;
    write_atomic(
        &dir.join(files::TABLE_MD),
        steerlab_report::table::markdown(&results.rows).as_bytes(),
    )?;
    write_atomic(
        &dir.join(files::TABLE_CSV),
        steerlab_report::table::csv(&results.rows).as_bytes(),
    )?;
    let timings_json: Vec<serde_json::Value> = timings
        .iter()
        .map(|(s, t)| serde_json::json!({"stage": s, "seconds": t}))
        .collect();
    write_atomic(
        &dir.join(files::TIMINGS_JSON),
        (serde_json::to_string_pretty(&timings_json)? + "\n").as_bytes(),
    )?;
    Ok(())
}

/// Whether a run finished all `epochs` (metrics.csv has them and `best` exists).
fn complete(run_dir: &Path, epochs: u64) -> bool {
    let m = run_dir.join(run_files::METRICS);
    let rows = std::fs::read_to_string(m).map_or(0, |s| s.lines().count().saturating_sub(1));
    rows as u64 >= epochs && run_dir.join(run_files::BEST).exists()
}

/// The `.steer` file of one side: the user's, or simulated (and selected) once.
fn dataset(
    dir: &Path,
    side: Side,
    c: &DataConfig,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<PathBuf> {
    if let Some(p) = &c.steer {
        return Ok(p.clone());
    }
    let name = side.as_str();
    let domain = match side {
        Side::Source => Domain::RightHand,
        Side::Target => Domain::LeftHand,
    };
    let data_dir = dir.join(files::DATA_DIR);
    std::fs::create_dir_all(&data_dir)?;
    let out = data_dir.join(format!("{name}.steer"));
    let spec_path = data_dir.join(format!("{name}.spec.json"));
    let spec = serde_json::to_string_pretty(
        &serde_json::json!({ "domain": domain.to_string(), "data": c }),
    )? + "\n";
    if out.exists()
        && std::fs::read_to_string(&spec_path).is_ok_and(|s| s == spec)
        && SteerDataset::open_unverified(&out).is_ok()
    {
        on_event(Event::Data {
            side,
            path: &out,
            cached: true,
        });
        return Ok(out);
    }
    // `c.steer` is None here (returned above), so the side is simulated.
    let sim = c
        .sim_config(domain)
        .context("no simulator settings for a simulated side")?;
    let split = SplitOptions {
        fractions: c.split,
        block_s: c.block_s,
    };
    let raw = if c.select.is_some() {
        data_dir.join(format!("{name}-all.steer"))
    } else {
        out.clone()
    };
    let total = c.frames;
    // The simulator reports from its worker threads; the callback is not `Sync`, so the
    // count is relayed through an atomic and reported here between frames.
    let done = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|scope| -> Result<()> {
        let sim_job = scope.spawn(|| {
            steerlab_sim::synth_to_steer(&sim, &raw, &PreprocessConfig::default(), &split, &|n| {
                done.store(n, std::sync::atomic::Ordering::Relaxed)
            })
        });
        while !sim_job.is_finished() {
            on_event(Event::Simulating {
                side,
                frames: done.load(std::sync::atomic::Ordering::Relaxed),
                total,
            });
            std::thread::sleep(std::time::Duration::from_millis(100));
        }
        sim_job
            .join()
            .map_err(|_| anyhow::anyhow!("the simulator thread panicked"))?
            .with_context(|| format!("simulating {}", raw.display()))?;
        Ok(())
    })?;
    on_event(Event::Simulating {
        side,
        frames: total,
        total,
    });
    if let Some(count) = c.select {
        select(&raw, &out, count, c.min_gap_s, &split)?;
    }
    write_atomic(&spec_path, spec.as_bytes())?;
    on_event(Event::Data {
        side,
        path: &out,
        cached: false,
    });
    Ok(out)
}

/// Keeps `count` frames of `raw` selected by steering variation in `out`, then removes `raw`.
fn select(
    raw: &Path,
    out: &Path,
    count: usize,
    min_gap_s: f64,
    split: &SplitOptions,
) -> Result<()> {
    let all = SteerDataset::open(raw)?;
    let sel = select_by_steering_variation(
        all.steering_deg(),
        all.timestamps_s(),
        all.sequence_ids(),
        &SelectOptions {
            count,
            min_gap_s,
            ..SelectOptions::default()
        },
    )
    .with_context(|| format!("selecting frames of {}", raw.display()))?;
    write_subset(
        &all,
        &sel.indices,
        out,
        split,
        format!(
            "{} ({count} frames selected by steering variation)",
            all.meta().source
        ),
    )?;
    drop(all);
    std::fs::remove_file(raw).ok();
    Ok(())
}

fn info(dir: &Path, ds: &SteerDataset) -> DataInfo {
    let mut splits = [0usize; 3];
    for s in ds.splits() {
        splits[*s as usize] += 1;
    }
    DataInfo {
        path: ds
            .path()
            .strip_prefix(dir)
            .unwrap_or(ds.path())
            .display()
            .to_string(),
        checksum: ds.checksum(),
        frames: ds.len(),
        splits,
    }
}

fn constant_baseline(target: &SteerDataset) -> f64 {
    let st = target.steering_deg();
    let train = target.indices(Split::Train);
    let test = target.indices(Split::Test);
    let mean = train.iter().map(|&i| st[i] as f64).sum::<f64>() / train.len().max(1) as f64;
    test.iter()
        .map(|&i| (st[i] as f64 - mean).powi(2))
        .sum::<f64>()
        / test.len().max(1) as f64
}
