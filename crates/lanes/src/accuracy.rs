//! Lane detection accuracy against ground truth (the simulator's lines in `.steer` files).
//!
//! Errors are horizontal distances, px of the analysed grid (200 px wide when prepared),
//! between a detected line and the true polyline at two rows: the **bottom row** (centre
//! `height − 0.5`) and the **mid-ROI row** (halfway between the ROI's top and bottom). On the
//! prepared grid the ego lane's lines usually leave the frame through its side borders above
//! the bottom row, so there both the fitted line and the truth (its end segment, see
//! [`crate::line::polyline_x_at`]) are extended beyond the border: the bottom row is the
//! hardest place to be right, and the one that decides the Left / Center / Right split
//! nearest the car.

use serde::{Deserialize, Serialize};
use steerlab_data::FrameLanes;

use crate::confidence::{FrameConfidence, TrustCounts, TrustPolicy};
use crate::detect::EgoLanes;
use crate::line::polyline_x_at;
use crate::roi::Roi;
use crate::sequence::FallbackCounts;

/// Tolerance of the accuracy target, px at the bottom row.
pub const DEFAULT_TOLERANCE_PX: f32 = 4.0;

/// Mean, 95th percentile and maximum of absolute errors, px.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ErrorStats {
    /// Errors counted (detected sides with truth).
    pub count: usize,
    /// Mean, px (0 when `count` is 0).
    pub mean_px: f64,
    /// 95th percentile (nearest rank), px.
    pub p95_px: f64,
    /// Largest, px.
    pub max_px: f64,
}

impl ErrorStats {
    /// Statistics of `errors` (absolute values, px).
    pub fn of(errors: &[f64]) -> Self {
        if errors.is_empty() {
            return Self::default();
        }
        let mut v = errors.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let rank = ((0.95 * n as f64).ceil() as usize).clamp(1, n);
        ErrorStats {
            count: n,
            mean_px: v.iter().sum::<f64>() / n as f64,
            p95_px: v[rank - 1],
            max_px: v[n - 1],
        }
    }
}

/// Accuracy of detected lines over a set of frames.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LaneAccuracy {
    /// Frames compared (those with both true lines).
    pub frames: usize,
    /// Frames with both lines detected (not a fallback).
    pub both_detected: usize,
    /// `both_detected / frames`.
    pub detection_rate: f64,
    /// The tolerance, px.
    pub tolerance_px: f32,
    /// Frames with both lines detected and both within the tolerance at the bottom row.
    pub within_tolerance: usize,
    /// `within_tolerance / frames` (the target: ≥ 0.95 at 4 px on simulator test data).
    pub within_tolerance_rate: f64,
    /// Bottom row, px from the top (continuous).
    pub bottom_y: f32,
    /// Mid-ROI row, px from the top.
    pub mid_roi_y: f32,
    /// Errors of detected sides at the bottom row.
    pub bottom: ErrorStats,
    /// Errors of detected sides at the mid-ROI row.
    pub mid_roi: ErrorStats,
}

/// Compares `detected[i]` with `truth[i]` on a `width`×`height` grid (frames without both
/// true lines are skipped; fallback lines count as not detected and add no error).
pub fn lane_accuracy(
    detected: &[EgoLanes],
    truth: &[Option<FrameLanes>],
    height: u32,
    roi: &Roi,
    tolerance_px: f32,
) -> LaneAccuracy {
    let bottom_y = height as f32 - 0.5;
    let (top, bot) = roi.y_range_px(height);
    let mid_roi_y = 0.5 * (top + bot);
    let (mut frames, mut both, mut within) = (0, 0, 0);
    let (mut eb, mut em) = (Vec::new(), Vec::new());
    for (d, t) in detected.iter().zip(truth) {
        let Some(t) = t else { continue };
        if t.left.len() < 2 || t.right.len() < 2 {
            continue;
        }
        frames += 1;
        let mut ok = d.both_detected();
        both += usize::from(ok);
        for (side, pts) in [(d.left, &t.left), (d.right, &t.right)] {
            let line = side.line.filter(|_| side.is_detected());
            let err = |y: f32| -> Option<f64> {
                Some((line?.x_at(y) - polyline_x_at(pts, y)?).abs() as f64)
            };
            match err(bottom_y) {
                Some(e) => {
                    eb.push(e);
                    ok &= e <= tolerance_px as f64;
                }
                None => ok = false,
            }
            if let Some(e) = err(mid_roi_y) {
                em.push(e);
            }
        }
        within += usize::from(ok);
    }
    let rate = |k: usize| {
        if frames > 0 {
            k as f64 / frames as f64
        } else {
            0.0
        }
    };
    LaneAccuracy {
        frames,
        both_detected: both,
        detection_rate: rate(both),
        tolerance_px,
        within_tolerance: within,
        within_tolerance_rate: rate(within),
        bottom_y,
        mid_roi_y,
        bottom: ErrorStats::of(&eb),
        mid_roi: ErrorStats::of(&em),
    }
}

/// The lane-robustness row of one group of frames (a condition): accuracy against the truth,
/// the line sources and the trust counts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConditionAccuracy {
    /// The group's name (e.g. the simulator condition's label).
    pub condition: String,
    /// Accuracy over the group's frames ([`DEFAULT_TOLERANCE_PX`] at the bottom row).
    pub accuracy: LaneAccuracy,
    /// Line sources (fallbacks) counted.
    pub counts: FallbackCounts,
    /// Trusted and used frames under the policy.
    pub trust: TrustCounts,
    /// Of the trusted frames with truth, the share with both lines within the tolerance at
    /// the bottom row (how right the trusted lines are; 0 when none is trusted).
    pub trusted_within_rate: f64,
}

