//! Lane detection over sequences of frames and datasets, with fallbacks.
//!
//! Three passes: first every frame is detected on its own ([`LaneDetector::detect_luma`], in
//! parallel); then, with [`crate::LaneDetectorConfig::tracking`] on (the default), each run of
//! consecutive frames of a sequence is tracked ([`crate::track`]: a lane-width constraint and a
//! Kalman prior from the neighbouring frames, a side still needing edge support in its own
//! frame to count as detected); finally the dataset median line of each side is formed from
//! the detected lines, and each side not detected in a frame falls back, in this order, to
//!
//! 1. [`LineSource::PreviousFrame`]: the last *detected* line of the same side in an earlier
//!    frame of the same sequence (frames are taken in the order given, which for a `.steer`
//!    file is time order), if it is at most [`crate::LaneDetectorConfig::carry_max_frames`] frames
//!    older;
//! 2. [`LineSource::DatasetMedian`]: the median line of the side (see [`median_line`]);
//! 3. [`LineSource::Missing`] when no frame had that side detected at all.
//!
//! Every fallback is counted in [`FallbackCounts`].

use std::collections::HashMap;

use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use steerlab_data::SteerDataset;

use crate::adaptive::DetectionMode;
use crate::confidence::{FrameConfidence, TrustCounts, TrustPolicy, frame_confidence};
use crate::detect::{EgoLanes, LaneDetector, LineSource, SideLine};
use crate::error::{LanesError, Result};
use crate::line::{LaneLine, MIN_V};
use crate::roi::Roi;
use crate::track::{FrameInput, FrameOutput, STRONG_INLIERS};

/// How one side's lines came about over a set of frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct SideCounts {
    /// Fitted to the frame's own edges.
    pub detected: usize,
    /// Carried over from an earlier frame of the sequence.
    pub previous_frame: usize,
    /// The dataset median line.
    pub dataset_median: usize,
    /// The configured default line (single images).
    pub default_line: usize,
    /// No line at all.
    pub missing: usize,
}

impl SideCounts {
    fn add(&mut self, s: LineSource) {
        match s {
            LineSource::Detected => self.detected += 1,
            LineSource::PreviousFrame => self.previous_frame += 1,
            LineSource::DatasetMedian => self.dataset_median += 1,
            LineSource::DefaultLine => self.default_line += 1,
            LineSource::Missing => self.missing += 1,
        }
    }

    /// Frames where this side was a fallback or missing.
    pub fn not_detected(&self) -> usize {
        self.previous_frame + self.dataset_median + self.default_line + self.missing
    }
}

/// Line sources counted over a set of frames.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FallbackCounts {
    /// Frames counted.
    pub frames: usize,
    /// Frames with both sides detected.
    pub both_detected: usize,
    /// The left side.
    pub left: SideCounts,
    /// The right side.
    pub right: SideCounts,
}

impl FallbackCounts {
    /// Counts one frame.
    pub fn add(&mut self, lanes: &EgoLanes) {
        self.frames += 1;
        self.both_detected += usize::from(lanes.both_detected());
        self.left.add(lanes.left.source);
        self.right.add(lanes.right.source);
    }

    /// Counts of a list of frames.
    pub fn of(lanes: &[EgoLanes]) -> Self {
        let mut c = Self::default();
        for l in lanes {
            c.add(l);
        }
        c
    }
}

/// The lines of a sequence or dataset of frames, after fallbacks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SequenceLanes {
    /// Frame width, px.
    pub width: u32,
    /// Frame height, px.
    pub height: u32,
    /// Per frame, in the order given.
    pub lanes: Vec<EgoLanes>,
    /// The dataset median left line (`None` if no left line was detected).
    pub median_left: Option<LaneLine>,
    /// The dataset median right line.
    pub median_right: Option<LaneLine>,
    /// Line sources counted.
    pub counts: FallbackCounts,
    /// Per frame, the confidences of the lines fitted to it (with the tracker's prior when
    /// tracked; empty lines where a side was not detected).
    #[serde(default)]
    pub confidence: Vec<FrameConfidence>,
}

impl SequenceLanes {
    /// Per frame, whether `policy` trusts both lines ([`TrustPolicy::is_trusted`]).
    pub fn trusted(&self, policy: &TrustPolicy) -> Vec<bool> {
        self.lanes
            .iter()
            .enumerate()
            .map(|(i, l)| policy.is_trusted(l, &self.confidence_at(i)))
            .collect()
    }

