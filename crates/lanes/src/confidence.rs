//! How much to trust a fitted line, and which frames' region shares to use.
//!
//! Each detected line gets a [`LineConfidence`] from three measurements of its own frame:
//!
//! * **support**: its inlier edge pixels (within 1.5 px of the line beyond the painted line's
//!   half-width, the same test as detection's `min_points`);
//! * **residual**: the RMS perpendicular distance of those pixels beyond the half-width, px;
//! * **prior agreement**: in a tracked sequence, the horizontal distance at the bottom row
//!   between the line and the tracker's prediction from the earlier frames, px (`None` for
//!   single images, the first frame of a track and untracked runs).
//!
//! The score is `(1 − e^(−support / 8)) · e^(−(residual / 1 px)²) · e^(−(prior / 6 px)²)` in
//! 0–1 (a missing prior contributes 1). A frame is **trusted** when both lines were detected
//! in it (no fallback) and both scores reach [`TrustPolicy::min_confidence`] (default
//! [`DEFAULT_MIN_CONFIDENCE`]). [`TrustPolicy::use_fallbacks`] (default false) instead uses
//! every frame that has two lines, fallbacks included — the behaviour before trust existed.
//! A share over fewer than [`TrustPolicy::min_frames`] used frames (default
//! [`DEFAULT_MIN_FRAMES`]) is too thin to draw a finding from ([`TrustCounts::is_enough`]).

use serde::{Deserialize, Serialize};

use crate::detect::{EgoLanes, INLIER_PX, LINE_WIDTH_PER_V, MIN_FIT_V, assign};
use crate::line::LaneLine;

/// Support scale of the score: 8 inlier pixels give 1 − 1/e.
pub const SUPPORT_SCALE: f32 = 8.0;
/// Residual scale of the score, px.
pub const RESIDUAL_SCALE_PX: f32 = 1.0;
/// Prior-disagreement scale of the score, px at the bottom row.
pub const PRIOR_SCALE_PX: f32 = 6.0;
/// Default [`TrustPolicy::min_confidence`].
pub const DEFAULT_MIN_CONFIDENCE: f32 = 0.35;
/// Default [`TrustPolicy::min_frames`]: the fewest used frames a region-share finding is drawn
/// from (a mean share over 30 frames has a standard error of about a fifth of the frames'
/// standard deviation).
pub const DEFAULT_MIN_FRAMES: usize = 30;

/// The confidence of one fitted line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LineConfidence {
    /// Inlier edge pixels of the frame.
    pub support: usize,
    /// RMS distance of the inliers beyond the painted line's half-width, px.
    pub residual_px: f32,
    /// Bottom-row distance from the tracker's prediction, px (`None`: no prediction).
    pub prior_px: Option<f32>,
    /// The combined score, 0–1 (module docs).
    pub score: f32,
}

impl LineConfidence {
    /// The score of the three measurements.
    pub fn new(support: usize, residual_px: f32, prior_px: Option<f32>) -> Self {
        let s = 1.0 - (-(support as f32) / SUPPORT_SCALE).exp();
        let r = (-(residual_px / RESIDUAL_SCALE_PX).powi(2)).exp();
        let p = prior_px.map_or(1.0, |d| (-(d / PRIOR_SCALE_PX).powi(2)).exp());
        let score = s * r * p;
        Self {
            support,
            residual_px,
            prior_px,
            score: if score.is_finite() { score } else { 0.0 },
        }
    }
}

/// The confidences of a frame's two lines (`None` where no line was fitted to the frame).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FrameConfidence {
    /// Left line.
    pub left: Option<LineConfidence>,
    /// Right line.
    pub right: Option<LineConfidence>,
}

/// Which frames' lines are used for region shares.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrustPolicy {
    /// Smallest score of each line of a trusted frame (default 0.35).
    pub min_confidence: f32,
    /// Use every frame with two lines, fallbacks (previous frame, dataset median) included,
    /// instead of the trusted ones only (default false).
    pub use_fallbacks: bool,
    /// The fewest used frames a finding is drawn from (default [`DEFAULT_MIN_FRAMES`]).
    pub min_frames: usize,
}

impl Default for TrustPolicy {
    fn default() -> Self {
        Self {
            min_confidence: DEFAULT_MIN_CONFIDENCE,
            use_fallbacks: false,
            min_frames: DEFAULT_MIN_FRAMES,
        }
    }
}

impl TrustPolicy {
    /// Both lines detected in the frame and both confident enough.
    pub fn is_trusted(&self, lanes: &EgoLanes, conf: &FrameConfidence) -> bool {
        let ok = |c: Option<LineConfidence>| c.is_some_and(|c| c.score >= self.min_confidence);
        lanes.both_detected() && ok(conf.left) && ok(conf.right)
    }

    /// Whether the frame's region shares are used under this policy: trusted, or (with
    /// `use_fallbacks`) any frame with two lines.
    pub fn is_used(&self, lanes: &EgoLanes, conf: &FrameConfidence) -> bool {
        if self.use_fallbacks {
            lanes.lines().is_some()
        } else {
            self.is_trusted(lanes, conf)
        }
    }

