//! Offline against closed loop, within replicates: does the strategy of lower test MSE also
//! need fewer interventions per km? Compared among the **fine-tuned** strategies only
//! (those that fine-tune on target labels: the source models' far larger MSE and far worse
//! driving would make any association trivial), and **within each replicate** (seed): the
//! replicate is the stratum, and the evidence is how often the models of one replicate are
//! ordered alike by the two measures.
//!
//! The statistic is the stratified Kendall score `S = Σ_s Σ_{i<j} sign(MSE_i − MSE_j) ·
//! sign(ipk_i − ipk_j)` over the replicates `s` and the pairs of strategies `i, j` that both
//! have a model in `s` (ipk: the model's pooled interventions per km); `τ = S / pairs` is
//! +1 when every replicate orders its models alike by both, −1 when oppositely. The
//! stratified permutation test of "no association" permutes the interventions per km among the
//! strategies within each replicate, independently across replicates; its distribution is
//! exact (the replicates' permutation distributions convolved), and the p-value is the
//! two-sided `P(|S*| ≥ |S|)`. With few strategies and replicates the smallest p the design
//! can reach is large (two strategies, three replicates: 2 of 8 permutations reach the
//! extreme, p ≥ 0.25); the sentence states it.

use std::collections::BTreeMap;

use steerlab_spec::Arch;
use steerlab_study::{Results, Strategy};

/// The within-replicate comparison of one architecture's fine-tuned strategies.
#[derive(Debug, Clone, PartialEq)]
pub struct Concordance {
    /// The architecture.
    pub arch: Arch,
    /// The strategies compared (in Table I's order).
    pub strategies: Vec<Strategy>,
    /// Replicates with at least two of them (the strata).
    pub replicates: usize,
    /// Strategy pairs within replicates.
    pub pairs: usize,
    /// Pairs ordered alike by MSE and interventions per km.
    pub concordant: usize,
    /// Pairs ordered oppositely.
    pub discordant: usize,
    /// `S / pairs`.
    pub tau: f64,
    /// The exact two-sided stratified permutation p-value.
    pub p: f64,
    /// The smallest two-sided p-value the design can reach.
    pub min_p: f64,
    /// Permutations (the product over replicates of `k_s!`).
    pub permutations: f64,
    /// Drive routes each model's interventions per km rest on.
    pub routes: usize,
}

/// Strategies of a replicate this test enumerates exactly (8! = 40,320 permutations).
const MAX_STRATEGIES: usize = 8;

/// Every permutation of `0..k` (Heap's algorithm).
fn permutations(k: usize) -> Vec<Vec<usize>> {
    let mut a: Vec<usize> = (0..k).collect();
    let mut out = vec![a.clone()];
    let mut c = vec![0usize; k];
    let mut i = 0;
    while i < k {
        if c[i] < i {
            if i % 2 == 0 {
                a.swap(0, i);
            } else {
                a.swap(c[i], i);
            }
            out.push(a.clone());
            c[i] += 1;
            i = 0;
        } else {
            c[i] = 0;
            i += 1;
        }
    }
    out
}

/// The Kendall score of `x` against `y`: Σ_{i<j} sign(x_i − x_j) · sign(y_i − y_j).
fn score(x: &[f64], y: &[f64]) -> i64 {
    let sign = |v: f64| (v > 0.0) as i64 - (v < 0.0) as i64;
    let mut s = 0;
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            s += sign(x[i] - x[j]) * sign(y[i] - y[j]);
        }
    }
    s
}

