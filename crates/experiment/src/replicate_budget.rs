//! `--time-budget`: as many replicates as a wall-time budget allows, chosen before any result
//! is seen (choosing on the data would void the intervals), recorded in
//! `jobs/replicates.json` and reused when the run is continued.
//!
//! ## The rule
//!
//! 1. A replicate's cost per architecture is predicted from a measured
//!    warm-up ([`crate::dry_run`]): seconds per training image × the image passes of one
//!    replicate's runs; evaluation at a third of a training image per test frame; saliency at
//!    a training image per integration step and image; every driving frame at a share of a measured
//!    forward pass of the fixed driving batch plus [`RENDER_S`]; [`JOB_OVERHEAD_S`] per job (a process, its libraries and
//!    its files); and the replicate's own drives at [`RENDER_S`] per rendered frame. The sum is
//!    divided by the jobs that run at once.
//! 2. Every architecture gets [`MIN_REPLICATES`]; when the budget is smaller the minimum wins,
//!    with a warning, and a budget below one replicate of the cheapest architecture is refused.
//! 3. The rest of the budget goes, one replicate at a time, to the architecture whose primary
//!    detectable difference falls most per second of its cost. Before any data the per-model
//!    spread is unknown, so the detectable difference is taken in units of it:
//!    `(t_{n−1, 0.975} + t_{n−1, 0.80}) / √n` (the test-set term, the same for every count, is
//!    left out), and its relative fall from `n` to `n + 1` divided by the replicate's cost.
//!
//! `results.json` records only the counts (as the configuration's `replicates`); given the
//! counts, `--replicates pilotnet=N,resnet18=M` reproduces the run byte for byte.

use std::path::Path;

use serde::{Deserialize, Serialize};
use steerlab_nn::Arch;
use steerlab_study::{ExperimentConfig, ReplicateCounts, Replicates};

use crate::error::{Error, Result, ResultExt};

/// Every architecture gets at least this many replicates (fewer cannot estimate the spread
/// between trained models with any precision).
pub const MIN_REPLICATES: u64 = 3;

/// Seconds to render one prepared frame of the simulator on one thread (measured: 0.9–1.4 ms
/// a closed-loop frame on a 2-core AMD EPYC, `cargo bench -p steerlab-sim --bench sim --
/// closed-loop`).
pub const RENDER_S: f64 = 0.0013;

/// Seconds a job costs besides its work: starting its process, loading libtorch, opening and
/// checking its files (measured: 0.4 s to start the binary, about 1 s more per job of the
/// `--quick` study on a 2-core AMD EPYC).
pub const JOB_OVERHEAD_S: f64 = 1.5;

/// The simulator driver's mean speed, m/s (its target speed wanders in 25–33 m/s): the frames
/// of a closed-loop route of a given length.
const DRIVE_SPEED_MPS: f64 = 29.0;

/// Seconds of driving one recovery trial takes at most (the 3 s to get back, the 2 s it must
/// stay back, a second of margin).
const RECOVERY_TRIAL_S: f64 = 6.0;

/// Camera frames `arch`'s models of `cfg` render in their drives: every route at each model's
/// length ([`ExperimentConfig::drive_of`]), and its recovery trials.
pub(crate) fn drive_frames(cfg: &ExperimentConfig, arch: Arch) -> f64 {
    let d = &cfg.drive;
    let plan = steerlab_study::plan(cfg);
    let budget = steerlab_study::budget_plan(cfg);
    plan.iter()
        .chain(&budget)
        .filter(|r| r.arch == arch)
        .map(|r| {
            let (km, trials) = cfg.drive_of(r);
            let seconds = km * 1000.0 / DRIVE_SPEED_MPS + trials as f64 * RECOVERY_TRIAL_S;
            d.routes.len() as f64 * seconds * d.fps
        })
        .sum()
}

/// The file a budgeted run records its choice in, under the experiment folder.
pub const CHOICE_FILE: &str = "jobs/replicates.json";

/// What a budget bought, and why (`jobs/replicates.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BudgetChoice {
    /// The wall-time budget, seconds.
    pub budget_s: f64,
    /// Jobs run at once.
    pub workers: usize,
    /// Predicted wall seconds of one replicate, per architecture.
    pub replicate_s: Vec<(Arch, f64)>,
    /// The counts chosen.
    pub counts: ReplicateCounts,
    /// Predicted wall seconds of the chosen counts.
    pub predicted_s: f64,
    /// The detectable difference of each architecture's primary question at its count, in
    /// units of the per-replicate spread (test-set term left out).
    pub detectable_sd: Vec<(Arch, f64)>,
    /// The rule, in words.
    pub rule: String,
    /// A warning when the minimum exceeds the budget.
    pub warning: Option<String>,
}

