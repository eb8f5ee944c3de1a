//! Train / validation / test assignment by contiguous time blocks.
//!
//! Neighbouring frames of a drive are near-duplicates, so a random split of frames leaks the
//! test set into training. Instead each recording sequence is cut into blocks of `block_s`
//! seconds (from the sequence's first timestamp), and whole blocks are assigned to splits:
//! blocks are visited in time order and each goes to the split that is furthest below its
//! target share of frames so far (ties: train, then val, then test). This is deterministic, keeps
//! every block contiguous, and spreads each split over the whole recording rather than putting
//! all test frames at the end.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};

/// Which split a frame belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "lowercase")]
#[repr(u8)]
pub enum Split {
    /// Training frames.
    Train = 0,
    /// Validation frames (model selection).
    Val = 1,
    /// Held-out test frames.
    Test = 2,
}

impl Split {
    /// All splits in order.
    pub const ALL: [Split; 3] = [Split::Train, Split::Val, Split::Test];

    /// The split of a stored byte.
    pub fn from_u8(b: u8) -> Option<Split> {
        match b {
            0 => Some(Split::Train),
            1 => Some(Split::Val),
            2 => Some(Split::Test),
            _ => None,
        }
    }

    /// Lower-case name (`train`, `val`, `test`).
    pub fn name(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Val => "val",
            Split::Test => "test",
        }
    }
}

impl std::str::FromStr for Split {
    type Err = DataError;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "train" => Ok(Split::Train),
            "val" | "validation" => Ok(Split::Val),
            "test" => Ok(Split::Test),
            _ => Err(DataError::Invalid(format!(
                "unknown split {s:?} (expected train, val or test)"
            ))),
        }
    }
}

/// How frames are split; the default is 70 / 15 / 15 % in 30 s blocks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SplitOptions {
    /// Target shares of train, val and test frames; they sum to 1.
    pub fractions: [f64; 3],
    /// Block length in seconds.
    pub block_s: f64,
}

impl Default for SplitOptions {
    fn default() -> Self {
        Self {
            fractions: [0.7, 0.15, 0.15],
            block_s: 30.0,
        }
    }
}

impl SplitOptions {
    /// Parses `"0.7,0.15,0.15"`.
    pub fn parse_fractions(s: &str) -> Result<[f64; 3]> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let bad = || {
            DataError::option(
                "split.fractions",
                format!("{s:?}"),
                "expected three non-negative numbers summing to 1, e.g. 0.7,0.15,0.15",
            )
        };
        if parts.len() != 3 {
            return Err(bad());
        }
        let mut f = [0.0; 3];
        for (i, p) in parts.iter().enumerate() {
            f[i] = p.parse::<f64>().map_err(|_| bad())?;
            if !f[i].is_finite() || f[i] < 0.0 {
                return Err(bad());
            }
        }
        if (f.iter().sum::<f64>() - 1.0).abs() > 1e-6 {
            return Err(bad());
        }
        Ok(f)
    }

    /// Checks the options.
    pub fn validate(&self) -> Result<()> {
        if !(self.block_s.is_finite() && self.block_s > 0.0) {
            return Err(DataError::option(
                "split.block_s",
                self.block_s,
                "must be a positive number of seconds",
            ));
        }
        let sum: f64 = self.fractions.iter().sum();
        if self.fractions.iter().any(|f| !f.is_finite() || *f < 0.0) || (sum - 1.0).abs() > 1e-6 {
            return Err(DataError::option(
                "split.fractions",
                format!("{:?}", self.fractions),
                "must be non-negative and sum to 1",
            ));
        }
        Ok(())
    }
}

/// The time block of every frame: `(sequence id, ⌊(t − the sequence's first timestamp) /
/// block_s⌋)`, the unit [`assign_splits`] assigns, and the unit a block bootstrap resamples.
///
/// Panics if the slices differ in length.
pub fn time_blocks(timestamps_s: &[f64], sequence_ids: &[u32], block_s: f64) -> Vec<(u32, u64)> {
    assert_eq!(timestamps_s.len(), sequence_ids.len());
    let mut start = std::collections::BTreeMap::<u32, f64>::new();
    for (&t, &s) in timestamps_s.iter().zip(sequence_ids) {
        let e = start.entry(s).or_insert(t);
        if t < *e {
            *e = t;
        }
    }
    timestamps_s
        .iter()
        .zip(sequence_ids)
        .map(|(&t, &s)| (s, ((t - start[&s]) / block_s).floor().max(0.0) as u64))
        .collect()
}