/// The within-replicate comparison of `arch`'s fine-tuned strategies (module docs); `None`
/// with fewer than two fine-tuned strategies in every replicate, or without drives.
pub fn concordance(results: &Results, arch: Arch) -> Option<Concordance> {
    let rows: Vec<_> = results
        .rows
        .iter()
        .filter(|r| r.arch == arch && r.strategy.finetunes() && r.strategy.uses_target_labels())
        .collect();
    // Per replicate: (mse, interventions per km) of each strategy that drove.
    let mut strata: BTreeMap<u64, Vec<(f64, f64)>> = BTreeMap::new();
    let mut routes = 0;
    for r in &rows {
        for s in &r.seeds {
            if let Some(ipk) = s.interventions_per_km {
                strata.entry(s.seed).or_default().push((s.mse_deg2, ipk));
                routes = routes.max(s.drive_routes.len());
            }
        }
    }
    strata.retain(|_, v| v.len() >= 2 && v.len() <= MAX_STRATEGIES);
    if strata.is_empty() {
        return None;
    }
    let t = stratified_test(&strata.into_values().collect::<Vec<_>>());
    Some(Concordance {
        arch,
        strategies: rows.iter().map(|r| r.strategy).collect(),
        replicates: t.strata,
        pairs: t.pairs,
        concordant: t.concordant,
        discordant: t.discordant,
        tau: t.score as f64 / t.pairs as f64,
        p: t.p,
        min_p: t.min_p,
        permutations: t.permutations,
        routes,
    })
}

/// The stratified permutation test of strata of (x, y) points (module docs).
#[derive(Debug, Clone, PartialEq)]
struct Stratified {
    strata: usize,
    score: i64,
    pairs: usize,
    concordant: usize,
    discordant: usize,
    p: f64,
    min_p: f64,
    permutations: f64,
}

/// The exact stratified permutation test: per stratum the scores over its permutations of
/// `y`, convolved over the strata.
fn stratified_test(strata: &[Vec<(f64, f64)>]) -> Stratified {
    let mut dist: BTreeMap<i64, f64> = BTreeMap::from([(0, 1.0)]);
    let (mut observed, mut pairs, mut concordant, mut discordant) = (0i64, 0, 0, 0);
    let mut permutations_n = 1.0;
    for v in strata {
        let (x, y): (Vec<f64>, Vec<f64>) = v.iter().copied().unzip();
        observed += score(&x, &y);
        let k = v.len();
        pairs += k * (k - 1) / 2;
        for i in 0..k {
            for j in i + 1..k {
                match score(&[x[i], x[j]], &[y[i], y[j]]) {
                    1 => concordant += 1,
                    -1 => discordant += 1,
                    _ => {}
                }
            }
        }
        let perms = permutations(k);
        permutations_n *= perms.len() as f64;
        let mut local: BTreeMap<i64, f64> = BTreeMap::new();
        for p in &perms {
            let yp: Vec<f64> = p.iter().map(|&i| y[i]).collect();
            *local.entry(score(&x, &yp)).or_default() += 1.0 / perms.len() as f64;
        }
        let mut next = BTreeMap::new();
        for (a, pa) in &dist {
            for (b, pb) in &local {
                *next.entry(a + b).or_default() += pa * pb;
            }
        }
        dist = next;
    }
    let tail = |t: i64| {
        dist.iter()
            .filter(|(s, _)| s.abs() >= t)
            .map(|(_, p)| p)
            .sum::<f64>()
            .min(1.0)
    };
    let extreme = dist.keys().map(|s| s.abs()).max().unwrap_or(0);
    Stratified {
        strata: strata.len(),
        score: observed,
        pairs,
        concordant,
        discordant,
        p: tail(observed.abs()),
        min_p: if extreme == 0 { 1.0 } else { tail(extreme) },
        permutations: permutations_n,
    }
}

