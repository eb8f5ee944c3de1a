//! What training says: the line of a started run, of each finished epoch and of the
//! finished run.

use super::{EpochMetrics, TrainSummary};

/// `training epochs 3..=50 on 900 frames (val 200)`: the line of a run that starts (or
/// resumes) at `epoch`.
pub fn started_line(epoch: u64, epochs: u64, train_frames: usize, val_frames: usize) -> String {
    format!("training epochs {epoch}..={epochs} on {train_frames} frames (val {val_frames})")
}

impl std::fmt::Display for EpochMetrics {
    /// `epoch   3: train loss 1.2345 deg², val MSE 2.3456 deg² (best)  (1.2 s, 800 img/s)`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let val = self
            .val_mse_deg2
            .map_or_else(|| "none".to_string(), |v| format!("{v:.4} deg²"));
        write!(
            f,
            "epoch {:>3}: train loss {:.4} deg², val MSE {val}{}  ({:.1} s, {:.0} img/s)",
            self.epoch,
            self.train_loss_deg2,
            if self.best { " (best)" } else { "" },
            self.seconds,
            self.images_per_s
        )
    }
}

impl TrainSummary {
    /// The note of a run stopped on request: how to continue it.
    pub fn interrupted_note(&self) -> String {
        format!(
            "interrupted: checkpoint saved; continue with `steerlab train --resume {}`",
            self.run_dir.display()
        )
    }
}

impl std::fmt::Display for TrainSummary {
    /// The epochs and steps trained, the best validation MSE and the run folder.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let run = self.run_dir.display();
        match (self.best_epoch, self.best_val_mse_deg2) {
            (Some(e), Some(m)) => write!(
                f,
                "trained {} epochs ({} steps); best val MSE {m:.3} deg² at epoch {e}; run: {run}",
                self.epochs_completed, self.steps
            ),
            (Some(_), None) => write!(
                f,
                "trained {} epochs ({} steps) without validation (best = last); run: {run}",
                self.epochs_completed, self.steps
            ),
            _ => write!(f, "run: {run}"),
        }
    }
}

impl steerlab_data::progress::Progress for super::TrainEvent {
    /// A bar per epoch (`ep 3 loss 1.234 850 img/s`), the start and each epoch's line on
    /// stderr.
    fn show(&self) -> Vec<steerlab_data::progress::Show> {
        use steerlab_data::progress::Show;
        match self {
            super::TrainEvent::Started {
                epoch,
                epochs,
                train_frames,
                val_frames,
                ..
            } => vec![Show::Log(started_line(
                *epoch,
                *epochs,
                *train_frames,
                *val_frames,
            ))],
            super::TrainEvent::Batch {
                epoch,
                batch,
                batches,
                epoch_loss_deg2,
                images_per_s,
                ..
            } => vec![Show::Bar {
                id: "train",
                label: format!("epoch {epoch}"),
                total: *batches,
                position: *batch,
                message: Some(format!(
                    "ep {epoch} loss {epoch_loss_deg2:.3} {images_per_s:.0} img/s"
                )),
            }],
            super::TrainEvent::Validating { .. } => Vec::new(),
            super::TrainEvent::EpochEnd(m) => vec![Show::Clear("train"), Show::Log(m.to_string())],
            super::TrainEvent::Stopped { .. } => vec![Show::Clear("train")],
        }
    }
}
