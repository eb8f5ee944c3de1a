//! Attention analysis of one model on dataset frames: saliency maps (steerlab-nn), lane regions
//! (steerlab-lanes) and the Left / Center / Right shares of the paper's Table I, with and
//! without the road ROI. Used by `steerlab saliency --data` and by the experiment.

use std::path::Path;

use anyhow::{Context, Result};
use image::RgbImage;
use serde::{Deserialize, Serialize};
use steerlab_data::preprocess::yuv_planar_to_image;
use steerlab_data::{Split, SteerDataset};
use steerlab_lanes::regions::{RegionShares, ShareStats, share_stats};
use steerlab_lanes::sequence::{FallbackCounts, SequenceLanes};
use steerlab_lanes::{FrameRegions, LaneDetector};
use steerlab_nn::SteeringModel;
use steerlab_nn::saliency::{ExplanationSummary, SaliencyConfig, explain_frames};

/// The lanes of a split, detected once (in time order, so a missing line can fall back to the
/// previous frame of its sequence) and shared by every model analysed on it.
#[derive(Debug)]
pub struct SplitLanes {
    /// The split's frame indices, in time order.
    pub indices: Vec<usize>,
    /// Their lines after fallbacks.
    pub lanes: SequenceLanes,
}

impl SplitLanes {
    /// Detects the lanes of every frame of `split`.
    pub fn detect(detector: &LaneDetector, ds: &SteerDataset, split: Split) -> Result<Self> {
        let indices = ds.indices(split);
        let lanes = detector
            .detect_dataset(ds, &indices)
            .with_context(|| format!("detecting lane lines in {}", ds.path().display()))?;
        Ok(Self { indices, lanes })
    }

    /// The regions of dataset frame `frame` (without and with the ROI), or why there are none.
    pub fn regions(
        &self,
        frame: usize,
        detector: &LaneDetector,
    ) -> std::result::Result<FrameRegions, String> {
        let pos = self
            .indices
            .binary_search(&frame)
            .map_err(|_| format!("frame {frame} is not in the split"))?;
        FrameRegions::new(
            self.lanes.width,
            self.lanes.height,
            &self.lanes.lanes[pos],
            &detector.config().roi,
        )
        .map_err(|e| e.to_string())
    }

    /// Fallback counts over the frames `frames` of the split.
    pub fn counts_of(&self, frames: &[usize]) -> FallbackCounts {
        let mut c = FallbackCounts::default();
        for f in frames {
            if let Ok(pos) = self.indices.binary_search(f) {
                c.add(&self.lanes.lanes[pos]);
            }
        }
        c
    }
}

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

/// A finished analysis: the report, the mean map and the mean frame it is drawn over.
pub struct Attention {
    /// `saliency.json`.
    pub report: AttentionReport,
    /// Mean normalised saliency map, row-major 66×200, sums to 1.
    pub mean_map: Vec<f32>,
    /// Mean RGB frame of the analysed images.
    pub mean_frame: RgbImage,
}