/// [`lane_accuracy`] per group: frame `i` (lines `detected[i]`, confidences `conf[i]`, truth
/// `truth[i]`) belongs to `groups[i]`; groups in order of first appearance.
pub fn lane_accuracy_by_group(
    detected: &[EgoLanes],
    conf: &[FrameConfidence],
    truth: &[Option<FrameLanes>],
    groups: &[String],
    height: u32,
    roi: &Roi,
    policy: &TrustPolicy,
) -> Vec<ConditionAccuracy> {
    let mut names: Vec<&String> = Vec::new();
    for g in groups {
        if !names.contains(&g) {
            names.push(g);
        }
    }
    names
        .into_iter()
        .map(|name| {
            let idx: Vec<usize> = (0..detected.len().min(groups.len()))
                .filter(|&i| &groups[i] == name)
                .collect();
            let d: Vec<EgoLanes> = idx.iter().map(|&i| detected[i]).collect();
            let c: Vec<FrameConfidence> = idx
                .iter()
                .map(|&i| conf.get(i).copied().unwrap_or_default())
                .collect();
            let t: Vec<Option<FrameLanes>> = idx
                .iter()
                .map(|&i| truth.get(i).cloned().flatten())
                .collect();
            let trusted: Vec<usize> = (0..d.len())
                .filter(|&k| policy.is_trusted(&d[k], &c[k]))
                .collect();
            let td: Vec<EgoLanes> = trusted.iter().map(|&k| d[k]).collect();
            let tt: Vec<Option<FrameLanes>> = trusted.iter().map(|&k| t[k].clone()).collect();
            let ta = lane_accuracy(&td, &tt, height, roi, DEFAULT_TOLERANCE_PX);
            ConditionAccuracy {
                condition: name.clone(),
                accuracy: lane_accuracy(&d, &t, height, roi, DEFAULT_TOLERANCE_PX),
                counts: FallbackCounts::of(&d),
                trust: policy.counts(&d, &c),
                trusted_within_rate: ta.within_tolerance_rate,
            }
        })
        .collect()
}

/// The per-condition table as Markdown: frames, both detected, within 4 px at the bottom row,
/// bottom-row error mean / p95, fallbacks (previous frame, median, missing; both sides), trusted
/// frames and the within-4-px share of the trusted ones.
pub fn condition_table(rows: &[ConditionAccuracy]) -> String {
    let mut s = String::from(
        "| condition | frames | both detected | within 4 px | bottom mean px | bottom p95 px | previous frame | median | missing | trusted | trusted within 4 px |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let a = &r.accuracy;
        let c = &r.counts;
        let pct = |k: usize, n: usize| 100.0 * k as f64 / n.max(1) as f64;
        s.push_str(&format!(
            "| {} | {} | {:.1} % | {:.1} % | {:.2} | {:.2} | {} | {} | {} | {:.1} % | {:.1} % |\n",
            r.condition,
            a.frames,
            100.0 * a.detection_rate,
            100.0 * a.within_tolerance_rate,
            a.bottom.mean_px,
            a.bottom.p95_px,
            c.left.previous_frame + c.right.previous_frame,
            c.left.dataset_median + c.right.dataset_median,
            c.left.missing + c.right.missing,
            pct(r.trust.trusted, r.trust.frames),
            100.0 * r.trusted_within_rate,
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::SideLine;
    use crate::line::LaneLine;

    #[test]
    fn errors_and_rates_are_counted() {
        let t = FrameLanes {
            left: vec![[10.0, 65.5], [90.0, 5.0]],
            right: vec![[190.0, 65.5], [110.0, 5.0]],
            roi: vec![],
        };
        let exact = EgoLanes {
            left: SideLine::detected(LaneLine::straight([10.0, 65.5], [90.0, 5.0])),
            right: SideLine::detected(LaneLine::straight([190.0, 65.5], [110.0, 5.0])),
        };
        let off = EgoLanes {
            left: SideLine::detected(LaneLine::straight([16.0, 65.5], [90.0, 5.0])),
            ..exact
        };
        let fallback = EgoLanes {
            right: SideLine {
                source: crate::LineSource::PreviousFrame,
                ..exact.right
            },
            ..exact
        };
        let a = lane_accuracy(
            &[exact, off, fallback, exact],
            &[Some(t.clone()), Some(t.clone()), Some(t), None],
            66,
            &Roi::default(),
            4.0,
        );
        assert_eq!((a.frames, a.both_detected, a.within_tolerance), (3, 2, 1));
        assert_eq!(a.bottom.count, 5);
        assert!((a.bottom.max_px - 6.0).abs() < 1e-4 && (a.bottom.mean_px - 1.2).abs() < 1e-4);
        assert!((a.within_tolerance_rate - 1.0 / 3.0).abs() < 1e-12);
        assert!(ErrorStats::of(&[]).count == 0);
        assert_eq!(
            ErrorStats::of(&(1..=100).map(f64::from).collect::<Vec<_>>()).p95_px,
            95.0
        );
    }
}