    /// Per frame, whether `policy` uses the frame's shares ([`TrustPolicy::is_used`]).
    pub fn used(&self, policy: &TrustPolicy) -> Vec<bool> {
        self.lanes
            .iter()
            .enumerate()
            .map(|(i, l)| policy.is_used(l, &self.confidence_at(i)))
            .collect()
    }

    /// Trusted, low-confidence, undetected and used frames under `policy`.
    pub fn trust_counts(&self, policy: &TrustPolicy) -> TrustCounts {
        policy.counts(&self.lanes, &self.confidence)
    }

    /// Frame `i`'s confidences (none when not computed).
    pub fn confidence_at(&self, i: usize) -> FrameConfidence {
        self.confidence.get(i).copied().unwrap_or_default()
    }
}

/// One frame's raw detection: its sequence id and the lines found (no fallback).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawLines {
    /// Sequence the frame belongs to.
    pub sequence_id: u32,
    /// Detected left line.
    pub left: Option<LaneLine>,
    /// Detected right line.
    pub right: Option<LaneLine>,
}

/// The median of `v` after dropping the values more than 3 robust standard deviations
/// (1.4826 × the median absolute deviation, that at least 0.5 px) from the median: the Hampel
/// identifier (F. R. Hampel, "The influence curve and its role in robust estimation", JASA
/// 69, 1974). The adaptive mode's lane width (`crate::track`, item 1): on the wet road some
/// of the per-frame widths are fits to puddles inside the lane, all of them narrower, and they
/// pull a plain median low (seed 31: 24 widths, 7 of them 22–187 px against 252.5 px).
pub(crate) fn hampel_median(v: Vec<f32>) -> Option<f32> {
    let m = upper_median(v.clone())?;
    let mad = upper_median(v.iter().map(|x| (x - m).abs()).collect())?;
    let reach = 3.0 * 1.4826 * mad.max(0.5);
    upper_median(v.into_iter().filter(|x| (x - m).abs() <= reach).collect())
}

/// One run tracked with one candidate lane width: the outputs and their cost.
type TrackedCandidate = (Vec<FrameOutput>, f64);

/// Largest gap between consecutive sorted per-frame lane widths of one cluster, px.
const WIDTH_CLUSTER_GAP_PX: f32 = 6.0;
/// Most candidate lane widths tracked per sequence (the largest clusters).
const WIDTH_CANDIDATES: usize = 6;

/// The candidate lane widths of a sequence (adaptive mode; `crate::track`, item 1): the
/// sorted per-frame widths split where consecutive ones are more than
/// [`WIDTH_CLUSTER_GAP_PX`] apart, and the Hampel median of each cluster of at least two (of
/// every cluster when none has two), the [`WIDTH_CANDIDATES`] largest clusters.
fn width_candidates(mut w: Vec<f32>) -> Vec<f32> {
    w.sort_by(f32::total_cmp);
    let mut clusters: Vec<Vec<f32>> = Vec::new();
    for x in w {
        match clusters.last_mut() {
            Some(c) if x - c[c.len() - 1] <= WIDTH_CLUSTER_GAP_PX => c.push(x),
            _ => clusters.push(vec![x]),
        }
    }
    if clusters.iter().any(|c| c.len() >= 2) {
        clusters.retain(|c| c.len() >= 2);
    }
    // Largest first; a stable sort keeps equal sizes in width order.
    clusters.sort_by_key(|c| std::cmp::Reverse(c.len()));
    clusters
        .into_iter()
        .take(WIDTH_CANDIDATES)
        .filter_map(hampel_median)
        .collect()
}

/// The upper median of `v` (the element at `len / 2` once sorted); `None` when `v` is empty.
fn upper_median(mut v: Vec<f32>) -> Option<f32> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f32::total_cmp);
    Some(v[v.len() / 2])
}

