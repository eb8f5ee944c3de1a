//! Lane-detection options shared by `steerlab saliency` and `steerlab lanes`.

use anyhow::Result;
use clap::Args;
use steerlab_lanes::{CannyOptions, DetectionMode, LaneDetectorConfig, Roi};

/// Canny thresholds and the road ROI.
#[derive(Args, Debug, Clone)]
pub struct LaneArgs {
    /// Edge detection: `fixed` (the paper's Canny at fixed thresholds, the default) or
    /// `adaptive` (thresholds, smoothing and marking filters from each frame; for real or
    /// textured roads).
    #[arg(long = "lane-mode", default_value = "fixed")]
    pub mode: DetectionMode,
    /// Canny weak-edge threshold (L2 Sobel magnitude after a σ = 1.4 blur; default 15).
    #[arg(long)]
    pub canny_low: Option<f32>,
    /// Canny strong-edge threshold (default 40).
    #[arg(long)]
    pub canny_high: Option<f32>,
    /// Road ROI polygon, vertices as fractions of width and height: `x,y;x,y;...`
    /// (default: a trapezoid on a full-width band, `0,1;0,0.6;0.4,0.08;0.6,0.08;1,0.6;1,1`).
    #[arg(long)]
    pub roi: Option<Roi>,
}

impl LaneArgs {
    /// The detector configuration: the defaults with these options applied, validated.
    pub fn config(&self) -> Result<LaneDetectorConfig> {
        let mut cfg = LaneDetectorConfig {
            mode: self.mode,
            ..LaneDetectorConfig::default()
        };
        let d = cfg.canny;
        cfg.canny = CannyOptions::new(
            self.canny_low.unwrap_or(d.low),
            self.canny_high.unwrap_or(d.high),
        );
        if let Some(roi) = &self.roi {
            cfg.roi = roi.clone();
        }
        cfg.validate()?;
        Ok(cfg)
    }
}
