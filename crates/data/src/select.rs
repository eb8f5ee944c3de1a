//! Frame selection by steering variation: a deterministic choice of `count` frames whose
//! steering distribution is as flat as the data allows, no two closer than a minimum gap.
//!
//! The paper picked 30,000 frames from 5 h of 26 FPS highway video "based on the steer variation
//! and not on the frame sequence": taking every n-th frame would keep the distribution of the
//! drive, which is mostly straight road (angles near 0°), and a model trained on it learns to
//! drive straight. Flattening the distribution keeps every curve and drops straight road.
//!
//! # Algorithm
//!
//! 1. **Bins.** Steering angles are binned symmetrically about 0 with
//!    [`SelectOptions::bins`] equal bins of a nice width covering the largest |angle|
//!    ([`Histogram::symmetric_for`]; odd counts give straight driving a bin of its own). When the
//!    largest |angle| is more than twice the 99th percentile of |angle| (a few outliers, e.g. a
//!    U-turn), the uniform bins cover the 99th percentile instead and two open outer bins reach
//!    to the largest |angle|, so outliers do not make the bins so wide that all highway driving
//!    falls into the centre bin.
//! 2. **Gap.** Two frames *conflict* when they belong to the same sequence and their timestamps
//!    differ by less than `min_gap_s` (less 1 µs, so that 10 FPS timestamps such as 0.2 and
//!    0.30000000000000004 are 0.1 s apart); frames of different sequences never conflict. The
//!    largest conflict-free set has a size computable exactly: greedily keeping frames
//!    earliest-first per sequence is optimal in one dimension (interval scheduling). That size is
//!    [`Selection::max_possible`]; asking for more is an error.
//! 3. **Quotas by water-filling.** Each bin's capacity is the greedy maximum of its own frames.
//!    Quotas are `min(capacity, L)` for the level `L` at which they sum to `count`: rare bins
//!    (large angles) are taken whole, common bins (near 0) are capped at a common level. Integer
//!    rounding gives the last few frames to the rarest capped bins.
//! 4. **Picking.** Bins are processed rarest first, so curves win conflicts against straight
//!    road. A bin with `m` candidate frames (time order) and quota `q` is cut into `q` equal
//!    windows of consecutive frames; from each window the frame nearest its middle that conflicts
//!    with no frame picked so far is taken, which spreads the picks evenly in time.
//! 5. **Redistribution.** A bin may fall short of its quota when its frames conflict with frames
//!    of other bins. Then the capacities are recomputed from the frames still free (not picked,
//!    conflicting with nothing picked), the quotas are water-filled again for the total `count`,
//!    and each bin picks its extra frames among its free ones; this repeats while it makes
//!    progress (at most 32 rounds).
//! 6. **Fallback.** If that still falls short (possible near `max_possible`), the selection is
//!    redone inside the greedy maximal set of step 2: any subset of it respects the gap, so
//!    water-filling and picking evenly inside it always yields exactly `count` frames.
//!
//! Everything is sorted with total orders and index tie-breaks, so the result is deterministic.
//! The cost is `O(n log n)` per round for `n` frames (sorting, plus an ordered set of the picked
//! frames for the conflict checks); 500,000 frames take well under a second in release builds.
//!
//! ## Reference
//!
//! The paper's selection of 30,000 diverse frames by steering variation: "Saliency-Guided
//! Domain Adaptation for Left-Hand Driving in Autonomous Steering", arXiv:2511.01223.

use std::collections::BTreeSet;

use crate::error::{DataError, Result};
use crate::histogram::{Histogram, symmetric_edges};

/// Tolerance on the minimum gap, seconds, for rounding errors in timestamps.
const GAP_TOLERANCE_S: f64 = 1e-6;
/// Quantile of |steering| the uniform bins cover when there are outliers.
const TAIL_QUANTILE: f64 = 0.99;
/// Most redistribution rounds before falling back.
const MAX_ROUNDS: usize = 32;

/// Options of [`select_by_steering_variation`].
#[derive(Debug, Clone, PartialEq)]
pub struct SelectOptions {
    /// Number of frames to pick (at least 1).
    pub count: usize,
    /// Smallest time between two picked frames of one sequence, seconds (≥ 0; default 0.1).
    pub min_gap_s: f64,
    /// Number of steering bins flattened (≥ 1, default 21; odd keeps 0° in a bin of its own).
    pub bins: usize,
}