/// The median line of `lines` on a `height`-row image with ROI `roi`: the line through the
/// medians of the lines' x at three rows (the bottom row centre `height − 0.5`, the ROI's
/// middle row and the row 2 px below the ROI top), with the median horizon. `None` for no
/// lines.
pub fn median_line(lines: &[LaneLine], height: u32, roi: &Roi) -> Option<LaneLine> {
    if lines.is_empty() {
        return None;
    }
    let med = |mut v: Vec<f32>| -> f32 {
        v.sort_by(f32::total_cmp);
        let n = v.len();
        if n % 2 == 1 {
            v[n / 2]
        } else {
            0.5 * (v[n / 2 - 1] + v[n / 2])
        }
    };
    let hy = med(lines.iter().map(|l| l.horizon_y).collect());
    let (top, bottom) = roi.y_range_px(height);
    let y_top = (top + 2.0).max(hy + MIN_V + 1.0);
    let y_bot = (height as f32 - 0.5).min(bottom.max(y_top + 2.0));
    let y_mid = 0.5 * (y_top + y_bot);
    let rows = [y_bot, y_mid, y_top];
    let xs: Vec<f32> = rows
        .iter()
        .map(|&y| med(lines.iter().map(|l| l.x_at(y)).collect()))
        .collect();
    LaneLine::through3(hy, [[xs[0], rows[0]], [xs[1], rows[1]], [xs[2], rows[2]]])
        .or_else(|| Some(LaneLine::straight([xs[0], rows[0]], [xs[2], rows[2]])))
}

/// Per sequence: frames seen, and the last detected left and right lines with their positions.
type SeqState = (usize, Option<(usize, LaneLine)>, Option<(usize, LaneLine)>);

/// Second pass: fallbacks for the raw detections `raw` (see the module docs).
pub fn resolve_fallbacks(
    raw: &[RawLines],
    width: u32,
    height: u32,
    roi: &Roi,
    carry_max_frames: usize,
) -> SequenceLanes {
    let lefts: Vec<LaneLine> = raw.iter().filter_map(|r| r.left).collect();
    let rights: Vec<LaneLine> = raw.iter().filter_map(|r| r.right).collect();
    let median_left = median_line(&lefts, height, roi);
    let median_right = median_line(&rights, height, roi);
    // Per sequence: (position within the sequence, last detected left, last detected right).
    let mut state: std::collections::HashMap<u32, SeqState> = Default::default();
    let mut lanes = Vec::with_capacity(raw.len());
    for r in raw {
        let st = state.entry(r.sequence_id).or_insert((0, None, None));
        let pos = st.0;
        st.0 += 1;
        let side = |found: Option<LaneLine>,
                    last: &mut Option<(usize, LaneLine)>,
                    median: Option<LaneLine>| {
            if let Some(l) = found {
                *last = Some((pos, l));
                return SideLine::detected(l);
            }
            if let Some((p, l)) = *last {
                if pos - p <= carry_max_frames {
                    return SideLine {
                        line: Some(l),
                        source: LineSource::PreviousFrame,
                    };
                }
            }
            match median {
                Some(l) => SideLine {
                    line: Some(l),
                    source: LineSource::DatasetMedian,
                },
                None => SideLine::missing(),
            }
        };
        let left = side(r.left, &mut st.1, median_left);
        let right = side(r.right, &mut st.2, median_right);
        lanes.push(EgoLanes { left, right });
    }
    let counts = FallbackCounts::of(&lanes);
    if counts.left.not_detected() + counts.right.not_detected() > 0 {
        tracing::info!(
            frames = counts.frames,
            left_previous = counts.left.previous_frame,
            left_median = counts.left.dataset_median,
            left_missing = counts.left.missing,
            right_previous = counts.right.previous_frame,
            right_median = counts.right.dataset_median,
            right_missing = counts.right.missing,
            "lane-line fallbacks"
        );
    }
    SequenceLanes {
        width,
        height,
        lanes,
        median_left,
        median_right,
        counts,
        confidence: vec![FrameConfidence::default(); raw.len()],
    }
}

/// A sequence's candidate lane widths at the bottom row and its horizon row.
type SequenceWidths = (Vec<Option<f32>>, f32);

/// Runs of consecutive frames: (sequence id, frame positions); `starts[i]` starts a new run.
fn runs_of(frames: &[(u32, &[u8])], starts: Option<&[bool]>) -> Vec<(u32, Vec<usize>)> {
    let mut runs: Vec<(u32, Vec<usize>)> = Vec::new();
    let mut open: HashMap<u32, usize> = Default::default();
    for (i, &(seq, _)) in frames.iter().enumerate() {
        let restart = starts.is_some_and(|s| s[i]);
        match open.get(&seq) {
            Some(&r) if !restart => runs[r].1.push(i),
            _ => {
                open.insert(seq, runs.len());
                runs.push((seq, vec![i]));
            }
        }
    }
    runs
}

