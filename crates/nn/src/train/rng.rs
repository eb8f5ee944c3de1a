//! The run's randomness: ChaCha8 generators keyed by `(seed, epoch, purpose, batch)`, the
//! shuffles and the batch choices drawn from them (see the module docs of [`super`]).

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};

use super::TrainConfig;
use crate::data::BatchItem;

/// The RNG scheme recorded in checkpoints (see the module docs).
pub(super) const RNG_SCHEME: &str =
    "chacha8 key = le64(seed) | le64(epoch) | le64(purpose) | le64(batch)";
pub(super) const PURPOSE_ORDER: u64 = 0;
const PURPOSE_AUGMENT: u64 = 1;
pub(super) const PURPOSE_TORCH: u64 = 2;
pub(super) const PURPOSE_TARGET_ORDER: u64 = 3;
pub(super) const PURPOSE_CLASSIFIER: u64 = 4;

/// Positions `start..start + count` of the stream of `train`: the concatenation of its
/// shuffles, cycle `c` shuffled with the generator of `(seed, c, purpose, 0)`.
pub(super) fn stream_items(
    train: &[usize],
    seed: u64,
    purpose: u64,
    start: u64,
    count: usize,
) -> Vec<usize> {
    let n = train.len() as u64;
    let mut out = Vec::with_capacity(count);
    let mut perm: Vec<usize> = Vec::new();
    let mut cycle = None;
    for pos in start..start + count as u64 {
        let c = pos / n;
        if cycle != Some(c) {
            perm = train.to_vec();
            shuffle(&mut rng_for(seed, c, purpose, 0), &mut perm);
            cycle = Some(c);
        }
        out.push(perm[(pos % n) as usize]);
    }
    out
}

/// The ChaCha8 generator of `(seed, epoch, purpose, batch)` (see the module docs).
fn rng_for(seed: u64, epoch: u64, purpose: u64, batch: u64) -> ChaCha8Rng {
    let mut key = [0u8; 32];
    for (i, w) in [seed, epoch, purpose, batch].into_iter().enumerate() {
        key[i * 8..i * 8 + 8].copy_from_slice(&w.to_le_bytes());
    }
    ChaCha8Rng::from_seed(key)
}

/// A uniform integer in `0..n` (n ≥ 1): Lemire's multiply-and-reject, no bias.
fn below(rng: &mut ChaCha8Rng, n: usize) -> usize {
    let n = n as u64;
    let threshold = n.wrapping_neg() % n;
    loop {
        let m = rng.next_u64() as u128 * n as u128;
        if (m as u64) >= threshold {
            return (m >> 64) as usize;
        }
    }
}

/// Fisher–Yates shuffle of `xs` in place.
fn shuffle<T>(rng: &mut ChaCha8Rng, xs: &mut [T]) {
    for i in (1..xs.len()).rev() {
        xs.swap(i, below(rng, i + 1));
    }
}

/// The training order of `epoch` (from 0): a permutation of `train`.
pub(super) fn epoch_order(train: &[usize], seed: u64, epoch: u64) -> Vec<usize> {
    let mut order = train.to_vec();
    shuffle(&mut rng_for(seed, epoch, PURPOSE_ORDER, 0), &mut order);
    order
}

/// The items of batch `batch` (from 0) of `epoch`: mirrored by `flip`, and with
/// `augment_flip` exactly ⌊n/2⌋ of them (a random choice) mirrored the other way.
pub(super) fn batch_items(
    chunk: &[usize],
    cfg: &TrainConfig,
    epoch: u64,
    batch: u64,
) -> Vec<BatchItem> {
    let mut mirrored = vec![cfg.flip; chunk.len()];
    if cfg.augment_flip {
        let mut pos: Vec<usize> = (0..chunk.len()).collect();
        shuffle(
            &mut rng_for(cfg.seed, epoch, PURPOSE_AUGMENT, batch),
            &mut pos,
        );
        for &p in &pos[..chunk.len() / 2] {
            mirrored[p] = !cfg.flip;
        }
    }
    chunk
        .iter()
        .zip(mirrored)
        .map(|(&index, mirrored)| BatchItem { index, mirrored })
        .collect()
}

/// libtorch's seed for a batch (non-negative i64).
pub(super) fn derived_seed(seed: u64, epoch: u64, purpose: u64, batch: u64) -> i64 {
    (rng_for(seed, epoch, purpose, batch).next_u64() >> 1) as i64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn epoch_order_is_a_seeded_permutation() {
        let train: Vec<usize> = (10..60).collect();
        let a = epoch_order(&train, 1, 0);
        assert_eq!(a, epoch_order(&train, 1, 0));
        assert_ne!(a, epoch_order(&train, 1, 1));
        assert_ne!(a, epoch_order(&train, 2, 0));
        assert_ne!(a, train);
        let mut sorted = a.clone();
        sorted.sort();
        assert_eq!(sorted, train);
    }

    #[test]
    fn augment_flip_mirrors_exactly_half_of_each_batch() {
        let chunk: Vec<usize> = (0..9).collect();
        let mut cfg = TrainConfig {
            augment_flip: true,
            ..TrainConfig::default()
        };
        let items = batch_items(&chunk, &cfg, 0, 0);
        assert_eq!(items.iter().filter(|i| i.mirrored).count(), 4);
        assert_eq!(items, batch_items(&chunk, &cfg, 0, 0));
        assert_ne!(items, batch_items(&chunk, &cfg, 0, 1));
        cfg.flip = true;
        let flipped = batch_items(&chunk, &cfg, 0, 0);
        assert_eq!(flipped.iter().filter(|i| i.mirrored).count(), 5);
        assert!(
            items
                .iter()
                .zip(&flipped)
                .all(|(a, b)| a.mirrored != b.mirrored)
        );
        cfg.augment_flip = false;
        assert!(batch_items(&chunk, &cfg, 3, 3).iter().all(|i| i.mirrored));
    }
}
