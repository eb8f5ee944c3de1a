//! Tracking the ego lane's lines through a sequence of frames (used by
//! [`LaneDetector::detect_frames`] and [`LaneDetector::detect_dataset`] when
//! [`crate::LaneDetectorConfig::tracking`] is on, the default).
//!
//! Frames of one sequence are in time order and the ego lane changes little from one frame to
//! the next, so each frame's joint fit ([`crate::detect`]) is repeated with two extra pieces of
//! information that come from the other frames' *detections*, never from ground truth:
//!
//! 1. **Lane width.** For a flat road and a fixed camera, the two lines' slopes differ by
//!    `k_R − k_L = f_y/f_x · W / h` (lane width `W`, camera height `h`), whatever the heading
//!    and curvature ([`crate::line`]): the ego lane's width at the bottom row is constant
//!    while the car stays in its lane. It is estimated per sequence as the median bottom-row
//!    width of the frames whose first-pass fit found both lines with at least 40 inliers each
//!    (at least 3 such frames, else any frame with both lines; none: no constraint), each
//!    refitted without the rows cut by the image border (below), and
//!    enters each fit as a soft constraint with σ = 0.5 px at the bottom row. In the adaptive
//!    mode the per-frame widths are split into clusters (sorted, a gap of more than 6 px ends
//!    one), each cluster of at least two gives a candidate — its median after the Hampel
//!    identifier has dropped the widths more than 3 robust standard deviations from it
//!    (`crate::sequence::hampel_median`) — and the split is tracked (items 2–6) with each of
//!    the 6 largest clusters' candidates in turn; the candidate whose tracks cost least over
//!    the sequence (each frame's weighted robust cost under the state taken, plus
//!    `RESTART_CHI2` per restart) is kept. On the wet road some of the frames' widths are fits
//!    to puddles inside the lane: on seed 31, 7 of 24 at 22–187 px against 252 px (a plain
//!    median 1–2 px narrow; wet 94.3 → 95.0 % with the Hampel median), and on the left-hand
//!    run of seed 72, 8 of 12 at 145–224 px against 256 px, where any median of them tracked
//!    the right line ≈ 34 px inside the lane in every frame (0 of 150 within 4 px; 94.0 %
//!    with the clusters). Puddles stream towards the camera while the painted lines stay, so
//!    a lane of the wrong width is tracked with restarts and clutter and costs more (on seed
//!    72: 24,485 for 256 px against 35,551 and 35,692 for 224 and 195 px).
//! 2. **Temporal prior.** A linear Kalman filter on the fit's parameters `(c, a, k_L, k_R)`:
//!    the previous frame's estimate with its covariance (the inverse of its normal matrix, an
//!    edge pixel weighing 1 / 1.5²), widened by a random-walk process noise per frame (σ = 0.3
//!    px, 1.5 px², 0.02, 0.02), is a Gaussian prior of the current fit. Two fits with that
//!    prior are tried, one started from the predicted lines and one from the frame's own
//!    first-pass lines; the one with the lower robust cost (squared distance of each edge pixel
//!    beyond the painted line's half-width to the nearer line, truncated at 2 px) plus prior χ²
//!    wins. In the adaptive mode the process noise is about a quarter of that (σ = 0.07 px,
//!    0.4 px², 0.005, 0.005; `Q_SIGMA_ADAPTIVE`), the truth's own change per frame on the
//!    simulator's roads: ≈ 0.1 px in `c`, ≤ 0.3 px² in `a` and ≈ 0.005 in `k` (a model fit of
//!    the truth lines of the condition runs). It was half the paper mode's (0.15, 0.75, 0.01,
//!    0.01) before the smoother of item 4; with it, within 4 px on the wet road went 85.7 →
//!    93.7 % (0.1, 0.5, 0.0075: 88.0 %; 0.05, 0.3, 0.0035: 93.0 %; 0.035, 0.2, 0.0025: 94.3 %,
//!    the trusted share falling as the noise shrinks; 300 frames each). Halving the paper
//!    mode's values, before the smoother: the paper-mode values let a frame whose only edges near the lines are
//!    puddle outlines shift the whole pair by 10–20 px at the bottom row for a frame or two
//!    (seed 32 frames 11–13, 35–36, 52–57 of the wet road, the width right but both slopes off
//!    by ≈ 0.2). The process noise of a random-walk model is the filter's statement of how fast
//!    the state moves (Y. Bar-Shalom, X. R. Li, T. Kirubarajan, *Estimation with Applications
//!    to Tracking and Navigation*, Wiley 2001, ch. 6). Within 4 px (300 frames each,
//!    `examples/condition_table.rs`): wet 78.0 → 81.7 %, shadows 96.7 → 97.3 %, patches 98.7 →
//!    99.0 %, faded 48.0 → 49.0 %, dusk 51.7 → 52.0 %, all 59.3 → 62.7 %, clean, grain, cracks,
//!    glare unchanged. Tried: the paper's values with a quarter in `k` (0.005) gave wet 81.0 %
//!    but clean 97.7 %, with half in `k` only 79.7 %; twice the paper's values wet 66.3 %; a
//!    third in `c` and `a`, half in `k` (0.1, 0.5, 0.01, 0.01) 83.0 % (not taken: a close call,
//!    within the run's variation). On the test's seeds (`tests/conditions.rs`) wet 64.0 → 69.0
//!    %, but the frames still wrong are wrong by more (bottom-row p95 39 → 48 px). The filter
//!    restarts from the frame's own fit without the prior when that lowers the weighted robust
//!    cost by more than 40 (a wrong track, a lane change), at the first frame of a sequence and
//!    after a gap in the frame indices ([`LaneDetector::detect_dataset`]).
//! 3. **Persistence of a restart** (adaptive mode only; the fixed mode, the paper's setting,
//!    restarts as above). A restart must also explain the next 3 frames (`RESTART_LOOKAHEAD`)
//!    better than the track it replaces: both are carried forward over those frames with the
//!    prior alone (no restart) and the restart wins only when its summed robust cost there is
//!    lower. Painted lines stay put in the image from frame to frame, while road-fixed clutter
//!    streams towards the camera, so a fit to clutter (on the wet road, puddles reflecting the
//!    sky) is not repeated in the following frames — the deferred-decision idea of
//!    multiple-hypothesis tracking (D. B. Reid, "An algorithm for tracking multiple targets",
//!    IEEE TAC 24(6), 1979) reduced to two hypotheses and a short window. Within 4 px on the
//!    simulator's wet road 67.3 % → 72.3 %, other conditions unchanged (300 frames each,
//!    `examples/condition_table.rs`).
//! 4. **Smoothing** (adaptive mode only). A split is processed as a whole, so each frame's
//!    estimate can use the frames after it too: a Rauch–Tung–Striebel smoother runs backwards
//!    over the filtered states (H. E. Rauch, F. Tung, C. T. Striebel, "Maximum likelihood
//!    estimates of linear dynamic systems", AIAA J. 3(8), 1965; Bar-Shalom et al. 2001, ch.
//!    8): `x_s(t) = x_f(t) + C (x_s(t+1) − x_p(t+1))` with gain `C = P_f(t) P_p(t+1)⁻¹`. A
//!    restart ends a segment (no smoothing across it). The detection test (edge pixels of the
//!    frame within the band) and the crossing test are applied to the smoothed lines. On the
//!    wet road a frame whose edges are a dash or none and puddle outlines no longer drags the
//!    lines for the frames after it: within 4 px 81.7 → 85.7 % at the process noise of that
//!    time, bottom-row error mean 1.99 → 1.61 px; shadows 97.3 → 98.0 %; the clean road's mean
//!    error 0.49 → 0.29 px (300 frames each).
//! 5. **Both directions** (adaptive mode only). A track that starts on clutter is wrong until
//!    a restart, and the smoother cannot reach across the restart, so the split is also
//!    tracked in reverse time order (filter, persistence test and smoother alike). Per frame
//!    the direction whose smoothed states have the lower robust cost over the frames within
//!    `MERGE_WINDOW` (4) of it, where both have a state, is taken, with its own prior. In the
//!    forward pass the first 9 frames of the test's right-hand wet run (seed 41) were 45–99
//!    px off; tracked backwards all 9 are within 4 px. Within 4 px on the wet road, on the
//!    test's seeds (200 frames): 77.5 → 92.5 %; on the table's (300 frames) 93.7 → 93.3 %.
//!    The comparison charges each direction `RESTART_CHI2` (the filter's own price of a
//!    restart, in the same weighted units) per restart inside the window: on the test's
//!    left-hand wet run the forward pass restarted on puddles at frames 35–37 and back at 38,
//!    and explained the window's edges by 5 units better than the backward pass that ran
//!    through (wet, test's seeds, 93.0 → 94.0 %; other conditions and sets unchanged but
//!    grain on seeds 61 / 62, 97.0 → 97.7 %).
//! 6. **Verification by oriented marking edges** (adaptive mode only). The pairing test of
//!    the adaptive edges ([`crate::adaptive`], item 5) drops a dash whose other edge is missing:
//!    a dash cut by the image border, or lying on a shadow band's boundary, which is where a
//!    side is lost on the shadowed and wet roads although the smoothed line runs through the
//!    dash. So a smoothed line is also detected when at least `min_points` Canny edge pixels of
//!    the frame that pass the marking and orientation tests (items 4 and 6 there, not the
//!    pairing) lie within 1.5 px (plus the half-width) of it *and* run within `ALIGN_DEG`
//!    (15°) of its direction there. How specific that is: the same test on a line 25 px beside
//!    the tracked one (where no line is) passes in 0.0 % of the probes on the clean road, 0.4 %
//!    on grain, 1.8 % in shadows and 15.2 % on the wet road, against 0.3 / 0.9 / 2.2 / 27.3 %
//!    for the filtered-edge test above; either test: 0.3 / 1.0 / 2.7 / 28.4 % (2,400 probes
//!    per condition). Within 4 px (table's sets; test's sets): wet 93.3 → 94.3 %; 92.5 → 93.0
//!    %, shadows 98.3 → 98.3 %; 93.0 → 94.0 %, cracks 98.7 → 99.3 %; 98.0 → 99.5 %, dusk 52.0
//!    → 53.3 %; 33.0 → 39.0 %; the trusted lines unchanged (the confidence uses the filtered
//!    edges only). Without the marking test (orientation alone) the probes pass in 8.9 % in
//!    shadows, and at 25° the shadows set reached 100 % — frames with no paint in the ROI
//!    counted as detected — so neither was taken.
//!
//! Rows where the line's outer edge has left the image through a side border are not fitted
//! by the tracker (nor by the width estimate's refits): the inner edge alone would pull the
//! fit towards the lane centre by half the painted line's width, which the extrapolation to
//! the bottom row magnifies. (The single-frame fit keeps those rows: without the other
//! frames' information it needs their leverage more than it suffers from the bias.)
//!
//! 7. **Rows cut by the ROI** (adaptive mode only). The ROI cuts the edge pixels too: where a
//!    line runs along the ROI's border, only its inner edge is left, and the fit was pulled
//!    towards the lane centre the same way (the left-hand grain run of seed 72, frames
//!    136–146: the left line 4–5 px off at the bottom row, trusted). In the rows where the
//!    line's outer edge lies outside the ROI and its inner edge inside, the pixels on the
//!    inner side are moved out by the painted line's half-width (`LINE_WIDTH_PER_V`·v) to
//!    where its centre is, and those on the outer side are dropped; rows with both edges
//!    outside are dropped. Dropping all such rows instead lost wet frames (fewer paint pixels
//!    against the puddles: 95.0 → 93.0 %). Within 4 px on seeds 71 / 72: grain 92.3 → 95.7
//!    %, cracks 95.3 → 98.7 %, shadows 92.7 → 95.7 %; on the four other seed sets unchanged
//!    within a frame.
//!
//! A side counts as **detected** only with at least `min_points` edge pixels of the *current*
//! frame within 1.5 px (plus the painted line's half-width) of its final line, the same test
//! as a single frame's (in the adaptive mode, or as many oriented marking edges along it, item
//! 6); a side kept alive by the prior alone is not detected and goes to the
//! fallbacks of [`crate::sequence`] (counted there), so tracking never turns a frame without
//! edge support into a detection.

