//! The work of each kind of job of the study's graph ([`steerlab_study::jobs::JobKind`]), one
//! module per kind: [`data`] (the datasets and held-out routes) and [`budget`] (the
//! label-budget subsets), [`train`], [`eval`], [`saliency`], [`drive`], [`shift`] (the
//! side × look ablation) and [`report`]. [`execute`] hands a job to its kind's `run`;
//! [`crate::job::run_job`] does what every job does around it (dependencies, markers).

pub(crate) mod budget;
pub(crate) mod coral;
pub(crate) mod data;
pub(crate) mod drive;
pub(crate) mod eval;
pub(crate) mod l2_sp;
pub(crate) mod report;
pub(crate) mod saliency;
pub mod shift;
pub(crate) mod train;

use std::path::Path;
use std::sync::atomic::AtomicBool;

use serde::de::DeserializeOwned;
use steerlab_data::SteerDataset;
use steerlab_study::ExperimentConfig;
use steerlab_study::Side;
use steerlab_study::jobs::{DataJob, DataPaths, Graph, JobKind};

use crate::Event;
use crate::error::{Result, ResultExt};

/// What a job runs with: the experiment's configuration, graph and folder, the device, the
/// stop flag (Ctrl-C), whether it resumes (it was started before with the same inputs and
/// killed), and the data files' paths.
pub(crate) struct Ctx<'a> {
    /// The experiment's resolved configuration (`DIR/jobs/config.toml`).
    pub(crate) cfg: &'a ExperimentConfig,
    /// Its job graph.
    pub(crate) graph: &'a Graph,
    /// The experiment folder.
    pub(crate) dir: &'a Path,
    /// Where models run.
    pub(crate) device: tch::Device,
    /// Set on Ctrl-C: a training run checkpoints and stops, a drive stops.
    pub(crate) stop: &'static AtomicBool,
    /// The job was started before with the same inputs and did not finish.
    pub(crate) resume: bool,
    /// The data files of the experiment, relative to `dir`.
    pub(crate) paths: DataPaths,
}

impl Ctx<'_> {
    /// Opens the dataset `rel` (relative to the experiment folder).
    pub(crate) fn open(&self, rel: impl AsRef<Path>) -> Result<SteerDataset> {
        open(self.dir, rel)
    }
}

/// Does the work of a job of `kind`.
pub(crate) fn execute(
    ctx: &Ctx<'_>,
    kind: &JobKind,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    match kind {
        JobKind::Data(DataJob::Source(r)) => {
            data::dataset(ctx, Side::Source, *r, on_event)?;
        }
        JobKind::Data(DataJob::Target(r)) => {
            data::dataset(ctx, Side::Target, *r, on_event)?;
        }
        JobKind::Data(DataJob::Test) => {
            data::test_routes(ctx.dir, &ctx.cfg.target, on_event)?;
        }
        JobKind::Data(DataJob::Shift(world)) => {
            data::shift_routes(ctx.dir, ctx.cfg, *world, on_event)?;
        }
        JobKind::Data(DataJob::Budget) => budget::run(ctx, on_event)?,
        JobKind::Train(planned) => train::run(ctx, planned, on_event)?,
        JobKind::Eval(planned) => eval::run(ctx, planned)?,
        JobKind::Saliency(planned) => saliency::run(ctx, planned, on_event)?,
        JobKind::Drive(planned) => drive::run(ctx, planned)?,
        JobKind::Shift(planned) => shift::run(ctx, planned)?,
        JobKind::Report => report::run(ctx)?,
    }
    Ok(())
}

/// Opens the dataset `dir/rel`.
pub(crate) fn open(dir: &Path, rel: impl AsRef<Path>) -> Result<SteerDataset> {
    let p = dir.join(rel);
    SteerDataset::open(&p).with_context(|| format!("reading {}", p.display()))
}

/// Reads the JSON file `path` (`reading PATH` when it cannot be read, `parsing PATH` when it
/// is not what is expected).
pub(crate) fn read_json<T: DeserializeOwned>(path: &Path) -> Result<T> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}