/// Per sequence, the candidate width whose runs' summed tracking cost is lowest.
fn best_candidates(
    tracked: &[(u32, Vec<usize>, Vec<TrackedCandidate>)],
    seq_info: &HashMap<u32, SequenceWidths>,
) -> HashMap<u32, usize> {
    let mut totals: HashMap<u32, Vec<f64>> = Default::default();
    for (seq, _, outs) in tracked {
        let t = totals.entry(*seq).or_insert_with(|| vec![0.0; outs.len()]);
        for (ti, (_, c)) in t.iter_mut().zip(outs) {
            *ti += c;
        }
    }
    totals
        .into_iter()
        .map(|(seq, t)| {
            let i = (0..t.len())
                .min_by(|&a, &b| t[a].total_cmp(&t[b]))
                .unwrap_or(0);
            let (ws, _) = &seq_info[&seq];
            tracing::debug!(sequence = seq, candidates_px = ?ws, costs = ?t, width_px = ?ws[i], "lane width chosen");
            (seq, i)
        })
        .collect()
}

impl LaneDetector {
    /// Detects the lines of `frames` (each `(sequence_id, plane)`: a luma plane, `width`×`height`
    /// bytes, in time order, consecutive frames of a sequence one frame apart) in parallel,
    /// tracks them through each sequence when [`crate::LaneDetectorConfig::tracking`] is on
    /// ([`crate::track`]), then resolves fallbacks (module docs).
    pub fn detect_frames(
        &self,
        frames: &[(u32, &[u8])],
        width: u32,
        height: u32,
    ) -> Result<SequenceLanes> {
        self.detect_linked(frames, None, width, height)
    }