use crate::adaptive::DetectionMode;
use crate::detect::{LINE_WIDTH_PER_V, LaneDetector, MIN_FIT_V, assign, band_at, inliers};
use crate::line::{LaneLine, MIN_V};
use crate::roi::polygon_contains;

/// First-pass inliers per side for a frame to take part in the width estimate.
pub(crate) const STRONG_INLIERS: usize = 40;
/// Standard deviation of the width constraint, px at the bottom row.
pub(crate) const WIDTH_SIGMA_PX: f64 = 0.5;
/// Random-walk process noise per frame of `(c, a, k_L, k_R)`: px, px², px/row, px/row.
pub(crate) const Q_SIGMA: [f64; 4] = [0.3, 1.5, 0.02, 0.02];
/// The adaptive mode's process noise: half of [`Q_SIGMA`] (module docs, item 2).
pub(crate) const Q_SIGMA_ADAPTIVE: [f64; 4] = [0.07, 0.4, 0.005, 0.005];
/// Standard deviation of one edge pixel around the line, px (neighbouring edge pixels are
/// correlated, so this is larger than the pixel noise).
const POINT_SIGMA: f64 = 1.5;
/// Weight of one edge pixel, `1 / POINT_SIGMA²`.
const POINT_W: f64 = 1.0 / (POINT_SIGMA * POINT_SIGMA);
/// Truncation of the robust cost of one edge pixel, px beyond the painted line's half-width.
const COST_TRUNC_PX: f32 = 2.0;
/// A restart replaces the tracked fit when the frame alone lowers the weighted robust cost
/// (`fit_cost`) by more than this.
const RESTART_CHI2: f64 = 40.0;
/// Weak priors of a fit with no temporal prior (those of the single-frame fit).
const PRIOR_A: f64 = 1.0 / (30.0 * 30.0);
const PRIOR_C: f64 = 1.0 / (40.0 * 40.0);
/// A fit with no support on a side still needs its slope: a negligible pull towards 0.
const PRIOR_K_NONE: f64 = 1e-6;

