//! The training curves of each architecture: pretraining then fine-tuning on one axis, read
//! from the run folders (no `results.json` needed).

use std::collections::BTreeSet;
use std::path::Path;

use steerlab_spec::Arch;
use steerlab_spec::run::files as run_files;
use steerlab_study::{Results, Strategy};

use super::{Collect, Figure, first_run, read_metrics};
use crate::error::{ReportError, Result, full_chain};

/// Training curves need only the run folders: pretraining then fine-tuning on one axis, of
/// each cell's first seed.
pub(super) fn training_figures(
    dir: &Path,
    results: Option<&Results>,
    archs: &[Arch],
    out: &Path,
    c: &mut Collect,
) {
    for &arch in archs {
        let file = format!("training_{arch}.png");
        let r = training_curves(dir, results, arch, &out.join(&file), &mut c.missing).map(
            |seeds| Figure {
                file: file.clone(),
                caption: format!(
                    "Training curves of {}: train loss and validation MSE per epoch (deg², log scale) of {seeds}; fine-tuning continues each pretraining's epochs.",
                    arch.display_name()
                ),
            },
        );
        c.add(r, &file);
    }
}

/// One training curve: label, (epoch, train loss, val MSE) points, fine-tuning start.
struct Curve {
    label: String,
    points: Vec<(f64, f64, f64)>,
    finetune_start: Option<f64>,
}

/// The training curves of `arch`'s runs (each cell's first seed), each fine-tuning run
/// continuing its pretraining's epochs; a run whose `metrics.csv` is missing or damaged is
/// left out and listed in `missing` (an error only when none of them can be read). Returns
/// which seed the curves show (for the caption).
fn training_curves(
    dir: &Path,
    results: Option<&Results>,
    arch: Arch,
    out: &Path,
    missing: &mut Vec<String>,
) -> Result<String> {
    let mut runs = Runs {
        dir,
        results,
        arch,
        unread: Vec::new(),
        notes: BTreeSet::new(),
    };
    let owned = runs.curves();
    if owned.is_empty() {
        return Err(ReportError::NoTrainingRun {
            arch,
            unread: runs.unread.join("; "),
        });
    }
    let name = out
        .file_name()
        .map_or(String::new(), |n| n.to_string_lossy().into_owned());
    missing.extend(
        runs.unread
            .into_iter()
            .map(|u| format!("{name} (curve left out): {u}")),
    );
    let series: Vec<crate::TrainingSeries<'_>> = owned
        .iter()
        .map(|c| crate::TrainingSeries {
            label: &c.label,
            points: &c.points,
            finetune_start: c.finetune_start,
        })
        .collect();
    crate::training_curves(&series, out)?;
    Ok(if runs.notes.len() == 1 {
        runs.notes.into_iter().next().expect("one")
    } else {
        "each cell's first seed".to_string()
    })
}

/// Reads `arch`'s training runs: what could not be read, and which seeds were.
struct Runs<'a> {
    dir: &'a Path,
    results: Option<&'a Results>,
    arch: Arch,
    /// Why a run's curve is left out.
    unread: Vec<String>,
    /// Which seed each curve is of ([`seed_note`](super::seed_note)).
    notes: BTreeSet<String>,
}

impl Runs<'_> {
    /// Whether the study ran `s` for the architecture (all of the paper's strategies without
    /// `results.json`); AdaBN trains nothing, so it has no curve.
    fn ran(&self, s: Strategy) -> bool {
        s != Strategy::AdaBn
            && self.results.map_or(s.is_papers(), |r| {
                r.rows
                    .iter()
                    .any(|row| row.arch == self.arch && row.strategy == s)
            })
    }

    /// Every pretraining's curve, each followed by the curves of the fine-tunings that start
    /// from it, on its epochs.
    fn curves(&mut self) -> Vec<Curve> {
        let mut owned = Vec::new();
        let pretrained: Vec<Strategy> = Strategy::ALL
            .into_iter()
            .filter(|&s| !s.finetunes() && self.ran(s))
            .collect();
        for pre in pretrained {
            let p = self.read(pre);
            let epochs = p.as_ref().map_or(0, Vec::len) as f64;
            if let Some(p) = p {
                owned.push(Curve {
                    label: pre.to_string(),
                    points: p,
                    finetune_start: None,
                });
            }
            let fine: Vec<Strategy> = Strategy::ALL
                .into_iter()
                .filter(|&s| s.starts_from() == Some(pre) && self.ran(s))
                .collect();
            for fine in fine {
                if let Some(f) = self.read(fine) {
                    owned.push(Curve {
                        label: fine.to_string(),
                        points: f.into_iter().map(|(e, a, b)| (e + epochs, a, b)).collect(),
                        finetune_start: (epochs > 0.0).then_some(epochs + 0.5),
                    });
                }
            }
        }
        owned
    }

    /// The `metrics.csv` of the first seed of strategy `s`; `None` (and why in `unread`) when
    /// there is no run folder, no finished epoch, or the file cannot be read.
    fn read(&mut self, s: Strategy) -> Option<Vec<(f64, f64, f64)>> {
        let arch = self.arch;
        let Some((run, note)) = first_run(self.dir, self.results, arch, s) else {
            self.unread.push(format!("no run folder of {arch}-{s}"));
            return None;
        };
        self.notes.insert(note);
        let path = self.dir.join(run).join(run_files::METRICS);
        match read_metrics(&path) {
            Ok(m) if !m.is_empty() => Some(m),
            Ok(_) => {
                self.unread
                    .push(format!("{}: no epoch finished yet", path.display()));
                None
            }
            Err(e) => {
                self.unread.push(full_chain(&e));
                None
            }
        }
    }
}
