//! `steerlab experiment`: the paper's study in one command, as a graph of jobs run on this
//! machine ([`steerlab_experiment::run_local`]) or on Slurm ([`steerlab_experiment::slurm`]);
//! `experiment run-job` runs one job, `experiment status` shows the graph's state.

use std::path::PathBuf;

use anyhow::{Result, bail};
use clap::{Args, Subcommand, ValueEnum, ValueHint};
use steerlab_nn::PrecisionChoice;
use steerlab_study::{ExperimentConfig, Suite};

use super::choice::one_of;
use super::model_args::DeviceArg;
use super::train::install_stop;
use crate::progress::{Display, Ui};

/// Arguments of `steerlab experiment`.
#[derive(Args, Debug)]
#[command(args_conflicts_with_subcommands = true)]
pub struct ExperimentArgs {
    #[command(subcommand)]
    job: Option<JobCommand>,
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
    #[command(flatten)]
    device: DeviceArg,
    /// Arithmetic of the training steps (overrides the config's `precision`); evaluation is
    /// always fp32.
    #[arg(long, value_parser = one_of::<PrecisionChoice>(PrecisionChoice::CHOICES), env = "STEERLAB_PRECISION")]
    precision: Option<PrecisionChoice>,
    /// Training seeds, every one on the same data (overrides the config's `seeds` and
    /// `replicates`): a comma list `1,2,3` or a range `1..=5`.
    #[arg(long, conflicts_with = "replicates")]
    seeds: Option<steerlab_study::SeedList>,
    /// Replicates per architecture (overrides `replicates`): `N`, or `pilotnet=N,resnet18=M`;
    /// on the simulator each replicate has its own world (`vary`).
    #[arg(long)]
    replicates: Option<steerlab_study::Replicates>,
    /// As many replicates as fit in this wall time on this machine, e.g. 2h or 90m (at least
    /// 3 per architecture), chosen from a measured warm-up before training and kept when the
    /// run is continued (DIR/jobs/replicates.json says why).
    #[arg(long, value_parser = steerlab_experiment::replicate_budget::parse_duration,
          conflicts_with_all = ["replicates", "seeds"])]
    time_budget: Option<f64>,
    /// Label budgets of the budget curve (overrides `[budget] sizes`): frame counts and `all`,
    /// e.g. `50,150,500,all`.
    #[arg(long)]
    budget: Option<steerlab_study::BudgetList>,
    /// The strategies beyond the paper's four: `full` runs every domain-adaptation baseline
    /// for both architectures, the budget curve of all four label-using strategies at
    /// 50,150,500,all and the side × look ablation; `shift` adds the side × look ablation
    /// (the plain, mirrored and mirrored fine-tuned models evaluated and driven in all four
    /// worlds of driving side × look; on a finished folder it reuses the trained models);
    /// `paper` runs none (the paper's four strategies only). Default: the config's
    /// `[adapt]`, `[budget]` and `[ablation]`.
    #[arg(long, value_parser = one_of::<Suite>(Suite::CHOICES))]
    suite: Option<Suite>,
    /// Jobs run at once on this machine (default: cores ÷ threads_per_job); 1 runs them in
    /// this process, one after another.
    #[arg(long, value_parser = clap::value_parser!(u16).range(1..))]
    jobs: Option<u16>,
    /// Where the jobs run: this machine, or a Slurm cluster (sbatch, one job per graph node,
    /// afterok dependencies; DIR must be on a folder every node sees).
    #[arg(long, value_enum, default_value_t = Launcher::Local)]
    launcher: Launcher,
    /// An extra sbatch flag for every job (repeatable), e.g. --sbatch-arg=--partition=gpu
    /// --sbatch-arg=--time=2:00:00.
    #[arg(long, allow_hyphen_values = true, requires = "launcher")]
    sbatch_arg: Vec<String>,
    /// The experiment folder (created; an existing one is continued).
    #[arg(long, value_hint = ValueHint::DirPath, required_unless_present_any = ["print_config", "dry_run"])]
    out: Option<PathBuf>,
}

/// Where the jobs of `steerlab experiment` run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum Launcher {
    /// This machine.
    Local,
    /// A Slurm cluster, through sbatch.
    Slurm,
}

/// `steerlab experiment run-job` and `status`.
#[derive(Subcommand, Debug)]
enum JobCommand {
    /// Runs one job of an experiment folder (what the scheduler and Slurm run).
    RunJob {
        /// The experiment folder.
        dir: PathBuf,
        /// The job id (see `steerlab experiment status DIR` or DIR/jobs/graph.json); `-`: the
        /// ids on stdin in turn, each answered `done ID ok|failed` (a worker of `--jobs N`).
        id: String,
        #[command(flatten)]
        device: DeviceArg,
    },
    /// What is done, running, failed and waiting in an experiment folder.
    Status {
        /// The experiment folder.
        dir: PathBuf,
    },
}