    /// [`Self::detect_frames`] where `starts[i]` (if given) says that frame `i` does not
    /// follow frame `i − 1` of its sequence in time (a gap): tracking restarts there.
    fn detect_linked(
        &self,
        frames: &[(u32, &[u8])],
        starts: Option<&[bool]>,
        width: u32,
        height: u32,
    ) -> Result<SequenceLanes> {
        let first = frames
            .par_iter()
            .map(|&(_, luma)| {
                let d = self.detect_plane(luma, width, height)?;
                Ok(FrameInput {
                    pts: crate::detect::roi_points(&d.roi_edges),
                    oriented: d.oriented,
                    left: d.left,
                    right: d.right,
                    left_inliers: d.left_inliers,
                    right_inliers: d.right_inliers,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let mut raw: Vec<RawLines> = frames
            .iter()
            .zip(&first)
            .map(|(&(sequence_id, _), f)| RawLines {
                sequence_id,
                left: f.left,
                right: f.right,
            })
            .collect();
        let mut priors = vec![(None, None); frames.len()];
        if self.config().tracking {
            self.track_all(frames, starts, &first, &mut raw, &mut priors, width, height);
        }
        let mut out = resolve_fallbacks(
            &raw,
            width,
            height,
            &self.config().roi,
            self.config().carry_max_frames,
        );
        let bottom = height as f32 - 0.5;
        out.confidence = first
            .par_iter()
            .zip(&raw)
            .zip(&priors)
            .map(|((f, r), &p)| frame_confidence(&f.pts, r.left, r.right, p, bottom))
            .collect();
        Ok(out)
    }

    /// Second pass: per sequence the lane width, then each run of consecutive frames tracked
    /// ([`crate::track`]); replaces `raw`'s lines by the tracked ones.
    #[allow(clippy::too_many_arguments)]
    fn track_all(
        &self,
        frames: &[(u32, &[u8])],
        starts: Option<&[bool]>,
        first: &[FrameInput],
        raw: &mut [RawLines],
        priors: &mut [(Option<LaneLine>, Option<LaneLine>)],
        width: u32,
        height: u32,
    ) {
        let bottom = height as f32 - 0.5;
        let runs = runs_of(frames, starts);
        let seq_info = self.sequence_widths(frames, first, width, height);
        // Per run and candidate width: the tracked outputs and their cost; per sequence the
        // candidate of the lowest summed cost is taken.
        let tracked: Vec<(u32, Vec<usize>, Vec<TrackedCandidate>)> = runs
            .into_par_iter()
            .map(|(seq, idx)| {
                let (ws, hy) = &seq_info[&seq];
                let inputs: Vec<&FrameInput> = idx.iter().map(|&i| &first[i]).collect();
                let outs = ws
                    .par_iter()
                    .map(|&w| self.track(&inputs, *hy, bottom, w, width as f32))
                    .collect();
                (seq, idx, outs)
            })
            .collect();
        let best = best_candidates(&tracked, &seq_info);
        let tracked: Vec<(Vec<usize>, Vec<FrameOutput>)> = tracked
            .into_iter()
            .map(|(seq, idx, mut outs)| (idx, outs.swap_remove(best[&seq]).0))
            .collect();
        for (idx, out) in tracked {
            for (i, o) in idx.into_iter().zip(out) {
                raw[i].left = o.left;
                raw[i].right = o.right;
                priors[i] = o.prior;
            }
        }
    }

    /// Per sequence of `frames`: the candidate lane widths at the bottom row (one but in the
    /// adaptive mode; `None` when too few frames measure it) and the horizon, from the first
    /// pass `first`.
    fn sequence_widths(
        &self,
        frames: &[(u32, &[u8])],
        first: &[FrameInput],
        width: u32,
        height: u32,
    ) -> HashMap<u32, SequenceWidths> {
        let bottom = height as f32 - 0.5;
        let med = upper_median;
        let mut seq_info: HashMap<u32, SequenceWidths> = Default::default();
        let (roi_top, _) = self.config().roi.y_range_px(height);
        for &(seq, _) in frames {
            if seq_info.contains_key(&seq) {
                continue;
            }
            let members: Vec<&FrameInput> = frames
                .iter()
                .zip(first)
                .filter(|((s, _), _)| *s == seq)
                .map(|(_, f)| f)
                .collect();
            let hy = self.config().horizon_y.unwrap_or_else(|| {
                med(members
                    .iter()
                    .filter_map(|f| f.left.or(f.right).map(|l| l.horizon_y))
                    .collect())
                .unwrap_or(roi_top - MIN_V - 2.0)
            });
            let widths = |min: usize| -> Vec<f32> {
                members
                    .par_iter()
                    .filter(|f| f.left_inliers.min(f.right_inliers) >= min)
                    .filter_map(|f| self.refit_width(f, hy, bottom, width as f32))
                    .collect()
            };
            let mut w = widths(STRONG_INLIERS);
            if w.len() < 3 {
                w = widths(self.config().min_points);
            }
            // The candidate widths (one but in the adaptive mode), tracked in turn.
            let w: Vec<Option<f32>> = if w.len() < 3 {
                vec![None]
            } else if self.config().mode == DetectionMode::Adaptive {
                width_candidates(w).into_iter().map(Some).collect()
            } else {
                vec![med(w)]
            };
            tracing::debug!(sequence = seq, width_candidates_px = ?w, horizon_y = hy, "lane tracking");
            seq_info.insert(seq, (w, hy));
        }
        seq_info
    }

    /// Detects the lines of the frames `indices` of a prepared `.steer` dataset (its Y planes;
    /// the sequence ids come from the file), in the order given; tracking links a frame to the
    /// one before it in `indices` only when that is the dataset frame just before it.
    pub fn detect_dataset(&self, ds: &SteerDataset, indices: &[usize]) -> Result<SequenceLanes> {
        let m = ds.meta();
        let (w, h) = (m.width, m.height);
        let n = w as usize * h as usize;
        if let Some(&bad) = indices.iter().find(|&&i| i >= ds.len()) {
            return Err(LanesError::InvalidConfig {
                field: "indices",
                value: bad.to_string(),
                reason: "frame index past the end of the dataset",
            });
        }
        let frames: Vec<(u32, &[u8])> = indices
            .iter()
            .map(|&i| {
                let img = ds.image(i);
                // The adaptive mode uses the colour planes too.
                let len = match self.config().mode {
                    crate::DetectionMode::Fixed => n,
                    crate::DetectionMode::Adaptive => 3 * n,
                };
                (ds.sequence_ids()[i], &img[..len.min(img.len())])
            })
            .collect();
        // A frame starts a new track unless the previous frame of its sequence in `indices` is
        // the dataset frame just before it.
        let mut last: std::collections::HashMap<u32, usize> = Default::default();
        let starts: Vec<bool> = indices
            .iter()
            .zip(&frames)
            .map(|(&i, &(seq, _))| {
                let start = last.get(&seq).is_none_or(|&p| p + 1 != i);
                last.insert(seq, i);
                start
            })
            .collect();
        self.detect_linked(&frames, Some(&starts), w, h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn line(x_bottom: f32) -> LaneLine {
        LaneLine::straight([x_bottom, 65.5], [100.0, 0.0])
    }

    #[test]
    fn width_candidates_are_the_clusters_of_per_frame_widths() {
        // The wet left-hand run of seed 72 (rounded): the right width, ≈ 256 px, is one of
        // the clusters (largest first, then by width) but not the median (222 px).
        let w = vec![
            145.0, 184.0, 193.0, 195.0, 204.0, 217.0, 222.0, 224.0, 247.0, 255.0, 256.0, 257.0,
        ];
        assert_eq!(width_candidates(w), vec![222.0, 256.0, 195.0]);
        // Without any cluster of two, every width is a candidate; one cluster gives one.
        assert_eq!(width_candidates(vec![100.0, 200.0]), vec![100.0, 200.0]);
        assert_eq!(
            width_candidates(vec![250.0, 251.0, 252.0, 254.0]),
            vec![252.0]
        );
    }

    #[test]
    fn hampel_median_drops_gross_outliers() {
        // The wet road's widths of seed 31 (rounded): seven fits to puddles, all narrower.
        let w = vec![
            22.1, 23.0, 124.3, 150.5, 153.0, 184.3, 186.0, 230.6, 236.8, 239.8, 242.4, 250.0,
            250.6, 251.5, 251.6, 252.0, 252.0, 252.1, 252.1, 252.4, 252.5, 252.7, 252.8, 253.4,
        ];
        let plain = {
            let mut v = w.clone();
            v.sort_by(f32::total_cmp);
            v[v.len() / 2]
        };
        assert_eq!(plain, 250.6);
        assert_eq!(hampel_median(w), Some(252.0));
        // Tight samples are kept whole (the MAD's floor), empty ones have no median.
        assert_eq!(hampel_median(vec![100.0, 100.0, 100.0, 101.0]), Some(100.0));
        assert_eq!(hampel_median(Vec::new()), None);
    }

    #[test]
    fn fallbacks_use_previous_frame_then_median_and_are_counted() {
        let raw = vec![
            RawLines {
                sequence_id: 0,
                left: Some(line(10.0)),
                right: Some(line(190.0)),
            },
            RawLines {
                sequence_id: 0,
                left: None,
                right: Some(line(190.0)),
            },
            RawLines {
                sequence_id: 1,
                left: None,
                right: None,
            },
            RawLines {
                sequence_id: 0,
                left: Some(line(20.0)),
                right: Some(line(180.0)),
            },
        ];
        let s = resolve_fallbacks(&raw, 200, 66, &Roi::default(), 10);
        assert_eq!(s.lanes[1].left.source, LineSource::PreviousFrame);
        assert_eq!(s.lanes[1].left.line, Some(line(10.0)));
        // Sequence 1 has no previous frame: the medians.
        assert_eq!(s.lanes[2].left.source, LineSource::DatasetMedian);
        assert_eq!(s.lanes[2].right.source, LineSource::DatasetMedian);
        let ml = s.median_left.unwrap();
        assert!((ml.x_at(65.5) - 15.0).abs() < 0.01, "{}", ml.x_at(65.5));
        assert_eq!(s.counts.frames, 4);
        assert_eq!(s.counts.both_detected, 2);
        assert_eq!(s.counts.left.previous_frame, 1);
        assert_eq!(s.counts.left.dataset_median, 1);
        assert_eq!(s.counts.right.dataset_median, 1);
        assert_eq!(s.counts.left.detected, 2);
    }

    #[test]
    fn old_lines_are_not_carried_and_nothing_detected_is_missing() {
        let mut raw = vec![RawLines {
            sequence_id: 0,
            left: Some(line(10.0)),
            right: None,
        }];
        raw.extend((0..3).map(|_| RawLines {
            sequence_id: 0,
            left: None,
            right: None,
        }));
        let s = resolve_fallbacks(&raw, 200, 66, &Roi::default(), 2);
        let src: Vec<LineSource> = s.lanes.iter().map(|l| l.left.source).collect();
        assert_eq!(
            src,
            [
                LineSource::Detected,
                LineSource::PreviousFrame,
                LineSource::PreviousFrame,
                LineSource::DatasetMedian
            ]
        );
        assert!(
            s.lanes
                .iter()
                .all(|l| l.right.source == LineSource::Missing)
        );
        assert_eq!(s.counts.right.missing, 4);
    }
}
