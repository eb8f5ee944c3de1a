//! The work of the data, train and eval jobs: simulating (and selecting) the datasets and the
//! held-out test routes, training a planned run, evaluating it on the test set.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use steerlab_data::select::{SelectOptions, select_by_steering_variation};
use steerlab_data::steer::write_subset;
use steerlab_data::{PreprocessConfig, Split, SplitOptions, SteerDataset};
use steerlab_nn::train::{
    AdaptConfig, AdaptMethod, Init, RunConfig, TrainConfig, TrainOptions, files as run_files,
};
use steerlab_sim::Domain;
use steerlab_study::layout::files;
use steerlab_study::{
    DataConfig, DataInfo, ExperimentConfig, Method, PlannedRun, SeedRow, Side, Stage, World,
};

use crate::Event;

/// The training configuration of a planned run. A budget run on target frames draws
/// `budget_batches` batches per epoch (those of the whole target train split), so every
/// budget trains for the same number of steps.
pub(crate) fn train_config(
    cfg: &ExperimentConfig,
    planned: &PlannedRun,
    budget_batches: Option<u64>,
) -> TrainConfig {
    let base = match planned.stage {
        Stage::Finetune => TrainConfig::finetune_defaults(),
        Stage::Pretrain => TrainConfig::default(),
    };
    let a = &cfg.adapt;
    let adapt = |method| {
        Some(AdaptConfig {
            lambda: match method {
                AdaptMethod::Coral => a.coral_lambda,
                AdaptMethod::Dann => a.dann_lambda,
                AdaptMethod::Joint => 0.0,
            },
            hidden: a.dann_hidden,
            target_share: a.joint_target_share,
            ..AdaptConfig::new(method)
        })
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
            Method::Joint => adapt(AdaptMethod::Joint),
            Method::Coral => adapt(AdaptMethod::Coral),
            Method::Dann => adapt(AdaptMethod::Dann),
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
/// file's checksum). No training, so no `metrics.csv`.
pub(crate) fn adabn_run(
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

/// The label-budget subsets (`data-budget`): for every seed and size of `[budget]`, the
/// nested subset of the target train split ([`steerlab_study::budget`]) written as
/// `data/budget/seed-<s>/n-<N>.steer`, every frame in its Train split (the runs have no
/// validation frames: N counts every label they read).
pub(crate) fn budget_subsets(
    cfg: &ExperimentConfig,
    dir: &Path,
    target: &SteerDataset,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    use steerlab_study::budget::{block_order, nested_subset, train_blocks};
    let blocks = train_blocks(target);
    let train_frames: usize = blocks.iter().map(Vec::len).sum();
    let all_train = SplitOptions {
        fractions: [1.0, 0.0, 0.0],
        block_s: target.meta().split.block_s,
    };
    for &seed in &cfg.seeds {
        let order = block_order(blocks.len(), seed);
        for &size in &cfg.budget.sizes {
            let n = size.frames(train_frames).map_err(|e| {
                anyhow::anyhow!("[budget] sizes: {e} ({})", target.path().display())
            })?;
            let out = dir.join(steerlab_study::jobs::DataPaths::budget(seed, size));
            let subset = nested_subset(&blocks, &order, n);
            write_subset(
                target,
                &subset,
                &out,
                &all_train,
                format!(
                    "{} — label budget {} of {train_frames} train frames, seed {seed}",
                    target.meta().source,
                    size.label()
                ),
            )
            .with_context(|| format!("writing {}", out.display()))?;
            on_event(Event::Data {
                side: Side::Target,
                path: &out,
            });
        }
    }
    Ok(())
}

/// The record of an AdaBN run (`RUN/adabn.json`).
pub(crate) const ADABN_JSON: &str = "adabn.json";

/// Trains `planned`; `resume` (the job was started before with the same inputs and killed):
/// continues from its last checkpoint, else trains afresh (clearing what an older
/// configuration left in the run folder).
#[allow(clippy::too_many_arguments)]
pub(crate) fn train_run(
    cfg: &ExperimentConfig,
    dir: &Path,
    planned: &PlannedRun,
    data: &SteerDataset,
    target: Option<&SteerDataset>,
    budget_batches: Option<u64>,
    opts: &TrainOptions,
    resume: bool,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    let name = planned.seeded_name();
    let run_dir = dir.join(planned.dir());
    let tc = train_config(cfg, planned, budget_batches);
    let same = run_dir.join(run_files::CONFIG).exists()
        && RunConfig::read(&run_dir).is_ok_and(|have| have.train == tc);
    if !(resume && same) && run_dir.exists() {
        std::fs::remove_dir_all(&run_dir)
            .with_context(|| format!("clearing {} for a new run", run_dir.display()))?;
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
        steerlab_nn::train::resume_adapted(&run_dir, data, target, opts, &mut forward)
    } else {
        if run_dir.exists() {
            std::fs::remove_dir_all(&run_dir)
                .with_context(|| format!("clearing the unfinished {}", run_dir.display()))?;
        }
        let init = planned.init.as_ref().map(|from| Init::Run(dir.join(from)));
        steerlab_nn::train::train_adapted(&tc, data, target, &run_dir, init, opts, &mut forward)
    }
    .with_context(|| format!("training {}", run_dir.display()))?;
    if summary.stopped {
        bail!("interrupted during {name}; run the same command again to continue");
    }
    Ok(())
}

/// Evaluates the best checkpoint of `planned` on the test set (the Test split of `test`):
/// `eval.json`, `predictions.csv` and its Table I row (without the attention columns).
pub(crate) fn evaluate_run(
    cfg: &ExperimentConfig,
    dir: &Path,
    planned: &PlannedRun,
    test: &SteerDataset,
    device: tch::Device,
) -> Result<SeedRow> {
    let run_dir = dir.join(planned.dir());
    let (model, _) = steerlab_nn::load_model(run_dir.join(run_files::BEST), device)
        .with_context(|| format!("loading {}", run_dir.display()))?;
    let rep = steerlab_nn::eval::evaluate(&model, test, Split::Test, cfg.eval_batch)
        .with_context(|| format!("evaluating {}", planned.seeded_name()))?;
    rep.write_json(run_dir.join(run_files::EVAL))?;
    rep.write_predictions_csv(run_dir.join(run_files::PREDICTIONS))?;
    Ok(seed_row(planned, &rep))
}

/// The Table I row of one seed's model from its evaluation (attention columns empty).
pub(crate) fn seed_row(planned: &PlannedRun, rep: &steerlab_nn::eval::EvalReport) -> SeedRow {
    SeedRow {
        seed: planned.seed,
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
        autonomy_pct: None,
        interventions_per_km: None,
        drive_routes: Vec::new(),
    }
}

/// Whether a run finished all `epochs` (metrics.csv has them and `best` exists).
fn complete(run_dir: &Path, epochs: u64) -> bool {
    let m = run_dir.join(run_files::METRICS);
    let rows = std::fs::read_to_string(m).map_or(0, |s| s.lines().count().saturating_sub(1));
    rows as u64 >= epochs && run_dir.join(run_files::BEST).exists()
}

/// The `.steer` file of one side: the user's (checked to open), or simulated (and selected).
pub(crate) fn dataset(
    dir: &Path,
    side: Side,
    c: &DataConfig,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<PathBuf> {
    if let Some(p) = &c.steer {
        let d = SteerDataset::open(p).with_context(|| format!("reading {}", p.display()))?;
        if !d.is_labelled() {
            bail!(
                "{}: [{}] steer has no steering labels (an unlabelled recording); the study trains on the source's labels and fine-tunes and evaluates on the target's, so both sides need labelled recordings",
                p.display(),
                side.as_str()
            );
        }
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
    // `c.steer` is None here (returned above), so the side is simulated.
    let sim = c
        .sim_config(domain)
        .context("no simulator settings for a simulated side")?;
    let split = SplitOptions {
        fractions: c.split,
        block_s: c.block_s,
    };
    simulate(&data_dir, name, side, &sim, c, &split, &out, on_event)?;
    on_event(Event::Data { side, path: &out });
    Ok(out)
}

/// `data/target-test.steer`: one drive per road seed of `c.test_routes`, each selected by
/// steering variation at the density of the side's own drive, joined with the route index as
/// sequence id; every frame is in the Test split and every route is one time block.
pub(crate) fn test_routes(
    dir: &Path,
    c: &DataConfig,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<PathBuf> {
    let routes = c
        .test_routes
        .as_ref()
        .context("the target side has no test_routes")?;
    let data_dir = dir.join(files::DATA_DIR);
    let source = format!(
        "{} held-out left-hand routes of {} s (road seeds {:?}), selected by steering variation",
        routes.road_seeds.len(),
        routes.seconds,
        routes.road_seeds
    );
    held_out_routes(
        c,
        routes,
        None,
        &data_dir.join("routes"),
        &data_dir.join("target-test.steer"),
        source,
        on_event,
    )
}

/// `data/shift/<world>.steer`: the held-out routes of the side × look ablation in `world`,
/// as [`test_routes`] makes them, from the road seeds of `[ablation]` in the shared world of
/// both sides (the same roads in all four worlds, mirrored on the left-hand side).
pub(crate) fn shift_routes(
    dir: &Path,
    cfg: &ExperimentConfig,
    world: World,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<PathBuf> {
    let routes = &cfg.ablation.routes;
    let out = dir.join(world.data_path());
    let parts = out.with_extension("routes");
    let source = format!(
        "{} held-out routes of {} s in the {} world (road seeds {:?}, shared by the four worlds of the side × look ablation), selected by steering variation",
        routes.road_seeds.len(),
        routes.seconds,
        world.label(),
        routes.road_seeds
    );
    held_out_routes(
        &cfg.target,
        routes,
        Some(world),
        &parts,
        &out,
        source,
        on_event,
    )
}

/// One drive per road seed of `routes` with `c`'s settings (in `world`, if given), each
/// selected by steering variation at the density of `c`'s own drive, simulated into `parts`
/// and joined into `out` with the route index as sequence id; every frame is in the Test
/// split and every route is one time block. `source` describes the file.
fn held_out_routes(
    c: &DataConfig,
    routes: &steerlab_study::TestRoutes,
    world: Option<World>,
    parts: &Path,
    out: &Path,
    source: String,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<PathBuf> {
    std::fs::create_dir_all(parts)?;
    let frames = (routes.seconds * c.fps).round().max(2.0) as usize;
    let density = c.select.map(|n| n as f64 / c.frames as f64);
    // One block per route: the block is as long as the route.
    let split = SplitOptions {
        fractions: [0.0, 0.0, 1.0],
        block_s: routes.seconds + 1.0 / c.fps,
    };
    let mut kept = Vec::new();
    for (k, &seed) in routes.road_seeds.iter().enumerate() {
        let route = DataConfig {
            frames,
            sim_seed: seed,
            select: density.map(|d| ((frames as f64 * d).round() as usize).clamp(1, frames)),
            // The test routes are recorded driving only.
            recovery: steerlab_sim::RecoveryViews::default(),
            ..c.clone()
        };
        let sim = route
            .sim_config(Domain::LeftHand)
            .context("no simulator settings for a simulated side")?;
        let sim = match world {
            Some(w) => w.sim_config(sim),
            None => sim,
        };
        let path = parts.join(format!("route-{k:03}-seed-{seed}.steer"));
        simulate(
            parts,
            &format!("route-{k:03}"),
            Side::Target,
            &sim,
            &route,
            &split,
            &path,
            on_event,
        )?;
        kept.push(path);
    }
    let first = SteerDataset::open(&kept[0])?;
    let mut meta = first.meta().clone();
    meta.split = split.clone();
    meta.source = source;
    drop(first);
    let mut w = steerlab_data::steer::SteerWriter::create(out, meta)?;
    for (k, p) in kept.iter().enumerate() {
        let ds = SteerDataset::open(p)?;
        for i in 0..ds.len() {
            let speed = ds.speeds_mps()[i];
            w.push(
                ds.image(i),
                &steerlab_data::steer::FrameRecord {
                    steering_deg: ds.steering_deg()[i],
                    timestamp_s: ds.timestamps_s()[i],
                    sequence_id: k as u32,
                    speed_mps: speed.is_finite().then_some(speed),
                    lanes: ds.lanes(i),
                },
            )?;
        }
    }
    w.finish()?;
    std::fs::remove_dir_all(parts).ok();
    on_event(Event::Data {
        side: Side::Target,
        path: out,
    });
    Ok(out.to_path_buf())
}

/// Simulates `sim` into `out` (through `DIR/<name>-all.steer` and a selection when
/// `c.select` is set), reporting progress.
#[allow(clippy::too_many_arguments)]
fn simulate(
    data_dir: &Path,
    name: &str,
    side: Side,
    sim: &steerlab_sim::SimConfig,
    c: &DataConfig,
    split: &SplitOptions,
    out: &Path,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    let raw = if c.select.is_some() {
        data_dir.join(format!("{name}-all.steer"))
    } else {
        out.to_path_buf()
    };
    let total = sim.frames;
    // The simulator reports from its worker threads; the callback is not `Sync`, so the
    // count is relayed through an atomic and reported here between frames.
    let done = std::sync::atomic::AtomicUsize::new(0);
    std::thread::scope(|scope| -> Result<()> {
        let sim_job = scope.spawn(|| {
            steerlab_sim::synth_to_steer(sim, &raw, &PreprocessConfig::default(), split, &|n| {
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
        select(&raw, out, count.min(sim.frames), c.min_gap_s, split)?;
    }
    Ok(())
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

pub(crate) fn info(dir: &Path, ds: &SteerDataset) -> DataInfo {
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

/// MSE on the test set of always predicting the target train split's mean angle.
pub(crate) fn constant_baseline(target: &SteerDataset, test: &SteerDataset) -> f64 {
    let st = target.steering_deg();
    let train = target.indices(Split::Train);
    let mean = train.iter().map(|&i| st[i] as f64).sum::<f64>() / train.len().max(1) as f64;
    let truth = test.steering_deg();
    let idx = test.indices(Split::Test);
    idx.iter()
        .map(|&i| (truth[i] as f64 - mean).powi(2))
        .sum::<f64>()
        / idx.len().max(1) as f64
}
