//! The experiment folder's schema: its file names, `results.json` and the rows of Table I.
//! Written by the experiment runner, read by the report; documented in `docs/formats.md`.
//!
//! ```text
//! DIR/
//!   data/            source.steer, target.steer (+ *.spec.json: what was simulated)
//!   runs/<arch>-<strategy>/     one run folder each (steerlab_spec::run)
//!   figures/         Figs. 3, 4, 7, 8 of the attention stage
//!   results.json     Results: config, data provenance, Table I rows
//!   table.md, table.csv, timings.json, findings.md
//!   report/          index.html and its figures
//! ```
//!
//! The layout leaves room for what later versions add inside a cell's folder: several seeds
//! (`runs/<arch>-<strategy>[-b<N>]/seed-<s>/`), label-budget variants (`-b<N>`) and
//! closed-loop drives of a run (`…/drive/`).

use std::path::Path;

use serde::{Deserialize, Serialize};
use steerlab_spec::Arch;

use crate::config::ExperimentConfig;
use crate::error::StudyError;
use crate::strategy::Strategy;

/// The version of `results.json`'s schema. Version 1 is the first versioned one; a file
/// without the field (written before it existed) has the same fields and reads as 1.
pub const SCHEMA_VERSION: u32 = 1;

/// File and folder names of an experiment folder.
pub mod files {
    /// The prepared (or simulated) datasets.
    pub const DATA_DIR: &str = "data";
    /// The run folders.
    pub const RUNS_DIR: &str = "runs";
    /// Figures drawn by the attention stage.
    pub const FIGURES_DIR: &str = "figures";
    /// The HTML report and its figures.
    pub const REPORT_DIR: &str = "report";
    /// The report's page.
    pub const REPORT_INDEX: &str = "index.html";
    /// [`super::Results`].
    pub const RESULTS_JSON: &str = "results.json";
    /// Table I as Markdown.
    pub const TABLE_MD: &str = "table.md";
    /// Table I as CSV.
    pub const TABLE_CSV: &str = "table.csv";
    /// Seconds per stage.
    pub const TIMINGS_JSON: &str = "timings.json";
    /// The research questions answered.
    pub const FINDINGS_MD: &str = "findings.md";
    /// Fig. 3 in [`FIGURES_DIR`].
    pub const FIG3: &str = "fig3_regions.png";
    /// Fig. 4 in [`FIGURES_DIR`].
    pub const FIG4: &str = "fig4_roi_regions.png";
    /// Fig. 7 in [`FIGURES_DIR`].
    pub const FIG7: &str = "fig7_mean_saliency.png";
    /// Fig. 8 in [`FIGURES_DIR`].
    pub const FIG8: &str = "fig8_region_shares.png";
}

/// `<arch>-<strategy>`.
pub fn run_name(arch: Arch, strategy: Strategy) -> String {
    format!("{arch}-{strategy}")
}

/// `runs/<arch>-<strategy>`, relative to the experiment folder.
pub fn run_dir(arch: Arch, strategy: Strategy) -> String {
    format!("{}/{}", files::RUNS_DIR, run_name(arch, strategy))
}

/// Provenance of one dataset in `results.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DataInfo {
    /// Path relative to the experiment folder, or as given.
    pub path: String,
    /// Checksum of the `.steer` file.
    pub checksum: String,
    /// Frames.
    pub frames: usize,
    /// Frames per split (train, val, test).
    pub splits: [usize; 3],
}

fn schema_v1() -> u32 {
    1
}

/// `results.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Results {
    /// [`SCHEMA_VERSION`] of the writer.
    #[serde(default = "schema_v1")]
    pub schema_version: u32,
    /// steerlab version.
    pub steerlab_version: String,
    /// The resolved configuration.
    pub config: ExperimentConfig,
    /// Source (right-hand) data.
    pub source: DataInfo,
    /// Target (left-hand) data.
    pub target: DataInfo,
    /// MSE of always predicting the target train split's mean angle, on the target test split.
    pub constant_baseline_mse_deg2: f64,
    /// Table I rows.
    pub rows: Vec<Row>,
}