/// One frame's first-pass result, as the tracker sees it.
pub(crate) struct FrameInput {
    /// Edge pixels inside the ROI (pixel centres).
    pub pts: Vec<[f32; 2]>,
    /// The adaptive mode's oriented Canny edge pixels `[x, y, dx, dy]` (empty in the fixed
    /// mode): the evidence that verifies a tracked line (module docs, item 6).
    pub oriented: Vec<[f32; 4]>,
    /// First-pass left line.
    pub left: Option<LaneLine>,
    /// First-pass right line.
    pub right: Option<LaneLine>,
    /// First-pass inliers.
    pub left_inliers: usize,
    /// First-pass inliers.
    pub right_inliers: usize,
}

/// One frame's tracked result: the lines with enough support in this frame.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct FrameOutput {
    pub left: Option<LaneLine>,
    pub right: Option<LaneLine>,
    /// The tracker's predicted lines (the prior before this frame), if any.
    pub prior: (Option<LaneLine>, Option<LaneLine>),
}

type Mat4 = [[f64; 4]; 4];

/// Adds the observation `row · θ = x` with weight `w` to the normal equations `m θ = b`.
fn add(m: &mut Mat4, b: &mut [f64; 4], row: [f64; 4], x: f64, w: f64) {
    for i in 0..4 {
        for j in 0..4 {
            m[i][j] += w * row[i] * row[j];
        }
        b[i] += w * row[i] * x;
    }
}

/// Mean and information matrix (inverse covariance) of `(c, a, k_L, k_R)`.
#[derive(Clone, Copy)]
struct State {
    mu: [f64; 4],
    info: Mat4,
}

fn invert(m: &Mat4) -> Option<Mat4> {
    let mut a: Vec<Vec<f64>> = (0..4)
        .map(|i| {
            let mut r = m[i].to_vec();
            r.extend((0..4).map(|j| f64::from(u8::from(i == j))));
            r
        })
        .collect();
    for col in 0..4 {
        let piv = (col..4).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[piv][col].abs() < 1e-15 {
            return None;
        }
        a.swap(col, piv);
        let p = a[col][col];
        for v in a[col].iter_mut() {
            *v /= p;
        }
        let pr = a[col].clone();
        for (r, row) in a.iter_mut().enumerate() {
            if r != col {
                let f = row[col];
                if f != 0.0 {
                    for (v, q) in row.iter_mut().zip(&pr) {
                        *v -= f * q;
                    }
                }
            }
        }
    }
    let mut out = [[0.0; 4]; 4];
    for i in 0..4 {
        for j in 0..4 {
            out[i][j] = a[i][4 + j];
        }
    }
    out.iter().flatten().all(|v| v.is_finite()).then_some(out)
}

fn solve4(m: &Mat4, b: &[f64; 4]) -> Option<[f64; 4]> {
    let mut rows: Vec<Vec<f64>> = (0..4)
        .map(|i| {
            let mut r = m[i].to_vec();
            r.push(b[i]);
            r
        })
        .collect();
    let s = crate::solve::solve(&mut rows)?;
    Some([s[0], s[1], s[2], s[3]])
}

fn lines_of(mu: &[f64; 4], hy: f32) -> (LaneLine, LaneLine) {
    let l = |k: f64| LaneLine {
        horizon_y: hy,
        c: mu[0] as f32,
        k: k as f32,
        a: mu[1] as f32,
    };
    (l(mu[2]), l(mu[3]))
}

/// The parameters of a first-pass pair (both sides share `c` and `a`); a missing side's slope
/// is taken from the other one and the width when known.
fn mu_of(l: Option<LaneLine>, r: Option<LaneLine>, width_k: Option<f64>) -> Option<[f64; 4]> {
    let any = l.or(r)?;
    let kl = l.map(|l| l.k as f64);
    let kr = r.map(|r| r.k as f64);
    let (kl, kr) = match (kl, kr, width_k) {
        (Some(a), Some(b), _) => (a, b),
        (Some(a), None, Some(w)) => (a, a + w),
        (None, Some(b), Some(w)) => (b - w, b),
        (Some(a), None, None) => (a, -a),
        (None, Some(b), None) => (-b, b),
        (None, None, _) => return None,
    };
    Some([any.c as f64, any.a as f64, kl, kr])
}

