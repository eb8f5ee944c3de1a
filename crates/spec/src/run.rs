//! The run folder's schema: the names of its files, the headers of its CSV files and its
//! provenance record, defined once for the writers (`steerlab-nn`'s training and evaluation,
//! the experiment's attention stage) and the readers (the report).
//!
//! ```text
//! RUN/
//!   config.toml            the run's configuration (data, model, hyper-parameters)
//!   metrics.csv            epoch,train_loss_deg2,val_mse_deg2,lr
//!   timings.csv            epoch,seconds,images_per_s
//!   best.safetensors       the weights of the epoch with the lowest validation MSE
//!   last.safetensors       weights + Adam state + data position at the latest epoch (or where
//!                          it was stopped): what `train --resume` continues from; a
//!                          study keeps only its weights once the run is finished
//!   provenance.json        one record per training session (date, host, CPU, threads, device)
//!   preprocessing.json     how the training frames were prepared (crop, size, filter, colour)
//!   eval.json              metrics on the evaluated split
//!   predictions.csv        index,timestamp_s,truth_deg,pred_deg
//!   saliency/              saliency.json, shares.csv, mean_map.npy, mean_map.png
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

/// File names inside a run folder.
pub mod files {
    /// The run's configuration.
    pub const CONFIG: &str = "config.toml";
    /// Per-epoch metrics ([`super::METRICS_HEADER`]).
    pub const METRICS: &str = "metrics.csv";
    /// Per-epoch timings ([`super::TIMINGS_HEADER`]).
    pub const TIMINGS: &str = "timings.csv";
    /// Per-epoch task and alignment losses of a CORAL or DANN run ([`super::ALIGN_HEADER`]).
    pub const ALIGN: &str = "align.csv";
    /// Checkpoint of the epoch with the lowest validation MSE.
    pub const BEST: &str = "best.safetensors";
    /// Checkpoint of the latest state (end of an epoch, or where it was stopped).
    pub const LAST: &str = "last.safetensors";
    /// Date, host, CPU, threads and device of each session ([`super::Provenance`]).
    pub const PROVENANCE: &str = "provenance.json";
    /// How the training frames were prepared (crop, size, filter, colour space), so the run
    /// alone says how to prepare a camera frame for its model.
    pub const PREPROCESSING: &str = "preprocessing.json";
    /// Metrics of the evaluation on the target test split.
    pub const EVAL: &str = "eval.json";
    /// Per-frame predictions of that evaluation ([`super::PREDICTIONS_HEADER`]).
    pub const PREDICTIONS: &str = "predictions.csv";
    /// The attention analysis' folder.
    pub const SALIENCY_DIR: &str = "saliency";
    /// In [`SALIENCY_DIR`]: the analysis, per image and averaged.
    pub const SALIENCY_JSON: &str = "saliency.json";
    /// In [`SALIENCY_DIR`]: the region shares per image ([`super::SHARES_HEADER`]).
    pub const SHARES_CSV: &str = "shares.csv";
    /// In [`SALIENCY_DIR`]: the mean normalised saliency map, float32 `[66, 200]`.
    pub const MEAN_MAP_NPY: &str = "mean_map.npy";
    /// In [`SALIENCY_DIR`]: the mean map drawn over the mean frame.
    pub const MEAN_MAP_PNG: &str = "mean_map.png";
    /// A study run's closed-loop drives: `drive/route-<seed>/` each.
    pub const DRIVE_DIR: &str = "drive";
    /// A drive's figures and settings.
    pub const DRIVE_JSON: &str = "drive.json";
    /// A drive's camera frames, one row each ([`super::DRIVE_CSV_HEADER`]).
    pub const DRIVE_CSV: &str = "drive.csv";
}

/// Header of a drive's `drive.csv`: time, distance, the car's lateral offset from the lane
/// centre (positive = left) and heading error, speed, the steering applied, the model's and
/// the reference driver's command, the line the car is over (`median`, `shoulder` or empty),
/// and the interventions since the previous frame.
pub const DRIVE_CSV_HEADER: &str = "t_s,distance_m,lateral_offset_m,heading_error_deg,speed_mps,\
steering_deg,model_deg,reference_deg,over_line,interventions";