impl Results {
    /// Reads `DIR/results.json`; a syntax error names the file, line and column, and a file of
    /// a newer schema is refused.
    pub fn read(dir: &Path) -> Result<Self, StudyError> {
        let path = dir.join(files::RESULTS_JSON);
        let text = std::fs::read_to_string(&path).map_err(|source| StudyError::Io {
            path: path.clone(),
            source,
        })?;
        let r: Results = serde_json::from_str(&text).map_err(|e| StudyError::json(&path, &e))?;
        if r.schema_version > SCHEMA_VERSION {
            return Err(StudyError::Json {
                path,
                line: 1,
                column: 1,
                message: format!(
                    "schema_version {} is newer than this steerlab's ({SCHEMA_VERSION}); use a newer steerlab",
                    r.schema_version
                ),
            });
        }
        Ok(r)
    }

    /// Pretty JSON with a final newline: the content of `results.json`.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("plain struct") + "\n"
    }
}

/// One row of Table I: a model evaluated on the target test split.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Row {
    /// Architecture.
    pub arch: Arch,
    /// Strategy.
    pub strategy: Strategy,
    /// Run folder, relative to the experiment folder.
    pub run: String,
    /// Frames evaluated.
    pub count: usize,
    /// Least-squares slope of prediction on truth (the paper's "Correlation").
    pub slope: Option<f64>,
    /// Pearson r.
    pub pearson_r: Option<f64>,
    /// Bias of the least-squares line, degrees.
    pub bias_deg: Option<f64>,
    /// MSE, degrees².
    pub mse_deg2: f64,
    /// RMSE, degrees.
    pub rmse_deg: f64,
    /// MAE, degrees.
    pub mae_deg: f64,
    /// Predictions barely vary.
    pub collapsed: bool,
    /// Saliency shares Left / Center / Right, % (whole image); computed by the attention stage.
    pub saliency: Option<[f64; 3]>,
    /// Saliency shares with the road ROI, %.
    pub saliency_roi: Option<[f64; 3]>,
    /// Standard deviations over images of the whole-image shares, %.
    pub saliency_sd: Option<[f64; 3]>,
    /// Standard deviations over images of the ROI shares, %.
    pub saliency_roi_sd: Option<[f64; 3]>,
    /// Images the shares are averaged over.
    pub saliency_images: Option<usize>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_without_a_schema_version_read_as_version_1() {
        let tmp = tempfile::tempdir().unwrap();
        let d = tmp.path().to_path_buf();
        let r = Results {
            schema_version: SCHEMA_VERSION,
            steerlab_version: "0.1.0".into(),
            config: ExperimentConfig::quick(),
            source: DataInfo {
                path: "data/source.steer".into(),
                checksum: "x".into(),
                frames: 1,
                splits: [1, 0, 0],
            },
            target: DataInfo {
                path: "data/target.steer".into(),
                checksum: "y".into(),
                frames: 1,
                splits: [0, 0, 1],
            },
            constant_baseline_mse_deg2: 1.0,
            rows: Vec::new(),
        };
        let old: String = r
            .to_json()
            .lines()
            .filter(|l| !l.contains("schema_version"))
            .collect::<Vec<_>>()
            .join("\n");
        std::fs::write(d.join(files::RESULTS_JSON), old).unwrap();
        assert_eq!(Results::read(&d).unwrap(), r);
        let newer = r
            .to_json()
            .replace("\"schema_version\": 1", "\"schema_version\": 9");
        std::fs::write(d.join(files::RESULTS_JSON), newer).unwrap();
        let e = Results::read(&d).unwrap_err().to_string();
        assert!(
            e.contains("results.json") && e.contains("schema_version 9"),
            "{e}"
        );
    }
}