/// Robust cost of the lines `mu` on the edge pixels `pts`: per pixel the squared distance
/// (perpendicular px, beyond [`LINE_WIDTH_PER_V`]·v of the painted line's half-width) to the
/// nearer line, truncated at [`COST_TRUNC_PX`]; pixels less than [`MIN_FIT_V`] below the
/// horizon are skipped.
fn fit_cost(pts: &[[f32; 2]], mu: &[f64; 4], hy: f32) -> f64 {
    let (l, r) = lines_of(mu, hy);
    let t2 = (COST_TRUNC_PX * COST_TRUNC_PX) as f64;
    pts.iter()
        .filter(|p| p[1] - hy >= MIN_FIT_V)
        .map(|p| {
            let d = |line: &LaneLine| {
                let s = line.slope_at(p[1]);
                let dx = (p[0] - line.x_at(p[1])).abs() - LINE_WIDTH_PER_V * (p[1] - hy);
                (dx.max(0.0) / (1.0 + s * s).sqrt()) as f64
            };
            let e = d(&l).min(d(&r));
            (e * e).min(t2)
        })
        .sum()
}

/// Reach of a painted line's edge beyond its half-width after the blur, px perpendicular.
const EDGE_REACH_PX: f32 = 2.0;

/// The points of `line` (`outer`: −1 for a left line, whose outer edge is to its left, +1
/// for a right one) the tracker fits, in the rows where both edges of the painted line lie
/// inside the image columns `[1, width − 1]` (Canny never marks the border): where the line
/// leaves the image through a side border, its outer edge is cut off first, and the inner
/// edge alone would pull the fit off the line's centre.
///
/// With `roi` (the ROI polygon in pixels; adaptive mode, module docs item 7) the rows where
/// the ROI cuts the painted line's outer edge off are treated as measurements of the inner
/// edge: there the pixels on the inner side are moved out by the painted line's half-width
/// (to where its centre is), those on the outer side and the rows where both edges are
/// outside the ROI are dropped.
pub(crate) fn fit_rows(
    pts: Vec<[f32; 2]>,
    line: &LaneLine,
    outer: f32,
    width: f32,
    roi: Option<&[[f32; 2]]>,
) -> Vec<[f32; 2]> {
    pts.into_iter()
        .filter_map(|p| {
            let x = line.x_at(p[1]);
            let m = band_at(line, p[1], EDGE_REACH_PX);
            if x - m < 1.0 || x + m > width - 1.0 {
                return None;
            }
            let Some(poly) = roi else { return Some(p) };
            if polygon_contains(poly, x + outer * m, p[1]) {
                return Some(p);
            }
            let inner_side = (p[0] - x) * outer < 0.0;
            (inner_side && polygon_contains(poly, x - outer * m, p[1])).then(|| {
                let half = LINE_WIDTH_PER_V * (p[1] - line.horizon_y).max(0.0);
                [p[0] + outer * half, p[1]]
            })
        })
        .collect()
}

/// Largest angle between an oriented edge pixel and a tracked line for the pixel to verify
/// it, degrees (module docs, item 6).
const ALIGN_DEG: f32 = 15.0;

/// The oriented edge pixels within [`crate::detect::INLIER_PX`] (beyond the painted line's
/// half-width) of `line` whose direction is within [`ALIGN_DEG`] of the line's there.
fn aligned(oriented: &[[f32; 4]], line: &LaneLine, hy: f32) -> usize {
    let cos_min = ALIGN_DEG.to_radians().cos();
    oriented
        .iter()
        .filter(|p| p[1] - hy >= MIN_FIT_V)
        .filter(|p| (p[0] - line.x_at(p[1])).abs() <= band_at(line, p[1], crate::detect::INLIER_PX))
        .filter(|p| {
            let s = line.slope_at(p[1]);
            let n = (1.0 + s * s).sqrt();
            ((p[2] * s + p[3]) / n).abs() >= cos_min
        })
        .count()
}

fn mat_mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut out = [[0.0; 4]; 4];
    for (i, row) in out.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

/// Rauch–Tung–Striebel smoothing of a random-walk track (module docs, item 4): `filtered[t]`
/// is frame `t`'s filtered state, `predicted[t]` its prediction from frame `t − 1` (the
/// filtered state with the process noise added) and `linked[t]` whether frame `t`'s state
/// was derived from that prediction (no restart). A restart or a frame without state ends a
/// segment: the smoothed state of the frame before it is its filtered one.
fn rts_smooth(
    filtered: &[Option<State>],
    predicted: &[Option<State>],
    linked: &[bool],
) -> Vec<Option<State>> {
    let mut smoothed = filtered.to_vec();
    for t in (0..filtered.len().saturating_sub(1)).rev() {
        if !linked[t + 1] {
            continue;
        }
        let (Some(f), Some(p), Some(s)) = (filtered[t], predicted[t + 1], smoothed[t + 1]) else {
            continue;
        };
        let Some(pf) = invert(&f.info) else { continue };
        let Some(pp) = invert(&p.info) else { continue };
        let Some(ps) = invert(&s.info) else { continue };
        // Gain C = P_f P_p⁻¹ (P_p⁻¹ is the prediction's information matrix).
        let gain = mat_mul(&pf, &p.info);
        let mut mu = f.mu;
        for (i, m) in mu.iter_mut().enumerate() {
            *m += (0..4)
                .map(|j| gain[i][j] * (s.mu[j] - p.mu[j]))
                .sum::<f64>();
        }
        let mut d = [[0.0; 4]; 4];
        for i in 0..4 {
            for j in 0..4 {
                d[i][j] = ps[i][j] - pp[i][j];
            }
        }
        let gd = mat_mul(&gain, &d);
        let mut cov = pf;
        for i in 0..4 {
            for j in 0..4 {
                cov[i][j] += (0..4).map(|k| gd[i][k] * gain[j][k]).sum::<f64>();
            }
        }
        if let Some(info) = invert(&cov) {
            smoothed[t] = Some(State { mu, info });
        }
    }
    smoothed
}