/// Assigns each frame to a split by time blocks (see the module docs).
///
/// ```
/// use steerlab_data::split::{Split, SplitOptions, assign_splits};
/// // 100 s at 1 FPS in 10 s blocks: every block lands whole in one split.
/// let t: Vec<f64> = (0..100).map(|i| i as f64).collect();
/// let s = assign_splits(&t, &vec![0; 100], &SplitOptions { fractions: [0.7, 0.15, 0.15], block_s: 10.0 });
/// assert!(s.chunks(10).all(|b| b.iter().all(|x| *x == b[0])));
/// assert_eq!(s.iter().filter(|x| **x == Split::Train).count(), 70);
/// ```
///
/// `timestamps_s[i]` and `sequence_ids[i]` describe frame `i`; frames need not be sorted.
pub fn assign_splits(
    timestamps_s: &[f64],
    sequence_ids: &[u32],
    opts: &SplitOptions,
) -> Vec<Split> {
    let n = timestamps_s.len();
    let block_ids = time_blocks(timestamps_s, sequence_ids, opts.block_s);
    let block_of = |i: usize| block_ids[i];
    // Frames per block, blocks in time order.
    let mut blocks = std::collections::BTreeMap::<(u32, u64), usize>::new();
    for i in 0..n {
        *blocks.entry(block_of(i)).or_default() += 1;
    }
    let mut assigned = [0usize; 3];
    let mut total = 0usize;
    let mut split_of_block = std::collections::BTreeMap::<(u32, u64), Split>::new();
    for (key, size) in blocks {
        total += size;
        let mut best = 0;
        let mut best_deficit = f64::NEG_INFINITY;
        for (k, (&frac, &got)) in opts.fractions.iter().zip(&assigned).enumerate() {
            if frac <= 0.0 {
                continue;
            }
            let deficit = frac * total as f64 - got as f64;
            if deficit > best_deficit + 1e-9 {
                best = k;
                best_deficit = deficit;
            }
        }
        assigned[best] += size;
        split_of_block.insert(key, Split::ALL[best]);
    }
    (0..n).map(|i| split_of_block[&block_of(i)]).collect()
}

/// A seeded random subset (e.g. the images a saliency or lanes analysis looks at) of `samples` of `split_indices` (e.g. the test split's frames), in
/// ascending order, and whether it was clamped: when `samples` exceeds the indices available,
/// all of them are returned and the flag is `true`.
///
/// The choice is a partial Fisher–Yates shuffle driven by ChaCha8 keyed by `seed`, so the same
/// seed and indices give the same subset on every platform.
pub fn sample_indices(split_indices: &[usize], samples: usize, seed: u64) -> (Vec<usize>, bool) {
    let n = split_indices.len();
    if samples >= n {
        let mut all = split_indices.to_vec();
        all.sort_unstable();
        return (all, samples > n);
    }
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(b"saliency");
    let mut rng = ChaCha8Rng::from_seed(key);
    let mut pool = split_indices.to_vec();
    for i in 0..samples {
        let span = (n - i) as u128;
        let j = i + ((rng.next_u64() as u128 * span) >> 64) as usize;
        pool.swap(i, j);
    }
    pool.truncate(samples);
    pool.sort_unstable();
    (pool, false)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_are_contiguous_and_shares_close_to_target() {
        let ts: Vec<f64> = (0..36_000).map(|i| i as f64 / 10.0).collect(); // 1 h at 10 FPS
        let seq = vec![0; ts.len()];
        let opts = SplitOptions::default();
        let s = assign_splits(&ts, &seq, &opts);
        // Every 30 s block has one split.
        for block in s.chunks(300) {
            assert!(block.iter().all(|x| *x == block[0]));
        }
        for (k, split) in Split::ALL.iter().enumerate() {
            let share = s.iter().filter(|x| *x == split).count() as f64 / s.len() as f64;
            assert!(
                (share - opts.fractions[k]).abs() < 0.02,
                "{split:?}: {share}"
            );
        }
        // The test split is spread over the recording, not only at its end.
        let first_test = s.iter().position(|x| *x == Split::Test).unwrap();
        assert!(first_test < s.len() / 4);
    }

    #[test]
    fn deterministic() {
        let ts: Vec<f64> = (0..1000).map(|i| i as f64 * 0.37).collect();
        let seq: Vec<u32> = (0..1000).map(|i| (i / 400) as u32).collect();
        let o = SplitOptions::default();
        assert_eq!(assign_splits(&ts, &seq, &o), assign_splits(&ts, &seq, &o));
    }

    #[test]
    fn parse_fractions_rejects_bad_sums() {
        assert!(SplitOptions::parse_fractions("0.7,0.15,0.15").is_ok());
        assert!(SplitOptions::parse_fractions("0.7,0.2,0.2").is_err());
        assert!(SplitOptions::parse_fractions("0.7,0.3").is_err());
        assert!(SplitOptions::parse_fractions("a,b,c").is_err());
    }
}