impl Default for SelectOptions {
    /// 30,000 frames (the paper's count), 0.1 s gap, 21 bins.
    fn default() -> Self {
        Self {
            count: 30_000,
            min_gap_s: 0.1,
            bins: 21,
        }
    }
}

/// The frames picked by [`select_by_steering_variation`].
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// Indices of the picked frames into the input slices, ascending.
    pub indices: Vec<usize>,
    /// Steering histogram (degrees) of all input frames, over the selection bins.
    pub before: Histogram,
    /// Steering histogram (degrees) of the picked frames, same edges as `before`.
    pub after: Histogram,
    /// Largest number of frames that can be picked under the gap.
    pub max_possible: usize,
}

/// Picks `opts.count` frames that flatten the steering distribution; see the module docs.
///
/// Frame `i` has steering angle `steering_deg[i]` (degrees, positive = left), time
/// `timestamps_s[i]` (seconds) and sequence `sequence_ids[i]`; frames need not be sorted.
///
/// # Errors
///
/// [`DataError::Invalid`] when `count` is 0 or larger than [`Selection::max_possible`] (the
/// message says how many can be picked), the slices differ in length, a steering angle or
/// timestamp is not finite (naming the frame and value), `min_gap_s` is negative or NaN, or
/// `bins` is 0.
pub fn select_by_steering_variation(
    steering_deg: &[f32],
    timestamps_s: &[f64],
    sequence_ids: &[u32],
    opts: &SelectOptions,
) -> Result<Selection> {
    validate(steering_deg, timestamps_s, sequence_ids, opts)?;
    let n = steering_deg.len();
    let count = opts.count;

    let (order, gap) = ranked(timestamps_s, sequence_ids, opts.min_gap_s);
    let all = gap.greedy(0..n);
    let max_possible = all.len();
    if count > max_possible {
        return Err(DataError::option(
            "select.count",
            count,
            format!(
                "at most {max_possible} frames can be picked with select.min_gap_s = {} (from {n} frames)",
                opts.min_gap_s
            ),
        ));
    }

    let before = Histogram::new(steering_deg, selection_edges(steering_deg, opts.bins))?;
    let bins = RankBins {
        steering_deg,
        order: &order,
        hist: &before,
    };
    let picked = fill_bins(&gap, &bins, n, count);
    let ranks: Vec<usize> = if picked.len() == count {
        picked.into_iter().collect()
    } else {
        tracing::info!(
            picked = picked.len(),
            count,
            max_possible,
            "steering bins could not be filled under the gap; selecting inside the greedy maximal set"
        );
        within_greedy(&all, &bins, count)
    };
    let mut indices: Vec<usize> = ranks.into_iter().map(|r| order[r]).collect();
    indices.sort_unstable();
    let picked: Vec<f32> = indices.iter().map(|&i| steering_deg[i]).collect();
    let after = Histogram::new(&picked, before.edges_deg.clone())?;
    tracing::info!(
        picked = indices.len(),
        from = n,
        max_possible,
        "selected frames by steering variation"
    );
    Ok(Selection {
        indices,
        before,
        after,
        max_possible,
    })
}

/// The frame of each rank (rank r is the r-th frame in (sequence, time, index) order) and
/// the gap between ranks.
fn ranked(timestamps_s: &[f64], sequence_ids: &[u32], min_gap_s: f64) -> (Vec<usize>, Gap) {
    let order = crate::resample::sequence_time_order(timestamps_s, sequence_ids);
    let gap = Gap {
        seq: order.iter().map(|&i| sequence_ids[i]).collect(),
        t: order.iter().map(|&i| timestamps_s[i]).collect(),
        min_s: min_gap_s - GAP_TOLERANCE_S,
    };
    (order, gap)
}

/// The selection bin of each rank: its frame's steering bin, out-of-range angles in the
/// outermost bins.
struct RankBins<'a> {
    steering_deg: &'a [f32],
    /// Frame of each rank.
    order: &'a [usize],
    /// The histogram of all frames over the selection bins.
    hist: &'a Histogram,
}