/// `(μ − μ_p)ᵀ Λ_p (μ − μ_p)`.
fn prior_chi2(mu: &[f64; 4], p: &State) -> f64 {
    let d: Vec<f64> = (0..4).map(|i| mu[i] - p.mu[i]).collect();
    (0..4)
        .map(|i| (0..4).map(|j| d[i] * p.info[i][j] * d[j]).sum::<f64>())
        .sum()
}

/// Frames after a restart over which it must explain the edges better than the track it
/// replaces (adaptive mode; module docs, item 3). 1 to 12 gave the same accuracy on the
/// condition table's runs.
pub(crate) const RESTART_LOOKAHEAD: usize = 3;

/// Frames on each side over which the two directions' states are compared (adaptive mode;
/// module docs, item 5).
const MERGE_WINDOW: usize = 4;

/// Where a frame's fit lives: the horizon row, the image width and the ROI polygon whose cut
/// rows the fit treats as inner-edge measurements (item 7; `None` in the fixed mode).
struct FitGeometry<'a> {
    hy: f32,
    image_width: f32,
    roi: Option<&'a [[f32; 2]]>,
}

#[derive(Clone, Copy)]
struct Fit {
    state: State,
    left_inliers: usize,
    right_inliers: usize,
}

/// The fixed inputs of one tracking pass ([`LaneDetector::track_pass`]) over `frames`.
struct Pass<'a> {
    det: &'a LaneDetector,
    frames: &'a [&'a FrameInput],
    hy: f32,
    bottom_y: f32,
    image_width: f32,
    /// The ego-lane width as `k_R − k_L`, if known.
    width_k: Option<f64>,
    /// The width constraint: `width_k` and its weight.
    width: Option<(f64, f64)>,
    geo: FitGeometry<'a>,
    /// Process noise per state component.
    q_sigma: [f64; 4],
    /// Frames a restart must explain better (0: no look-ahead).
    lookahead: usize,
}

impl Pass<'_> {
    /// Predict: the covariance grows by the process noise.
    fn predict(&self, s: Option<State>) -> Option<State> {
        let s = s?;
        let mut cov = invert(&s.info)?;
        for (i, q) in self.q_sigma.iter().enumerate() {
            cov[i][i] += q * q;
        }
        Some(State {
            mu: s.mu,
            info: invert(&cov)?,
        })
    }

    /// With a prior: the prior's lines and the frame's own first-pass lines, each refitted
    /// with the prior; the one of lower robust cost plus prior χ².
    fn with_prior(&self, f: &FrameInput, p: State) -> Option<Fit> {
        let fresh_init = mu_of(f.left, f.right, self.width_k);
        let mut pick: Option<Fit> = None;
        let mut best_j = f64::INFINITY;
        for init in [Some(p.mu), fresh_init].into_iter().flatten() {
            if let Some(fit) = self
                .det
                .fit_tracked(&f.pts, init, Some(p), self.width, &self.geo)
            {
                let j = POINT_W * fit_cost(&f.pts, &fit.state.mu, self.hy)
                    + prior_chi2(&fit.state.mu, &p);
                if j < best_j {
                    best_j = j;
                    pick = Some(fit);
                }
            }
        }
        pick
    }

    /// Frame `t` (`f`) given the prediction `prior`: its output, its state and whether that
    /// follows from the previous frame's.
    fn step(
        &self,
        t: usize,
        f: &FrameInput,
        prior: Option<State>,
    ) -> (FrameOutput, Option<State>, bool) {
        let mut pick: Option<Fit> = prior.and_then(|p| self.with_prior(f, p));
        let mut from_prior = pick.is_some();
        // A restart: the first-pass lines refitted without the prior.
        let fresh = mu_of(f.left, f.right, self.width_k).and_then(|mu| {
            self.det
                .fit_tracked(&f.pts, mu, None, self.width, &self.geo)
        });
        if let Some(fit) = fresh {
            if self.restarts(t, f, pick.as_ref(), prior, &fit) {
                pick = Some(fit);
                from_prior = false;
            }
        }
        let mut o = FrameOutput::default();
        let predicted = prior.map(|p| {
            let (l, r) = lines_of(&p.mu, self.hy);
            (Some(l), Some(r))
        });
        let state = match pick {
            Some(p) => {
                let (l, r) = lines_of(&p.state.mu, self.hy);
                let min = self.det.config().min_points;
                o.left = (p.left_inliers >= min).then_some(l);
                o.right = (p.right_inliers >= min).then_some(r);
                // The lines must not cross at the bottom row.
                if r.x_at(self.bottom_y) - l.x_at(self.bottom_y) < 0.1 * self.image_width {
                    o = FrameOutput::default();
                    from_prior = prior.is_some();
                    prior
                } else {
                    Some(p.state)
                }
            }
            None => {
                from_prior = prior.is_some();
                prior
            }
        };
        o.prior = predicted.unwrap_or_default();
        (o, state, from_prior)
    }

    /// Whether the fresh fit `fit` of frame `t` (`f`) replaces the track's `pick`: it
    /// explains the frame better by more than a restart costs, and (adaptive mode) the next
    /// frames too.
    fn restarts(
        &self,
        t: usize,
        f: &FrameInput,
        pick: Option<&Fit>,
        prior: Option<State>,
        fit: &Fit,
    ) -> bool {
        let hy = self.hy;
        let restart = match (pick, prior) {
            (Some(t), Some(_)) => {
                POINT_W * (fit_cost(&f.pts, &t.state.mu, hy) - fit_cost(&f.pts, &fit.state.mu, hy))
                    > RESTART_CHI2
            }
            _ => true,
        };
        // The restart must also explain the next frames better than the track it replaces
        // (adaptive mode).
        let persists = match pick {
            Some(old) if restart && self.lookahead > 0 => {
                let later = &self.frames[t + 1..(t + 1 + self.lookahead).min(self.frames.len())];
                later.is_empty() || self.cost_of(later, fit.state) < self.cost_of(later, old.state)
            }
            _ => true,
        };
        restart && persists
    }

    /// The weighted cost of the frames `later` tracked on from `start`.
    fn cost_of(&self, later: &[&FrameInput], start: State) -> f64 {
        let mut s = Some(start);
        let mut sum = 0.0;
        for g in later {
            let p = self.predict(s);
            let next = p.and_then(|p| self.with_prior(g, p));
            let mu = next.map(|n| n.state.mu).or(p.map(|p| p.mu));
            sum += mu.map_or(0.0, |mu| fit_cost(&g.pts, &mu, self.hy));
            s = next.map(|n| n.state).or(p);
        }
        POINT_W * sum
    }

    /// The outputs from the smoothed states (adaptive mode), keeping each frame's prior.
    fn smoothed_outputs(&self, out: &mut [FrameOutput], smoothed: &[Option<State>]) {
        let (hy, bottom_y) = (self.hy, self.bottom_y);
        let min = self.det.config().min_points;
        for ((o, f), s) in out.iter_mut().zip(self.frames).zip(smoothed) {
            let prior = o.prior;
            *o = FrameOutput::default();
            o.prior = prior;
            let Some(s) = s else { continue };
            let (l, r) = lines_of(&s.mu, hy);
            if r.x_at(bottom_y) - l.x_at(bottom_y) < 0.1 * self.image_width {
                continue;
            }
            let (li, ri, _) = inliers(&f.pts, Some(l), Some(r), hy);
            // Detected: the frame's filtered edges, or its oriented marking edges, support
            // the smoothed line (module docs, item 6).
            o.left = (li >= min || aligned(&f.oriented, &l, hy) >= min).then_some(l);
            o.right = (ri >= min || aligned(&f.oriented, &r, hy) >= min).then_some(r);
        }
    }
}

