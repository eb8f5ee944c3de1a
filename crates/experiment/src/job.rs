//! One job of the study's graph ([`steerlab_study::jobs`]), run in this process: what
//! `steerlab experiment run-job DIR JOB_ID` does, locally or on a Slurm node.
//!
//! A job reads the experiment's resolved configuration from `DIR/jobs/config.toml`, checks that
//! its dependencies are done, writes its start marker, sets libtorch to `threads_per_job`
//! threads, does its work and writes its done marker (or its failure marker). A job that was
//! started with the same inputs and did not finish (killed) continues: a training run resumes
//! from its last checkpoint; other jobs start over (they write their files atomically).

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use steerlab_data::atomic::write_atomic;
use steerlab_data::{Split, SteerDataset};
use steerlab_nn::train::TrainOptions;
use steerlab_spec::run::files as run_files;
use steerlab_study::jobs::{DataJob, DataPaths, Graph, Job, JobKind};
use steerlab_study::layout::{SCHEMA_VERSION, files};
use steerlab_study::markers::{self, JobState};
use steerlab_study::{
    BudgetRow, ExperimentConfig, Method, PlannedRun, Results, Row, SeedRow, Side,
};

use crate::Event;
use crate::runner;

/// Reads `DIR/jobs/config.toml`, the configuration every job of the folder runs with.
pub fn read_config(dir: &Path) -> Result<ExperimentConfig> {
    let p = markers::config_path(dir);
    if !p.exists() {
        bail!(
            "{} is missing: {} is not a steerlab experiment folder (start one with `steerlab experiment --out {}`)",
            p.display(),
            dir.display(),
            dir.display()
        );
    }
    Ok(ExperimentConfig::read(&p)?)
}

/// Runs job `id` of the experiment in `dir` (see the module docs). Its start marker records
/// the launcher: `slurm` inside a Slurm job (`SLURM_JOB_ID` set), else `local`. Returns
/// `false` when it was already done.
pub fn run_job(
    dir: &Path,
    id: &str,
    device: tch::Device,
    stop: &'static AtomicBool,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<bool> {
    let launcher = if std::env::var_os("SLURM_JOB_ID").is_some() {
        "slurm"
    } else {
        "local"
    };
    let cfg = read_config(dir)?;
    let graph = Graph::of(&cfg);
    let Some(job) = graph.get(id) else {
        let ids: Vec<&str> = graph.jobs.iter().map(|j| j.id.as_str()).collect();
        bail!(
            "{}: no job {id:?} in this experiment (its jobs: {})",
            dir.display(),
            ids.join(", ")
        );
    };
    for d in &job.deps {
        let dep = graph.get(d).expect("dependencies are jobs of the graph");
        if !markers::is_done(dir, dep) {
            bail!("job {id} needs {d}, which is not done yet");
        }
    }
    let resume = match markers::state(dir, job) {
        JobState::Done(_) => return Ok(false),
        JobState::Started(_) => true,
        JobState::Failed(_) | JobState::Waiting => false,
    };
    markers::mark_started(dir, job, launcher)?;
    tch::set_num_threads(cfg.threads_per_job as i32);
    let t = Instant::now();
    match execute(&cfg, &graph, dir, job, device, stop, resume, on_event) {
        Ok(()) => {
            markers::mark_done(dir, job, t.elapsed().as_secs_f64())?;
            Ok(true)
        }
        Err(e) => {
            // An interrupted job stays "started" so that the next run resumes it.
            if !stop.load(Ordering::Relaxed) {
                markers::mark_failed(dir, job, &format!("{e:#}"))?;
            }
            Err(e.context(format!("job {id}")))
        }
    }
}

fn open(dir: &Path, rel: &str) -> Result<SteerDataset> {
    let p = dir.join(rel);
    SteerDataset::open(&p).with_context(|| format!("reading {}", p.display()))
}

