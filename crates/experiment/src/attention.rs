//! Attention analysis of one model on dataset frames: saliency maps (steerlab-nn), lane regions
//! (steerlab-lanes) and the Left / Center / Right shares of the paper's Table I, with and
//! without the road ROI. Used by `steerlab saliency --data` and by the experiment; the
//! schema of what it writes (`saliency.json`) is [`steerlab_study::attention`].

use std::path::{Path, PathBuf};

pub use crate::attention_text::{Explainer, run_name, sample_split, summary};
use crate::error::{Result, ResultExt, bail};
use image::RgbImage;
use steerlab_data::atomic::write_atomic;
use steerlab_data::preprocess::yuv_planar_to_image;
use steerlab_data::{Split, SteerDataset};
use steerlab_lanes::regions::{RegionShares, share_stats};
use steerlab_lanes::sequence::{FallbackCounts, SequenceLanes};
use steerlab_lanes::{FrameRegions, LaneDetector, TrustCounts, TrustPolicy};
use steerlab_nn::SteeringModel;
use steerlab_nn::saliency::{
    Explanation, SaliencyConfig, explain, explain_frames, write_attributions_npy, write_map_npy,
};
use steerlab_spec::run::{SHARES_HEADER, files as run_files};
pub use steerlab_study::attention::{AttentionReport, FrameAttention};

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

    /// The regions of dataset frame `frame` (without and with the ROI), or why there are none:
    /// not in the split, lines that `policy` does not use (named with their sources and
    /// confidences), or lines the regions cannot be drawn from.
    pub fn regions(
        &self,
        frame: usize,
        detector: &LaneDetector,
        policy: &TrustPolicy,
    ) -> std::result::Result<FrameRegions, String> {
        let pos = self
            .indices
            .binary_search(&frame)
            .map_err(|_| format!("frame {frame} is not in the split"))?;
        let lanes = &self.lanes.lanes[pos];
        let conf = self.lanes.confidence_at(pos);
        if !policy.is_used(lanes, &conf) {
            let score = |c: Option<steerlab_lanes::LineConfidence>| {
                c.map_or("none".to_string(), |c| format!("{:.2}", c.score))
            };
            return Err(format!(
                "lane lines not trusted (left {}, confidence {}; right {}, confidence {}; the policy needs both detected in the frame with confidence ≥ {})",
                lanes.left.source.as_str(),
                score(conf.left),
                lanes.right.source.as_str(),
                score(conf.right),
                policy.min_confidence
            ));
        }
        FrameRegions::new(
            self.lanes.width,
            self.lanes.height,
            lanes,
            &detector.config().roi,
        )
        .map_err(|e| e.to_string())
    }

    /// Trust counts of `policy` over the frames `frames` of the split.
    pub fn trust_of(&self, frames: &[usize], policy: &TrustPolicy) -> TrustCounts {
        let pos: Vec<usize> = frames
            .iter()
            .filter_map(|f| self.indices.binary_search(f).ok())
            .collect();
        let lanes: Vec<_> = pos.iter().map(|&p| self.lanes.lanes[p]).collect();
        let conf: Vec<_> = pos.iter().map(|&p| self.lanes.confidence_at(p)).collect();
        policy.counts(&lanes, &conf)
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

/// A finished analysis: the report, the mean map and the mean frame it is drawn over.
pub struct Attention {
    /// `saliency.json`.
    pub report: AttentionReport,
    /// Mean normalised saliency map, row-major 66×200, sums to 1.
    pub mean_map: Vec<f32>,
    /// Mean RGB frame of the analysed images.
    pub mean_frame: RgbImage,
}

/// Analyses `model` on dataset `frames` (indices into `ds`, all in the split of `lanes`);
/// the region shares of the frames whose lines `policy` does not use are left out (the
/// image's `no_shares` says why) and counted in the report's `trust`.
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
    policy: &TrustPolicy,
) -> Result<Attention> {
    let ex = explain_frames(model, ds, frames, cfg)
        .with_context(|| format!("saliency of {}", model_dir.display()))?;
    let mut images = Vec::with_capacity(frames.len());
    let (mut all, mut all_roi) = (Vec::new(), Vec::new());
    for (k, &frame) in frames.iter().enumerate() {
        let map = ex.map(k)?;
        let mut fa = frame_attention(&ex, k, frame);
        match lanes.regions(frame, detector, policy) {
            Ok(regions) => add_shares(&mut fa, regions.shares(&map), &mut all, &mut all_roi),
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
        trust_policy: *policy,
        trust: lanes.trust_of(frames, policy),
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

/// The attention of the `k`-th explained image (dataset frame `frame`), without its shares.
fn frame_attention(ex: &Explanation, k: usize, frame: usize) -> FrameAttention {
    let c = ex.completeness.as_ref();
    FrameAttention {
        frame,
        f_x_deg: ex.f_x[k],
        f_baseline_deg: c.map(|c| c.f_baseline[k]),
        delta_deg: c.map(|c| c.delta[k]),
        delta_rel: c.and_then(|c| c.delta_rel[k]),
        shares: None,
        shares_roi: None,
        no_shares: None,
    }
}

/// Puts a frame's region shares (without and with the ROI) into `fa` and the pools `all` and
/// `all_roi`, or why there are none into its `no_shares`.
fn add_shares<E: std::fmt::Display>(
    fa: &mut FrameAttention,
    (s, s_roi): (Result<RegionShares, E>, Result<RegionShares, E>),
    all: &mut Vec<RegionShares>,
    all_roi: &mut Vec<RegionShares>,
) {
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
    write_atomic(
        &dir.join(run_files::SALIENCY_JSON),
        a.report.to_json().as_bytes(),
    )?;
    let mut csv = format!("{SHARES_HEADER}\n");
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
    write_atomic(&dir.join(run_files::SHARES_CSV), csv.as_bytes())?;
    steerlab_nn::saliency::write_npy(
        &dir.join(run_files::MEAN_MAP_NPY),
        &a.mean_map,
        &[
            a.mean_frame.height() as usize,
            a.mean_frame.width() as usize,
        ],
    )?;
    Ok(())
}

/// A one-panel heat map of `map` over `frame`, written to `out` (PNG).
pub fn heatmap_png(title: &str, map: &[f32], frame: &RgbImage, out: &Path) -> Result<()> {
    let panel = steerlab_report::SaliencyPanel {
        title,
        saliency: map,
        frame: frame.as_raw(),
        width: frame.width() as usize,
        height: frame.height() as usize,
    };
    steerlab_report::saliency_grid(&[panel], 1, out)?;
    Ok(())
}

/// One image explained by [`explain_images`].
#[derive(Debug, Clone, PartialEq)]
pub struct ExplainedImage {
    /// The image file.
    pub image: PathBuf,
    /// The prediction f(x), degrees.
    pub f_x_deg: f64,
    /// IG: f(x′), degrees.
    pub f_baseline_deg: Option<f64>,
    /// IG: the completeness gap δ, degrees.
    pub delta_deg: Option<f64>,
    /// Region shares (whole image), if both lane lines were found.
    pub shares: Option<RegionShares>,
    /// Region shares inside the ROI.
    pub shares_roi: Option<RegionShares>,
}

/// Explains prepared frames (`frames[k]` the planar YUV of `images[k]`, `size` = width ×
/// height) with `model` and writes into `out`, per image, `STEM.npy` (attributions, float32
/// `[3, 66, 200]`, or the map for VisualBackProp), `STEM.png` (the map over the frame) and
/// `STEM.json` (f(x), f(x′), δ, lane lines, shares), to compare with Captum on exported
/// weights (`steerlab saliency --image`).
#[allow(clippy::too_many_arguments)]
pub fn explain_images(
    model: &SteeringModel,
    model_dir: &Path,
    images: &[PathBuf],
    frames: &[Vec<u8>],
    size: (u32, u32),
    cfg: &SaliencyConfig,
    detector: &LaneDetector,
    out: &Path,
) -> Result<Vec<ExplainedImage>> {
    if frames.is_empty() || frames.len() != images.len() {
        bail!(
            "{} images and {} frames: give one prepared frame per image",
            images.len(),
            frames.len()
        );
    }
    let (w, h) = (size.0, size.1);
    let mut bytes = Vec::with_capacity(frames.len() * frames[0].len());
    for f in frames {
        bytes.extend_from_slice(f);
    }
    let x = tch::Tensor::from_slice(&bytes).view([
        frames.len() as i64,
        steerlab_nn::model::INPUT_CHANNELS,
        i64::from(h),
        i64::from(w),
    ]);
    let ex =
        explain(model, &x, cfg).with_context(|| format!("saliency of {}", model_dir.display()))?;
    let files = ImageFiles {
        ex: &ex,
        model_dir,
        size,
        cfg,
        detector,
        out,
    };
    let mut out_list = Vec::with_capacity(frames.len());
    let mut stems = std::collections::HashSet::new();
    for (k, (path, yuv)) in images.iter().zip(frames).enumerate() {
        let mut stem = path
            .file_stem()
            .map_or("image".into(), |s| s.to_string_lossy().into_owned());
        if !stems.insert(stem.clone()) {
            stem = format!("{stem}-{k}");
            stems.insert(stem.clone());
        }
        out_list.push(files.write(k, path, yuv, &stem)?);
    }
    Ok(out_list)
}

/// What [`explain_images`] writes each image's files with.
struct ImageFiles<'a> {
    ex: &'a Explanation,
    model_dir: &'a Path,
    size: (u32, u32),
    cfg: &'a SaliencyConfig,
    detector: &'a LaneDetector,
    out: &'a Path,
}

impl ImageFiles<'_> {
    /// Writes `STEM.npy`, `STEM.png` and `STEM.json` of the `k`-th image (`path`, its
    /// prepared frame `yuv`).
    fn write(&self, k: usize, path: &Path, yuv: &[u8], stem: &str) -> Result<ExplainedImage> {
        let (ex, cfg, detector, out) = (self.ex, self.cfg, self.detector, self.out);
        let (w, h) = self.size;
        let map = ex.map(k)?;
        let rgb = steerlab_data::preprocess::yuv_planar_to_image(yuv, w, h);
        let (_, lanes) = detector.detect_image(&yuv[..(w * h) as usize], w, h)?;
        let shares = steerlab_lanes::FrameRegions::new(w, h, &lanes, &detector.config().roi)
            .map(|r| r.shares(&map));
        let (s, s_roi) = match &shares {
            Ok((s, r)) => (s.as_ref().ok().copied(), r.as_ref().ok().copied()),
            Err(_) => (None, None),
        };
        if let Some(att) = &ex.attributions {
            write_attributions_npy(&out.join(format!("{stem}.npy")), &att.get(k as i64))?;
        } else {
            write_map_npy(&out.join(format!("{stem}.npy")), &ex.maps.get(k as i64))?;
        }
        heatmap_png(
            &format!("{} · {}", path.display(), cfg.method),
            &map,
            &rgb,
            &out.join(format!("{stem}.png")),
        )?;
        let c = ex.completeness.as_ref();
        let json = serde_json::json!({
            "image": path.display().to_string(),
            "model": self.model_dir.display().to_string(),
            "method": cfg.method,
            "saliency": cfg,
            "npy": format!("{stem}.npy"),
            "npy_layout": if ex.attributions.is_some() { "attributions [3, 66, 200], model-input layout (Y, U, V planes scaled to [-1, 1])" } else { "map [66, 200]" },
            "f_x_deg": ex.f_x[k],
            "f_baseline_deg": c.map(|c| c.f_baseline[k]),
            "delta_deg": c.map(|c| c.delta[k]),
            "delta_rel": c.and_then(|c| c.delta_rel[k]),
            "lanes": lanes,
            "shares": s,
            "shares_roi": s_roi,
            "no_shares": shares.as_ref().err().map(|e| e.to_string()),
        });
        steerlab_data::atomic::write_atomic(
            &out.join(format!("{stem}.json")),
            (serde_json::to_string_pretty(&json)? + "\n").as_bytes(),
        )?;
        Ok(ExplainedImage {
            image: path.to_path_buf(),
            f_x_deg: ex.f_x[k],
            f_baseline_deg: c.map(|c| c.f_baseline[k]),
            delta_deg: c.map(|c| c.delta[k]),
            shares: s,
            shares_roi: s_roi,
        })
    }
}
