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

use crate::detect::EgoLanes;
use crate::line::polyline_x_at;
use crate::roi::Roi;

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
