//! The eval jobs: a model's best checkpoint evaluated on the test set, and its Table I row.

use std::path::Path;

use steerlab_data::{Split, SteerDataset};
use steerlab_nn::eval::EvalReport;
use steerlab_nn::train::files as run_files;
use steerlab_study::{ExperimentConfig, PlannedRun, SeedRow};

use super::Ctx;
use crate::error::{Result, ResultExt, bail};

/// The eval job of `planned`: [`evaluate_run`] on the Test split of the test set (an error
/// when it is empty).
pub(crate) fn run(ctx: &Ctx<'_>, planned: &PlannedRun) -> Result<()> {
    let test = ctx.open(&ctx.paths.test)?;
    if test.indices(Split::Test).is_empty() {
        bail!(
            "{}: the test split is empty; use more frames or a smaller block_s",
            test.path().display()
        );
    }
    evaluate_run(ctx.cfg, ctx.dir, planned, &test, ctx.device)?;
    Ok(())
}

/// The `eval.json` of a run (or of a world of its shift job) in `dir`.
pub(crate) fn read_eval(dir: &Path) -> Result<EvalReport> {
    super::read_json(&dir.join(run_files::EVAL))
}

/// The test MSE of the run in `dir` from its `eval.json`, deg² (`None` when it cannot be
/// read).
pub(crate) fn eval_mse(dir: &Path) -> Option<f64> {
    read_eval(dir).ok().map(|r| r.mse_deg2)
}

/// Evaluates the best checkpoint of `planned` on the test set (the Test split of `test`):
/// `eval.json`, `predictions.csv` and its Table I row (without the attention columns).
fn evaluate_run(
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
pub(crate) fn seed_row(planned: &PlannedRun, rep: &EvalReport) -> SeedRow {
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
