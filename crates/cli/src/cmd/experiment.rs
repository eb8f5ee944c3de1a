//! `steerlab experiment`: the paper's study in one command.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::{Args, ValueHint};

use super::device::{device_name, parse_device};
use crate::experiment::config::ExperimentConfig;
use crate::progress::Ui;

/// Arguments of `steerlab experiment`.
#[derive(Args, Debug)]
pub struct ExperimentArgs {
    /// Experiment definition (TOML); every key optional (see --print-config).
    #[arg(value_hint = ValueHint::FilePath)]
    config: Option<PathBuf>,
    /// A smoke test of the same path on tiny data (about a minute).
    #[arg(long, conflicts_with = "paper")]
    quick: bool,
    /// The paper's sizes (hours on a CPU; meant for a GPU).
    #[arg(long)]
    paper: bool,
    /// Print sizes, image passes and an ETA from a short warm-up; train nothing.
    #[arg(long)]
    dry_run: bool,
    /// Print the full configuration as TOML and exit.
    #[arg(long)]
    print_config: bool,
    /// cpu, cuda or cuda:N (default: cuda if available, else cpu).
    #[arg(long, env = "STEERLAB_DEVICE")]
    device: Option<String>,
    /// Arithmetic of the training steps (overrides the config's `precision`); evaluation is
    /// always fp32.
    #[arg(long, value_enum)]
    precision: Option<crate::cmd::train::PrecisionArg>,
    /// The experiment folder (created; an existing one is continued).
    #[arg(long, value_hint = ValueHint::DirPath, required_unless_present_any = ["print_config", "dry_run"])]
    out: Option<PathBuf>,
}

/// Runs `steerlab experiment`.
pub fn run(a: ExperimentArgs, ui: &Ui) -> Result<()> {
    let mut cfg = match (&a.config, a.quick, a.paper) {
        (Some(p), false, false) => ExperimentConfig::read(p)?,
        (Some(_), _, _) => bail!("give either a CONFIG.toml or --quick/--paper, not both"),
        (None, true, _) => ExperimentConfig::quick(),
        (None, _, true) => ExperimentConfig::paper(),
        (None, false, false) => ExperimentConfig::default(),
    };
    if let Some(p) = a.precision {
        cfg.precision = p.into();
    }
    if a.print_config {
        print!("{}", cfg.to_toml());
        return Ok(());
    }
    let device = parse_device(a.device.as_deref())?;
    if a.dry_run {
        return crate::experiment::dry_run(&cfg, device);
    }
    let Some(out) = a.out else {
        bail!("--out DIR is required");
    };
    if ui.verbose() {
        eprintln!(
            "device: {}; experiment folder: {}",
            device_name(device),
            out.display()
        );
    }
    crate::cmd::train::install_ctrl_c();
    let t = std::time::Instant::now();
    let results = crate::experiment::run(&cfg, &out, device, ui, &crate::cmd::train::STOP)?;
    let index = crate::cmd::report::write_report(&out)?;
    if ui.verbose() {
        println!("{}", crate::experiment::table::markdown(&results.rows));
        println!(
            "constant predictor (target train mean) on the target test split: MSE {:.3} deg²",
            results.constant_baseline_mse_deg2
        );
        println!(
            "wrote {}/results.json, table.md, table.csv in {:.1} min",
            out.display(),
            t.elapsed().as_secs_f64() / 60.0
        );
        println!("report: {}", index.display());
    }
    Ok(())
}
