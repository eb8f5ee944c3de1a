//! `steerlab experiment --dry-run`: the sizes of an experiment and an ETA from a measured
//! warm-up, without training.

use std::time::Instant;

use crate::error::Result;
use steerlab_nn::Arch;
use steerlab_nn::train::AdaptMethod;
use steerlab_study::{DataConfig, ExperimentConfig, Method, PlannedRun, Stage};

/// A side's world for a line of text: `right-hand`, or `left-hand (us look)` when its look is
/// not its side's own.
fn world(c: &DataConfig, own: steerlab_sim::Domain) -> String {
    match c.sim_config(own) {
        Some(s) if s.look.is_some() => format!("{} ({} look)", s.domain, s.look()),
        Some(s) => s.domain.to_string(),
        None => own.to_string(),
    }
}

/// Sizes, image passes and an ETA from a measured warm-up (`--dry-run`), as lines of text.
pub fn dry_run(cfg: &ExperimentConfig, device: tch::Device) -> Result<String> {
    let mut lines = data_lines(cfg);
    let budget = steerlab_study::plan::budget_plan(cfg);
    let models = steerlab_study::plan(cfg).len() + budget.len();
    lines.push(drive_line(cfg, models));
    if !cfg.ablation.is_off() {
        lines.push(ablation_line(cfg));
    }
    let mut total = 0.0;
    let precision = cfg.precision.resolve();
    for &arch in &cfg.archs {
        let s_per_img = measure(arch, cfg.pretrain.get(arch).batch, precision, device)?;
        stage_lines(cfg, arch, s_per_img, &mut total, &mut lines);
        let runs: Vec<&PlannedRun> = budget.iter().filter(|r| r.arch == arch).collect();
        if !runs.is_empty() {
            let (line, secs) = budget_line(cfg, arch, &runs, s_per_img);
            total += secs;
            lines.push(line);
        }
    }
    lines.push(format!(
        "total training ETA on {}: {:.1} h (from a {}-step {} warm-up per architecture)",
        steerlab_nn::train::device_name(device),
        total / 3600.0,
        WARMUP_STEPS,
        precision
    ));
    let mut text = String::new();
    for line in lines {
        text += &line;
        text.push('\n');
    }
    Ok(text)
}

/// Frames of `c` in its train split.
fn train_frames(c: &DataConfig) -> u64 {
    (c.select.unwrap_or(c.frames) as f64 * c.split[0]).round() as u64
}

/// Frames of `c` in its validation split.
fn val_frames(c: &DataConfig) -> u64 {
    (c.select.unwrap_or(c.frames) as f64 * c.split[1]).round() as u64
}

/// `N WORLD frames at F FPS (M min)` of a side.
fn side_frames(c: &DataConfig, own: steerlab_sim::Domain) -> String {
    format!(
        "{} {} frames at {} FPS ({:.1} min)",
        c.frames,
        world(c, own),
        c.fps,
        c.frames as f64 / c.fps / 60.0
    )
}

/// The source, the target, and the seeds with the test set.
fn data_lines(cfg: &ExperimentConfig) -> Vec<String> {
    vec![
        format!(
            "source: {}{}",
            side_frames(&cfg.source, steerlab_sim::Domain::RightHand),
            cfg.source
                .steer
                .as_ref()
                .map_or(String::new(), |p| format!(" from {}", p.display()))
        ),
        format!(
            "target: {}, {} selected",
            side_frames(&cfg.target, steerlab_sim::Domain::LeftHand),
            cfg.target
                .select
                .map_or("all".to_string(), |n| n.to_string())
        ),
        format!(
            "{}; test set: {}",
            replicates_text(cfg),
            cfg.target.test_routes.as_ref().map_or(
                "the target's test split".to_string(),
                |r| format!("{} held-out routes of {} s", r.road_seeds.len(), r.seconds)
            )
        ),
    ]
}

/// `replicates: pilotnet 3, resnet18 3, each in its own world`, or the seeds of a study whose
/// seeds share one world.
fn replicates_text(cfg: &ExperimentConfig) -> String {
    if cfg.replicates.is_none() {
        return format!("seeds: {:?} (every cell trained once per seed)", cfg.seeds);
    }
    let counts: Vec<String> = cfg
        .archs
        .iter()
        .map(|&a| format!("{a} {}", cfg.replicate_seeds(a).len()))
        .collect();
    let what = if cfg.varies_world() {
        "each with its own simulated source and target drive and initialisation"
    } else {
        "each a new initialisation and batch order on the same data"
    };
    format!("replicates: {} ({what})", counts.join(", "))
}