#[allow(clippy::too_many_arguments)]
fn execute(
    cfg: &ExperimentConfig,
    graph: &Graph,
    dir: &Path,
    job: &Job,
    device: tch::Device,
    stop: &'static AtomicBool,
    resume: bool,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    let paths = DataPaths::of(cfg);
    match &job.kind {
        JobKind::Data(DataJob::Source) => {
            runner::dataset(dir, Side::Source, &cfg.source, on_event)?;
        }
        JobKind::Data(DataJob::Target) => {
            runner::dataset(dir, Side::Target, &cfg.target, on_event)?;
        }
        JobKind::Data(DataJob::Test) => {
            runner::test_routes(dir, &cfg.target, on_event)?;
        }
        JobKind::Data(DataJob::Shift(world)) => {
            runner::shift_routes(dir, cfg, *world, on_event)?;
        }
        JobKind::Data(DataJob::Budget) => {
            let target = open(dir, &paths.target)?;
            runner::budget_subsets(cfg, dir, &target, on_event)?;
        }
        JobKind::Train(planned) => {
            // A budget run reads its subset of the target train split instead of the target.
            let target_path = match planned.budget {
                Some(size) => DataPaths::budget(planned.seed, size),
                None => paths.target.clone(),
            };
            let data = open(
                dir,
                match planned.data {
                    Side::Source => &paths.source,
                    Side::Target => &target_path,
                },
            )?;
            let method = planned.strategy.recipe().method;
            if method == Method::AdaBn {
                return runner::adabn_run(dir, planned, &data, device, on_event);
            }
            // Joint, CORAL and DANN train on the source side with the target frames too.
            let target = if planned.data == Side::Source && method != Method::Supervised {
                Some(open(dir, &target_path)?)
            } else {
                None
            };
            // Every budget trains the steps of the whole target train split.
            let budget_batches = match (planned.budget, planned.data) {
                (Some(_), Side::Target) => {
                    let full = open(dir, &paths.target)?;
                    let frames = full.indices(Split::Train).len();
                    Some(frames.div_ceil(planned.hyper.batch) as u64)
                }
                _ => None,
            };
            let opts = TrainOptions {
                device,
                stop: Some(stop),
            };
            runner::train_run(
                cfg,
                dir,
                planned,
                &data,
                target.as_ref(),
                budget_batches,
                &opts,
                resume,
                on_event,
            )?;
        }
        JobKind::Eval(planned) => {
            let test = open(dir, &paths.test)?;
            if test.indices(Split::Test).is_empty() {
                bail!(
                    "{}: the test split is empty; use more frames or a smaller block_s",
                    test.path().display()
                );
            }
            runner::evaluate_run(cfg, dir, planned, &test, device)?;
        }
        JobKind::Saliency(planned) => {
            let test = open(dir, &paths.test)?;
            crate::stage::saliency_job(cfg, dir, &test, planned, device, on_event)?;
        }
        JobKind::Drive(planned) => {
            crate::drive::study_drive_job(cfg, dir, planned, device, stop)?;
        }
        JobKind::Shift(planned) => {
            crate::shift::shift_job(cfg, dir, planned, device, stop)?;
        }
        JobKind::Report => {
            report(cfg, graph, dir, &paths)?;
        }
    }
    Ok(())
}