/// Columns of `metrics.csv`.
pub const METRICS_COLUMNS: [&str; 4] = ["epoch", "train_loss_deg2", "val_mse_deg2", "lr"];
/// Header of `metrics.csv`.
pub const METRICS_HEADER: &str = "epoch,train_loss_deg2,val_mse_deg2,lr";
/// Header of `timings.csv`.
pub const TIMINGS_HEADER: &str = "epoch,seconds,images_per_s";
/// Columns of a CORAL or DANN run's `align.csv`, per epoch: the source MSE and the unweighted
/// alignment term (CORAL's ‖C_s − C_t‖²_F / (4d²), DANN's domain cross-entropy), both
/// averaged over the epoch's batches in the loss's own units (normalised steering², not
/// degrees²), and the weight the alignment had at the epoch's end (CORAL's λ, DANN's reversal
/// coefficient).
pub const ALIGN_COLUMNS: [&str; 4] = ["epoch", "task_loss", "align_loss", "align_weight"];
/// Header of `align.csv`.
pub const ALIGN_HEADER: &str = "epoch,task_loss,align_loss,align_weight";
/// Columns of `predictions.csv`: dataset frame index, its time, truth and prediction.
pub const PREDICTIONS_COLUMNS: [&str; 4] = ["index", "timestamp_s", "truth_deg", "pred_deg"];
/// Header of `predictions.csv`.
pub const PREDICTIONS_HEADER: &str = "index,timestamp_s,truth_deg,pred_deg";
/// Header of `saliency/shares.csv`.
pub const SHARES_HEADER: &str = "frame,f_x_deg,delta_deg,left_pct,center_pct,right_pct,left_roi_pct,center_roi_pct,right_roi_pct";

/// `provenance.json`: the sessions (training, resumes) that made a run, oldest first.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The sessions.
    #[serde(default)]
    pub sessions: Vec<Session>,
}

/// One training or resume session. Every field but `kind` may be unknown (`null` or absent):
/// a machine without `/etc/hostname` or `/proc/cpuinfo` still records its session.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Session {
    /// `train` or `resume`.
    pub kind: String,
    /// Start, seconds since 1970-01-01 UTC.
    #[serde(default)]
    pub unix_time_s: Option<u64>,
    /// Host name.
    #[serde(default)]
    pub host: Option<String>,
    /// CPU model.
    #[serde(default)]
    pub cpu: Option<String>,
    /// Logical CPUs available.
    #[serde(default)]
    pub cpus: Option<u64>,
    /// libtorch's intra-op threads.
    #[serde(default)]
    pub torch_threads: Option<i64>,
    /// `cpu`, `cuda:N`, …
    #[serde(default)]
    pub device: Option<String>,
    /// The GPU's model and driver (`nvidia-smi`), for a CUDA device; absent on the CPU.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gpu: Option<String>,
    /// `true` when the session ran under libtorch's deterministic mode (`--deterministic`);
    /// absent otherwise.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deterministic: Option<bool>,
    /// steerlab's version.
    #[serde(default)]
    pub steerlab_version: Option<String>,
}

impl Provenance {
    /// Reads `path`; `Err` names the file and, for JSON errors, the line and column.
    pub fn read(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_json::from_str(&text).map_err(|e| {
            format!(
                "{}: line {}, column {}: {e}",
                path.display(),
                e.line(),
                e.column()
            )
        })
    }

    /// As pretty JSON with a final newline, the form written to `provenance.json`.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("plain struct") + "\n"
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn null_and_absent_fields_are_unknown_not_an_error() {
        let p: Provenance = serde_json::from_str(
            r#"{"sessions":[{"kind":"train","unix_time_s":5,"host":null,"cpu":null,"cpus":null,"torch_threads":2,"device":"cpu"}]}"#,
        )
        .unwrap();
        let s = &p.sessions[0];
        assert_eq!(
            (
                s.host.as_deref(),
                s.cpus,
                s.torch_threads,
                s.steerlab_version.as_deref()
            ),
            (None, None, Some(2), None)
        );
        let back: Provenance = serde_json::from_str(&p.to_json()).unwrap();
        assert_eq!(back, p);
    }

    #[test]
    fn headers_are_their_columns() {
        assert_eq!(METRICS_HEADER, METRICS_COLUMNS.join(","));
        assert_eq!(ALIGN_HEADER, ALIGN_COLUMNS.join(","));
        assert_eq!(PREDICTIONS_HEADER, PREDICTIONS_COLUMNS.join(","));
    }
}