impl RankBins<'_> {
    fn count(&self) -> usize {
        self.hist.bins()
    }

    fn of(&self, r: usize) -> usize {
        let v = self.steering_deg[self.order[r]];
        self.hist
            .bin_of(v)
            .unwrap_or(if v < self.hist.edges_deg[0] {
                0
            } else {
                self.count() - 1
            })
    }
}

/// Steps 3 to 5 of the module docs over the `n` ranks: quotas water-filled, bins picked
/// rarest first, again while rounds make progress; the ranks picked (maybe fewer than
/// `count`).
fn fill_bins(gap: &Gap, bins: &RankBins<'_>, n: usize, count: usize) -> BTreeSet<usize> {
    let nbins = bins.count();
    let mut by_bin: Vec<Vec<usize>> = vec![Vec::new(); nbins];
    for r in 0..n {
        by_bin[bins.of(r)].push(r);
    }
    let mut picker = Picker {
        gap,
        picked: BTreeSet::new(),
    };
    let mut picked_in = vec![0usize; nbins];
    for round in 0..MAX_ROUNDS {
        if picker.picked.len() >= count {
            break;
        }
        let free: Vec<Vec<usize>> = by_bin
            .iter()
            .map(|l| {
                l.iter()
                    .copied()
                    .filter(|&r| !picker.conflicts(r))
                    .collect()
            })
            .collect();
        let caps: Vec<usize> = free
            .iter()
            .zip(&picked_in)
            .map(|(f, &p)| p + gap.greedy(f.iter().copied()).len())
            .collect();
        let quotas = water_fill(&caps, count);
        let mut progress = 0;
        for b in rarest_first(&caps) {
            let want = quotas[b].saturating_sub(picked_in[b]);
            let got = picker.pick_spread(&free[b], want);
            picked_in[b] += got;
            progress += got;
        }
        tracing::debug!(
            round,
            picked = picker.picked.len(),
            count,
            "frame selection round"
        );
        if progress == 0 {
            break;
        }
    }
    picker.picked
}

/// Step 6 of the module docs: `count` ranks spread by water-filled quotas inside the greedy
/// maximal set `all`.
fn within_greedy(all: &[usize], bins: &RankBins<'_>, count: usize) -> Vec<usize> {
    let mut in_bin: Vec<Vec<usize>> = vec![Vec::new(); bins.count()];
    for &r in all {
        in_bin[bins.of(r)].push(r);
    }
    let caps: Vec<usize> = in_bin.iter().map(Vec::len).collect();
    let quotas = water_fill(&caps, count);
    in_bin
        .iter()
        .zip(&quotas)
        .flat_map(|(list, &q)| spread(list.len(), q).map(|j| list[j]))
        .collect()
}

fn validate(steering: &[f32], ts: &[f64], seq: &[u32], opts: &SelectOptions) -> Result<()> {
    let bad = |m: String| Err(DataError::Invalid(m));
    if opts.count == 0 {
        return Err(DataError::option(
            "select.count",
            0,
            "must pick at least 1 frame",
        ));
    }
    if steering.len() != ts.len() || steering.len() != seq.len() {
        return bad(format!(
            "frame selection: {} steering angles, {} timestamps and {} sequence ids (must be equal)",
            steering.len(),
            ts.len(),
            seq.len()
        ));
    }
    if !(opts.min_gap_s >= 0.0 && opts.min_gap_s.is_finite()) {
        return Err(DataError::option(
            "select.min_gap_s",
            opts.min_gap_s,
            "must be a non-negative number of seconds",
        ));
    }
    if opts.bins == 0 {
        return Err(DataError::option(
            "select.bins",
            0,
            "frame selection needs at least 1 steering bin",
        ));
    }
    if let Some(i) = steering.iter().position(|v| !v.is_finite()) {
        return bad(format!(
            "frame {i}: steering_deg {} is not a finite number",
            steering[i]
        ));
    }
    if let Some(i) = ts.iter().position(|v| !v.is_finite()) {
        return bad(format!(
            "frame {i}: timestamp_s {} is not a finite number",
            ts[i]
        ));
    }
    Ok(())
}

