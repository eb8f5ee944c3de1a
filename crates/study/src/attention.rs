//! `saliency.json`: the attention analysis of one model on dataset frames (saliency, lane
//! regions, Left / Center / Right shares). Written by the experiment's attention stage and
//! `steerlab saliency --data`, read by the report.

use serde::{Deserialize, Serialize};
use steerlab_lanes::regions::{RegionShares, ShareStats};
use steerlab_lanes::sequence::FallbackCounts;
use steerlab_lanes::{TrustCounts, TrustPolicy};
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
    /// Which images' shares were used ([`TrustPolicy`]; files written before trust existed
    /// read as the policy that used every image with two lines).
    #[serde(default = "legacy_policy")]
    pub trust_policy: TrustPolicy,
    /// Of the analysed images: trusted, low-confidence, not detected, and used for shares.
    #[serde(default)]
    pub trust: TrustCounts,
    /// Mean and standard deviation of the shares over the images that have them (whole image).
    pub shares: Option<ShareStats>,
    /// The same with the ROI.
    pub shares_roi: Option<ShareStats>,
    /// Per image.
    pub images: Vec<FrameAttention>,
}

/// The policy of a `saliency.json` without one: every image with two lines was used.
fn legacy_policy() -> TrustPolicy {
    TrustPolicy {
        use_fallbacks: true,
        ..TrustPolicy::default()
    }
}

impl AttentionReport {
    /// Whether enough images were used to draw a finding from this model's shares
    /// ([`TrustPolicy::min_frames`]). A file written before trust existed counts the images
    /// that have shares.
    pub fn has_enough_shares(&self) -> bool {
        let used = if self.trust.frames == 0 {
            self.images.iter().filter(|i| i.shares.is_some()).count()
        } else {
            self.trust.used
        };
        used >= self.trust_policy.min_frames
    }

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

#[cfg(test)]
mod tests {
    use super::*;
    use steerlab_spec::saliency::Method;

    fn report(used: usize, analysed: usize, policy: TrustPolicy) -> AttentionReport {
        let image = |frame| FrameAttention {
            frame,
            f_x_deg: 0.0,
            f_baseline_deg: None,
            delta_deg: None,
            delta_rel: None,
            shares: (frame < used).then_some(RegionShares {
                left: 20.0,
                center: 60.0,
                right: 20.0,
            }),
            shares_roi: None,
            no_shares: (frame >= used).then(|| "lane lines not trusted".into()),
        };
        AttentionReport {
            model: "runs/x/seed-1".into(),
            data: "au.steer".into(),
            data_checksum: "c".into(),
            split: "test".into(),
            samples_requested: analysed,
            samples: analysed,
            saliency: SaliencyConfig::default(),
            summary: ExplanationSummary {
                method: Method::IntegratedGradients,
                images: analysed,
                zero_maps: 0,
                mean_f_x_deg: 0.0,
                mean_f_baseline_deg: None,
                mean_abs_delta_deg: None,
                mean_delta_rel: None,
                max_delta_rel: None,
            },
            lanes: FallbackCounts::default(),
            trust_policy: policy,
            trust: TrustCounts {
                frames: analysed,
                trusted: used,
                low_confidence: analysed - used,
                not_detected: 0,
                used,
            },
            shares: None,
            shares_roi: None,
            images: (0..analysed).map(image).collect(),
        }
    }

    #[test]
    fn a_finding_needs_the_policys_minimum_of_used_images() {
        let policy = TrustPolicy::default();
        assert!(report(30, 34, policy).has_enough_shares());
        assert!(!report(29, 34, policy).has_enough_shares());
        let lenient = TrustPolicy {
            min_frames: 5,
            ..policy
        };
        assert!(report(5, 6, lenient).has_enough_shares());
        // Round trip; a file without trust fields reads as the legacy policy (every image
        // with two lines used) and counts the images that have shares.
        let r = report(29, 34, policy);
        let back: AttentionReport = serde_json::from_str(&r.to_json()).unwrap();
        assert_eq!(back, r);
        let mut v: serde_json::Value = serde_json::from_str(&r.to_json()).unwrap();
        let o = v.as_object_mut().unwrap();
        o.remove("trust");
        o.remove("trust_policy");
        let old: AttentionReport = serde_json::from_value(v).unwrap();
        assert!(old.trust_policy.use_fallbacks);
        assert_eq!(old.trust, TrustCounts::default());
        assert!(!old.has_enough_shares(), "29 images with shares < 30");
    }
}