/// Parses a duration: `90m`, `2h`, `1h30m`, `45min`, `3600s`, `1.5h` (a unit is required).
pub fn parse_duration(s: &str) -> std::result::Result<f64, String> {
    let t = s.trim().to_ascii_lowercase();
    let mut total = 0.0;
    let mut rest = t.as_str();
    if rest.is_empty() {
        return Err("give a duration such as 90m, 2h or 1h30m".into());
    }
    while !rest.is_empty() {
        let num_end = rest
            .find(|c: char| !(c.is_ascii_digit() || c == '.'))
            .ok_or_else(|| format!("{s:?} has no unit: give e.g. {s}m or {s}h"))?;
        let (num, tail) = rest.split_at(num_end);
        let value: f64 = num
            .parse()
            .map_err(|_| format!("{s:?}: {num:?} is not a number"))?;
        let unit_end = tail
            .find(|c: char| c.is_ascii_digit() || c == '.')
            .unwrap_or(tail.len());
        let (unit, next) = tail.split_at(unit_end);
        let scale = match unit.trim() {
            "h" | "hr" | "hour" | "hours" => 3600.0,
            "m" | "min" | "mins" | "minute" | "minutes" => 60.0,
            "s" | "sec" | "secs" | "second" | "seconds" => 1.0,
            u => return Err(format!("{s:?}: unknown unit {u:?} (use h, m or s)")),
        };
        total += value * scale;
        rest = next;
    }
    if !(total.is_finite() && total > 0.0) {
        return Err(format!("{s:?} is not a positive duration"));
    }
    Ok(total)
}

/// The detectable difference with `n` replicates in units of the per-replicate spread.
pub fn detectable_sd(n: u64) -> f64 {
    if n < 2 {
        return f64::INFINITY;
    }
    let df = (n - 1) as f64;
    let t = steerlab_report::interval::t_quantile;
    (t(0.975, df) + t(0.80, df)) / (n as f64).sqrt()
}

/// The counts for `budget_s` wall seconds when a replicate of each architecture costs
/// `replicate_s` wall seconds (the rule of the module docs), with a warning when the minimum
/// exceeds the budget; an error when the budget is below one replicate of every architecture.
pub fn choose_counts(
    replicate_s: &[(Arch, f64)],
    budget_s: f64,
) -> std::result::Result<(ReplicateCounts, Option<String>), String> {
    let one: f64 = replicate_s.iter().map(|(_, s)| s).sum();
    if budget_s < one {
        return Err(format!(
            "the budget ({}) is below one replicate of every architecture, which takes {} here (measured: {})",
            minutes(budget_s),
            minutes(one),
            per_arch(replicate_s)
        ));
    }
    let mut counts = ReplicateCounts::default();
    for &(a, _) in replicate_s {
        counts.set(a, MIN_REPLICATES);
    }
    let mut spent = one * MIN_REPLICATES as f64;
    let warning = (spent > budget_s).then(|| {
        format!(
            "the budget ({}) is below {MIN_REPLICATES} replicates of every architecture ({}): running the minimum, {MIN_REPLICATES} each",
            minutes(budget_s),
            minutes(spent)
        )
    });
    loop {
        let best = replicate_s
            .iter()
            .filter(|(_, s)| spent + s <= budget_s)
            .map(|&(a, s)| {
                let n = counts.get(a).unwrap_or(0);
                let gain = (detectable_sd(n) - detectable_sd(n + 1)) / detectable_sd(n) / s;
                (a, s, gain)
            })
            .max_by(|x, y| x.2.total_cmp(&y.2));
        let Some((a, s, _)) = best else { break };
        counts.set(a, counts.get(a).unwrap_or(0) + 1);
        spent += s;
    }
    Ok((counts, warning))
}

fn minutes(s: f64) -> String {
    format!("{:.0} min", s / 60.0)
}

fn per_arch(v: &[(Arch, f64)]) -> String {
    v.iter()
        .map(|(a, s)| format!("{a} {}", minutes(*s)))
        .collect::<Vec<_>>()
        .join(", ")
}

