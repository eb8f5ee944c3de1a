//! The label budget: its sizes (`--budget`, [`BudgetSize`]), the `[budget]` table
//! ([`BudgetConfig`]) and its subsets of the target train split: contiguous time blocks, drawn
//! in an order seeded per training seed, nested, the last block truncated.

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use steerlab_data::split::time_blocks;
use steerlab_data::{Split, SteerDataset};
use steerlab_spec::Arch;

use crate::config::ConfigError;
use crate::config::check::ensure;
use crate::strategy::Strategy;

/// One label budget: a number of labelled target train frames, or all of them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(untagged)]
pub enum BudgetSize {
    /// N frames.
    Frames(usize),
    /// The whole target train split (`"all"`).
    All(AllFrames),
}

/// The keyword `"all"` of [`BudgetSize::All`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum AllFrames {
    /// `"all"`.
    #[serde(rename = "all")]
    All,
}

impl BudgetSize {
    /// The whole target train split.
    pub const ALL: BudgetSize = BudgetSize::All(AllFrames::All);

    /// `50` or `all`: the suffix of its run folders (`-b50`, `-ball`) and its label.
    pub fn label(self) -> String {
        match self {
            BudgetSize::Frames(n) => n.to_string(),
            BudgetSize::All(_) => "all".into(),
        }
    }

    /// Its frames of a target train split of `train_frames`, or an error naming both
    /// numbers when it asks for more.
    pub fn frames(self, train_frames: usize) -> Result<usize, String> {
        match self {
            BudgetSize::All(_) => Ok(train_frames),
            BudgetSize::Frames(n) if n <= train_frames => Ok(n),
            BudgetSize::Frames(n) => Err(format!(
                "a label budget of {n} frames is more than the {train_frames} frames of the target train split"
            )),
        }
    }
}

/// Parses `--budget`: comma-separated frame counts and `all`, e.g. `50,150,500,all`.
pub fn parse_budget(s: &str) -> Result<Vec<BudgetSize>, ConfigError> {
    let bad = |reason: String| ConfigError::new("budget.sizes", format!("{s:?}"), reason);
    let mut out = Vec::new();
    for t in s.split(',').map(str::trim) {
        let size = if t == "all" {
            BudgetSize::ALL
        } else {
            BudgetSize::Frames(
                t.parse::<usize>()
                    .map_err(|_| bad(format!("{t:?} is neither a number of frames nor `all`")))?,
            )
        };
        out.push(size);
    }
    check_budget(&out).map_err(bad)?;
    Ok(out)
}

/// Budgets must be at least 2 frames, distinct.
fn check_budget(sizes: &[BudgetSize]) -> Result<(), String> {
    for (i, s) in sizes.iter().enumerate() {
        if let BudgetSize::Frames(n) = s
            && *n < 2
        {
            return Err(format!("a budget of {n} frames is too small (at least 2)"));
        }
        if sizes[..i].contains(s) {
            return Err(format!("the budget {} is repeated", s.label()));
        }
    }
    Ok(())
}

/// The label-budget curve (`[budget]`): every label-using strategy of `strategies` is trained,
/// for every seed and architecture of `archs`, on N labelled frames of the target train
/// split for each N of `sizes`. N counts every target label the run reads: the subsets have no
/// validation frames, so the runs keep their last epoch (`best` = `last`). Every budget trains
/// for the same number of optimiser steps: those of the fine-tuning stage on the whole target
/// train split (⌈train frames / batch⌉ × epochs; joint training: its own, which do not depend
/// on N). The subsets are contiguous time blocks of the target train split (the split's
/// blocks), drawn in an order seeded per training seed, nested (N = 50 ⊂ 150 ⊂ …), the last
/// block truncated to reach N. N = 0 is the source model: plotted from Table I, not trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct BudgetConfig {
    /// The budgets (frames, or `"all"`); empty: no budget curve.
    pub sizes: Vec<BudgetSize>,
    /// The label-using strategies trained at every budget (finetuned, finetuned-flipped,
    /// l2-sp, joint).
    pub strategies: Vec<Strategy>,
    /// Architectures of the curve (those also in the study's `archs`).
    pub archs: Vec<Arch>,
    /// The budget finding's comparison, named before any result: the smallest N at which
    /// `compare[0]` (a budget strategy) has a significantly lower test MSE than `compare[1]`
    /// (a Table I strategy of the study, typically a label-free one), seed-paired.
    pub compare: [Strategy; 2],
}