/// Analyses `model` on dataset `frames` (indices into `ds`, all in the split of `lanes`).
#[allow(clippy::too_many_arguments)]
pub fn analyse(
    model: &SteeringModel,
    model_dir: &Path,
    ds: &SteerDataset,
    split: Split,
    frames: &[usize],
    samples_requested: usize,
    cfg: &SaliencyConfig,
    detector: &LaneDetector,
    lanes: &SplitLanes,
) -> Result<Attention> {
    let ex = explain_frames(model, ds, frames, cfg)
        .with_context(|| format!("saliency of {}", model_dir.display()))?;
    let mut images = Vec::with_capacity(frames.len());
    let (mut all, mut all_roi) = (Vec::new(), Vec::new());
    for (k, &frame) in frames.iter().enumerate() {
        let map = ex.map(k)?;
        let c = ex.completeness.as_ref();
        let mut fa = FrameAttention {
            frame,
            f_x_deg: ex.f_x[k],
            f_baseline_deg: c.map(|c| c.f_baseline[k]),
            delta_deg: c.map(|c| c.delta[k]),
            delta_rel: c.and_then(|c| c.delta_rel[k]),
            shares: None,
            shares_roi: None,
            no_shares: None,
        };
        match lanes.regions(frame, detector) {
            Ok(regions) => {
                let (s, s_roi) = regions.shares(&map);
                let mut why = Vec::new();
                match s {
                    Ok(s) => {
                        all.push(s);
                        fa.shares = Some(s);
                    }
                    Err(e) => why.push(e.to_string()),
                }
                match s_roi {
                    Ok(s) => {
                        all_roi.push(s);
                        fa.shares_roi = Some(s);
                    }
                    Err(e) => why.push(e.to_string()),
                }
                if !why.is_empty() {
                    fa.no_shares = Some(why.join("; "));
                }
            }
            Err(why) => fa.no_shares = Some(why),
        }
        images.push(fa);
    }
    let without = images.iter().filter(|i| i.shares.is_none()).count();
    if without > 0 {
        tracing::warn!(
            model = %model_dir.display(),
            images = without,
            "images without region shares (see saliency.json)"
        );
    }
    let mean_map = steerlab_nn::saliency::map_values(&ex.mean_map()?)?;
    let report = AttentionReport {
        model: model_dir.display().to_string(),
        data: ds.path().display().to_string(),
        data_checksum: ds.checksum(),
        split: split.name().to_string(),
        samples_requested,
        samples: frames.len(),
        saliency: *cfg,
        summary: ex.summary(),
        lanes: lanes.counts_of(frames),
        shares: share_stats(&all),
        shares_roi: share_stats(&all_roi),
        images,
    };
    Ok(Attention {
        report,
        mean_map,
        mean_frame: mean_frame(ds, frames),
    })
}

/// The mean RGB frame of dataset `frames`.
pub fn mean_frame(ds: &SteerDataset, frames: &[usize]) -> RgbImage {
    let m = ds.meta();
    let (w, h) = (m.width, m.height);
    let mut sum = vec![0u64; (w * h * 3) as usize];
    for &f in frames {
        let rgb = yuv_planar_to_image(ds.image(f), w, h);
        for (s, &v) in sum.iter_mut().zip(rgb.as_raw()) {
            *s += u64::from(v);
        }
    }
    let n = frames.len().max(1) as u64;
    let px: Vec<u8> = sum.iter().map(|&s| ((s + n / 2) / n) as u8).collect();
    RgbImage::from_raw(w, h, px).expect("w×h×3 bytes")
}

/// Writes `saliency.json`, `shares.csv` and `mean_map.npy` of `a` into `dir`.
pub fn write_files(a: &Attention, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    crate::experiment::write_atomic(
        &dir.join("saliency.json"),
        &(serde_json::to_string_pretty(&a.report)? + "\n"),
    )?;
    let mut csv = String::from(
        "frame,f_x_deg,delta_deg,left_pct,center_pct,right_pct,left_roi_pct,center_roi_pct,right_roi_pct\n",
    );
    let cell = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.4}"));
    for i in &a.report.images {
        let s = |f: fn(&RegionShares) -> f64, r: Option<RegionShares>| cell(r.as_ref().map(f));
        csv += &format!(
            "{},{:.4},{},{},{},{},{},{},{}\n",
            i.frame,
            i.f_x_deg,
            cell(i.delta_deg),
            s(|r| r.left, i.shares),
            s(|r| r.center, i.shares),
            s(|r| r.right, i.shares),
            s(|r| r.left, i.shares_roi),
            s(|r| r.center, i.shares_roi),
            s(|r| r.right, i.shares_roi),
        );
    }
    crate::experiment::write_atomic(&dir.join("shares.csv"), &csv)?;
    steerlab_nn::saliency::write_npy(
        &dir.join("mean_map.npy"),
        &a.mean_map,
        &[
            a.mean_frame.height() as usize,
            a.mean_frame.width() as usize,
        ],
    )?;
    Ok(())
}