impl LaneDetector {
    /// The ROI polygon in pixels of the `image_width` × (`bottom_y` + 0.5) frame when the
    /// tracker leaves out rows where a line's edge is outside it (adaptive mode, item 7).
    fn tracker_roi(&self, image_width: f32, bottom_y: f32) -> Option<Vec<[f32; 2]>> {
        (self.config().mode == DetectionMode::Adaptive).then(|| {
            self.config()
                .roi
                .pixels(image_width as u32, (bottom_y + 0.5) as u32)
        })
    }

    /// The bottom-row width of a frame's first-pass pair refitted on its own (no prior, no
    /// width constraint, border-cut rows left out), if it has both lines.
    pub(crate) fn refit_width(
        &self,
        f: &FrameInput,
        hy: f32,
        bottom_y: f32,
        image_width: f32,
    ) -> Option<f32> {
        f.left?;
        f.right?;
        let roi = self.tracker_roi(image_width, bottom_y);
        let geo = FitGeometry {
            hy,
            image_width,
            roi: roi.as_deref(),
        };
        let fit = self.fit_tracked(&f.pts, mu_of(f.left, f.right, None)?, None, None, &geo)?;
        let min = self.config().min_points;
        if fit.left_inliers < min || fit.right_inliers < min {
            return None;
        }
        let (l, r) = lines_of(&fit.state.mu, hy);
        Some(r.x_at(bottom_y) - l.x_at(bottom_y))
    }

    /// Tracks one sequence's frames (in time order); `width_px` is the sequence's ego-lane
    /// width at the bottom row, if known.
    pub(crate) fn track(
        &self,
        frames: &[&FrameInput],
        hy: f32,
        bottom_y: f32,
        width_px: Option<f32>,
        image_width: f32,
    ) -> (Vec<FrameOutput>, f64) {
        let (fwd, fwd_states, fwd_linked) =
            self.track_pass(frames, hy, bottom_y, width_px, image_width);
        if self.config().mode == DetectionMode::Fixed {
            return (fwd, 0.0);
        }
        // The same in reverse time order; per frame the direction whose states explain the
        // frames around it better (module docs, item 5).
        let rev: Vec<&FrameInput> = frames.iter().rev().copied().collect();
        let (mut bwd, mut bwd_states, bwd_linked) =
            self.track_pass(&rev, hy, bottom_y, width_px, image_width);
        bwd.reverse();
        bwd_states.reverse();
        // `breaks[j]`: the direction's state at frame `j + 1` does not follow from frame `j`'s
        // (a restart between them, in that direction's time order).
        let n = frames.len();
        let fwd_breaks: Vec<bool> = (0..n.saturating_sub(1))
            .map(|j| !fwd_linked[j + 1])
            .collect();
        let bwd_breaks: Vec<bool> = (0..n.saturating_sub(1))
            .map(|j| !bwd_linked[n - 1 - j])
            .collect();
        // Weighted robust cost over the window plus `RESTART_CHI2` per restart inside it: the
        // price the filter itself puts on a restart.
        let cost =
            |states: &[Option<State>], breaks: &[bool], t: usize, other: &[Option<State>]| -> f64 {
                let lo = t.saturating_sub(MERGE_WINDOW);
                let hi = (t + MERGE_WINDOW + 1).min(n);
                let fit: f64 = (lo..hi)
                    .filter(|&j| states[j].is_some() && other[j].is_some())
                    .map(|j| fit_cost(&frames[j].pts, &states[j].expect("checked").mu, hy))
                    .sum();
                let restarts = (lo..hi.saturating_sub(1)).filter(|&j| breaks[j]).count();
                POINT_W * fit + RESTART_CHI2 * restarts as f64
            };
        let mut out = Vec::with_capacity(frames.len());
        let mut total = 0.0;
        for t in 0..frames.len() {
            let take_bwd = match (&fwd_states[t], &bwd_states[t]) {
                (None, Some(_)) => true,
                (Some(_), Some(_)) => {
                    cost(&bwd_states, &bwd_breaks, t, &fwd_states)
                        < cost(&fwd_states, &fwd_breaks, t, &bwd_states)
                }
                _ => false,
            };
            out.push(if take_bwd { bwd[t] } else { fwd[t] });
            // The trajectory's cost: each frame's weighted robust cost under the state taken
            // (every pixel at the truncation without one), `RESTART_CHI2` per restart.
            let (states, breaks) = if take_bwd {
                (&bwd_states, &bwd_breaks)
            } else {
                (&fwd_states, &fwd_breaks)
            };
            total += match states[t] {
                Some(st) => POINT_W * fit_cost(&frames[t].pts, &st.mu, hy),
                None => {
                    let t2 = (COST_TRUNC_PX * COST_TRUNC_PX) as f64;
                    POINT_W * t2 * frames[t].pts.len() as f64
                }
            };
            if t + 1 < n && breaks[t] {
                total += RESTART_CHI2;
            }
        }
        (out, total)
    }

