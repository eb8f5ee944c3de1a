//! `steerlab eval`: metrics of a run on a split of a dataset.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, ValueHint};
use steerlab_data::{Split, SteerDataset};

use super::model_args::{DeviceArg, RunArgs};
use crate::progress::Ui;

/// Arguments of `steerlab eval`.
#[derive(Args, Debug)]
pub struct EvalArgs {
    #[command(flatten)]
    run: RunArgs,
    /// The dataset (.steer).
    #[arg(long, value_hint = ValueHint::FilePath)]
    data: PathBuf,
    /// Split to evaluate: train, val or test.
    #[arg(long, default_value = "test")]
    split: Split,
    /// Frames per inference batch.
    #[arg(long, default_value_t = 256)]
    batch: usize,
    #[command(flatten)]
    device: DeviceArg,
    /// eval.json path (default RUN/eval.json; predictions.csv goes beside it).
    #[arg(long, value_hint = ValueHint::FilePath)]
    out: Option<PathBuf>,
}

/// Runs `steerlab eval`.
pub fn run(a: EvalArgs, ui: &Ui) -> Result<()> {
    let device = a.device.get()?;
    let (model, _) = a.run.load(device)?;
    let data =
        SteerDataset::open(&a.data).with_context(|| format!("reading {}", a.data.display()))?;
    steerlab_nn::eval::check_preprocessing(&a.run.model, &data)?;
    let report =
        steerlab_nn::eval::evaluate(&model, &data, a.split, a.batch).with_context(|| {
            format!(
                "evaluating {} on {}",
                a.run.model.display(),
                a.data.display()
            )
        })?;
    let out = a.out.unwrap_or_else(|| a.run.model.join("eval.json"));
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| {
            format!(
                "creating {}, the folder of {}",
                dir.display(),
                out.display()
            )
        })?;
    }
    report
        .write_json(&out)
        .with_context(|| format!("writing {}", out.display()))?;
    let preds = out.with_file_name("predictions.csv");
    report
        .write_predictions_csv(&preds)
        .with_context(|| format!("writing {}", preds.display()))?;
    if let Some(w) = report.collapse_warning() {
        eprintln!("{w}");
    }
    if ui.verbose() {
        println!("{}", report.metrics_line());
        println!("wrote {} and {}", out.display(), preds.display());
    }
    Ok(())
}
