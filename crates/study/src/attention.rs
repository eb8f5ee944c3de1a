//! `saliency.json`: the attention analysis of one model on dataset frames (saliency, lane
//! regions, Left / Center / Right shares). Written by the experiment's attention stage and
//! `steerlab saliency --data`, read by the report.

use serde::{Deserialize, Serialize};
use steerlab_lanes::regions::{RegionShares, ShareStats};
use steerlab_lanes::sequence::FallbackCounts;
use steerlab_spec::saliency::{ExplanationSummary, SaliencyConfig};

use crate::error::StudyError;

/// One image's numbers in `saliency.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameAttention {
    /// Dataset frame index.
    pub frame: usize,
    /// The prediction f(x), degrees.
    pub f_x_deg: f64,
    /// IG: f(x′) of the baseline, degrees.
    pub f_baseline_deg: Option<f64>,
    /// IG: δ = Σ attributions − (f(x) − f(x′)), degrees.
    pub delta_deg: Option<f64>,
    /// IG: |δ| / |f(x) − f(x′)|.
    pub delta_rel: Option<f64>,
    /// Saliency shares in the Left / Center / Right regions, % (whole image).
    pub shares: Option<RegionShares>,
    /// The same inside the road ROI, %.
    pub shares_roi: Option<RegionShares>,
    /// Why the image has no shares (no lane lines, a map with no saliency), if so.
    pub no_shares: Option<String>,
}

/// The attention analysis of one model: `saliency.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AttentionReport {
    /// The run folder analysed.
    pub model: String,
    /// The dataset file.
    pub data: String,
    /// Its checksum.
    pub data_checksum: String,
    /// The split the images come from.
    pub split: String,
    /// Images requested.
    pub samples_requested: usize,
    /// Images analysed (fewer when the split is smaller).
    pub samples: usize,
    /// How saliency was computed.
    pub saliency: SaliencyConfig,
    /// Averages of f(x) and of IG's completeness gap.
    pub summary: ExplanationSummary,
    /// Where the lane lines of the analysed images came from.
    pub lanes: FallbackCounts,
    /// Mean and standard deviation of the shares over the images that have them (whole image).
    pub shares: Option<ShareStats>,
    /// The same with the ROI.
    pub shares_roi: Option<ShareStats>,
    /// Per image.
    pub images: Vec<FrameAttention>,
}

impl AttentionReport {
    /// Reads a `saliency.json`.
    pub fn read(path: &std::path::Path) -> Result<Self, StudyError> {
        let text = std::fs::read_to_string(path).map_err(|source| StudyError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        serde_json::from_str(&text).map_err(|e| StudyError::json(path, &e))
    }

    /// Pretty JSON with a final newline: the content of `saliency.json`.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("plain struct") + "\n"
    }
}
