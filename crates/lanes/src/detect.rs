//! Ego-lane line detection in one frame: Canny edges inside the ROI → Hough candidates split
//! by slope sign → the candidate nearest the image centre at the bottom row on each side → a
//! joint least-squares fit of both lines ([`crate::line`]'s hyperbola-pair model) to the edge
//! pixels near the candidates, refined twice.
//!
//! Single frames fall back only to the configured default lines ([`LaneDetectorConfig::
//! default_left`] / [`LaneDetectorConfig::default_right`]); sequences of frames fall back to
//! the previous frame and the dataset median ([`crate::sequence`]). Every fallback is reported
//! in the result's [`LineSource`] and counted, never silent.
//!
//! ## Reference
//! R. O. Duda, P. E. Hart, "Use of the Hough transformation to detect lines and curves in
//! pictures", CACM 15(1), 1972.

use crate::hough::detect_lines;
use image::GrayImage;
use serde::{Deserialize, Serialize};

use crate::adaptive::{AdaptiveStats, DetectionMode, adaptive_edges};
use crate::canny::{CannyOptions, canny_luma};
use crate::confidence::{FrameConfidence, frame_confidence};
use crate::error::{LanesError, Result};
use crate::line::{LaneLine, MIN_V};
use crate::roi::{Mask, Roi};

/// Horizon row of the paper's camera on the prepared grid: row ≈ 380 of the 1920×1200 frame,
/// 400 rows cropped, 800 rows scaled to 66 → (380 − 400) · 66 / 800 = −1.65 px.
pub const PAPER_HORIZON_Y: f32 = -1.65;

/// Settings of [`LaneDetector`]; every field has a default (`#[serde(default)]`), so a TOML
/// table may give only some.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LaneDetectorConfig {
    /// How edges are found (default [`DetectionMode::Fixed`], the paper's Canny; see
    /// [`crate::adaptive`] for [`DetectionMode::Adaptive`]).
    pub mode: DetectionMode,
    /// Canny thresholds (fixed mode; the adaptive mode derives its own per frame).
    pub canny: CannyOptions,
    /// Road region of interest: the lane search uses only edges inside it.
    pub roi: Roi,
    /// Horizon row, px on the analysed grid; `None` estimates it per frame (grid search
    /// −20…+10 px for the best joint fit). Default [`PAPER_HORIZON_Y`].
    pub horizon_y: Option<f32>,
    /// Edge pixels a Hough line needs to be a candidate (default 8).
    pub hough_votes: u32,
    /// Non-maximum-suppression radius of the Hough accumulator, px and degrees (default 2).
    pub hough_suppression: u32,
    /// Smallest |dx/dy| of a candidate (default 0.25; steeper lines are vehicle sides, poles).
    pub min_abs_slope: f32,
    /// Largest |dx/dy| of a candidate (default 8; flatter lines are shadows, the horizon).
    pub max_abs_slope: f32,
    /// A candidate's column at the horizon row (its vanishing point) must lie in this range,
    /// fractions of the width (default 0.2–0.8): lines of the road meet near the centre, stray
    /// edges (vehicles, shadows, the far side of a neighbouring line) do not.
    pub vanishing_x_range: [f32; 2],
    /// Half-width of the band around a candidate whose edge pixels are fitted, px (default 3;
    /// the refinements use 2).
    pub band_px: f32,
    /// Inlier edge pixels (within 1.5 px of the fit) a side needs to count as detected
    /// (default 6).
    pub min_points: usize,
    /// Single-image fallback for a missing left line (default none).
    pub default_left: Option<LaneLine>,
    /// Single-image fallback for a missing right line (default none).
    pub default_right: Option<LaneLine>,
    /// Sequences: a missing line takes the last detected line of the same sequence if it is at
    /// most this many frames old, else the dataset median (default 10).
    pub carry_max_frames: usize,
    /// Sequences: track the lines from frame to frame (a lane-width constraint and a Kalman
    /// prior from the neighbouring frames' detections, see [`crate::track`]); a side still
    /// needs `min_points` edge pixels of its own frame to count as detected (default true).
    pub tracking: bool,
}