/// Bin edges of the selection (module docs, step 1).
fn selection_edges(steering: &[f32], bins: usize) -> Vec<f32> {
    let max_abs = steering.iter().fold(0.0f64, |m, v| m.max(v.abs() as f64));
    if bins >= 3 && !steering.is_empty() {
        let mut a: Vec<f32> = steering.iter().map(|v| v.abs()).collect();
        let k = ((a.len() - 1) as f64 * TAIL_QUANTILE).round() as usize;
        let (_, q, _) = a.select_nth_unstable_by(k, f32::total_cmp);
        let inner = symmetric_edges(*q as f64, bins - 2);
        let extent = *inner.last().unwrap_or(&0.0) as f64;
        if *q > 0.0 && max_abs > 2.0 * extent {
            let mut e = Vec::with_capacity(bins + 1);
            e.push(-(max_abs as f32));
            e.extend(inner);
            e.push(max_abs as f32);
            return e;
        }
    }
    symmetric_edges(max_abs, bins)
}

/// The conflict relation over frames in rank order.
struct Gap {
    seq: Vec<u32>,
    t: Vec<f64>,
    /// `min_gap_s` less the tolerance; frames closer than this conflict.
    min_s: f64,
}

impl Gap {
    /// Whether ranks `a <= b` conflict.
    fn close(&self, a: usize, b: usize) -> bool {
        self.seq[a] == self.seq[b] && self.t[b] - self.t[a] < self.min_s
    }

    /// The greedy earliest-first conflict-free subset of `ranks` (ascending): the largest one.
    fn greedy(&self, ranks: impl Iterator<Item = usize>) -> Vec<usize> {
        let mut out: Vec<usize> = Vec::new();
        for r in ranks {
            if out.last().is_none_or(|&l| !self.close(l, r)) {
                out.push(r);
            }
        }
        out
    }
}

/// Frames picked so far, by rank.
struct Picker<'a> {
    gap: &'a Gap,
    picked: BTreeSet<usize>,
}

impl Picker<'_> {
    /// Whether rank `r` is picked or conflicts with a picked frame. The nearest picked frames in
    /// rank order are the nearest in time within the sequence, so two look-ups suffice.
    fn conflicts(&self, r: usize) -> bool {
        if self.picked.contains(&r) {
            return true;
        }
        let before = self.picked.range(..r).next_back();
        let after = self.picked.range(r + 1..).next();
        before.is_some_and(|&p| self.gap.close(p, r))
            || after.is_some_and(|&s| self.gap.close(r, s))
    }

    /// Picks up to `quota` frames of `list` (ranks ascending), one per window, each the free
    /// frame nearest its window's middle; returns how many were picked.
    fn pick_spread(&mut self, list: &[usize], quota: usize) -> usize {
        let m = list.len();
        let q = quota.min(m);
        let mut got = 0;
        for k in 0..q {
            let (a, b) = (k * m / q, (k + 1) * m / q);
            let mid = a + (b - a) / 2;
            let found = (0..=(b - a)).find_map(|d| {
                [Some(mid + d), mid.checked_sub(d).filter(|_| d > 0)]
                    .into_iter()
                    .flatten()
                    .filter(|&j| j >= a && j < b)
                    .find(|&j| !self.conflicts(list[j]))
            });
            if let Some(j) = found {
                self.picked.insert(list[j]);
                got += 1;
            }
        }
        got
    }
}

/// Positions of `q` frames spread evenly over `m` (the middle of each of `q` equal windows).
fn spread(m: usize, q: usize) -> impl Iterator<Item = usize> {
    let q = q.min(m);
    (0..q).map(move |k| {
        let (a, b) = (k * m / q, (k + 1) * m / q);
        a + (b - a) / 2
    })
}

/// Bins by capacity ascending, ties by bin index.
fn rarest_first(caps: &[usize]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..caps.len()).collect();
    idx.sort_by_key(|&b| (caps[b], b));
    idx
}