    /// Counts over frames (`lanes[i]` with `conf[i]`; a missing confidence counts as none).
    pub fn counts(&self, lanes: &[EgoLanes], conf: &[FrameConfidence]) -> TrustCounts {
        let mut c = TrustCounts::default();
        for (i, l) in lanes.iter().enumerate() {
            let f = conf.get(i).copied().unwrap_or_default();
            c.frames += 1;
            if self.is_trusted(l, &f) {
                c.trusted += 1;
            } else if l.both_detected() {
                c.low_confidence += 1;
            } else {
                c.not_detected += 1;
            }
            c.used += usize::from(self.is_used(l, &f));
        }
        c
    }
}

/// How many frames a [`TrustPolicy`] trusts and uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TrustCounts {
    /// Frames counted.
    pub frames: usize,
    /// Both lines detected and confident.
    pub trusted: usize,
    /// Both lines detected, at least one below the confidence threshold.
    pub low_confidence: usize,
    /// At least one line not detected (a fallback or missing).
    pub not_detected: usize,
    /// Frames whose shares are used (`trusted`, or with `use_fallbacks` every frame with two
    /// lines).
    pub used: usize,
}

impl TrustCounts {
    /// Frames excluded from the shares.
    pub fn excluded(&self) -> usize {
        self.frames - self.used
    }

    /// Whether enough frames are used to draw a finding: at least `policy.min_frames`.
    pub fn is_enough(&self, policy: &TrustPolicy) -> bool {
        self.used >= policy.min_frames
    }
}

/// The confidence of `line` (and the other side's line `other`, which takes its nearer edge
/// pixels) on the edge pixels `pts`, with the tracker's prediction `prior` at row `bottom_y`.
pub(crate) fn line_confidence(
    pts: &[[f32; 2]],
    line: LaneLine,
    other: Option<LaneLine>,
    is_left: bool,
    prior: Option<LaneLine>,
    bottom_y: f32,
) -> LineConfidence {
    let hy = line.horizon_y;
    let (l, r) = if is_left {
        (Some(line), other)
    } else {
        (other, Some(line))
    };
    let (lp, rp) = assign(pts, l, r, INLIER_PX, hy);
    let own = if is_left { lp } else { rp };
    let mut sse = 0.0f32;
    for p in &own {
        let s = line.slope_at(p[1]);
        let dx = (p[0] - line.x_at(p[1])).abs() - LINE_WIDTH_PER_V * (p[1] - hy).max(MIN_FIT_V);
        let e = dx.max(0.0) / (1.0 + s * s).sqrt();
        sse += e * e;
    }
    let rms = if own.is_empty() {
        f32::INFINITY
    } else {
        (sse / own.len() as f32).sqrt()
    };
    let prior_px = prior.map(|p| (p.x_at(bottom_y) - line.x_at(bottom_y)).abs());
    LineConfidence::new(own.len(), rms, prior_px)
}

/// Both lines' confidences.
pub(crate) fn frame_confidence(
    pts: &[[f32; 2]],
    left: Option<LaneLine>,
    right: Option<LaneLine>,
    prior: (Option<LaneLine>, Option<LaneLine>),
    bottom_y: f32,
) -> FrameConfidence {
    FrameConfidence {
        left: left.map(|l| line_confidence(pts, l, right, true, prior.0, bottom_y)),
        right: right.map(|r| line_confidence(pts, r, left, false, prior.1, bottom_y)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::detect::SideLine;

    #[test]
    fn score_falls_with_support_residual_and_prior() {
        let good = LineConfidence::new(60, 0.2, Some(0.5));
        assert!(good.score > 0.9, "{good:?}");
        assert!(LineConfidence::new(6, 0.2, None).score < good.score);
        assert!(LineConfidence::new(60, 1.5, None).score < 0.2);
        assert!(LineConfidence::new(60, 0.2, Some(12.0)).score < 0.05);
        assert_eq!(LineConfidence::new(0, f32::INFINITY, None).score, 0.0);
    }

    #[test]
    fn policy_trusts_only_confident_detected_pairs() {
        let l = LaneLine::straight([10.0, 65.5], [90.0, 5.0]);
        let r = LaneLine::straight([190.0, 65.5], [110.0, 5.0]);
        let both = EgoLanes {
            left: SideLine::detected(l),
            right: SideLine::detected(r),
        };
        let fallback = EgoLanes {
            right: SideLine {
                line: Some(r),
                source: crate::LineSource::PreviousFrame,
            },
            ..both
        };
        let hi = Some(LineConfidence::new(60, 0.2, None));
        let lo = Some(LineConfidence::new(3, 0.2, None));
        let good = FrameConfidence {
            left: hi,
            right: hi,
        };
        let weak = FrameConfidence {
            left: hi,
            right: lo,
        };
        let p = TrustPolicy::default();
        assert!(p.is_trusted(&both, &good));
        assert!(!p.is_trusted(&both, &weak));
        assert!(!p.is_trusted(&fallback, &good));
        let c = p.counts(&[both, both, fallback], &[good, weak, good]);
        assert_eq!(
            (
                c.frames,
                c.trusted,
                c.low_confidence,
                c.not_detected,
                c.used
            ),
            (3, 1, 1, 1, 1)
        );
        assert_eq!(c.excluded(), 2);
        assert!(!c.is_enough(&p));
        assert!(c.is_enough(&TrustPolicy { min_frames: 1, ..p }));
        let all = TrustPolicy {
            use_fallbacks: true,
            ..p
        };
        assert_eq!(
            all.counts(&[both, both, fallback], &[good, weak, good])
                .used,
            3
        );
    }
}