impl Default for LaneDetectorConfig {
    fn default() -> Self {
        Self {
            mode: DetectionMode::Fixed,
            canny: CannyOptions::default(),
            roi: Roi::default(),
            horizon_y: Some(PAPER_HORIZON_Y),
            hough_votes: 8,
            hough_suppression: 2,
            min_abs_slope: 0.25,
            max_abs_slope: 8.0,
            vanishing_x_range: [0.2, 0.8],
            band_px: 3.0,
            min_points: 6,
            default_left: None,
            default_right: None,
            carry_max_frames: 10,
            tracking: true,
        }
    }
}

impl LaneDetectorConfig {
    /// Checks every field; the error names the field and value.
    pub fn validate(&self) -> Result<()> {
        self.canny.validate()?;
        let bad = |field: &'static str, value: String, reason: &'static str| {
            Err(LanesError::InvalidConfig {
                field,
                value,
                reason,
            })
        };
        if let Some(h) = self.horizon_y {
            if !h.is_finite() {
                return bad("horizon_y", h.to_string(), "must be finite");
            }
        }
        if self.hough_votes == 0 {
            return bad("hough_votes", "0".into(), "must be at least 1");
        }
        if !(self.min_abs_slope.is_finite()
            && self.max_abs_slope.is_finite()
            && self.min_abs_slope >= 0.0
            && self.min_abs_slope < self.max_abs_slope)
        {
            return bad(
                "min_abs_slope",
                format!("{} (max {})", self.min_abs_slope, self.max_abs_slope),
                "need 0 <= min_abs_slope < max_abs_slope",
            );
        }
        let [v0, v1] = self.vanishing_x_range;
        if !(v0.is_finite() && v1.is_finite() && v0 < v1) {
            return bad(
                "vanishing_x_range",
                format!("[{v0}, {v1}]"),
                "need two finite fractions, the first smaller",
            );
        }
        if !(self.band_px.is_finite() && self.band_px >= 1.0 && self.band_px <= 20.0) {
            return bad("band_px", self.band_px.to_string(), "must be in [1, 20]");
        }
        if self.min_points < 2 {
            return bad(
                "min_points",
                self.min_points.to_string(),
                "must be at least 2",
            );
        }
        Ok(())
    }
}

/// Where a frame's line comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LineSource {
    /// Fitted to this frame's edges.
    Detected,
    /// Carried over from an earlier frame of the same sequence (fallback).
    PreviousFrame,
    /// The median of the dataset's detected lines (fallback).
    DatasetMedian,
    /// The configured default line (single-image fallback).
    DefaultLine,
    /// Not found, and no fallback available.
    Missing,
}

impl LineSource {
    /// The name `saliency.json` and the lanes report use (`detected`, `previous-frame`, …).
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Detected => "detected",
            Self::PreviousFrame => "previous-frame",
            Self::DatasetMedian => "dataset-median",
            Self::DefaultLine => "default-line",
            Self::Missing => "missing",
        }
    }
}

/// One side's line and where it came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SideLine {
    /// The line (`None` only when `source` is [`LineSource::Missing`]).
    pub line: Option<LaneLine>,
    /// Its origin.
    pub source: LineSource,
}

impl SideLine {
    /// A detected line.
    pub fn detected(line: LaneLine) -> Self {
        Self {
            line: Some(line),
            source: LineSource::Detected,
        }
    }

    /// No line.
    pub fn missing() -> Self {
        Self {
            line: None,
            source: LineSource::Missing,
        }
    }

    /// Whether it was fitted to this frame (not a fallback).
    pub fn is_detected(&self) -> bool {
        self.source == LineSource::Detected
    }
}

/// The ego lane's lines of one frame after fallbacks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EgoLanes {
    /// Left line.
    pub left: SideLine,
    /// Right line.
    pub right: SideLine,
}

impl EgoLanes {
    /// Both lines fitted to this frame.
    pub fn both_detected(&self) -> bool {
        self.left.is_detected() && self.right.is_detected()
    }

    /// Both lines, if both exist (detected or fallback).
    pub fn lines(&self) -> Option<(LaneLine, LaneLine)> {
        Some((self.left.line?, self.right.line?))
    }

    /// The lanes of the mirrored image `width` px wide: lines mirrored, sides swapped.
    pub fn mirrored(&self, width: f32) -> Self {
        let m = |s: SideLine| SideLine {
            line: s.line.map(|l| l.mirrored(width)),
            source: s.source,
        };
        EgoLanes {
            left: m(self.right),
            right: m(self.left),
        }
    }
}