/// Quotas `min(cap, L)` summing to `total` (or to the sum of `caps` when that is smaller); the
/// remainder of the integer level goes one each to the rarest capped bins.
fn water_fill(caps: &[usize], total: usize) -> Vec<usize> {
    let idx = rarest_first(caps);
    let mut q = vec![0; caps.len()];
    let mut remaining = total;
    for (i, &b) in idx.iter().enumerate() {
        let left = idx.len() - i;
        let share = remaining / left;
        if caps[b] <= share {
            q[b] = caps[b];
            remaining -= caps[b];
        } else {
            // Every bin left has capacity > share (sorted), so share + 1 fits.
            let extra = remaining - share * left;
            for (j, &c) in idx[i..].iter().enumerate() {
                q[c] = share + usize::from(j < extra);
            }
            break;
        }
    }
    q
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A small deterministic generator (xorshift64*), to build inputs without extra crates.
    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 ^= self.0 >> 12;
            self.0 ^= self.0 << 25;
            self.0 ^= self.0 >> 27;
            (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        }
    }

    /// Mostly-straight highway driving at 26 FPS with occasional curves: noise of ±0.5° plus,
    /// about 15% of the time, smooth bumps of 3–40° lasting 2–8 s.
    fn highway(seconds: f64, sequences: u32, seed: u64) -> (Vec<f32>, Vec<f64>, Vec<u32>) {
        let mut rng = Rng(seed | 1);
        let (mut st, mut ts, mut sq) = (Vec::new(), Vec::new(), Vec::new());
        for s in 0..sequences {
            let frames = (seconds * 26.0) as usize;
            let mut curve_left = 0usize;
            let (mut amp, mut len) = (0.0, 1usize);
            for i in 0..frames {
                if curve_left == 0 && rng.next() < 0.15 / (5.0 * 26.0) {
                    len = (26.0 * (2.0 + 6.0 * rng.next())) as usize;
                    curve_left = len;
                    amp = (3.0 + 37.0 * rng.next()) * if rng.next() < 0.5 { -1.0 } else { 1.0 };
                }
                let mut v = (rng.next() - 0.5) as f32;
                if curve_left > 0 {
                    let x = (len - curve_left) as f64 / len as f64;
                    v += (amp * (std::f64::consts::PI * x).sin()) as f32;
                    curve_left -= 1;
                }
                st.push(v);
                ts.push(100.0 * s as f64 + i as f64 / 26.0);
                sq.push(s);
            }
        }
        (st, ts, sq)
    }

    fn near_zero_share(v: impl Iterator<Item = f32>) -> f64 {
        let (mut z, mut n) = (0usize, 0usize);
        for x in v {
            n += 1;
            z += usize::from(x.abs() < 1.0);
        }
        z as f64 / n as f64
    }

    /// Checks count, order, uniqueness and the gap.
    fn check_selection(sel: &Selection, ts: &[f64], sq: &[u32], count: usize, gap: f64) {
        assert_eq!(sel.indices.len(), count);
        assert!(
            sel.indices.windows(2).all(|w| w[0] < w[1]),
            "ascending, unique"
        );
        let mut by: Vec<(u32, f64)> = sel.indices.iter().map(|&i| (sq[i], ts[i])).collect();
        by.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        for w in by.windows(2) {
            if w[0].0 == w[1].0 {
                assert!(
                    w[1].1 - w[0].1 >= gap - GAP_TOLERANCE_S,
                    "frames at {} and {} of sequence {} are closer than {gap}",
                    w[0].1,
                    w[1].1,
                    w[0].0
                );
            }
        }
    }

    #[test]
    fn flattens_mostly_straight_driving() {
        let (st, ts, sq) = highway(600.0, 3, 7);
        let opts = SelectOptions {
            count: 1500,
            ..SelectOptions::default()
        };
        let sel = select_by_steering_variation(&st, &ts, &sq, &opts).unwrap();
        check_selection(&sel, &ts, &sq, 1500, 0.1);
        let before = near_zero_share(st.iter().copied());
        let after = near_zero_share(sel.indices.iter().map(|&i| st[i]));
        assert!(before > 0.5, "input is mostly straight: {before}");
        assert!(after < before / 3.0, "near-zero share {before} -> {after}");
        // Large angles are kept: the picks reach the tails of the input.
        let max_in = st.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let max_out = sel.indices.iter().fold(0.0f32, |m, &i| m.max(st[i].abs()));
        assert!(max_out > 0.9 * max_in, "{max_out} vs {max_in}");
        assert_eq!(sel.before.total(), st.len());
        assert_eq!(sel.after.total(), 1500);
        assert_eq!(sel.before.edges_deg, sel.after.edges_deg);
    }

    #[test]
    fn rare_bins_are_taken_whole() {
        // 1000 straight frames 1 s apart plus 20 large angles between them.
        let mut st = vec![0.0f32; 1000];
        let mut ts: Vec<f64> = (0..1000).map(|i| i as f64).collect();
        for k in 0..20 {
            st.push(if k % 2 == 0 { 25.0 } else { -25.0 });
            ts.push(k as f64 * 50.0 + 0.5);
        }
        let sq = vec![0; st.len()];
        let opts = SelectOptions {
            count: 100,
            min_gap_s: 0.1,
            bins: 11,
        };
        let sel = select_by_steering_variation(&st, &ts, &sq, &opts).unwrap();
        check_selection(&sel, &ts, &sq, 100, 0.1);
        assert_eq!(sel.indices.iter().filter(|&&i| st[i] != 0.0).count(), 20);
        // Straight frames are spread over the drive, not taken from its start.
        let straight: Vec<f64> = sel
            .indices
            .iter()
            .filter(|&&i| st[i] == 0.0)
            .map(|&i| ts[i])
            .collect();
        assert!(straight[0] < 50.0 && *straight.last().unwrap() > 950.0);
    }

    #[test]
    fn deterministic() {
        let (st, ts, sq) = highway(120.0, 2, 3);
        let opts = SelectOptions {
            count: 1000,
            ..SelectOptions::default()
        };
        let a = select_by_steering_variation(&st, &ts, &sq, &opts).unwrap();
        let b = select_by_steering_variation(&st, &ts, &sq, &opts).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn exact_maximum_and_error_message() {
        // 26 FPS, 0.1 s gap: every third frame (3/26 s = 0.115 s; 2/26 s = 0.077 s).
        let n = 2000;
        let ts: Vec<f64> = (0..n).map(|i| i as f64 / 26.0).collect();
        let st: Vec<f32> = (0..n).map(|i| ((i as f32) * 0.01).sin() * 20.0).collect();
        let sq = vec![0u32; n];
        let max = n.div_ceil(3);
        let opts = |count| SelectOptions {
            count,
            ..SelectOptions::default()
        };
        let e = select_by_steering_variation(&st, &ts, &sq, &opts(5000)).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "select.count = 5000: at most {max} frames can be picked with select.min_gap_s = 0.1 (from 2000 frames)"
            )
        );
        assert!(select_by_steering_variation(&st, &ts, &sq, &opts(max + 1)).is_err());
        // Exactly the maximum always succeeds.
        let sel = select_by_steering_variation(&st, &ts, &sq, &opts(max)).unwrap();
        assert_eq!(sel.max_possible, max);
        check_selection(&sel, &ts, &sq, max, 0.1);
    }

    #[test]
    fn ten_fps_timestamps_are_a_gap_apart() {
        // 0.30000000000000004 - 0.2 and 0.3 - 0.2 both count as 0.1 s.
        let ts: Vec<f64> = (0..100).map(|i| i as f64 * 0.1).collect();
        let st = vec![0.0f32; 100];
        let sq = vec![0u32; 100];
        let opts = SelectOptions {
            count: 100,
            ..SelectOptions::default()
        };
        let sel = select_by_steering_variation(&st, &ts, &sq, &opts).unwrap();
        assert_eq!(sel.max_possible, 100);
    }

    #[test]
    fn sequences_do_not_conflict() {
        // Two sequences with the same timestamps: each allows 10 frames 1 s apart.
        let ts: Vec<f64> = (0..20).map(|i| (i % 10) as f64).collect();
        let sq: Vec<u32> = (0..20).map(|i| i / 10).collect();
        let st: Vec<f32> = (0..20).map(|i| i as f32).collect();
        let opts = SelectOptions {
            count: 20,
            min_gap_s: 1.0,
            bins: 5,
        };
        let sel = select_by_steering_variation(&st, &ts, &sq, &opts).unwrap();
        assert_eq!(sel.indices, (0..20).collect::<Vec<_>>());
    }

    #[test]
    fn bad_input_errors_name_the_value() {
        let st = [0.0f32, 1.0, f32::NAN];
        let ts = [0.0, 1.0, 2.0];
        let sq = [0u32; 3];
        let o = |count, min_gap_s| SelectOptions {
            count,
            min_gap_s,
            bins: 5,
        };
        let msg = |r: Result<Selection>| r.unwrap_err().to_string();
        assert!(
            msg(select_by_steering_variation(&st, &ts, &sq, &o(1, 0.1)))
                .contains("frame 2: steering_deg NaN")
        );
        let st = [0.0f32; 3];
        let ts_nan = [0.0, f64::INFINITY, 2.0];
        assert!(
            msg(select_by_steering_variation(&st, &ts_nan, &sq, &o(1, 0.1)))
                .contains("frame 1: timestamp_s inf")
        );
        assert!(
            msg(select_by_steering_variation(&st, &ts, &sq, &o(0, 0.1)))
                .contains("select.count = 0")
        );
        assert!(
            msg(select_by_steering_variation(&st, &ts, &sq, &o(1, -1.0)))
                .contains("select.min_gap_s = -1")
        );
        assert!(
            msg(select_by_steering_variation(&st, &ts, &sq, &o(1, f64::NAN)))
                .contains("select.min_gap_s = NaN")
        );
        assert!(
            msg(select_by_steering_variation(&st, &ts[..2], &sq, &o(1, 0.1)))
                .contains("3 steering angles, 2 timestamps")
        );
        assert!(
            msg(select_by_steering_variation(&[], &[], &[], &o(1, 0.1)))
                .contains("at most 0 frames")
        );
        let mut zero_bins = o(1, 0.1);
        zero_bins.bins = 0;
        assert!(select_by_steering_variation(&st, &ts, &sq, &zero_bins).is_err());
    }

    #[test]
    fn outliers_get_open_outer_bins() {
        let mut st: Vec<f32> = (0..1000).map(|i| ((i as f32) * 0.1).sin() * 10.0).collect();
        st.push(450.0);
        let e = selection_edges(&st, 21);
        assert_eq!(e.len(), 22);
        assert_eq!((e[0], e[21]), (-450.0, 450.0));
        assert!(e[20] < 20.0, "inner bins cover the 99th percentile: {e:?}");
    }

    #[test]
    fn water_fill_caps_common_bins() {
        assert_eq!(water_fill(&[2, 100, 5, 100], 50), vec![2, 22, 5, 21]);
        assert_eq!(water_fill(&[2, 3], 10), vec![2, 3]);
        assert_eq!(water_fill(&[], 10), Vec::<usize>::new());
    }

    #[test]
    fn half_a_million_frames_are_fast() {
        let (st, ts, sq) = highway(19_300.0, 1, 11); // 501,800 frames
        let t0 = std::time::Instant::now();
        let opts = SelectOptions::default();
        let sel = select_by_steering_variation(&st, &ts, &sq, &opts).unwrap();
        assert_eq!(sel.indices.len(), 30_000);
        // O(n log n): about a second even at the test profile's opt-level 1.
        assert!(t0.elapsed().as_secs() < 30, "{:?}", t0.elapsed());
    }

    proptest! {
        #[test]
        fn never_picks_two_frames_closer_than_the_gap(
            frames in proptest::collection::vec((0.0f64..0.2, 0u32..3, -50.0f32..50.0), 1..300),
            gap_choice in 0usize..4,
            frac in 0.0f64..=1.0,
            bins in 1usize..25,
        ) {
            let gap = [0.0, 0.05, 0.1, 0.3][gap_choice];
            // Time increments per sequence (0 allowed: duplicate timestamps).
            let mut clock = [0.0f64; 3];
            let mut ts = Vec::new();
            let mut sq = Vec::new();
            let mut st = Vec::new();
            for &(dt, s, v) in &frames {
                clock[s as usize] += (dt * 20.0).round() / 100.0; // multiples of 0.01 s
                ts.push(clock[s as usize]);
                sq.push(s);
                st.push(v);
            }
            let probe = select_by_steering_variation(&st, &ts, &sq, &SelectOptions { count: 1, min_gap_s: gap, bins }).unwrap();
            let max = probe.max_possible;
            let count = 1 + ((max - 1) as f64 * frac) as usize;
            let opts = SelectOptions { count, min_gap_s: gap, bins };
            let sel = select_by_steering_variation(&st, &ts, &sq, &opts).unwrap();
            check_selection(&sel, &ts, &sq, count, gap);
            prop_assert_eq!(sel.max_possible, max);
            let over = SelectOptions { count: max + 1, ..opts };
            prop_assert!(select_by_steering_variation(&st, &ts, &sq, &over).is_err());
        }
    }
}
