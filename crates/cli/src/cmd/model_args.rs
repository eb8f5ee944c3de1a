//! The flags of the commands that load a trained run (`--model RUN --checkpoint best|last`)
//! and of those that pick a device (`--device`).

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::{Args, ValueHint};
use steerlab_nn::run_folder::Checkpoint;
use steerlab_nn::{CheckpointMeta, SteeringModel};

use super::choice::one_of;

/// `--model RUN --checkpoint best|last`.
#[derive(Args, Debug)]
pub struct RunArgs {
    /// The run folder of the model.
    #[arg(long, value_hint = ValueHint::DirPath)]
    pub model: PathBuf,
    /// Which of the run's checkpoints.
    #[arg(long, value_parser = one_of::<Checkpoint>(Checkpoint::CHOICES), default_value = "best")]
    pub checkpoint: Checkpoint,
}

impl RunArgs {
    /// Loads the checkpoint onto `device` (the error names the file).
    pub fn load(&self, device: tch::Device) -> Result<(SteeringModel, CheckpointMeta)> {
        let ckpt = self.checkpoint.path(&self.model)?;
        steerlab_nn::load_model(&ckpt, device)
            .with_context(|| format!("loading {}", ckpt.display()))
    }
}

/// `--device`.
#[derive(Args, Debug)]
pub struct DeviceArg {
    /// cpu, cuda or cuda:N (default: cuda if available, else cpu).
    #[arg(long, env = "STEERLAB_DEVICE")]
    pub device: Option<String>,
}

impl DeviceArg {
    /// The device asked for (`steerlab_nn::device::parse_device`).
    pub fn get(&self) -> Result<tch::Device> {
        Ok(steerlab_nn::device::parse_device(self.device.as_deref())?)
    }

    /// `d` as a job's `--device`: the name asked for, or `d`'s.
    pub fn name(&self, d: tch::Device) -> String {
        (self.device.clone()).unwrap_or_else(|| steerlab_nn::device::device_name(d))
    }

    /// The line `-v` prints of `d` (and why it was chosen when none was asked for).
    pub fn line(&self, d: tch::Device) -> String {
        steerlab_nn::device::device_line(self.device.as_deref(), d)
    }
}