/// What one frame's detection found before any fallback, with its intermediate images.
#[derive(Debug, Clone)]
pub struct FrameDetection {
    /// Canny edges of the whole frame (0 / 255).
    pub edges: GrayImage,
    /// Edges inside the ROI (0 / 255).
    pub roi_edges: GrayImage,
    /// The ROI mask used.
    pub roi_mask: Mask,
    /// The fitted left line, if found.
    pub left: Option<LaneLine>,
    /// The fitted right line, if found.
    pub right: Option<LaneLine>,
    /// Inlier edge pixels of the left fit.
    pub left_inliers: usize,
    /// Inlier edge pixels of the right fit.
    pub right_inliers: usize,
    /// Hough candidates considered (after the slope filter).
    pub candidates: usize,
    /// The fitted lines' confidences (no tracking prior in a single frame).
    pub confidence: FrameConfidence,
    /// What the adaptive mode measured (`None` in the fixed mode).
    pub adaptive: Option<AdaptiveStats>,
    /// The adaptive mode's Canny edge pixels inside the ROI that pass its orientation test,
    /// `[x, y, dx, dy]` with the edge's unit direction (empty in the fixed mode).
    pub(crate) oriented: Vec<[f32; 4]>,
}

impl FrameDetection {
    /// The lines as [`EgoLanes`] with no fallback (missing sides stay missing).
    pub fn ego_lanes(&self) -> EgoLanes {
        let s = |l: Option<LaneLine>| l.map_or_else(SideLine::missing, SideLine::detected);
        EgoLanes {
            left: s(self.left),
            right: s(self.right),
        }
    }
}

/// The lane detector; build with [`LaneDetector::new`].
#[derive(Debug, Clone)]
pub struct LaneDetector {
    cfg: LaneDetectorConfig,
}

/// A candidate line from the Hough transform, as `x = x0 + s·y` (continuous pixels).
#[derive(Debug, Clone, Copy)]
struct Candidate {
    x0: f32,
    s: f32,
    support: usize,
}

impl Candidate {
    fn x_at(&self, y: f32) -> f32 {
        self.x0 + self.s * y
    }
}

/// Pseudo-observation weights (priors) of the joint fit: the curvature term `a` ~ N(0, 30²)
/// and the vanishing point `c` ~ N(width / 2, 40²), against ≈ 1 px noise per edge pixel.
const PRIOR_A: f64 = 1.0 / (30.0 * 30.0);
const PRIOR_C: f64 = 1.0 / (40.0 * 40.0);
/// Fit rows must lie at least this far below the horizon.
pub(crate) const MIN_FIT_V: f32 = 2.0;
/// Inlier distance, px perpendicular to the line.
pub(crate) const INLIER_PX: f32 = 1.5;
/// Half the width of a painted line, horizontal px per row below the horizon: a 0.2 m line
/// seen from 1.2 m on the prepared grid of the paper's camera (0.21 px/row wide).
pub(crate) const LINE_WIDTH_PER_V: f32 = 0.11;

impl LaneDetector {
    /// A detector with validated settings.
    pub fn new(cfg: LaneDetectorConfig) -> Result<Self> {
        cfg.validate()?;
        Ok(Self { cfg })
    }

    /// The settings.
    pub fn config(&self) -> &LaneDetectorConfig {
        &self.cfg
    }

    /// Detects the ego lane's lines in the luma plane `luma` (`width`×`height` bytes, row-major),
    /// with no fallback.
    pub fn detect_luma(&self, luma: &[u8], width: u32, height: u32) -> Result<FrameDetection> {
        self.detect_planes(luma, None, width, height)
    }