/// The sentence of a [`Concordance`], with the few-blocks warning when its models drove fewer
/// than [`crate::findings::FEW_BLOCKS`] routes.
pub fn concordance_sentence(c: &Concordance) -> String {
    let names: Vec<&str> = c.strategies.iter().map(|s| s.as_str()).collect();
    let verdict = if c.min_p >= 0.05 {
        format!(
            "the smallest p this design can reach is {:.2}, so it cannot be significant at 5 %",
            c.min_p
        )
    } else if c.p < 0.05 {
        "significant at 5 %".to_string()
    } else {
        "no significant association".to_string()
    };
    let ties = c.pairs - c.concordant - c.discordant;
    let ties = if ties > 0 {
        format!(", {ties} tied")
    } else {
        String::new()
    };
    let warning = crate::findings::few_blocks_note("drive stage's route set", c.routes)
        .map_or(String::new(), |n| format!(" Warning: {n}"));
    format!(
        "Offline MSE against closed loop within replicates (the fine-tuned strategies only: {}; the unit is the replicate, within which the strategies' models are compared): of {} strategy pairs in {} replicates, test MSE and interventions per km order {} alike and {} oppositely{ties} (stratified Kendall τ = {:+.2}, + = lower MSE goes with fewer interventions; stratified permutation test, strata = replicates, exact over {} permutations: p = {:.3}; {verdict}).{warning}",
        names.join(", "),
        c.pairs,
        c.replicates,
        c.concordant,
        c.discordant,
        c.tau,
        c.permutations,
        c.p,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn permutations_are_every_ordering() {
        let p = permutations(3);
        assert_eq!(p.len(), 6);
        let mut sorted = p.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), 6);
        assert_eq!(permutations(1), vec![vec![0]]);
    }

    #[test]
    fn scores_count_concordant_minus_discordant_pairs() {
        assert_eq!(score(&[1.0, 2.0, 3.0], &[1.0, 2.0, 3.0]), 3);
        assert_eq!(score(&[1.0, 2.0, 3.0], &[3.0, 2.0, 1.0]), -3);
        assert_eq!(score(&[1.0, 2.0], &[5.0, 5.0]), 0);
    }

    #[test]
    fn the_stratified_test_is_exact() {
        // Two strategies, three replicates, every replicate ordered alike: S = 3 of 3 pairs;
        // of the 2³ = 8 within-replicate permutations, S = ±3 in 2: p = 0.25, also the
        // smallest p this design can reach.
        let alike = vec![vec![(1.0, 0.5), (2.0, 3.0)]; 3];
        let t = stratified_test(&alike);
        assert_eq!((t.score, t.pairs, t.concordant, t.discordant), (3, 3, 3, 0));
        assert_eq!(t.permutations, 8.0);
        assert!(
            (t.p - 0.25).abs() < 1e-12 && (t.min_p - 0.25).abs() < 1e-12,
            "{t:?}"
        );
        // Two alike, one opposite: S = 1, P(|S*| ≥ 1) = 1.
        let mixed = vec![
            vec![(1.0, 0.5), (2.0, 3.0)],
            vec![(1.0, 0.5), (2.0, 3.0)],
            vec![(1.0, 3.0), (2.0, 0.5)],
        ];
        let t = stratified_test(&mixed);
        assert_eq!((t.score, t.concordant, t.discordant), (1, 2, 1));
        assert!((t.p - 1.0).abs() < 1e-12, "{t:?}");
        // Three strategies in each of five replicates, all alike: S = 15 of 15; per replicate
        // P(S_s = ±3) = 2/6, so p = 2 · (1/6)⁵ (both signs), the design's smallest.
        let three = vec![vec![(1.0, 1.0), (2.0, 2.0), (3.0, 3.0)]; 5];
        let t = stratified_test(&three);
        assert_eq!((t.score, t.pairs), (15, 15));
        let p = 2.0 * (1.0f64 / 6.0).powi(5);
        assert!(
            (t.p - p).abs() < 1e-12 && (t.min_p - p).abs() < 1e-12,
            "{t:?}"
        );
        // A tie in the driving measure counts neither way.
        let tied = vec![vec![(1.0, 2.0), (2.0, 2.0)]];
        let t = stratified_test(&tied);
        assert_eq!((t.score, t.concordant, t.discordant), (0, 0, 0));
        assert_eq!(t.p, 1.0);
    }
}
