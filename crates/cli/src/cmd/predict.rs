//! `steerlab predict`: steering angles for camera images.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueHint};

use super::model_args::{DeviceArg, RunArgs};
use crate::progress::Ui;

/// Arguments of `steerlab predict`.
#[derive(Args, Debug)]
pub struct PredictArgs {
    #[command(flatten)]
    run: RunArgs,
    /// Images are already prepared 200×66 RGB frames (no crop or resize; YUV and scaling
    /// still apply).
    #[arg(long)]
    prepared: bool,
    /// Print JSON lines instead of `path<TAB>steering_deg`.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    device: DeviceArg,
    /// Camera images (raw frames, prepared like the run's training data).
    #[arg(required = true, value_hint = ValueHint::FilePath)]
    images: Vec<PathBuf>,
}

/// Runs `steerlab predict`.
pub fn run(a: PredictArgs, _ui: &Ui) -> Result<()> {
    let device = a.device.get()?;
    let (model, _) = a.run.load(device)?;
    let pre = steerlab_nn::eval::run_preprocessing(&a.run.model)?;
    let mut out = String::new();
    for (path, yuv) in a.images.iter().zip(steerlab_data::preprocess::load_frames(
        &a.images, a.prepared, &pre,
    )?) {
        let deg = model.predict_frame_deg(&yuv, pre.width, pre.height, device)?;
        if a.json {
            out += &format!(
                "{}\n",
                serde_json::json!({"image": path.display().to_string(), "steering_deg": deg})
            );
        } else {
            out += &format!("{}\t{deg:.4}\n", path.display());
        }
    }
    use std::io::Write;
    std::io::stdout().write_all(out.as_bytes())?;
    Ok(())
}