/// Predicted job-seconds of one replicate of `arch` in `cfg` at the measured `costs` (the
/// rule of the module docs).
pub(crate) fn replicate_job_s(
    cfg: &ExperimentConfig,
    arch: Arch,
    costs: &crate::dry_run::StepCosts,
) -> f64 {
    let one = ExperimentConfig {
        replicates: Some(Replicates::All(1)),
        ..cfg.clone()
    };
    let runs = steerlab_study::plan(&one)
        .iter()
        .filter(|r| r.arch == arch)
        .count() as f64;
    let budget_runs = steerlab_study::budget_plan(&one)
        .iter()
        .filter(|r| r.arch == arch)
        .count() as f64;
    let frames = |c: &steerlab_study::DataConfig| c.select.unwrap_or(c.frames) as f64;
    let test_frames = match &cfg.target.test_routes {
        Some(t) => {
            t.road_seeds.len() as f64 * t.seconds * cfg.target.fps * frames(&cfg.target)
                / cfg.target.frames as f64
        }
        None => frames(&cfg.target) * cfg.target.split[2],
    };
    let train = crate::dry_run::replicate_training_s(&one, arch, costs.train_s);
    let eval = (runs + budget_runs) * test_frames * costs.train_s / 3.0;
    let images = steerlab_study::jobs::saliency_images(cfg, arch) as f64;
    let saliency = runs * images * cfg.attention.saliency.steps as f64 * costs.train_s;
    // A lockstep step runs ⌈cars / DRIVE_BATCH⌉ forward passes of the fixed driving batch,
    // shared by the routes.
    let cars = cfg.drive.routes.len().max(1);
    let passes = cars.div_ceil(steerlab_nn::DRIVE_BATCH) as f64;
    let drive = drive_frames(&one, arch) * (costs.drive_pass_s * passes / cars as f64 + RENDER_S);
    let jobs = runs * if images > 0.0 { 4.0 } else { 3.0 } + budget_runs * 3.0;
    // The replicate's own drives, when replicates vary their world, are shared by both
    // architectures: each carries half.
    let data = if cfg.varies_world() {
        (frames(&cfg.source) + frames(&cfg.target)) * RENDER_S / cfg.archs.len() as f64
    } else {
        0.0
    };
    train + eval + saliency + drive + jobs * JOB_OVERHEAD_S + data
}

/// The replicate counts of a budgeted run of `cfg` in `dir`: the ones it chose before (from
/// [`CHOICE_FILE`]), or chosen now from a warm-up on `device` for `budget_s` wall seconds and
/// `workers` jobs at once, and recorded.
pub fn replicates_for_budget(
    cfg: &ExperimentConfig,
    dir: &Path,
    budget_s: f64,
    workers: usize,
    device: tch::Device,
) -> Result<BudgetChoice> {
    let path = dir.join(CHOICE_FILE);
    if path.exists() {
        return crate::jobs::read_json(&path);
    }
    let replicate_s = cfg
        .archs
        .iter()
        .map(|&arch| {
            let costs = crate::dry_run::step_costs(cfg, arch, device)?;
            Ok((
                arch,
                replicate_job_s(cfg, arch, &costs) / workers.max(1) as f64,
            ))
        })
        .collect::<Result<Vec<_>>>()?;
    let (counts, warning) = choose_counts(&replicate_s, budget_s)
        .map_err(|e| Error::msg(format!("--time-budget: {e}")))?;
    let predicted_s = replicate_s
        .iter()
        .map(|&(a, s)| s * counts.get(a).unwrap_or(0) as f64)
        .sum();
    let detectable = replicate_s
        .iter()
        .map(|&(a, _)| (a, detectable_sd(counts.get(a).unwrap_or(0))))
        .collect();
    let choice = BudgetChoice {
        budget_s,
        workers,
        replicate_s,
        counts,
        predicted_s,
        detectable_sd: detectable,
        rule: format!(
            "at least {MIN_REPLICATES} replicates per architecture, then one at a time to the architecture whose primary detectable difference (t_0.975 + t_0.80)/sqrt(n), in units of the per-replicate spread, falls most per second; a replicate's cost is predicted from a measured warm-up (training, evaluation, saliency and driving steps, {JOB_OVERHEAD_S} s per job, {RENDER_S} s per rendered frame) / {workers} jobs at once"
        ),
        warning,
    };
    std::fs::create_dir_all(dir.join("jobs"))?;
    let text = serde_json::to_string_pretty(&choice).expect("json") + "\n";
    steerlab_data::atomic::write_atomic(&path, text.as_bytes())
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(choice)
}

