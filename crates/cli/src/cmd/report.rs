//! `steerlab report DIR`: regenerate an experiment's HTML report and figures
//! ([`steerlab_report::write_report_with`], with the simulator).

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, ValueHint};

use crate::progress::Ui;

/// Arguments of `steerlab report`.
#[derive(Args, Debug)]
pub struct ReportArgs {
    /// The experiment folder (holds results.json).
    #[arg(value_hint = ValueHint::DirPath)]
    dir: PathBuf,
}

/// Runs `steerlab report`.
pub fn run(a: ReportArgs, _ui: &Ui) -> Result<()> {
    let index = steerlab_report::write_report_with(
        &a.dir,
        &steerlab_experiment::report_inputs::ReportSimulator,
    )?;
    println!("wrote {}", index.display());
    Ok(())
}
