//! The attention stage (`[attention]`): which test images, how saliency is computed, how lanes
//! are found and trusted.

use serde::{Deserialize, Serialize};
use steerlab_lanes::{LaneDetectorConfig, TrustPolicy};
use steerlab_spec::SaliencyConfig;

use super::check::{ConfigError, in_range};

/// The attention stage: which test images, how saliency is computed, how lanes are found.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AttentionConfig {
    /// Test images sampled (seeded) for every PilotNet model, per seed (all of them if the
    /// test set is smaller); 0 skips saliency. Every seed draws its own sample; all strategies
    /// of one seed see the same images, so their shares are paired.
    pub samples: usize,
    /// Images for every ResNet-18 model, per seed: the first of the same seed's PilotNet sample
    /// (at most `samples`). ResNet-18's Integrated Gradients cost ~10× more per image, so the
    /// default, 34, spreads about 100 images per cell over the default 3 seeds: a seed's mean
    /// share then has a standard error of about sd/√34 (≈ 1–2 points for the 5–10-point
    /// image-to-image sd of the quick and default studies), below the seed-to-seed spread the
    /// intervals count.
    pub resnet18_samples: usize,
    /// Seed of the samples.
    pub seed: u64,
    /// Saliency method and its parameters (default: Integrated Gradients, 50 Gauss–Legendre
    /// steps, black baseline).
    pub saliency: SaliencyConfig,
    /// Lane detection: Canny thresholds, ROI, line fitting.
    pub lanes: LaneDetectorConfig,
    /// Which images' region shares count: by default only those whose two lane lines were
    /// both detected in the image and are both trusted (confidence ≥ 0.35); the others are
    /// excluded and counted in `saliency.json`, and a share comparison is drawn only where
    /// every model has at least `min_frames` (30) used images. `use_fallbacks = true` uses
    /// every image with two lines, fallbacks (previous frame, dataset median) included.
    pub trust: TrustPolicy,
}

impl Default for AttentionConfig {
    fn default() -> Self {
        Self {
            samples: 100,
            resnet18_samples: 34,
            seed: 0,
            saliency: SaliencyConfig::default(),
            lanes: LaneDetectorConfig::default(),
            trust: TrustPolicy::default(),
        }
    }
}

impl AttentionConfig {
    /// Checks the saliency and lane settings (each by its own crate's rules) and the trust
    /// policy; the first bad one is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let table =
            |key: &str, e: &dyn std::fmt::Display| ConfigError::new(key, "(table)", e.to_string());
        self.saliency
            .validate()
            .map_err(|e| table("attention.saliency", &e))?;
        self.lanes
            .validate()
            .map_err(|e| table("attention.lanes", &e))?;
        let t = &self.trust;
        in_range(
            "attention.trust.min_confidence",
            t.min_confidence,
            0.0..=1.0,
            "must be a score from 0 to 1",
        )?;
        let images = "must be at least 1 image";
        in_range("attention.trust.min_frames", t.min_frames, 1.., images)
    }
}