    /// Detection on a luma plane with, optionally, the U and V planes (the adaptive mode's
    /// colour cue).
    fn detect_planes(
        &self,
        luma: &[u8],
        chroma: Option<(&[u8], &[u8])>,
        width: u32,
        height: u32,
    ) -> Result<FrameDetection> {
        match self.cfg.mode {
            DetectionMode::Fixed => {
                let edges = canny_luma(luma, width, height, &self.cfg.canny)?;
                Ok(self.detect_edges(edges))
            }
            DetectionMode::Adaptive => {
                let n = width as usize * height as usize;
                if luma.len() != n {
                    return Err(LanesError::BufferSize {
                        what: "luma plane",
                        width,
                        height,
                        expected: n,
                        got: luma.len(),
                    });
                }
                let roi = self.cfg.roi.mask(width, height);
                let (top, _) = self.cfg.roi.y_range_px(height);
                let hy = self.cfg.horizon_y.unwrap_or(top);
                let (edges, stats, oriented) =
                    adaptive_edges(luma, chroma, width, height, &roi, hy)?;
                let mut d = self.detect_edges(edges);
                d.adaptive = Some(stats);
                d.oriented = oriented;
                Ok(d)
            }
        }
    }

    /// Detection on a luma plane (`width × height` bytes) or a planar YUV frame (three times
    /// that), told apart by the length.
    pub fn detect_plane(&self, plane: &[u8], width: u32, height: u32) -> Result<FrameDetection> {
        let n = width as usize * height as usize;
        if plane.len() == 3 * n && n > 0 {
            self.detect_yuv(plane, width, height)
        } else {
            self.detect_luma(plane, width, height)
        }
    }

    /// Detects the lines in a prepared planar YUV frame (`3 × height × width` bytes, Y first).
    pub fn detect_yuv(&self, yuv: &[u8], width: u32, height: u32) -> Result<FrameDetection> {
        let n = width as usize * height as usize;
        if yuv.len() != 3 * n {
            return Err(LanesError::BufferSize {
                what: "planar YUV frame",
                width,
                height,
                expected: 3 * n,
                got: yuv.len(),
            });
        }
        self.detect_planes(
            &yuv[..n],
            Some((&yuv[n..2 * n], &yuv[2 * n..])),
            width,
            height,
        )
    }

    /// [`Self::detect_image`] on a planar YUV frame (the adaptive mode uses its colour).
    pub fn detect_image_yuv(
        &self,
        yuv: &[u8],
        width: u32,
        height: u32,
    ) -> Result<(FrameDetection, EgoLanes)> {
        let det = self.detect_yuv(yuv, width, height)?;
        Ok(self.with_default_lines(det))
    }

    /// A single image's lines with the single-image fallback: a side not found takes the
    /// configured default line ([`LineSource::DefaultLine`]) or stays
    /// [`LineSource::Missing`].
    pub fn detect_image(
        &self,
        luma: &[u8],
        width: u32,
        height: u32,
    ) -> Result<(FrameDetection, EgoLanes)> {
        let det = self.detect_luma(luma, width, height)?;
        Ok(self.with_default_lines(det))
    }

    /// The single-image fallback applied to a detection.
    fn with_default_lines(&self, det: FrameDetection) -> (FrameDetection, EgoLanes) {
        let mut lanes = det.ego_lanes();
        for (side, default) in [
            (&mut lanes.left, self.cfg.default_left),
            (&mut lanes.right, self.cfg.default_right),
        ] {
            if !side.is_detected() {
                if let Some(l) = default {
                    *side = SideLine {
                        line: Some(l),
                        source: LineSource::DefaultLine,
                    };
                }
            }
        }
        (det, lanes)
    }

    /// Detection on an edge image already computed (0 / non-zero).
    pub fn detect_edges(&self, edges: GrayImage) -> FrameDetection {
        let (_, h) = edges.dimensions();
        let mut out = self.detect_edges_raw(edges);
        let pts = roi_points(&out.roi_edges);
        out.confidence = frame_confidence(&pts, out.left, out.right, (None, None), h as f32 - 0.5);
        out
    }

