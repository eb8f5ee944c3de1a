//! The label budget's subsets of the target train split ([`crate::BudgetConfig`]): contiguous
//! time blocks, drawn in an order seeded per training seed, nested, the last block truncated.

use sha2::{Digest, Sha256};
use steerlab_data::split::time_blocks;
use steerlab_data::{Split, SteerDataset};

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
