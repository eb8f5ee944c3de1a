//! `steerlab export`: a run's weights as a PyTorch `state_dict` safetensors file, or its model
//! as ONNX (through the Python companion, `steerlab_nn::onnx`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum, ValueHint};

use super::model_args::RunArgs;
use crate::progress::Ui;

/// Export formats.
#[derive(Clone, Copy, Debug, ValueEnum)]
enum ExportFormat {
    /// safetensors with PyTorch names and layouts (`load_state_dict(strict=True)`).
    Safetensors,
    /// ONNX (opset 17, output steering_deg, dynamic batch) and OUT.json documenting the
    /// preprocessing; runs the Python companion ($STEERLAB_PYTHON or python3 with
    /// `pip install './python[onnx]'`).
    Onnx,
}

/// Arguments of `steerlab export`.
#[derive(Args, Debug)]
pub struct ExportArgs {
    #[command(flatten)]
    run: RunArgs,
    /// Output format.
    #[arg(long, value_enum, default_value = "safetensors")]
    format: ExportFormat,
    /// Output file.
    #[arg(long, value_hint = ValueHint::FilePath)]
    out: PathBuf,
}

/// Runs `steerlab export`.
pub fn run(a: ExportArgs, ui: &Ui) -> Result<()> {
    if let ExportFormat::Onnx = a.format {
        let python = steerlab_nn::onnx::companion_python();
        let said =
            steerlab_nn::onnx::export_onnx(&python, &a.run.model, a.run.checkpoint.name(), &a.out)?;
        if ui.verbose() {
            print!("{said}");
        }
        return Ok(());
    }
    let (model, meta) = a.run.load(tch::Device::Cpu)?;
    let names = steerlab_nn::export_safetensors(&model, &a.out)
        .with_context(|| format!("writing {}", a.out.display()))?;
    if ui.verbose() {
        println!(
            "exported {} tensors of {} ({} parameters, target scale {} deg) to {}",
            names.len(),
            meta.model.arch,
            model.parameter_count(),
            meta.model.target_scale_deg,
            a.out.display()
        );
    }
    Ok(())
}