    /// One tracking pass over `frames` in the order given: the outputs, each frame's state
    /// (smoothed in the adaptive mode) and whether it follows from the previous frame's (no
    /// restart).
    fn track_pass(
        &self,
        frames: &[&FrameInput],
        hy: f32,
        bottom_y: f32,
        width_px: Option<f32>,
        image_width: f32,
    ) -> (Vec<FrameOutput>, Vec<Option<State>>, Vec<bool>) {
        let v_bottom = (bottom_y - hy).max(MIN_V) as f64;
        let width_k = width_px.map(|w| w as f64 / v_bottom);
        let roi_px = self.tracker_roi(image_width, bottom_y);
        let fixed = self.config().mode == DetectionMode::Fixed;
        let pass = Pass {
            det: self,
            frames,
            hy,
            bottom_y,
            image_width,
            width_k,
            // The constraint `k_R − k_L = width_k` with σ = WIDTH_SIGMA_PX at the bottom row.
            width: width_k.map(|wk| (wk, (v_bottom / WIDTH_SIGMA_PX).powi(2))),
            geo: FitGeometry {
                hy,
                image_width,
                roi: roi_px.as_deref(),
            },
            q_sigma: if fixed { Q_SIGMA } else { Q_SIGMA_ADAPTIVE },
            lookahead: if fixed { 0 } else { RESTART_LOOKAHEAD },
        };
        let mut state: Option<State> = None;
        let mut out = Vec::with_capacity(frames.len());
        // For the smoother (adaptive mode): each frame's filtered state, its prediction of the
        // next frame, and whether the frame's state came from the previous one's (no restart).
        let mut filtered: Vec<Option<State>> = Vec::with_capacity(frames.len());
        let mut predicted_states: Vec<Option<State>> = Vec::with_capacity(frames.len());
        let mut linked: Vec<bool> = Vec::with_capacity(frames.len());
        for (t, f) in frames.iter().enumerate() {
            let prior = pass.predict(state);
            let (o, next, from_prior) = pass.step(t, f, prior);
            state = next;
            out.push(o);
            filtered.push(state);
            predicted_states.push(prior);
            linked.push(from_prior);
        }
        if fixed {
            return (out, filtered, linked);
        }
        let smoothed = rts_smooth(&filtered, &predicted_states, &linked);
        pass.smoothed_outputs(&mut out, &smoothed);
        (out, smoothed, linked)
    }