    fn detect_edges_raw(&self, edges: GrayImage) -> FrameDetection {
        let (w, h) = edges.dimensions();
        let roi_mask = self.cfg.roi.mask(w, h);
        let (roi_edges, pts) = roi_edges_and_points(&edges, &roi_mask);
        let mut out = FrameDetection {
            edges,
            roi_edges,
            roi_mask,
            left: None,
            right: None,
            left_inliers: 0,
            right_inliers: 0,
            candidates: 0,
            confidence: FrameConfidence::default(),
            adaptive: None,
            oriented: Vec::new(),
        };
        if pts.len() < self.cfg.min_points {
            return out;
        }
        let (roi_top, _) = self.cfg.roi.y_range_px(h);
        let cands = self.distinct_candidates(&out.roi_edges, &pts, roi_top);
        out.candidates = cands.len();
        let bottom = h as f32 - 0.5;
        let (l0, r0) = innermost(&cands, bottom);
        if l0.is_none() && r0.is_none() {
            return out;
        }
        if let Some(f) = self.fit_at_horizon(&pts, l0, r0, w as f32, roi_top) {
            out.left_inliers = f.left_inliers;
            out.right_inliers = f.right_inliers;
            out.left = f.left.filter(|_| f.left_inliers >= self.cfg.min_points);
            out.right = f.right.filter(|_| f.right_inliers >= self.cfg.min_points);
            // The lines must not cross at the bottom row: keep the better supported one.
            if let (Some(l), Some(r)) = (out.left, out.right) {
                if r.x_at(bottom) - l.x_at(bottom) < 0.1 * w as f32 {
                    if f.left_inliers >= f.right_inliers {
                        out.right = None;
                    } else {
                        out.left = None;
                    }
                }
            }
        }
        out
    }

    /// The candidates whose vanishing point lies in the configured range, one per line: the
    /// best supported of those within 4 px of each other at two rows of the ROI (Hough maxima
    /// cluster around each line at neighbouring angles).
    fn distinct_candidates(
        &self,
        roi_edges: &GrayImage,
        pts: &[[f32; 2]],
        roi_top: f32,
    ) -> Vec<Candidate> {
        let (w, h) = roi_edges.dimensions();
        let vp_row = self.cfg.horizon_y.unwrap_or(roi_top);
        let [v0, v1] = self.cfg.vanishing_x_range;
        let mut cands: Vec<Candidate> = self
            .candidates(roi_edges, pts)
            .into_iter()
            .filter(|c| (v0 * w as f32..=v1 * w as f32).contains(&c.x_at(vp_row)))
            .collect();
        cands.sort_by_key(|c| std::cmp::Reverse(c.support));
        let (ya, yb) = (
            roi_top + 0.25 * (h as f32 - roi_top),
            roi_top + 0.75 * (h as f32 - roi_top),
        );
        let mut kept: Vec<Candidate> = Vec::new();
        for c in cands {
            let dup = kept.iter().any(|k| {
                (k.x_at(ya) - c.x_at(ya)).abs() <= 4.0 && (k.x_at(yb) - c.x_at(yb)).abs() <= 4.0
            });
            if !dup {
                kept.push(c);
            }
        }
        kept
    }

    /// The pair fitted from `l0`, `r0` at the configured horizon, or else the best scored
    /// over horizons from −20 px to just above the ROI.
    fn fit_at_horizon(
        &self,
        pts: &[[f32; 2]],
        l0: Option<LaneLine>,
        r0: Option<LaneLine>,
        width: f32,
        roi_top: f32,
    ) -> Option<PairFit> {
        if let Some(hy) = self.cfg.horizon_y {
            return self.fit_pair(pts, l0, r0, hy, width);
        }
        let mut best: Option<PairFit> = None;
        let mut hy = -20.0f32;
        while hy <= 10.0f32.min(roi_top - MIN_FIT_V - 1.0) {
            if let Some(f) = self.fit_pair(pts, l0, r0, hy, width) {
                if best.as_ref().is_none_or(|b| f.score() > b.score()) {
                    best = Some(f);
                }
            }
            hy += 1.0;
        }
        best
    }

    /// Hough lines of the ROI edges whose slope passes the filter, each with at least
    /// `hough_votes` edge pixels within 1 px.
    fn candidates(&self, roi_edges: &GrayImage, pts: &[[f32; 2]]) -> Vec<Candidate> {
        let mut out = Vec::new();
        for pl in detect_lines(roi_edges, self.cfg.hough_votes, self.cfg.hough_suppression) {
            // imageproc: x·cos θ + y·sin θ = r on integer pixel indices.
            let th = (pl.angle_in_degrees as f32).to_radians();
            let (s, c) = th.sin_cos();
            if c.abs() < 1e-3 {
                continue;
            }
            let slope = -s / c;
            if !(self.cfg.min_abs_slope..=self.cfg.max_abs_slope).contains(&slope.abs()) {
                continue;
            }
            // To continuous coordinates (pixel centres at +0.5).
            let x0 = pl.r / c + 0.5 - slope * 0.5;
            let mut cand = Candidate {
                x0,
                s: slope,
                support: 0,
            };
            let support = pts
                .iter()
                .filter(|p| (p[0] - cand.x_at(p[1])).abs() <= 1.0 + 0.5 * slope.abs())
                .count();
            if support >= self.cfg.hough_votes as usize {
                cand.support = support;
                out.push(cand);
            }
        }
        out
    }