/// The drive stage: `models` drive every route.
fn drive_line(cfg: &ExperimentConfig, models: usize) -> String {
    let d = &cfg.drive;
    if d.routes.is_empty() {
        "drive: none (no [drive] routes)".into()
    } else {
        let km: f64 = steerlab_study::plan(cfg)
            .iter()
            .chain(&steerlab_study::budget_plan(cfg))
            .map(|r| cfg.drive_of(r).0 * d.routes.len() as f64)
            .sum();
        let p = &d.primary;
        format!(
            "drive: {models} models × {} left-hand routes at {} FPS: {km:.1} km of closed-loop driving ({} km a route; the primary questions' models PilotNet {} km and ResNet-18 {} km, with {} and {} recovery starts a route)",
            d.routes.len(),
            d.fps,
            d.km_per_route,
            p.pilotnet_km_per_route,
            p.resnet18_km_per_route,
            p.pilotnet_recovery_trials,
            p.resnet18_recovery_trials,
        )
    }
}

/// The side × look ablation (when it is on).
fn ablation_line(cfg: &ExperimentConfig) -> String {
    let (ab, d) = (&cfg.ablation, &cfg.drive);
    let shifted = steerlab_study::plan(cfg)
        .iter()
        .filter(|r| ab.strategies.contains(&r.strategy))
        .count();
    let drives = if ab.drive && !d.routes.is_empty() {
        format!(
            ", each driving the {} drive routes in every world ({:.1} km)",
            d.routes.len(),
            4.0 * shifted as f64 * d.routes.len() as f64 * d.km_per_route
        )
    } else {
        String::new()
    };
    format!(
        "side × look ablation: {shifted} models evaluated in 4 worlds on {} routes of {} s{drives}",
        ab.routes.road_seeds.len(),
        ab.routes.seconds
    )
}

/// Measured seconds per image of one architecture: a training step's (forward, backward and
/// Adam, per image of a batch) and a closed-loop step's (one forward pass of the fixed driving
/// batch, [`steerlab_nn::DRIVE_BATCH`] frames, shared by the cars driving in lockstep).
pub(crate) struct StepCosts {
    /// Seconds per training image at the pretraining batch size.
    pub train_s: f64,
    /// Seconds per forward pass of a driving batch (one lockstep step's inference).
    pub drive_pass_s: f64,
}

/// [`StepCosts`] of `arch` from a warm-up on `device`, with the `threads_per_job` libtorch
/// threads a job has (restored after).
pub(crate) fn step_costs(
    cfg: &ExperimentConfig,
    arch: Arch,
    device: tch::Device,
) -> Result<StepCosts> {
    let precision = cfg.precision.resolve();
    let threads = tch::get_num_threads();
    tch::set_num_threads(cfg.threads_per_job as i32);
    let costs =
        measure(arch, cfg.pretrain.get(arch).batch, precision, device).and_then(|train_s| {
            Ok(StepCosts {
                train_s,
                drive_pass_s: measure_forward(arch, device)?,
            })
        });
    tch::set_num_threads(threads);
    costs
}

/// Training seconds of one replicate of `arch` (its pretraining, fine-tuning and budget runs)
/// at `train_s` seconds per training image, as `--dry-run` predicts them.
pub(crate) fn replicate_training_s(cfg: &ExperimentConfig, arch: Arch, train_s: f64) -> f64 {
    let one = ExperimentConfig {
        replicates: Some(steerlab_study::Replicates::All(1)),
        ..cfg.clone()
    };
    let mut total = 0.0;
    stage_lines(&one, arch, train_s, &mut total, &mut Vec::new());
    let budget = steerlab_study::plan::budget_plan(&one);
    let runs: Vec<&PlannedRun> = budget.iter().filter(|r| r.arch == arch).collect();
    if !runs.is_empty() {
        total += budget_line(&one, arch, &runs, train_s).1;
    }
    total
}

/// Seconds per forward pass of `arch` at the driving batch, measured.
fn measure_forward(arch: Arch, device: tch::Device) -> Result<f64> {
    tch::manual_seed(0);
    let model = steerlab_nn::ModelConfig::new(arch).init(device)?;
    let shape = [
        steerlab_nn::DRIVE_BATCH as i64,
        steerlab_nn::model::INPUT_CHANNELS,
        steerlab_nn::model::INPUT_HEIGHT,
        steerlab_nn::model::INPUT_WIDTH,
    ];
    let x = tch::Tensor::rand(shape, (tch::Kind::Float, device));
    let _guard = tch::no_grad_guard();
    let run = || model.forward_in(&x, false, steerlab_nn::Precision::Fp32);
    let _ = run();
    let t = Instant::now();
    for _ in 0..WARMUP_STEPS * 3 {
        let _ = run();
    }
    Ok(t.elapsed().as_secs_f64() / (WARMUP_STEPS * 3) as f64)
}