    /// Joint fit of both lines from `init`, with the Gaussian `prior` (or the weak static
    /// priors) and the width constraint; edge pixels are taken in bands around the current
    /// lines, narrowing from `band_px` to 2 px.
    fn fit_tracked(
        &self,
        pts: &[[f32; 2]],
        init: [f64; 4],
        prior: Option<State>,
        width: Option<(f64, f64)>,
        geo: &FitGeometry<'_>,
    ) -> Option<Fit> {
        let (hy, image_width, roi) = (geo.hy, geo.image_width, geo.roi);
        let band_px = self.config().band_px;
        let bands = [band_px, band_px, 2.0f32.min(band_px), 2.0f32.min(band_px)];
        let mut mu = init;
        let mut info = [[0.0; 4]; 4];
        let wp = POINT_W;
        for band in bands {
            let (l, r) = lines_of(&mu, hy);
            let (lp, rp) = assign(pts, Some(l), Some(r), band, hy);
            let (lp, rp) = (
                fit_rows(lp, &l, -1.0, image_width, roi),
                fit_rows(rp, &r, 1.0, image_width, roi),
            );
            let mut m = [[0.0f64; 4]; 4];
            let mut b = [0.0f64; 4];
            for (side, pts) in [(2usize, &lp), (3, &rp)] {
                for p in pts.iter() {
                    let v = ((p[1] - hy).max(MIN_V)) as f64;
                    let mut row = [1.0, 1.0 / v, 0.0, 0.0];
                    row[side] = v;
                    add(&mut m, &mut b, row, p[0] as f64, wp);
                }
            }
            if let Some((wk, wgt)) = width {
                add(&mut m, &mut b, [0.0, 0.0, -1.0, 1.0], wk, wgt);
            }
            match prior {
                Some(p) => {
                    for ((mi, bi), pi) in m.iter_mut().zip(b.iter_mut()).zip(&p.info) {
                        for ((mij, pij), muj) in mi.iter_mut().zip(pi).zip(&p.mu) {
                            *mij += pij;
                            *bi += pij * muj;
                        }
                    }
                }
                None => {
                    add(&mut m, &mut b, [0.0, 1.0, 0.0, 0.0], 0.0, PRIOR_A);
                    add(
                        &mut m,
                        &mut b,
                        [1.0, 0.0, 0.0, 0.0],
                        image_width as f64 / 2.0,
                        PRIOR_C,
                    );
                }
            }
            if prior.is_none() && width.is_none() {
                if lp.is_empty() {
                    add(&mut m, &mut b, [0.0, 0.0, 1.0, 0.0], 0.0, PRIOR_K_NONE);
                }
                if rp.is_empty() {
                    add(&mut m, &mut b, [0.0, 0.0, 0.0, 1.0], 0.0, PRIOR_K_NONE);
                }
            }
            if lp.len() + rp.len() < self.config().min_points {
                return None;
            }
            mu = solve4(&m, &b)?;
            info = m;
        }
        let (l, r) = lines_of(&mu, hy);
        let (li, ri, _) = inliers(pts, Some(l), Some(r), hy);
        Some(Fit {
            state: State { mu, info },
            left_inliers: li,
            right_inliers: ri,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn diag(v: f64) -> Mat4 {
        let mut m = [[0.0; 4]; 4];
        for (i, row) in m.iter_mut().enumerate() {
            row[i] = v;
        }
        m
    }

    /// Oriented marking edges verify a line only where they lie on it and run along it.
    #[test]
    fn oriented_edges_verify_only_a_line_they_run_along() {
        let hy = -1.65;
        let line = LaneLine {
            horizon_y: hy,
            c: 100.0,
            k: -1.5,
            a: 0.0,
        };
        let dir = |s: f32| {
            let n = (1.0 + s * s).sqrt();
            [s / n, 1.0 / n]
        };
        let along: Vec<[f32; 4]> = (20..30)
            .map(|y| {
                let y = y as f32 + 0.5;
                let d = dir(line.slope_at(y));
                [line.x_at(y), y, d[0], d[1]]
            })
            .collect();
        assert_eq!(aligned(&along, &line, hy), 10);
        // The same pixels 12 px to the side: none.
        let beside: Vec<[f32; 4]> = along
            .iter()
            .map(|p| [p[0] + 12.0, p[1], p[2], p[3]])
            .collect();
        assert_eq!(aligned(&beside, &line, hy), 0);
        // On the line but running across it (a shadow band's edge), or 20° off: none.
        let across: Vec<[f32; 4]> = along.iter().map(|p| [p[0], p[1], 1.0, 0.0]).collect();
        assert_eq!(aligned(&across, &line, hy), 0);
        let rot = |p: &[f32; 4], deg: f32| {
            let (s, c) = deg.to_radians().sin_cos();
            [p[0], p[1], c * p[2] - s * p[3], s * p[2] + c * p[3]]
        };
        let off: Vec<[f32; 4]> = along.iter().map(|p| rot(p, 20.0)).collect();
        assert_eq!(aligned(&off, &line, hy), 0);
        // 10° off, and the opposite direction: still along the line.
        let near: Vec<[f32; 4]> = along.iter().map(|p| rot(p, 10.0)).collect();
        assert_eq!(aligned(&near, &line, hy), 10);
        let flipped: Vec<[f32; 4]> = along.iter().map(|p| [p[0], p[1], -p[2], -p[3]]).collect();
        assert_eq!(aligned(&flipped, &line, hy), 10);
    }

    /// Two frames, unit covariance at frame 0, process noise q: the RTS gain is 1 / (1 + q),
    /// so frame 0's smoothed mean moves that share of the way to frame 1's, and its variance
    /// is 1 + (s1 − (1 + q)) / (1 + q)² for frame 1's smoothed variance s1.
    #[test]
    fn rows_where_the_roi_cuts_a_lines_outer_edge_measure_its_inner_edge() {
        // A left line through (30, 10) and (20, 30), leaning left (x = 15 at row 40, 5 at row
        // 60), and an ROI whose left border is x = 15 on the rows below y = 30 and x = 0 above.
        let line = LaneLine::straight([30.0, 10.0], [20.0, 30.0]);
        let roi = [
            [15.0, 66.0],
            [15.0, 30.0],
            [0.0, 30.0],
            [0.0, 0.0],
            [200.0, 0.0],
            [200.0, 66.0],
        ];
        let half = |y: f32| LINE_WIDTH_PER_V * (y - line.horizon_y).max(0.0);
        let x = |y: f32| line.x_at(y);
        let pts = vec![
            // Row 20: both edges inside, kept as is.
            [x(20.0) - half(20.0), 20.0],
            [x(20.0) + half(20.0), 20.0],
            // Row 40 (x ≈ 15): the outer edge outside, the inner one moved out by the
            // half-width, the outer-side pixel dropped.
            [x(40.0) + half(40.0), 40.0],
            [x(40.0) - 0.5, 40.0],
            // Row 60 (x ≈ 10): both edges outside, dropped.
            [x(60.0) + half(60.0), 60.0],
        ];
        let kept = fit_rows(pts, &line, -1.0, 200.0, Some(&roi));
        assert_eq!(kept.len(), 3, "{kept:?}");
        assert_eq!(kept[0], [x(20.0) - half(20.0), 20.0]);
        assert_eq!(kept[1], [x(20.0) + half(20.0), 20.0]);
        assert!(
            (kept[2][0] - x(40.0)).abs() < 1e-4 && kept[2][1] == 40.0,
            "{kept:?}"
        );
    }

    #[test]
    fn rts_smoothing_moves_a_frame_towards_the_later_one() {
        let q = 0.25;
        let f0 = State {
            mu: [100.0, 0.0, -1.0, 1.0],
            info: diag(1.0),
        };
        let p1 = State {
            mu: f0.mu,
            info: diag(1.0 / (1.0 + q)),
        };
        // Frame 1: a measurement of unit variance at mu1.
        let mu1 = [102.0, 4.0, -1.5, 0.5];
        let info1 = 1.0 / (1.0 + q) + 1.0;
        let f1 = State {
            mu: std::array::from_fn(|i| (f0.mu[i] / (1.0 + q) + mu1[i]) / info1),
            info: diag(info1),
        };
        let s = rts_smooth(&[Some(f0), Some(f1)], &[None, Some(p1)], &[false, true]);
        let s0 = s[0].unwrap();
        for i in 0..4 {
            let want = f0.mu[i] + (f1.mu[i] - f0.mu[i]) / (1.0 + q);
            assert!(
                (s0.mu[i] - want).abs() < 1e-9,
                "{i}: {} vs {want}",
                s0.mu[i]
            );
            let var = 1.0 + (1.0 / info1 - (1.0 + q)) / (1.0 + q).powi(2);
            assert!((1.0 / s0.info[i][i] - var).abs() < 1e-9);
        }
        // The last frame keeps its filtered state.
        assert_eq!(s[1].unwrap().mu, f1.mu);
        // A restart at frame 1 ends the segment: frame 0 stays as filtered.
        let s = rts_smooth(&[Some(f0), Some(f1)], &[None, Some(p1)], &[false, false]);
        assert_eq!(s[0].unwrap().mu, f0.mu);
        // A frame without state passes nothing on.
        let s = rts_smooth(&[Some(f0), None], &[None, Some(p1)], &[false, true]);
        assert_eq!(s[0].unwrap().mu, f0.mu);
    }
}