    /// Joint fit around initial lines `l0`, `r0` with the horizon at `hy`.
    fn fit_pair(
        &self,
        pts: &[[f32; 2]],
        l0: Option<LaneLine>,
        r0: Option<LaneLine>,
        hy: f32,
        width: f32,
    ) -> Option<PairFit> {
        let (mut l, mut r) = (l0, r0);
        let bands = [
            self.cfg.band_px,
            self.cfg.band_px,
            2.0f32.min(self.cfg.band_px),
            2.0f32.min(self.cfg.band_px),
        ];
        let mut last = None;
        for band in bands {
            let (lp, rp) = assign(pts, l, r, band, hy);
            let use_l = lp.len() >= self.cfg.min_points;
            let use_r = rp.len() >= self.cfg.min_points;
            if !use_l && !use_r {
                return None;
            }
            let (nl, nr) = fit_joint(
                if use_l { &lp } else { &[] },
                if use_r { &rp } else { &[] },
                hy,
                width,
            )?;
            l = nl;
            r = nr;
            last = Some((l, r));
        }
        let (l, r) = last?;
        let (li, ri, sse) = inliers(pts, l, r, hy);
        Some(PairFit {
            left: l,
            right: r,
            left_inliers: li,
            right_inliers: ri,
            sse,
        })
    }
}

/// Result of one joint fit.
struct PairFit {
    left: Option<LaneLine>,
    right: Option<LaneLine>,
    left_inliers: usize,
    right_inliers: usize,
    sse: f64,
}

impl PairFit {
    /// Higher is better: inliers, minus a small residual penalty.
    fn score(&self) -> f64 {
        (self.left_inliers + self.right_inliers) as f64 - 0.1 * self.sse
    }
}

/// Horizontal half-width of the search band of `line` at row `y`: `band` px measured
/// perpendicular to the line, plus [`LINE_WIDTH_PER_V`] · v for the painted line's own width
/// (both of its edges must fall in the band, so the fit lands on its centre).
pub(crate) fn band_at(line: &LaneLine, y: f32, band: f32) -> f32 {
    let s = line.slope_at(y);
    band * (1.0 + s * s).sqrt() + LINE_WIDTH_PER_V * (y - line.horizon_y).max(0.0)
}

/// Pixel centres of the non-zero pixels of `edges`, row by row.
pub(crate) fn roi_points(edges: &GrayImage) -> Vec<[f32; 2]> {
    edges
        .enumerate_pixels()
        .filter(|(_, _, p)| p[0] != 0)
        .map(|(x, y, _)| [x as f32 + 0.5, y as f32 + 0.5])
        .collect()
}

/// Edge points within the band of `l` or `r` (the nearer one), at least [`MIN_FIT_V`] below
/// the horizon.
pub(crate) fn assign(
    pts: &[[f32; 2]],
    l: Option<LaneLine>,
    r: Option<LaneLine>,
    band: f32,
    hy: f32,
) -> (Vec<[f32; 2]>, Vec<[f32; 2]>) {
    let (mut lp, mut rp) = (Vec::new(), Vec::new());
    for &p in pts {
        if p[1] - hy < MIN_FIT_V {
            continue;
        }
        let near = |line: Option<LaneLine>| {
            line.map_or(f32::INFINITY, |line| {
                (p[0] - line.x_at(p[1])).abs() / band_at(&line, p[1], band)
            })
        };
        let (dl, dr) = (near(l), near(r));
        if dl <= 1.0 && dl <= dr {
            lp.push(p);
        } else if dr <= 1.0 {
            rp.push(p);
        }
    }
    (lp, rp)
}

