//! L2-SP with its α chosen on the target's validation split (`adapt.l2_sp_alphas`, when no
//! fixed `adapt.l2_sp_alpha` is set).
//!
//! The train job of an `l2-sp` run fine-tunes once per candidate α into `RUN/alpha-<α>/`
//! (each resumable like any run), keeps the candidate with the lowest best validation MSE
//! (the target's val split, which the fine-tuning already reads: L2-SP is supervised), copies
//! that candidate's files into `RUN/`, and records every candidate's figure and the choice in
//! `RUN/l2_sp_alpha.json`. A tie goes to the smaller α (the one closer to plain fine-tuning).
//! The test split is never read.

use std::path::Path;

use serde::{Deserialize, Serialize};
use steerlab_data::SteerDataset;
use steerlab_nn::train::{Init, TrainConfig, files as run_files};
use steerlab_study::PlannedRun;

use super::Ctx;
use super::train::{TrainJob, open_chosen_run, train_run};
use crate::Event;
use crate::error::{Result, ResultExt, bail};

/// The record of the choice, in the run folder.
pub const L2_SP_JSON: &str = "l2_sp_alpha.json";

/// `RUN/l2_sp_alpha.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AlphaChoice {
    /// The α kept.
    pub chosen: f64,
    /// Every candidate: α and its run's best validation MSE on the target, deg².
    pub candidates: Vec<(f64, f64)>,
    /// The rule, in words.
    pub rule: String,
}

/// The train job of an `l2-sp` run choosing its α (module docs). `tc` is the run's training
/// configuration; each candidate replaces its `l2`.
pub(super) fn select(
    ctx: &Ctx<'_>,
    planned: &PlannedRun,
    data: &SteerDataset,
    tc: TrainConfig,
    on_event: &mut dyn FnMut(Event<'_>),
) -> Result<()> {
    let Some((name, run_dir, record)) =
        open_chosen_run(ctx, planned, L2_SP_JSON, tc.epochs, on_event)?
    else {
        return Ok(());
    };
    let mut candidates = Vec::new();
    for alpha in ctx.cfg.adapt.l2_sp_candidates() {
        let run = TrainJob {
            name: format!("{name} (α = {alpha:e})"),
            run_dir: run_dir.join(format!("alpha-{alpha:e}")),
            tc: TrainConfig { l2: alpha, ..tc },
            init: planned
                .init
                .as_ref()
                .map(|from| Init::Run(ctx.dir.join(from))),
            data: planned.data,
        };
        train_run(ctx, &run, data, None, on_event)?;
        candidates.push((alpha, best_val_mse(&run.run_dir)?));
    }
    let choice = choose(candidates);
    let from = run_dir.join(format!("alpha-{:e}", choice.chosen));
    copy_run_files(&from, &run_dir)?;
    on_event(Event::Note(&format!(
        "{name}: α = {:e} chosen on the target's validation split ({})",
        choice.chosen,
        choice
            .candidates
            .iter()
            .map(|(a, v)| format!("α {a:e}: {v:.4} deg²"))
            .collect::<Vec<_>>()
            .join(", ")
    )));
    let text = serde_json::to_string_pretty(&choice).expect("plain JSON") + "\n";
    steerlab_data::atomic::write_atomic(&record, text.as_bytes())
        .with_context(|| format!("writing {}", record.display()))?;
    Ok(())
}

/// The candidate with the lowest validation MSE, the smaller α on a tie.
fn choose(mut candidates: Vec<(f64, f64)>) -> AlphaChoice {
    candidates.sort_by(|a, b| a.0.total_cmp(&b.0));
    let chosen = candidates
        .iter()
        .fold(None::<(f64, f64)>, |best, &c| match best {
            Some(b) if b.1 <= c.1 => Some(b),
            _ => Some(c),
        })
        .map_or(f64::NAN, |c| c.0);
    AlphaChoice {
        chosen,
        candidates,
        rule: "one fine-tuning per α; the lowest best validation MSE on the target's val split \
               kept, the smaller α on a tie"
            .into(),
    }
}

/// The lowest validation MSE over the epochs of the run in `dir` (its `metrics.csv`), deg².
fn best_val_mse(dir: &Path) -> Result<f64> {
    let path = dir.join(run_files::METRICS);
    let text =
        std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
    let col = steerlab_spec::run::METRICS_COLUMNS
        .iter()
        .position(|c| *c == "val_mse_deg2")
        .expect("metrics.csv has val_mse_deg2");
    let best = text
        .lines()
        .skip(1)
        .filter_map(|l| l.split(',').nth(col)?.parse::<f64>().ok())
        .filter(|v| v.is_finite())
        .fold(f64::INFINITY, f64::min);
    if !best.is_finite() {
        bail!(
            "{}: no validation MSE (is the target's val split empty?); L2-SP cannot choose its α without one",
            path.display()
        );
    }
    Ok(best)
}

/// Copies the plain files of the run folder `from` (checkpoints, metrics, configuration,
/// provenance, preprocessing) into `to`, each atomically.
pub(super) fn copy_run_files(from: &Path, to: &Path) -> Result<()> {
    let entries = std::fs::read_dir(from).with_context(|| format!("reading {}", from.display()))?;
    for e in entries {
        let e = e.with_context(|| format!("reading {}", from.display()))?;
        if !e.file_type().is_ok_and(|t| t.is_file()) {
            continue;
        }
        let bytes =
            std::fs::read(e.path()).with_context(|| format!("reading {}", e.path().display()))?;
        let dest = to.join(e.file_name());
        steerlab_data::atomic::write_atomic(&dest, &bytes)
            .with_context(|| format!("writing {}", dest.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_lowest_validation_mse_is_kept_and_a_tie_goes_to_the_smaller_alpha() {
        let c = choose(vec![(1e-2, 0.5), (1e-4, 0.7), (1e-3, 0.4), (1e-1, 0.9)]);
        assert_eq!(c.chosen, 1e-3);
        assert_eq!(c.candidates[0], (1e-4, 0.7), "sorted by α");
        let tie = choose(vec![(1e-1, 0.4), (1e-3, 0.4)]);
        assert_eq!(tie.chosen, 1e-3);
    }

    #[test]
    fn the_best_validation_mse_is_read_from_metrics_csv() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join(run_files::METRICS),
            "epoch,train_loss_deg2,val_mse_deg2,lr\n1,2.0,1.5,1e-4\n2,1.0,0.75,1e-4\n3,0.5,0.9,1e-4\n",
        )
        .unwrap();
        assert_eq!(best_val_mse(dir.path()).unwrap(), 0.75);
        std::fs::write(
            dir.path().join(run_files::METRICS),
            "epoch,train_loss_deg2,val_mse_deg2,lr\n1,2.0,NaN,1e-4\n",
        )
        .unwrap();
        let e = best_val_mse(dir.path()).unwrap_err().to_string();
        assert!(e.contains("no validation MSE"), "{e}");
    }
}