/// `cfg` with the replicates a budget of `budget_s` wall seconds buys in `dir` (or bought,
/// when the folder is continued: [`replicates_for_budget`]) at the launch's jobs at once
/// (default: [`crate::default_jobs`] for `device_arg`), validated; and the choice. Refused on
/// Slurm, where a wall-time budget of this machine means nothing.
pub fn budgeted_config(
    cfg: &ExperimentConfig,
    dir: &Path,
    budget_s: f64,
    launch: &crate::Launch,
    device_arg: &str,
    device: tch::Device,
) -> Result<(ExperimentConfig, BudgetChoice)> {
    let crate::Launch::Local { jobs } = launch else {
        return Err(Error::msg(
            "--time-budget is the wall time of a run on this machine; on Slurm give --replicates",
        ));
    };
    let jobs = jobs.unwrap_or_else(|| crate::default_jobs(cfg, device_arg));
    let choice = replicates_for_budget(cfg, dir, budget_s, jobs, device)?;
    let cfg = ExperimentConfig {
        replicates: Some(choice.replicates()),
        ..cfg.clone()
    };
    cfg.validate()
        .map_err(|e| Error::msg(format!("invalid option: {e}")))?;
    Ok((cfg, choice))
}

impl BudgetChoice {
    /// The counts as the configuration's `replicates`.
    pub fn replicates(&self) -> Replicates {
        Replicates::PerArch(self.counts)
    }

    /// What was chosen and why, as lines for the terminal.
    pub fn summary(&self) -> String {
        let counts: Vec<String> = self
            .replicate_s
            .iter()
            .map(|&(a, s)| {
                let n = self.counts.get(a).unwrap_or(0);
                let d = self
                    .detectable_sd
                    .iter()
                    .find(|(x, _)| *x == a)
                    .map_or(f64::NAN, |d| d.1);
                format!(
                    "{a} {n} (≈ {:.1} min each; detectable ≈ {d:.2} × the per-replicate sd)",
                    s / 60.0
                )
            })
            .collect();
        let mut text = format!(
            "time budget {}: replicates {}; predicted {} of wall time ({} jobs at once); why: {}\n",
            minutes(self.budget_s),
            counts.join(", "),
            minutes(self.predicted_s),
            self.workers,
            CHOICE_FILE
        );
        if let Some(w) = &self.warning {
            text.push_str(&format!("warning: {w}\n"));
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_need_a_unit_and_add_up() {
        assert_eq!(parse_duration("90m").unwrap(), 5400.0);
        assert_eq!(parse_duration("2h").unwrap(), 7200.0);
        assert_eq!(parse_duration("1h30m").unwrap(), 5400.0);
        assert_eq!(parse_duration("1.5h").unwrap(), 5400.0);
        assert_eq!(parse_duration("45min").unwrap(), 2700.0);
        assert_eq!(parse_duration("3600s").unwrap(), 3600.0);
        let e = parse_duration("120").unwrap_err();
        assert!(e.contains("has no unit"), "{e}");
        assert!(parse_duration("2d").unwrap_err().contains("unknown unit"));
        assert!(parse_duration("0m").is_err());
        assert!(parse_duration("").is_err());
    }

    #[test]
    fn the_detectable_difference_falls_with_replicates() {
        let d: Vec<f64> = (2..=8).map(detectable_sd).collect();
        assert!(d.windows(2).all(|w| w[1] < w[0]), "{d:?}");
        // With 3 replicates about 2.8 sd (t_2 quantiles), with 5 about 1.6.
        assert!(
            (2.5..3.2).contains(&detectable_sd(3)),
            "{}",
            detectable_sd(3)
        );
        assert!(
            (1.4..1.8).contains(&detectable_sd(5)),
            "{}",
            detectable_sd(5)
        );
    }

    #[test]
    fn the_budget_buys_the_minimum_then_the_cheapest_gain() {
        let costs = [(Arch::PilotNet, 600.0), (Arch::ResNet18, 1800.0)];
        // 3 of each cost 7,200 s; the rest goes where the detectable difference falls most
        // per second, which is the cheap architecture first.
        let (c, w) = choose_counts(&costs, 7200.0 + 1800.0).unwrap();
        assert!(w.is_none());
        assert_eq!((c.pilotnet, c.resnet18), (Some(6), Some(3)));
        let (c, _) = choose_counts(&costs, 7200.0 + 3000.0).unwrap();
        assert!(c.pilotnet.unwrap() * 600 + c.resnet18.unwrap() * 1800 <= 10_200);
        // ResNet-18 gets more once PilotNet's gains have shrunk.
        let (c, _) = choose_counts(&costs, 40_000.0).unwrap();
        assert!(c.resnet18.unwrap() > 3, "{c:?}");
        // The minimum wins over a small budget, with a warning; below one replicate, refused.
        let (c, w) = choose_counts(&costs, 3000.0).unwrap();
        assert_eq!((c.pilotnet, c.resnet18), (Some(3), Some(3)));
        assert!(w.unwrap().contains("below 3 replicates"));
        let e = choose_counts(&costs, 2000.0).unwrap_err();
        assert!(e.contains("below one replicate"), "{e}");
        assert!(e.contains("pilotnet 10 min, resnet18 30 min"), "{e}");
    }
}
