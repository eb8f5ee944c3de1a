//! `steerlab experiment`: the paper's study in one command ([`steerlab_experiment::run`]).

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::{Args, ValueHint};
use steerlab_experiment::Event;
use steerlab_study::ExperimentConfig;

use super::device::{device_name, parse_device};
use super::train::{Progress, STOP, install_ctrl_c};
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
        print!("{}", steerlab_experiment::dry_run(&cfg, device)?);
        return Ok(());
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
    install_ctrl_c();
    let t = std::time::Instant::now();
    let mut display = Display::new(ui);
    let results = steerlab_experiment::run(&cfg, &out, device, &STOP, &mut |e| display.event(e))?;
    let index = steerlab_report::write_report(&out)?;
    if ui.verbose() {
        println!("{}", steerlab_report::table::markdown(&results.rows));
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

/// Experiment events as progress bars and lines on stderr.
struct Display<'a> {
    ui: &'a Ui,
    train: Progress<'a>,
    sim: Option<indicatif::ProgressBar>,
}

impl<'a> Display<'a> {
    fn new(ui: &'a Ui) -> Self {
        Self {
            ui,
            train: Progress::new(ui),
            sim: None,
        }
    }

    fn event(&mut self, e: Event<'_>) {
        let say = self.ui.verbose();
        match e {
            Event::Simulating {
                side,
                frames,
                total,
            } => {
                let bar = self.sim.get_or_insert_with(|| {
                    self.ui.bar(total as u64, &format!("{} sim", side.as_str()))
                });
                bar.set_position(frames as u64);
            }
            Event::Data { side, path, cached } => {
                if let Some(b) = self.sim.take() {
                    b.finish_and_clear();
                }
                if say {
                    let name = side.as_str();
                    if cached {
                        eprintln!("{name} data: {} (exists)", path.display());
                    } else {
                        eprintln!("{name} data: {}", path.display());
                    }
                }
            }
            Event::RunSkipped { name } if say => eprintln!("{name}: complete, skipped"),
            Event::RunStarted { name, epochs, data } if say => {
                eprintln!("{name}: training {epochs} epochs on {}", data.as_str());
            }
            Event::Train(t) => self.train.event(t),
            Event::Attention {
                name,
                method,
                images,
                reused,
            } if say => {
                if reused {
                    eprintln!("{name}: saliency complete, skipped");
                } else {
                    eprintln!("{name}: {method} of {images} test images");
                }
            }
            Event::Note(n) if say => eprintln!("{n}"),
            Event::Timings(t) if say => {
                for (s, secs) in t {
                    eprintln!("  {s:<40} {secs:>8.1} s");
                }
            }
            _ => {}
        }
    }
}
