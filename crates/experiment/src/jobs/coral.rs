//! CORAL with its λ set by Sun & Saenko's rule (`adapt.coral_lambda` absent): "the weight λ
//! is chosen so that at the end of training the classification loss and the CORAL loss are
//! roughly the same" (Deep CORAL, 2016).
//!
//! The train job of a `coral` run first trains a calibration run at λ = 1 into
//! `RUN/lambda-calibration/`, reads the last epoch of its `align.csv` (the source MSE and the
//! unweighted CORAL term, in the loss's units), trains the run at λ = task / CORAL into
//! `RUN/lambda-<λ>/`, copies that run's files into `RUN/`, and records both runs' end-of-training
//! terms and the choice in `RUN/coral_lambda.json`. Both runs resume like any run. No target
//! label is read: CORAL stays unsupervised.

use std::path::Path;

use serde::{Deserialize, Serialize};
use steerlab_data::SteerDataset;
use steerlab_nn::train::{Init, TrainConfig, files as run_files};
use steerlab_study::PlannedRun;

use super::Ctx;
use super::l2_sp::copy_run_files;
use super::train::{TrainJob, open_chosen_run, train_run};
use crate::Event;
use crate::error::{Result, ResultExt, bail};

/// The record of the choice, in the run folder.
pub const CORAL_JSON: &str = "coral_lambda.json";

/// The λ of the calibration run.
pub const CALIBRATION_LAMBDA: f64 = 1.0;

/// `RUN/coral_lambda.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LambdaChoice {
    /// The λ the run trained with.
    pub chosen: f64,
    /// The calibration run's λ, and its last epoch's source MSE and unweighted CORAL term.
    pub calibration: EndOfTraining,
    /// The same figures of the run at the chosen λ: how balanced the two terms came out.
    pub result: EndOfTraining,
    /// The rule, in words.
    pub rule: String,
}

/// A run's λ and the two terms of its loss averaged over its last epoch, in the loss's units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EndOfTraining {
    /// The weight of the CORAL term.
    pub lambda: f64,
    /// The source MSE (normalised steering²).
    pub task_loss: f64,
    /// The CORAL term, unweighted.
    pub coral_loss: f64,
    /// λ · CORAL term.
    pub weighted_coral_loss: f64,
}

/// The train job of a `coral` run with its λ balanced (module docs). `tc` is the run's
/// training configuration; each of its two trainings replaces the adaptation's λ.
pub(super) fn balance(
    ctx: &Ctx<'_>,
    planned: &PlannedRun,
    data: &SteerDataset,
    target: &SteerDataset,
    tc: TrainConfig,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    let Some((name, run_dir, record)) =
        open_chosen_run(ctx, planned, CORAL_JSON, tc.epochs, on_event)?
    else {
        return Ok(());
    };
    let init = || {
        planned
            .init
            .as_ref()
            .map(|from| Init::Run(ctx.dir.join(from)))
    };
    let calibration = TrainJob {
        name: format!("{name} (λ calibration at {CALIBRATION_LAMBDA})"),
        run_dir: run_dir.join("lambda-calibration"),
        tc: with_lambda(&tc, CALIBRATION_LAMBDA),
        init: init(),
        data: planned.data,
    };
    train_run(ctx, &calibration, data, Some(target), on_event)?;
    let calibrated = end_of_training(&calibration.run_dir, CALIBRATION_LAMBDA)?;
    let chosen = balanced_lambda(&calibration.run_dir, &calibrated)?;
    let run = TrainJob {
        name: format!("{name} (λ = {chosen:.4e})"),
        run_dir: run_dir.join(format!("lambda-{chosen:e}")),
        tc: with_lambda(&tc, chosen),
        init: init(),
        data: planned.data,
    };
    train_run(ctx, &run, data, Some(target), on_event)?;
    let result = end_of_training(&run.run_dir, chosen)?;
    copy_run_files(&run.run_dir, &run_dir)?;
    on_event(Event::Note(&format!(
        "{name}: CORAL λ = {chosen:.4e}, balancing the calibration run's last epoch \
         (source MSE {:.3e}, CORAL term {:.3e} at λ = {CALIBRATION_LAMBDA}); at that λ the \
         last epoch's terms are {:.3e} and {:.3e}",
        calibrated.task_loss, calibrated.coral_loss, result.task_loss, result.weighted_coral_loss
    )));
    let choice = LambdaChoice {
        chosen,
        calibration: calibrated,
        result,
        rule: "Sun & Saenko: λ such that the task and CORAL losses are about the same at the \
               end of training; λ = source MSE / CORAL term of a calibration run at λ = 1, \
               both averaged over its last epoch"
            .into(),
    };
    let text = serde_json::to_string_pretty(&choice).expect("plain JSON") + "\n";
    steerlab_data::atomic::write_atomic(&record, text.as_bytes())
        .with_context(|| format!("writing {}", record.display()))?;
    Ok(())
}