/// The report job: `results.json` (every seed of every cell), `table.md`, `table.csv`,
/// `timings.json` (every job's seconds and the critical path), Figs. 3, 4, 7, 8 and the HTML
/// report.
fn report(cfg: &ExperimentConfig, graph: &Graph, dir: &Path, paths: &DataPaths) -> Result<()> {
    let source = open(dir, &paths.source)?;
    let target = open(dir, &paths.target)?;
    let test = open(dir, &paths.test)?;
    let mut rows: Vec<Row> = Vec::new();
    for planned in steerlab_study::plan(cfg) {
        let seed_row = read_seed_row(cfg, dir, &planned)?;
        match rows
            .iter_mut()
            .find(|r| r.arch == planned.arch && r.strategy == planned.strategy)
        {
            Some(r) => r.seeds.push(seed_row),
            None => rows.push(Row {
                arch: planned.arch,
                strategy: planned.strategy,
                seeds: vec![seed_row],
            }),
        }
    }
    if cfg.attention.samples > 0 {
        crate::stage::attention_figures(cfg, dir, &test, &mut rows)?;
    }
    let mut budget: Vec<BudgetRow> = Vec::new();
    for planned in steerlab_study::budget_plan(cfg) {
        let size = planned.budget.expect("a budget run has a budget");
        let seed_row = read_seed_row(cfg, dir, &planned)?;
        let subset = open(dir, &DataPaths::budget(planned.seed, size))?;
        match budget
            .iter_mut()
            .find(|r| r.arch == planned.arch && r.strategy == planned.strategy && r.size == size)
        {
            Some(r) => r.seeds.push(seed_row),
            None => budget.push(BudgetRow {
                arch: planned.arch,
                strategy: planned.strategy,
                size,
                frames: subset.len(),
                seeds: vec![seed_row],
            }),
        }
    }
    let idx = test.indices(Split::Test);
    let blocks = steerlab_data::split::time_blocks(
        test.timestamps_s(),
        test.sequence_ids(),
        test.meta().split.block_s,
    );
    let test_blocks = idx
        .iter()
        .map(|&i| blocks[i])
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    let (shift, shift_data) = crate::shift::rows(cfg, dir)?;
    let results = Results {
        schema_version: SCHEMA_VERSION,
        steerlab_version: env!("CARGO_PKG_VERSION").into(),
        config: cfg.clone(),
        source: runner::info(dir, &source),
        target: runner::info(dir, &target),
        test: runner::info(dir, &test),
        test_blocks,
        constant_baseline_mse_deg2: runner::constant_baseline(&target, &test),
        rows,
        budget,
        shift,
        shift_data,
    };
    write_atomic(&dir.join(files::RESULTS_JSON), results.to_json().as_bytes())?;
    write_atomic(
        &dir.join(files::TABLE_MD),
        steerlab_report::table::markdown(&results.rows).as_bytes(),
    )?;
    write_atomic(
        &dir.join(files::TABLE_CSV),
        steerlab_report::table::csv(&results.rows).as_bytes(),
    )?;
    write_timings(graph, dir)?;
    steerlab_report::write_report_with(dir, &crate::report_inputs::ReportSimulator)?;
    Ok(())
}

/// The Table I figures of one model: its `eval.json` and, with a drive stage, its drives.
fn read_seed_row(cfg: &ExperimentConfig, dir: &Path, planned: &PlannedRun) -> Result<SeedRow> {
    let eval = dir.join(planned.dir()).join(run_files::EVAL);
    let text =
        std::fs::read_to_string(&eval).with_context(|| format!("reading {}", eval.display()))?;
    let rep: steerlab_nn::eval::EvalReport =
        serde_json::from_str(&text).with_context(|| format!("parsing {}", eval.display()))?;
    let mut seed_row = runner::seed_row(planned, &rep);
    if !cfg.drive.routes.is_empty() {
        let d = crate::drive::study_drive_summary(cfg, dir, planned)?;
        seed_row.autonomy_pct = Some(d.autonomy_pct);
        seed_row.interventions_per_km = Some(d.interventions_per_km);
        seed_row.drive_routes = d.routes;
    }
    Ok(seed_row)
}

/// `timings.json`: every finished job's seconds and host, and the critical path (the longest
/// chain of dependent jobs: the least wall time any number of workers could reach).
pub(crate) fn write_timings(graph: &Graph, dir: &Path) -> Result<()> {
    // One read of each job's markers.
    let done: Vec<Option<markers::Done>> = graph
        .jobs
        .iter()
        .map(|j| match markers::state(dir, j) {
            JobState::Done(d) => Some(d),
            _ => None,
        })
        .collect();
    let seconds_of = |i: usize| done[i].as_ref().map_or(0.0, |d| d.seconds);
    let (path, critical) = graph.critical_path(|j| {
        graph
            .jobs
            .iter()
            .position(|x| x.id == j.id)
            .map_or(0.0, seconds_of)
    });
    let jobs: Vec<serde_json::Value> = graph
        .jobs
        .iter()
        .zip(&done)
        .filter_map(|(j, d)| {
            let d = d.as_ref()?;
            Some(serde_json::json!({
                "stage": j.id,
                "seconds": d.seconds,
                "host": d.host,
                "critical_path": path.contains(&j.id),
            }))
        })
        .collect();
    let total: f64 = (0..graph.jobs.len()).map(seconds_of).sum();
    let json = serde_json::json!({
        "jobs": jobs,
        "job_seconds_total": total,
        "critical_path": path,
        "critical_path_seconds": critical,
    });
    write_atomic(
        &dir.join(files::TIMINGS_JSON),
        (serde_json::to_string_pretty(&json)? + "\n").as_bytes(),
    )?;
    Ok(())
}
