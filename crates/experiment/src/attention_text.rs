//! `steerlab saliency`'s work on a dataset: a seeded sample of a split explained, written and
//! summed up ([`sample_split`], [`explain_sample`], [`summary`]), and the line of one
//! explained image ([`ExplainedImage`]'s `Display`).

use std::fmt::Write as _;
use std::path::Path;

use steerlab_data::{Split, SteerDataset};
use steerlab_lanes::regions::RegionShares;
use steerlab_lanes::{LaneDetector, TrustPolicy};
use steerlab_nn::SteeringModel;
use steerlab_nn::saliency::{SaliencyConfig, sample_indices};

use crate::attention::{
    AttentionReport, ExplainedImage, SplitLanes, analyse, heatmap_png, write_files,
};
use crate::error::{Result, bail};

/// The last component of a run folder, for titles (the whole path when it has none).
pub fn run_name(run: &Path) -> String {
    run.file_name().map_or_else(
        || run.display().to_string(),
        |n| n.to_string_lossy().into_owned(),
    )
}

/// A seeded sample of `samples` frames of `split` of `ds` (read from `data`), and the note to
/// show when the split has fewer; an error when it has none.
pub fn sample_split(
    ds: &SteerDataset,
    data: &Path,
    split: Split,
    samples: usize,
    seed: u64,
) -> Result<(Vec<usize>, Option<String>)> {
    let indices = ds.indices(split);
    if indices.is_empty() {
        bail!(
            "{}: the {} split has no frames",
            data.display(),
            split.name()
        );
    }
    let (frames, clamped) = sample_indices(&indices, samples, seed);
    let note = clamped.then(|| {
        format!(
            "note: the {} split has {} frames, fewer than --samples {samples}; using all of them",
            split.name(),
            indices.len(),
        )
    });
    Ok((frames, note))
}

/// What [`Explainer::explain_sample`] explains: the model of run folder `run`, the saliency method and
/// the lane detector with its trust policy.
pub struct Explainer<'a> {
    /// The model.
    pub model: &'a SteeringModel,
    /// Its run folder.
    pub run: &'a Path,
    /// The saliency method.
    pub cfg: &'a SaliencyConfig,
    /// The lane detector.
    pub detector: &'a LaneDetector,
    /// Which frames' region shares count.
    pub policy: &'a TrustPolicy,
}

impl Explainer<'_> {
    /// Explains `frames` of `split` of `ds` (a sample of `samples` asked for) and writes the
    /// analysis files and `mean_map.png` into `out`.
    pub fn explain_sample(
        &self,
        ds: &SteerDataset,
        split: Split,
        frames: &[usize],
        samples: usize,
        out: &Path,
    ) -> Result<AttentionReport> {
        let lanes = SplitLanes::detect(self.detector, ds, split)?;
        let att = analyse(
            self.model,
            self.run,
            ds,
            split,
            frames,
            samples,
            self.cfg,
            self.detector,
            &lanes,
            self.policy,
        )?;
        write_files(&att, out)?;
        let title = format!(
            "{} · {} · mean of {} images",
            run_name(self.run),
            self.cfg.method,
            frames.len()
        );
        heatmap_png(
            &title,
            &att.mean_map,
            &att.mean_frame,
            &out.join("mean_map.png"),
        )?;
        Ok(att.report)
    }
}

/// The summary of an analysis that took `secs` seconds: images and speed, completeness (IG),
/// lane-line detection and fallbacks, and the shares with and without the ROI (lines, each
/// ending in a newline).
pub fn summary(r: &AttentionReport, secs: f64) -> String {
    let mut s = format!(
        "{} images of {} ({} split), {} in {secs:.1} s ({:.2} maps/s)\n",
        r.samples,
        r.data,
        r.split,
        r.saliency.method,
        r.samples as f64 / secs.max(1e-9)
    );
    if let (Some(d), Some(rel)) = (r.summary.mean_abs_delta_deg, r.summary.mean_delta_rel) {
        let _ = writeln!(
            s,
            "completeness: mean |δ| {d:.2e} deg, mean |δ|/|f(x)−f(x′)| {:.3} % (max {:.3} %)",
            rel * 100.0,
            r.summary.max_delta_rel.unwrap_or(f64::NAN) * 100.0
        );
    }
    let l = &r.lanes;
    let _ = writeln!(
        s,
        "lane lines: both detected in {}/{} images; fallbacks left {} (previous {}, median {}, missing {}), right {} (previous {}, median {}, missing {})",
        l.both_detected,
        l.frames,
        l.left.not_detected(),
        l.left.previous_frame,
        l.left.dataset_median,
        l.left.missing,
        l.right.not_detected(),
        l.right.previous_frame,
        l.right.dataset_median,
        l.right.missing
    );
    for (name, sh) in [("whole image", &r.shares), ("with ROI", &r.shares_roi)] {
        let _ = match sh {
            Some(x) => writeln!(
                s,
                "shares {name:<12} Left {:5.1} ± {:4.1} %   Center {:5.1} ± {:4.1} %   Right {:5.1} ± {:4.1} %   ({} images)",
                x.mean.left,
                x.sd.left,
                x.mean.center,
                x.sd.center,
                x.mean.right,
                x.sd.right,
                x.count
            ),
            None => writeln!(s, "shares {name:<12} — (no image has lane regions)"),
        };
    }
    s
}

impl std::fmt::Display for ExplainedImage {
    /// `IMAGE\tf(x) … deg[\tf(x') …\tδ …]\tshares L … / C … / R … %\tROI …`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let fmt = |s: Option<RegionShares>| {
            s.map_or("—".into(), |s| {
                format!("L {:.1} / C {:.1} / R {:.1} %", s.left, s.center, s.right)
            })
        };
        write!(
            f,
            "{}\tf(x) {:.3} deg{}\tshares {}\tROI {}",
            self.image.display(),
            self.f_x_deg,
            match (self.f_baseline_deg, self.delta_deg) {
                (Some(b), Some(d)) => format!("\tf(x') {b:.3}\tδ {d:.2e}"),
                _ => String::new(),
            },
            fmt(self.shares),
            fmt(self.shares_roi)
        )
    }
}