/// Inlier counts and the sum of squared residuals of the inliers.
pub(crate) fn inliers(
    pts: &[[f32; 2]],
    l: Option<LaneLine>,
    r: Option<LaneLine>,
    hy: f32,
) -> (usize, usize, f64) {
    let (lp, rp) = assign(pts, l, r, INLIER_PX, hy);
    let sse = |v: &[[f32; 2]], line: Option<LaneLine>| -> f64 {
        line.map_or(0.0, |line| {
            v.iter()
                .map(|p| ((p[0] - line.x_at(p[1])) as f64).powi(2))
                .sum()
        })
    };
    (lp.len(), rp.len(), sse(&lp, l) + sse(&rp, r))
}

/// Least squares of `x = c + k_side·v + a / v` over both sides' points (shared `c`, `a`), with
/// weak priors on `a` and `c` ([`PRIOR_A`], [`PRIOR_C`]). An empty side gets no line.
fn fit_joint(
    lp: &[[f32; 2]],
    rp: &[[f32; 2]],
    hy: f32,
    width: f32,
) -> Option<(Option<LaneLine>, Option<LaneLine>)> {
    // Unknowns: c, a, kL, kR (columns of absent sides are dropped).
    let (has_l, has_r) = (!lp.is_empty(), !rp.is_empty());
    let cols: Vec<usize> = [0, 1]
        .into_iter()
        .chain(has_l.then_some(2))
        .chain(has_r.then_some(3))
        .collect();
    let n = cols.len();
    let mut ata = vec![vec![0.0f64; n + 1]; n];
    let mut add = |row: [f64; 4], x: f64, wgt: f64| {
        for (i, &ci) in cols.iter().enumerate() {
            for (j, &cj) in cols.iter().enumerate() {
                ata[i][j] += wgt * row[ci] * row[cj];
            }
            ata[i][n] += wgt * row[ci] * x;
        }
    };
    for (side, pts) in [(2usize, lp), (3, rp)] {
        for p in pts {
            let v = ((p[1] - hy).max(MIN_V)) as f64;
            let mut row = [1.0, 1.0 / v, 0.0, 0.0];
            row[side] = v;
            add(row, p[0] as f64, 1.0);
        }
    }
    add([0.0, 1.0, 0.0, 0.0], 0.0, PRIOR_A);
    add([1.0, 0.0, 0.0, 0.0], width as f64 / 2.0, PRIOR_C);
    let s = crate::solve::solve(&mut ata)?;
    let (c, a) = (s[0] as f32, s[1] as f32);
    let mut idx = 2;
    let mut take = |present: bool| {
        present.then(|| {
            let k = s[idx] as f32;
            idx += 1;
            LaneLine {
                horizon_y: hy,
                c,
                k,
                a,
            }
        })
    };
    let l = take(has_l);
    let r = take(has_r);
    Some((l, r))
}
/// The innermost candidate per side as a starting line: largest x at the bottom row on the
/// left (negative slope), smallest on the right.
fn innermost(cands: &[Candidate], bottom: f32) -> (Option<LaneLine>, Option<LaneLine>) {
    let left = cands
        .iter()
        .filter(|c| c.s < 0.0)
        .max_by(|a, b| a.x_at(bottom).total_cmp(&b.x_at(bottom)))
        .copied();
    let right = cands
        .iter()
        .filter(|c| c.s > 0.0)
        .min_by(|a, b| a.x_at(bottom).total_cmp(&b.x_at(bottom)))
        .copied();
    let init = |c: Option<Candidate>| {
        c.map(|c| LaneLine {
            horizon_y: 0.0,
            c: c.x0,
            k: c.s,
            a: 0.0,
        })
    };
    (init(left), init(right))
}

/// The edge pixels of `edges` inside the ROI `roi_mask`: as an image (255) and as pixel
/// centres, in row order.
fn roi_edges_and_points(edges: &GrayImage, roi_mask: &Mask) -> (GrayImage, Vec<[f32; 2]>) {
    let (w, h) = edges.dimensions();
    let mut roi_edges = GrayImage::new(w, h);
    let mut pts: Vec<[f32; 2]> = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if edges.get_pixel(x, y)[0] != 0 && roi_mask.get(x, y) {
                roi_edges.put_pixel(x, y, image::Luma([255]));
                pts.push([x as f32 + 0.5, y as f32 + 0.5]);
            }
        }
    }
    (roi_edges, pts)
}