/// The pretraining and fine-tuning lines of `arch` at `s_per_img` seconds per training
/// image, added to `lines`, their seconds to `total` (in that order).
fn stage_lines(
    cfg: &ExperimentConfig,
    arch: Arch,
    s_per_img: f64,
    total: &mut f64,
    lines: &mut Vec<String>,
) {
    let (pre, fine) = (cfg.pretrain.get(arch), cfg.finetune.get(arch));
    for (stage, h, c, runs) in [
        (
            "pretrain",
            pre,
            &cfg.source,
            runs_of(cfg, arch, Stage::Pretrain) * cfg.replicate_seeds(arch).len() as f64,
        ),
        (
            "finetune",
            fine,
            &cfg.target,
            runs_of(cfg, arch, Stage::Finetune) * cfg.replicate_seeds(arch).len() as f64,
        ),
    ] {
        let passes = (runs * (h.epochs * train_frames(c)) as f64).round() as u64;
        let val = (runs * (h.epochs * val_frames(c)) as f64).round() as u64;
        // Validation is forward only: about a third of a training pass.
        let secs = s_per_img * (passes as f64 + val as f64 / 3.0);
        *total += secs;
        lines.push(format!(
            "{arch} {stage}: {runs} run-equivalents × {} epochs × {} frames = {passes} training image passes (+{val} validation); ETA {:.1} h",
            h.epochs,
            train_frames(c),
            secs / 3600.0
        ));
    }
}

/// The budget runs of `arch` (`runs`, not empty): their line and seconds. Every budget run
/// trains the steps of its strategy's run on the whole split (a fine-tuning: those of the
/// target train split), without validation.
fn budget_line(
    cfg: &ExperimentConfig,
    arch: Arch,
    runs: &[&PlannedRun],
    s_per_img: f64,
) -> (String, f64) {
    let (pre, fine) = (cfg.pretrain.get(arch), cfg.finetune.get(arch));
    let passes: f64 = runs
        .iter()
        .map(|r| {
            let weight = weight_of(cfg, r.strategy.recipe().method);
            match r.strategy.recipe().stage {
                Stage::Pretrain => weight * (pre.epochs * train_frames(&cfg.source)) as f64,
                Stage::Finetune => weight * (fine.epochs * train_frames(&cfg.target)) as f64,
            }
        })
        .sum();
    let secs = s_per_img * passes;
    let line = format!(
        "{arch} budget: {} runs (strategies × budgets × seeds = {} × {} × {}) = {} training image passes (no validation); ETA {:.1} h",
        runs.len(),
        cfg.budget.strategies.len(),
        cfg.budget.sizes.len(),
        cfg.replicate_seeds(arch).len(),
        passes.round() as u64,
        secs / 3600.0
    );
    (line, secs)
}

const WARMUP_STEPS: usize = 3;

/// Runs of `arch` per seed in `stage`, in units of a plain run's image passes: joint, CORAL
/// and DANN pass a target batch beside every source batch (twice the images; joint at the
/// default half share), AdaBN trains nothing.
fn runs_of(cfg: &ExperimentConfig, arch: Arch, stage: Stage) -> f64 {
    steerlab_study::plan::strategies(cfg, arch)
        .into_iter()
        .filter(|s| s.recipe().stage == stage)
        .map(|s| weight_of(cfg, s.recipe().method))
        .sum()
}

/// A run of `method` in units of a plain run's image passes (L2-SP: one fine-tuning per
/// candidate α; CORAL with its λ balanced: the calibration run too).
fn weight_of(cfg: &ExperimentConfig, method: Method) -> f64 {
    match method {
        Method::Supervised => 1.0,
        Method::L2Sp => cfg.adapt.l2_sp_candidates().len() as f64,
        Method::Adapt(AdaptMethod::Coral) if cfg.adapt.coral_lambda.is_none() => 4.0,
        Method::Adapt(AdaptMethod::Coral | AdaptMethod::Dann) => 2.0,
        Method::Adapt(AdaptMethod::Joint) => 1.0 / (1.0 - cfg.adapt.joint_target_share),
        Method::AdaBn => 0.0,
    }
}

/// Seconds per training image (forward + backward + Adam) at `batch` and `precision`,
/// measured.
fn measure(
    arch: Arch,
    batch: usize,
    precision: steerlab_nn::Precision,
    device: tch::Device,
) -> Result<f64> {
    tch::manual_seed(0);
    let model = steerlab_nn::ModelConfig::new(arch).init(device)?;
    let mut adam = steerlab_nn::Adam::new(model.var_store(), steerlab_nn::AdamConfig::default())?;
    let shape = [
        batch as i64,
        steerlab_nn::model::INPUT_CHANNELS,
        steerlab_nn::model::INPUT_HEIGHT,
        steerlab_nn::model::INPUT_WIDTH,
    ];
    let x = tch::Tensor::rand(shape, (tch::Kind::Float, device)) * 2.0 - 1.0;
    let y = tch::Tensor::zeros([batch as i64, 1], (tch::Kind::Float, device));
    let mut step = || {
        adam.zero_grad();
        let loss = (model.forward_in(&x, true, precision) - &y)
            .square()
            .mean(tch::Kind::Float);
        loss.backward();
        adam.step();
    };
    step();
    let t = Instant::now();
    for _ in 0..WARMUP_STEPS {
        step();
    }
    Ok(t.elapsed().as_secs_f64() / (WARMUP_STEPS * batch) as f64)
}