/// `tc` with its adaptation's λ replaced.
fn with_lambda(tc: &TrainConfig, lambda: f64) -> TrainConfig {
    let mut tc = *tc;
    if let Some(a) = tc.adapt.as_mut() {
        a.lambda = lambda;
    }
    tc
}

/// λ = task / CORAL of the calibration run's last epoch; an error when the CORAL term is not
/// a positive finite number (nothing to balance).
fn balanced_lambda(dir: &Path, end: &EndOfTraining) -> Result<f64> {
    let lambda = end.task_loss / end.coral_loss;
    if !(end.coral_loss > 0.0 && lambda.is_finite() && lambda > 0.0) {
        bail!(
            "{}: the calibration run ended with source MSE {} and CORAL term {}, so no λ \
             balances them; set `[adapt] coral_lambda` to a fixed value",
            dir.join(run_files::ALIGN).display(),
            end.task_loss,
            end.coral_loss
        );
    }
    Ok(lambda)
}

/// The last epoch's row of the `align.csv` in `dir`, for a run trained at `lambda`.
fn end_of_training(dir: &Path, lambda: f64) -> Result<EndOfTraining> {
    let path = dir.join(run_files::ALIGN);
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let col = |name: &str| {
        steerlab_spec::run::ALIGN_COLUMNS
            .iter()
            .position(|c| *c == name)
            .expect("a column of align.csv")
    };
    let (lines, last) = (text.lines().count(), text.lines().last().unwrap_or(""));
    let cells: Vec<&str> = last.split(',').collect();
    let read = |name: &str| -> Result<f64> {
        let cell = cells.get(col(name)).copied().unwrap_or("");
        cell.parse::<f64>().map_err(|_| {
            crate::error::Error::msg(format!(
                "{} line {lines}: `{name}` is {cell:?}, not a number",
                path.display()
            ))
        })
    };
    if lines < 2 {
        bail!("{}: no epoch rows", path.display());
    }
    let (task_loss, coral_loss) = (read("task_loss")?, read("align_loss")?);
    Ok(EndOfTraining {
        lambda,
        task_loss,
        coral_loss,
        weighted_coral_loss: lambda * coral_loss,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_align(dir: &Path, rows: &str) {
        std::fs::write(
            dir.join(run_files::ALIGN),
            format!("{}\n{rows}", steerlab_spec::run::ALIGN_HEADER),
        )
        .unwrap();
    }

    #[test]
    fn lambda_is_the_ratio_of_the_last_epochs_terms() {
        let dir = tempfile::tempdir().unwrap();
        write_align(dir.path(), "1,0.5,2e-6,1\n2,0.02,4e-7,1\n");
        let end = end_of_training(dir.path(), 1.0).unwrap();
        assert_eq!((end.task_loss, end.coral_loss), (0.02, 4e-7));
        let lambda = balanced_lambda(dir.path(), &end).unwrap();
        assert!((lambda - 5e4).abs() < 1e-6, "{lambda}");
        let at = end_of_training(dir.path(), lambda).unwrap();
        assert!((at.weighted_coral_loss - at.task_loss).abs() < 1e-12);
    }

    #[test]
    fn a_zero_coral_term_or_a_bad_row_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        write_align(dir.path(), "1,0.02,0,1\n");
        let end = end_of_training(dir.path(), 1.0).unwrap();
        let e = balanced_lambda(dir.path(), &end).unwrap_err().to_string();
        assert!(e.contains("align.csv") && e.contains("coral_lambda"), "{e}");
        write_align(dir.path(), "1,0.02,x,1\n");
        let e = end_of_training(dir.path(), 1.0).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("align_loss"), "{e}");
        write_align(dir.path(), "");
        let e = end_of_training(dir.path(), 1.0).unwrap_err().to_string();
        assert!(e.contains("no epoch rows"), "{e}");
    }
}