impl Default for BudgetConfig {
    /// No budget curve.
    fn default() -> Self {
        Self {
            sizes: Vec::new(),
            strategies: vec![Strategy::Finetuned, Strategy::FinetunedFlipped],
            archs: vec![Arch::PilotNet],
            compare: [Strategy::FinetunedFlipped, Strategy::SourceFlipped],
        }
    }
}

impl BudgetConfig {
    /// Checks the sizes, that every strategy uses target labels, and that the comparison's
    /// first strategy is one of them; the first bad one is returned.
    pub fn validate(&self) -> Result<(), ConfigError> {
        check_budget(&self.sizes)
            .map_err(|r| ConfigError::new("budget.sizes", format!("{:?}", self.sizes), r))?;
        for s in &self.strategies {
            ensure(
                s.uses_target_labels() && (s.finetunes() || *s == Strategy::Joint),
                "budget.strategies",
                s,
                "is not a label-using strategy: list finetuned, finetuned-flipped, l2-sp or joint",
            )?;
        }
        ensure(
            self.sizes.is_empty() || self.strategies.contains(&self.compare[0]),
            "budget.compare",
            self.compare[0],
            "the first strategy of the comparison must be one of budget.strategies",
        )
    }
}

/// The target train split's frames grouped by time block (the split's own blocks of
/// `block_s` seconds per sequence), blocks and frames in time order.
pub fn train_blocks(target: &SteerDataset) -> Vec<Vec<usize>> {
    let keys = time_blocks(
        target.timestamps_s(),
        target.sequence_ids(),
        target.meta().split.block_s,
    );
    let mut blocks: Vec<Vec<usize>> = Vec::new();
    let mut last = None;
    for i in target.indices(Split::Train) {
        if last != Some(keys[i]) {
            blocks.push(Vec::new());
            last = Some(keys[i]);
        }
        blocks.last_mut().expect("pushed above").push(i);
    }
    blocks
}

/// The order in which seed `seed` draws `blocks` blocks: a permutation sorted by the SHA-256
/// of `"steerlab budget" ‖ le64(seed) ‖ le64(block)`, the same on every platform.
pub fn block_order(blocks: usize, seed: u64) -> Vec<usize> {
    let key = |b: usize| {
        let mut h = Sha256::new();
        h.update(b"steerlab budget");
        h.update(seed.to_le_bytes());
        h.update((b as u64).to_le_bytes());
        h.finalize().to_vec()
    };
    let mut order: Vec<usize> = (0..blocks).collect();
    order.sort_by_cached_key(|&b| key(b));
    order
}

/// The first `n` frames of the blocks taken in `order` (each block's frames in time order, the
/// last block truncated), sorted by index: so the subsets of one order are nested. `n` must
/// not exceed the frames of the blocks.
pub fn nested_subset(blocks: &[Vec<usize>], order: &[usize], n: usize) -> Vec<usize> {
    let mut out: Vec<usize> = order
        .iter()
        .flat_map(|&b| blocks[b].iter().copied())
        .take(n)
        .collect();
    out.sort_unstable();
    out
}

/// A `--budget` list ([`parse_budget`]); the error is the reason alone (the flag names itself).
#[derive(Debug, Clone, PartialEq)]
pub struct BudgetList(pub Vec<BudgetSize>);

impl std::str::FromStr for BudgetList {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        parse_budget(s).map(BudgetList).map_err(|e| e.reason)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subsets_are_nested_contiguous_blocks_drawn_per_seed() {
        let blocks: Vec<Vec<usize>> = (0..6).map(|b| (b * 10..b * 10 + 10).collect()).collect();
        let order = block_order(blocks.len(), 1);
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..6).collect::<Vec<_>>(), "a permutation");
        assert_ne!(order, block_order(6, 2), "each seed its own order");
        assert_eq!(order, block_order(6, 1), "deterministic");
        let small = nested_subset(&blocks, &order, 15);
        let large = nested_subset(&blocks, &order, 35);
        assert_eq!(small.len(), 15);
        assert!(small.iter().all(|i| large.contains(i)), "nested");
        // One whole block and the first half of the next, in time order.
        let whole = &blocks[order[0]];
        assert!(whole.iter().all(|i| small.contains(i)));
        let part: Vec<usize> = small
            .iter()
            .copied()
            .filter(|i| !whole.contains(i))
            .collect();
        assert_eq!(part, blocks[order[1]][..5]);
        assert_eq!(nested_subset(&blocks, &order, 60).len(), 60);
    }
}