/// Runs `steerlab experiment`.
pub fn run(a: ExperimentArgs, ui: &Ui) -> Result<()> {
    if let Some(job) = a.job {
        return job_command(job, ui);
    }
    let cfg = config(&a)?;
    if a.print_config {
        print!("{}", cfg.to_toml());
        return Ok(());
    }
    let device = a.device.get()?;
    if a.dry_run {
        print!("{}", steerlab_experiment::dry_run(&cfg, device)?);
        return Ok(());
    }
    let Some(out) = a.out.clone() else {
        bail!("--out DIR is required");
    };
    if ui.verbose() {
        let line = a.device.line(device);
        eprintln!("device: {line}; experiment folder: {}", out.display());
    }
    let launch = match a.launcher {
        Launcher::Slurm => steerlab_experiment::Launch::Slurm {
            extra: a.sbatch_arg.clone(),
        },
        Launcher::Local => steerlab_experiment::Launch::Local {
            jobs: a.jobs.map(usize::from),
        },
    };
    let dev = a.device.name(device);
    let budgeted = steerlab_experiment::replicate_budget::budgeted_config;
    let cfg = match a.time_budget {
        Some(budget_s) => {
            let (cfg, choice) = budgeted(&cfg, &out, budget_s, &launch, &dev, device)?;
            if ui.verbose() {
                eprint!("{}", choice.summary());
            }
            cfg
        }
        None => cfg,
    };
    install_stop();
    let t = std::time::Instant::now();
    let mut display = Display::new(ui);
    let (exe, stop) = (std::env::current_exe()?, steerlab_data::stop::flag());
    let ev = &mut |e: steerlab_experiment::Event<'_>| display.event(&e);
    let results = steerlab_experiment::launch(&cfg, &out, device, &dev, &exe, stop, launch, ev)?;
    let minutes = t.elapsed().as_secs_f64() / 60.0;
    let summary = steerlab_experiment::results_summary(&results, &out, minutes);
    ui.verbose().then(|| print!("{summary}"));
    Ok(())
}

/// `experiment status` and `experiment run-job`.
fn job_command(job: JobCommand, ui: &Ui) -> Result<()> {
    match job {
        JobCommand::Status { dir } => print!("{}", steerlab_experiment::status(&dir)?),
        JobCommand::RunJob { dir, id, device } => {
            install_stop();
            let (device, stop) = (device.get()?, steerlab_data::stop::flag());
            let run = &mut |id: &str| {
                let mut display = Display::new(ui);
                let ev = &mut |e: steerlab_experiment::Event<'_>| display.event(&e);
                steerlab_experiment::run_job(&dir, id, device, stop, ev).map(drop)
            };
            if id == "-" {
                let stdin = std::io::stdin().lock();
                return Ok(steerlab_experiment::workers::serve(&dir, stdin, stop, run)?);
            }
            let r = run(&id);
            if let Err(e) = &r
                && steerlab_data::stop::requested()
            {
                // A job a signal stopped (checkpointed) goes back into Slurm's queue.
                let sig = steerlab_data::stop::received().unwrap_or(0);
                eprintln!(
                    "error (stopped by signal {sig}): {}",
                    steerlab_spec::error::chain_text(e)
                );
                steerlab_experiment::slurm::requeue_this_job();
                return Err(super::Stopped.into());
            }
            r?;
        }
    }
    Ok(())
}

/// The configuration: CONFIG.toml, `--quick`, `--paper` or the default, with the flags that
/// override it.
fn config(a: &ExperimentArgs) -> Result<ExperimentConfig> {
    let base = match (&a.config, a.quick, a.paper) {
        (Some(p), false, false) => ExperimentConfig::read(p)?,
        (Some(_), _, _) => bail!("give either a CONFIG.toml or --quick/--paper, not both"),
        (None, true, _) => ExperimentConfig::quick(),
        (None, _, true) => ExperimentConfig::paper(),
        (None, false, false) => ExperimentConfig::default(),
    };
    base.with_overrides(&steerlab_study::Overrides {
        precision: a.precision,
        seeds: a.seeds.as_ref().map(|s| s.0.clone()),
        replicates: a.replicates,
        suite: a.suite,
        budget: a.budget.as_ref().map(|b| b.0.clone()),
    })
    .map_err(|e| anyhow::anyhow!("invalid option: {e}"))
}
