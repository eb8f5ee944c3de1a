//! Seed-paired intervals of a difference between two training strategies, counting both
//! sources of variation: training randomness (the seeds) and test-set sampling (the test
//! blocks). Pure functions; the findings ([`crate::findings`]) feed them per-block sums read
//! from the run folders.
//!
//! ## The estimator
//!
//! Strategy A (the baseline) and strategy B were each trained once per seed `s = 1 … n` and
//! evaluated on one shared test set of `B` blocks (a route, or a time block of a drive: the
//! unit inside which frames are correlated). A metric that is a weighted mean over test items
//! (the MSE: squared errors over frames; a saliency share: shares over images) is given per
//! seed and block as a sum of the paired differences `Δ[s][b] = Σ_{i∈b} (x_B,i − x_A,i)` and a
//! weight `w[s][b]` (frames or images of the block). Then
//!
//! - `d_s = Σ_b Δ[s][b] / W_s` (with `W_s = Σ_b w[s][b]`) is seed `s`'s paired difference and
//!   `d̄` their mean;
//! - `a = s²_seed / n`, where `s²_seed` is the sample variance of the `d_s`: training
//!   randomness. All seeds share the test set, so the spread between seeds does not contain
//!   the test set's sampling variance;
//! - `b = s²_test`, the sampling variance of `d̄` over test sets, from the blocks: `d̄` is a
//!   ratio (frame-weighted) mean, whose linearisation gives seed `s` in block `b` the
//!   influence `z[s][b] = (Δ[s][b] − d_s · w[s][b]) / W_s` (`Σ_b z[s][b] = 0`). The cluster
//!   variance of the seed-averaged influences `z̄_b`, `B/(B−1) · Σ_b z̄_b²`, is the analytic
//!   counterpart of a block bootstrap of `d̄` (whose variance converges to `(B−1)/B` times
//!   it): exact, free of a resampling seed, and fast enough for the coverage test. Its
//!   expectation holds, besides the test set's common effect, `1/n` of the seed × block
//!   interaction (each seed's model errs differently on each route), which the spread of the
//!   `d_s` already contains; counting it twice made the interval cover 98–99 % in the
//!   coverage test. So `b` subtracts the interaction's share,
//!   `B/(B−1) · Σ_b Σ_s (z[s][b] − z̄_b)² / (n (n − 1))` (a method-of-moments, two-way
//!   ANOVA estimate), truncated at 0; with one seed nothing is subtracted. `b` is so a
//!   difference of two mean squares, `b = M₁ − M₂` (the common term on `B − 1` degrees of
//!   freedom, the interaction's share on `(B − 1)(n − 1)`). Its degrees of freedom are taken
//!   as `ν_b = B − 1`, those of `M₁`: Satterthwaite's for the difference,
//!   `b² / (M₁² / (B − 1) + M₂² / ((B − 1)(n − 1)))`, was measured in the coverage simulation
//!   and made the interval over-cover (above 98 % in 23 of its 36 cases, 98.3 % for the
//!   default study's 20 blocks and 3 seeds, against 6 of 36 with `B − 1`) and lose power
//!   (27 % against 41 % at 1 sd with 4 blocks): the difference's Satterthwaite degrees of
//!   freedom are known to be too small when `M₂` is not small beside `M₁` (docs/statistics.md);
//! - the interval is `d̄ ± t_{ν, 0.975} · √(a + b)` with the Satterthwaite degrees of freedom
//!   `ν = (a + b)² / (a² / (n − 1) + b² / ν_b)`, and the two-sided p-value of `d̄ = 0` is
//!   `2 · P(T_ν > |d̄| / √(a + b))` from the same `t` ([`PairedInterval::p_value`]).
//!
//! ## Verdicts
//!
//! [`PairedInterval::verdict`] gives no verdict where the interval cannot speak for the
//! strategies: two models that predict the same (flagged by the caller: [`Verdict::SameModel`]),
//! a standard error at most [`SPREAD_TOLERANCE`] of the metric's scale (the mean magnitude of
//! its items; [`Verdict::NoSpread`]), and one seed ([`Verdict::OneSeed`]: the interval then
//! counts test-set sampling only and compares two trained models, not two strategies).
//!
//! With one seed the seed term cannot be estimated: the interval is the test-only one
//! (`ν = B − 1`), labelled "one seed: training randomness not counted".
//!
//! The smallest difference the comparison could detect with 80 % power (two-sided 5 % test),
//! from the study's own variances, is `MDD = (t_{ν, 0.975} + t_{ν, 0.80}) · √(a + b)`.
//!
//! The coverage test in this module simulates studies with skewed (squared-error) per-frame
//! errors, AR(1)-correlated frames within 20 blocks, per-seed training effects and a strategy ×
//! block interaction, with a true difference of 0, and checks that the interval contains 0 in
//! 92–98 % of 1,000 studies for 3 and for 5 seeds (`examples/interval_coverage.rs` prints the
//! coverage and the power).
//!
//! Student-t quantiles are computed here ([`t_quantile`]: the regularised incomplete beta
//! function by its continued fraction, inverted by bisection; the normal quantile for
//! ν > 10⁷) rather than with statrs 0.18 (in the lock file, without its `nalgebra` feature),
//! because the two do not agree to 1e-12 everywhere, so replacing them would change results:
//! measured on a grid of ν from 0.3 to 10⁷ and p from 0.500001 to 0.9999, they agree to about
//! 1e-15 relative for 0.5 ≤ ν ≤ 10 and 1e-13 up to ν = 100 at p = 0.8 and 0.975 (a test checks 1e-12 there; in the
//! far tails of ν < 1, 1.4e-12 at ν = 0.3, p = 0.99 and 2.2e-12 at ν = 0.5, p = 0.999), but differ by
//! 2.8e-9 at ν = 10³ and p = 0.8, by 3.5e-6 at ν = 10⁵ and p = 0.975, and by 7 % at
//! ν = 10⁷, where statrs's inverse incomplete beta drifts (and takes seconds); the hand-written
//! t also loses relative precision next to p = 0.5 (5.6e-6 relative at p = 0.500001, ν = 1,
//! where the quantile is 3e-6), which the report never asks for.

use std::collections::BTreeMap;

/// A standard error at most this fraction of the metric's scale (the mean magnitude of its
/// items, e.g. of the per-frame squared errors) is "no spread": the interval is then too
/// narrow to be read, and [`PairedInterval::verdict`] gives none.
pub const SPREAD_TOLERANCE: f64 = 1e-6;

/// What an interval says about the difference of two strategies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// The two strategies gave the same model (the caller compared their predictions).
    SameModel,
    /// The standard error is at most [`SPREAD_TOLERANCE`] of the metric's scale.
    NoSpread,
    /// One seed: the interval counts test-set sampling only.
    OneSeed,
    /// The interval contains 0.
    NotSignificant,
    /// The interval excludes 0.
    Significant,
}

impl Verdict {
    /// The verdict in words, e.g. `no significant difference`.
    pub fn text(self) -> &'static str {
        match self {
            Verdict::SameModel => "same model (identical predictions): no verdict",
            Verdict::NoSpread => "no verdict (spread below the tolerance)",
            Verdict::OneSeed => {
                "no strategy verdict (one seed: the interval counts test-set sampling only, so it compares two trained models, not two strategies)"
            }
            Verdict::NotSignificant => "no significant difference",
            Verdict::Significant => "significant",
        }
    }
}

/// A seed-paired comparison's interval of the difference `B − A` of a metric.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PairedInterval {
    /// `d̄`: the mean over seeds of the per-seed paired difference.
    pub diff: f64,
    /// Seeds paired.
    pub seeds: usize,
    /// Test blocks (or, for a test variance not computed from blocks, its degrees of freedom
    /// plus one).
    pub blocks: usize,
    /// `s²_seed / n`, the training-randomness part of the variance of `d̄`; `None` with one
    /// seed (not estimable).
    pub seed_var: Option<f64>,
    /// `s²_test`, the test-set sampling part of the variance of `d̄`.
    pub test_var: f64,
    /// Standard error `√(seed_var + test_var)`.
    pub se: f64,
    /// Satterthwaite degrees of freedom (infinite when both variances are 0).
    pub df: f64,
    /// The 95 % interval `d̄ ± t_{ν,0.975} · se`.
    pub ci95: [f64; 2],
    /// The smallest true difference detectable with 80 % power at the 5 % level:
    /// `(t_{ν,0.975} + t_{ν,0.80}) · se`.
    pub mdd80: f64,
    /// The test-set term's own degrees of freedom `ν_b` (module docs).
    pub test_df: f64,
    /// Whether `se` is at most [`SPREAD_TOLERANCE`] of the metric's scale.
    pub no_spread: bool,
    /// Whether the two strategies gave the same model (set by the caller; see
    /// [`PairedInterval::flag_same_model`]).
    pub same_model: bool,
}

impl PairedInterval {
    /// Whether the interval contains 0 ("no significant difference").
    pub fn contains_zero(&self) -> bool {
        self.ci95[0] <= 0.0 && 0.0 <= self.ci95[1]
    }

    /// Whether only one seed was paired, so the interval counts test-set sampling only.
    pub fn one_seed(&self) -> bool {
        self.seed_var.is_none()
    }

    /// This interval, marked as comparing two models that predict the same.
    pub fn flag_same_model(mut self, same: bool) -> Self {
        self.same_model = same;
        self
    }

    /// The interval at confidence `level` (e.g. `1 − 0.05/k` for a Bonferroni family of `k`).
    pub fn ci_at(&self, level: f64) -> [f64; 2] {
        if level == 0.95 {
            return self.ci95;
        }
        let h = t_quantile(1.0 - (1.0 - level) / 2.0, self.df) * self.se;
        [self.diff - h, self.diff + h]
    }

    /// The smallest difference detectable with 80 % power by a two-sided test at level
    /// `1 − level`: `(t_{ν, 1−(1−level)/2} + t_{ν,0.80}) · se`.
    pub fn mdd80_at(&self, level: f64) -> f64 {
        (t_quantile(1.0 - (1.0 - level) / 2.0, self.df) + t_quantile(0.8, self.df)) * self.se
    }

    /// The two-sided p-value of "no difference", `2 · P(T_ν > |d̄| / se)` (1 when `d̄ = 0`;
    /// `None` when `se = 0` and `d̄ ≠ 0`).
    pub fn p_value(&self) -> Option<f64> {
        if self.diff == 0.0 {
            return Some(1.0);
        }
        if self.se == 0.0 {
            return None;
        }
        Some(t_two_sided_p(self.diff.abs() / self.se, self.df))
    }

    /// The verdict at confidence `level`, reasons for none first (module docs).
    pub fn verdict_at(&self, level: f64) -> Verdict {
        let [lo, hi] = self.ci_at(level);
        if self.same_model {
            Verdict::SameModel
        } else if self.no_spread {
            Verdict::NoSpread
        } else if self.one_seed() {
            Verdict::OneSeed
        } else if lo <= 0.0 && 0.0 <= hi {
            Verdict::NotSignificant
        } else {
            Verdict::Significant
        }
    }

    /// The verdict of the 95 % interval.
    pub fn verdict(&self) -> Verdict {
        self.verdict_at(0.95)
    }

    /// Whether the 95 % interval supports a strategy verdict and excludes 0.
    pub fn significant(&self) -> bool {
        self.verdict() == Verdict::Significant
    }

    /// The seeds that would make the smallest difference detectable with 80 % power at level
    /// `level` as small as `target` (scaling only the seed term `a = s²_seed / n` with the
    /// seed count, the test set fixed): `Ok(n)`, `Err(None)` where the fixed test-set term
    /// alone keeps it above `target` ("not reachable with this test set"), and
    /// `Err(Some(n))` where it is beyond `n` = [`MAX_SEEDS_SEARCHED`] seeds or the seed term
    /// is not estimable (one seed: `Some(0)`).
    pub fn seeds_to_detect(&self, target: f64, level: f64) -> Result<usize, Option<usize>> {
        let Some(a) = self.seed_var else {
            return Err(Some(0));
        };
        let n0 = self.seeds as f64;
        let q = 1.0 - (1.0 - level) / 2.0;
        let b = self.test_var;
        let nu_b = self.test_df;
        let mdd = |n: f64| {
            let an = a * n0 / n;
            let den = an * an / (n - 1.0) + if b > 0.0 { b * b / nu_b } else { 0.0 };
            let df = if an + b == 0.0 {
                f64::INFINITY
            } else {
                (an + b).powi(2) / den
            };
            (t_quantile(q, df) + t_quantile(0.8, df)) * (an + b).sqrt()
        };
        // The limit of many seeds: the test-set term alone, on its own degrees of freedom.
        let floor = if b > 0.0 {
            (t_quantile(q, nu_b) + t_quantile(0.8, nu_b)) * b.sqrt()
        } else {
            0.0
        };
        if floor >= target {
            return Err(None);
        }
        (2..=MAX_SEEDS_SEARCHED)
            .find(|&n| mdd(n as f64) <= target)
            .ok_or(Some(MAX_SEEDS_SEARCHED))
    }
}

/// The most seeds [`PairedInterval::seeds_to_detect`] searches.
pub const MAX_SEEDS_SEARCHED: usize = 10_000;

/// Holm's step-down adjustment of a family's p-values (same order as given; each adjusted
/// p-value is at most 1 and the adjusted sequence is monotone in the raw order).
pub fn holm(p: &[f64]) -> Vec<f64> {
    let k = p.len();
    let mut order: Vec<usize> = (0..k).collect();
    order.sort_by(|&i, &j| p[i].total_cmp(&p[j]));
    let mut out = vec![0.0; k];
    let mut running = 0.0f64;
    for (rank, &i) in order.iter().enumerate() {
        running = running.max(((k - rank) as f64 * p[i]).min(1.0));
        out[i] = running;
    }
    out
}

/// Two-sided tail `2 · P(T_ν > t)` for `t ≥ 0` (the normal tail for `ν > 10⁷`).
pub fn t_two_sided_p(t: f64, df: f64) -> f64 {
    if df > 1e7 {
        return erfc(t / std::f64::consts::SQRT_2);
    }
    inc_beta(df / (df + t * t), df / 2.0, 0.5)
}

/// The test-set sampling variance of a seed-averaged difference and the degrees of freedom it
/// rests on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TestVariance {
    /// Variance of `d̄` over test sets.
    pub var: f64,
    /// Degrees of freedom of that estimate (for a block variance with several seeds,
    /// Satterthwaite's for a difference of mean squares: at most blocks − 1).
    pub df: f64,
    /// Test blocks it comes from (for a variance not computed from blocks, its degrees of
    /// freedom plus one).
    pub blocks: usize,
}

/// Per-block sums of paired differences of one metric: `delta[s][b]` and weights `w[s][b]`
/// (seed `s`, block `b`; see the module docs). Build it with [`BlockSums::from_items`] or
/// [`BlockSums::push_seed`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BlockSums {
    delta: Vec<Vec<f64>>,
    weight: Vec<Vec<f64>>,
    blocks: usize,
    /// The metric's scale for [`SPREAD_TOLERANCE`] (0: only a zero spread is none).
    scale: f64,
}

impl BlockSums {
    /// No seeds yet, over `blocks` blocks.
    pub fn new(blocks: usize) -> Self {
        Self {
            delta: Vec::new(),
            weight: Vec::new(),
            blocks,
            scale: 0.0,
        }
    }

    /// Sets the metric's scale (the mean magnitude of its items) that [`SPREAD_TOLERANCE`]
    /// is a fraction of; [`BlockSums::from_items`] sets it from the items.
    pub fn set_scale(&mut self, scale: f64) {
        self.scale = scale;
    }

    /// Adds one seed's per-block sums of `x_B − x_A` and weights (both of length `blocks`).
    ///
    /// # Panics
    ///
    /// When a slice's length is not the block count.
    pub fn push_seed(&mut self, delta: Vec<f64>, weight: Vec<f64>) {
        assert_eq!(delta.len(), self.blocks, "delta per block");
        assert_eq!(weight.len(), self.blocks, "weight per block");
        self.delta.push(delta);
        self.weight.push(weight);
    }

    /// From per-item paired values: for each seed, `(block key, x_A, x_B)` per item (a frame
    /// and its squared errors under both models, an image and its shares). Blocks are the
    /// distinct keys over all seeds, in key order; every item weighs 1.
    pub fn from_items<K: Ord + Clone>(seeds: &[Vec<(K, f64, f64)>]) -> Self {
        let keys: BTreeMap<K, usize> = {
            let mut m = BTreeMap::new();
            for (k, _, _) in seeds.iter().flatten() {
                m.entry(k.clone()).or_insert(0);
            }
            m.into_keys().enumerate().map(|(i, k)| (k, i)).collect()
        };
        let mut out = Self::new(keys.len());
        let (mut mag, mut count) = (0.0, 0usize);
        for (_, a, b) in seeds.iter().flatten() {
            mag += 0.5 * (a.abs() + b.abs());
            count += 1;
        }
        out.scale = if count > 0 { mag / count as f64 } else { 0.0 };
        for items in seeds {
            let mut delta = vec![0.0; keys.len()];
            let mut weight = vec![0.0; keys.len()];
            for (k, a, b) in items {
                let i = keys[k];
                delta[i] += b - a;
                weight[i] += 1.0;
            }
            out.push_seed(delta, weight);
        }
        out
    }

    /// Seeds added.
    pub fn seeds(&self) -> usize {
        self.delta.len()
    }

    /// Blocks.
    pub fn blocks(&self) -> usize {
        self.blocks
    }

    /// Blocks that hold at least one item of some seed.
    pub fn used_blocks(&self) -> usize {
        (0..self.blocks)
            .filter(|&b| self.weight.iter().any(|w| w[b] > 0.0))
            .count()
    }

    /// Shifts every item's `x_B` by `shift` (adds `shift · w` to each block's difference): a
    /// true difference of `shift` added to the metric, as the power calculation uses it.
    pub fn shifted(&self, shift: f64) -> Self {
        let mut s = self.clone();
        for (d, w) in s.delta.iter_mut().zip(&self.weight) {
            for (d, w) in d.iter_mut().zip(w) {
                *d += shift * w;
            }
        }
        s
    }

    /// Each seed's paired difference `d_s` (`None` for a seed without items).
    pub fn per_seed(&self) -> Vec<Option<f64>> {
        self.delta
            .iter()
            .zip(&self.weight)
            .map(|(d, w)| {
                let ws: f64 = w.iter().sum();
                (ws > 0.0).then(|| d.iter().sum::<f64>() / ws)
            })
            .collect()
    }

    /// The test-set sampling variance of the seed-averaged difference over the used blocks
    /// (module docs): the cluster variance of the seed-averaged block influences, less the
    /// seed × block interaction that [`seed_paired_interval`]'s seed term already counts;
    /// `None` without seeds, with a seed without items, or with fewer than 2 used blocks.
    pub fn test_variance(&self) -> Option<TestVariance> {
        let d: Vec<f64> = self.per_seed().into_iter().collect::<Option<_>>()?;
        let n = d.len();
        let used = self.used_blocks();
        if n == 0 || used < 2 {
            return None;
        }
        let totals: Vec<f64> = self.weight.iter().map(|w| w.iter().sum()).collect();
        let (mut common, mut interaction) = (0.0, 0.0);
        for b in 0..self.blocks {
            if self.weight.iter().all(|w| w[b] == 0.0) {
                continue;
            }
            let z: Vec<f64> = (0..n)
                .map(|s| (self.delta[s][b] - d[s] * self.weight[s][b]) / totals[s])
                .collect();
            let mean = z.iter().sum::<f64>() / n as f64;
            common += mean * mean;
            interaction += z.iter().map(|v| (v - mean).powi(2)).sum::<f64>();
        }
        let k = used as f64;
        let m1 = k / (k - 1.0) * common;
        if n == 1 {
            return Some(TestVariance {
                var: m1,
                df: k - 1.0,
                blocks: used,
            });
        }
        // E[Σ_b z̄_b²] = (common test effect) + (interaction)/n, and the interaction is
        // also in the spread of the d_s (s²_seed): take it out here so it counts once.
        let nf = n as f64;
        let m2 = k / (k - 1.0) * interaction / (nf * (nf - 1.0));
        let var = (m1 - m2).max(0.0);
        // The degrees of freedom of M₁ (module docs: Satterthwaite's for the difference was
        // measured to over-cover).
        Some(TestVariance {
            var,
            df: k - 1.0,
            blocks: used,
        })
    }

    /// The seed-paired interval ([`seed_paired_interval`]) of these sums.
    pub fn interval(&self) -> Option<PairedInterval> {
        let d: Vec<f64> = self.per_seed().into_iter().collect::<Option<_>>()?;
        let t = self.test_variance()?;
        seed_paired_interval(&d, t, self.scale)
    }
}

/// The seed-paired interval from the per-seed differences `d_s` and the test-set variance of
/// their mean (module docs), `scale` the metric's for [`SPREAD_TOLERANCE`]; `None` when `d` is
/// empty or a number is not finite.
pub fn seed_paired_interval(d: &[f64], test: TestVariance, scale: f64) -> Option<PairedInterval> {
    let n = d.len();
    if n == 0 || d.iter().any(|v| !v.is_finite()) || !test.var.is_finite() || test.var < 0.0 {
        return None;
    }
    let mean = d.iter().sum::<f64>() / n as f64;
    let seed_var = (n > 1)
        .then(|| d.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64 / n as f64);
    let a = seed_var.unwrap_or(0.0);
    let b = test.var;
    let df = match seed_var {
        _ if a + b == 0.0 => f64::INFINITY,
        Some(_) => {
            let den = a * a / (n - 1) as f64 + if b > 0.0 { b * b / test.df } else { 0.0 };
            (a + b).powi(2) / den
        }
        None => test.df,
    };
    let se = (a + b).sqrt();
    let t975 = t_quantile(0.975, df);
    let t80 = t_quantile(0.80, df);
    Some(PairedInterval {
        diff: mean,
        seeds: n,
        blocks: test.blocks,
        seed_var,
        test_var: b,
        se,
        df,
        ci95: [mean - t975 * se, mean + t975 * se],
        mdd80: (t975 + t80) * se,
        test_df: test.df,
        no_spread: se <= SPREAD_TOLERANCE * scale.abs(),
        same_model: false,
    })
}

/// The `p`-quantile of Student's t distribution with `df` degrees of freedom (`df > 0`, not
/// necessarily an integer; infinite `df` gives the standard normal quantile), for
/// `0 < p < 1`. Accurate to about 1e-10 relative.
///
/// # Panics
///
/// When `p` is not in (0, 1) or `df` is not positive.
pub fn t_quantile(p: f64, df: f64) -> f64 {
    assert!(p > 0.0 && p < 1.0, "p = {p} must be in (0, 1)");
    assert!(df > 0.0, "df = {df} must be positive");
    if p == 0.5 {
        return 0.0;
    }
    if p < 0.5 {
        return -t_quantile(1.0 - p, df);
    }
    if df > 1e7 {
        return normal_quantile(p);
    }
    // For t > 0: P(T > t) = I_x(ν/2, 1/2) / 2 with x = ν / (ν + t²), decreasing in t.
    // Solve I_x = 2(1 − p) for x by bisection (I_x increases with x).
    let target = 2.0 * (1.0 - p);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if mid <= lo || mid >= hi {
            break;
        }
        if inc_beta(mid, df / 2.0, 0.5) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let x = 0.5 * (lo + hi);
    (df * (1.0 - x) / x).sqrt()
}

/// The standard normal quantile (P. J. Acklam's rational approximation, refined by one Halley
/// step on the complementary error function).
fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969_683_028_665_376e1,
        2.209_460_984_245_205e2,
        -2.759_285_104_469_687e2,
        1.383_577_518_672_69e2,
        -3.066_479_806_614_716e1,
        2.506_628_277_459_239,
    ];
    const B: [f64; 5] = [
        -5.447_609_879_822_406e1,
        1.615_858_368_580_409e2,
        -1.556_989_798_598_866e2,
        6.680_131_188_771_972e1,
        -1.328_068_155_288_572e1,
    ];
    const C: [f64; 6] = [
        -7.784_894_002_430_293e-3,
        -3.223_964_580_411_365e-1,
        -2.400_758_277_161_838,
        -2.549_732_539_343_734,
        4.374_664_141_464_968,
        2.938_163_982_698_783,
    ];
    const D: [f64; 4] = [
        7.784_695_709_041_462e-3,
        3.224_671_290_700_398e-1,
        2.445_134_137_142_996,
        3.754_408_661_907_416,
    ];
    let tail = |q: f64| {
        let r = (-2.0 * q.ln()).sqrt();
        (((((C[0] * r + C[1]) * r + C[2]) * r + C[3]) * r + C[4]) * r + C[5])
            / ((((D[0] * r + D[1]) * r + D[2]) * r + D[3]) * r + 1.0)
    };
    let x = if p < 0.02425 {
        tail(p)
    } else if p > 1.0 - 0.02425 {
        -tail(1.0 - p)
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    };
    // Halley refinement with Φ(x) = erfc(−x/√2)/2.
    let e = 0.5 * erfc(-x / std::f64::consts::SQRT_2) - p;
    let u = e * (2.0 * std::f64::consts::PI).sqrt() * (x * x / 2.0).exp();
    x - u / (1.0 + x * u / 2.0)
}

/// The complementary error function (W. J. Cody's rational Chebyshev approximation as in
/// Numerical Recipes' `erfcc`, fractional error below 1.2e-7; one Halley step on top of
/// Acklam's approximation makes the normal quantile accurate to about 1e-9).
fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let r = t
        * (-z * z - 1.265_512_23
            + t * (1.000_023_68
                + t * (0.374_091_96
                    + t * (0.096_784_18
                        + t * (-0.186_288_06
                            + t * (0.278_868_07
                                + t * (-1.135_203_98
                                    + t * (1.488_515_87
                                        + t * (-0.822_152_23 + t * 0.170_872_77)))))))))
            .exp();
    if x >= 0.0 { r } else { 2.0 - r }
}

/// `ln Γ(x)` for `x > 0` (Lanczos approximation, g = 7, 9 terms; about 1e-15 relative).
fn ln_gamma(x: f64) -> f64 {
    const G: f64 = 7.0;
    const COEF: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        // Reflection: Γ(x) Γ(1 − x) = π / sin(πx).
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let mut a = COEF[0];
    let t = x + G + 0.5;
    for (i, c) in COEF.iter().enumerate().skip(1) {
        a += c / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The regularised incomplete beta function `I_x(a, b)` (continued fraction by the modified
/// Lentz method, as in Numerical Recipes' `betai`).
fn inc_beta(x: f64, a: f64, b: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    let ln_front = ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln();
    let front = ln_front.exp();
    if x < (a + 1.0) / (a + b + 2.0) {
        front * beta_cf(x, a, b) / a
    } else {
        1.0 - front * beta_cf(1.0 - x, b, a) / b
    }
}

fn beta_cf(x: f64, a: f64, b: f64) -> f64 {
    const TINY: f64 = 1e-300;
    let (qab, qap, qam) = (a + b, a + 1.0, a - 1.0);
    let mut c = 1.0;
    let floor = |v: f64| if v.abs() < TINY { TINY } else { v };
    let mut d = 1.0 / floor(1.0 - qab * x / qap);
    let mut h = d;
    // One Lentz step with coefficient `aa`: returns the factor that multiplies `h`.
    let step = |aa: f64, c: &mut f64, d: &mut f64| {
        *d = 1.0 / floor(1.0 + aa * *d);
        *c = floor(1.0 + aa / *c);
        *d * *c
    };
    for m in 1..10_000 {
        let m = m as f64;
        let m2 = 2.0 * m;
        h *= step(m * (b - m) * x / ((qam + m2) * (a + m2)), &mut c, &mut d);
        let del = step(
            -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)),
            &mut c,
            &mut d,
        );
        h *= del;
        if (del - 1.0).abs() < 1e-15 {
            break;
        }
    }
    h
}

/// The coverage of 0 by the 95 % interval that the simulation measured over its 12 scenarios
/// per block count (`examples/interval_coverage.rs` with 1,000 studies per row, 3 and 5
/// seeds; docs/statistics.md): (blocks, lowest, highest).
pub const SIMULATED_COVERAGE: [(usize, f64, f64); 3] =
    [(4, 0.952, 0.989), (8, 0.941, 0.983), (20, 0.919, 0.981)];

/// What the coverage simulation measured below 20 blocks, as a clause for the few-blocks
/// warning (empty at 20 blocks and more, where [`coverage_caveat`] speaks).
pub fn coverage_note(blocks: usize) -> String {
    if blocks >= 20 {
        return String::new();
    }
    let [(b4, l4, h4), (b8, l8, h8), _] = SIMULATED_COVERAGE;
    format!(
        " (in the coverage simulation, docs/statistics.md, the 95 % intervals covered {:.1}–{:.1} % at {b4} blocks and {:.1}–{:.1} % at {b8}, above 98 % where every seed is its own world)",
        100.0 * l4,
        100.0 * h4,
        100.0 * l8,
        100.0 * h8
    )
}

/// The simulated coverage at the default study's 20 blocks, where it leaves 92–98 %.
pub fn coverage_caveat() -> String {
    let (b, lo, hi) = SIMULATED_COVERAGE[2];
    format!(
        "in simulation (docs/statistics.md) the 95 % interval covered {:.1}–{:.1} % at {b} blocks: below 92 % where the two strategies' seed variances differ (with 5 seeds), above 98 % where every seed is its own world",
        100.0 * lo,
        100.0 * hi
    )
}

pub mod counts;
pub mod simulation;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn t_quantiles_match_tables() {
        // Reference values: R's qt(p, df), checked by numerical integration of the density.
        for (p, df, q) in [
            (0.975, 2.0, 4.302_652_729_911_275),
            (0.975, 4.0, 2.776_445_105_197_793),
            (0.975, 19.0, 2.093_024_054_408_263),
            (0.975, 1.0, 12.706_204_736_174_7),
            (0.80, 2.0, 1.060_660_171_779_821),
            (0.80, 19.0, 0.860_950_550_268_933),
            (0.975, 3.5, 2.940_088_637_982_54),
            (0.975, f64::INFINITY, 1.959_963_984_540_054),
            (0.80, 1e9, 0.841_621_233_572_914_3),
        ] {
            let got = t_quantile(p, df);
            assert!(
                (got - q).abs() < 1e-7 * q.max(1.0),
                "t({p}, {df}) = {got}, not {q}"
            );
        }
        assert_eq!(t_quantile(0.5, 3.0), 0.0);
        assert!((t_quantile(0.025, 4.0) + 2.776_445_105_197_793).abs() < 1e-7);
        // Large df approaches the normal quantile from above.
        let big = t_quantile(0.975, 5e6);
        assert!(big > 1.959_963_98 && big < 1.959_965, "{big}");
    }

    /// The hand-written quantiles against statrs 0.18 on a grid: they agree to 1e-12 relative
    /// for 0.5 ≤ ν ≤ 100 at the probabilities the report uses (0.8, 0.975, and 0.2, 0.025); beyond
    /// (ν = 10³: 2.8e-9; ν ≥ 10⁵: statrs's `inv_beta_reg` drifts, 20 % off at ν = 10⁷; and the
    /// hand-written t near p = 0.5) they do not, so the hand-written code is kept (module docs).
    #[test]
    fn t_quantiles_agree_with_statrs_up_to_100_degrees_of_freedom() {
        use statrs::distribution::{ContinuousCDF, StudentsT};
        for df in [
            0.5, 1.0, 1.5, 1.8, 2.0, 3.0, 4.0, 5.0, 7.3, 10.0, 19.0, 30.0, 100.0,
        ] {
            for p in [0.025, 0.2, 0.8, 0.975] {
                let ours = t_quantile(p, df);
                let theirs = StudentsT::new(0.0, 1.0, df).unwrap().inverse_cdf(p);
                let rel = (ours - theirs).abs() / theirs.abs();
                assert!(
                    rel < 1e-12,
                    "t({p}, {df}): {ours} vs statrs {theirs} ({rel:e})"
                );
            }
        }
        let statrs_1e3 = StudentsT::new(0.0, 1.0, 1e3).unwrap().inverse_cdf(0.8);
        let rel = (t_quantile(0.8, 1e3) - statrs_1e3).abs() / statrs_1e3;
        assert!(rel > 1e-12 && rel < 1e-8, "ν = 1000: {rel:e}");
    }

    #[test]
    fn identical_models_give_a_zero_width_interval_at_zero() {
        let items: Vec<Vec<(u32, f64, f64)>> = (0..3)
            .map(|_| (0..40).map(|i| (i / 10, i as f64, i as f64)).collect())
            .collect();
        let i = BlockSums::from_items(&items).interval().unwrap();
        assert_eq!((i.diff, i.ci95, i.seeds, i.blocks), (0.0, [0.0, 0.0], 3, 4));
        assert!(i.contains_zero() && i.df.is_infinite());
    }

    #[test]
    fn a_hand_computed_study() {
        // Two seeds, two blocks of one frame each, weights 1: Δ[s][b].
        let mut s = BlockSums::new(2);
        s.push_seed(vec![1.0, 3.0], vec![1.0, 1.0]); // d_1 = 2
        s.push_seed(vec![2.0, 6.0], vec![1.0, 1.0]); // d_2 = 4
        assert_eq!(s.per_seed(), vec![Some(2.0), Some(4.0)]);
        // z[s][b] = (Δ − d_s)/2: seed 1 (−0.5, +0.5), seed 2 (−1, +1); z̄ = (−0.75, +0.75).
        // Cluster variance M₁ = 2 · (2 · 0.75²) = 2.25, less the interaction counted by the
        // seed term: M₂ = 2 · (4 · 0.25²) / (2 · 1) = 0.25; b = 2, on M₁'s 1 degree of freedom.
        let t = s.test_variance().unwrap();
        assert!((t.var - 2.0).abs() < 1e-12, "{t:?}");
        let nu_b = 1.0;
        assert_eq!(t.df, nu_b, "{t:?}");
        assert_eq!(t.blocks, 2);
        let i = s.interval().unwrap();
        // a = var(2, 4) / 2 = 1; ν = 3² / (1²/1 + 2²/ν_b).
        let nu = 9.0 / (1.0 + 4.0 / nu_b);
        assert!((i.df - nu).abs() < 1e-12, "{}", i.df);
        assert!((i.se - 3f64.sqrt()).abs() < 1e-12);
        let h = t_quantile(0.975, nu) * i.se;
        assert!((i.ci95[0] - (3.0 - h)).abs() < 1e-9 && (i.ci95[1] - (3.0 + h)).abs() < 1e-9);
        let mdd = (t_quantile(0.975, nu) + t_quantile(0.8, nu)) * i.se;
        assert!((i.mdd80 - mdd).abs() < 1e-9);
        assert_eq!(i.seed_var, Some(1.0));
    }

    #[test]
    fn one_seed_gives_the_test_only_interval() {
        let items = vec![
            (0..60)
                .map(|i| (i / 10, 1.0, 1.0 + (i % 3) as f64))
                .collect(),
        ];
        let s = BlockSums::from_items(&items);
        let i = s.interval().unwrap();
        assert!(i.one_seed() && i.seed_var.is_none());
        assert_eq!(i.df, 5.0);
        assert_eq!(i.test_var, s.test_variance().unwrap().var);
        assert!((i.diff - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_shift_moves_the_difference_and_not_the_variances() {
        let mut g = simulation::Normal::new(3);
        let s = simulation::null_study(&mut g, 3);
        let (a, b) = (s.interval().unwrap(), s.shifted(2.5).interval().unwrap());
        assert!((b.diff - a.diff - 2.5).abs() < 1e-9);
        assert!((b.se - a.se).abs() < 1e-9 * a.se.max(1.0));
    }

    #[test]
    fn too_few_blocks_or_no_items_give_none() {
        let one_block = vec![vec![(0u8, 1.0, 2.0), (0, 1.0, 3.0)]];
        assert!(BlockSums::from_items(&one_block).interval().is_none());
        let empty: Vec<Vec<(u8, f64, f64)>> = vec![vec![]];
        assert!(BlockSums::from_items(&empty).interval().is_none());
        assert!(
            seed_paired_interval(
                &[],
                TestVariance {
                    var: 1.0,
                    df: 3.0,
                    blocks: 4
                },
                1.0
            )
            .is_none()
        );
    }

    #[test]
    fn p_values_match_the_interval_and_holm_steps_down() {
        let mut g = simulation::Normal::new(5);
        let s = simulation::null_study(&mut g, 3).shifted(0.4);
        let i = s.interval().unwrap();
        // At the interval's edge the two-sided p is exactly 0.05 (and the level's own).
        let p = i.p_value().unwrap();
        let t = i.diff.abs() / i.se;
        assert!((t_two_sided_p(t_quantile(0.975, i.df), i.df) - 0.05).abs() < 1e-9);
        assert_eq!(p < 0.05, !i.contains_zero(), "p = {p}, {:?}", i.ci95);
        assert!((t_two_sided_p(t, i.df) - p).abs() < 1e-15);
        // Bonferroni for k = 2: the 97.5 % interval is wider and excludes 0 iff p < 0.025.
        let [lo, hi] = i.ci_at(0.975);
        assert!(lo < i.ci95[0] && hi > i.ci95[1]);
        assert_eq!(i.ci_at(0.95), i.ci95);
        assert!(i.mdd80_at(0.975) > i.mdd80);
        // Holm: sorted p × (k − rank), cumulative maximum, capped at 1.
        let adj = holm(&[0.01, 0.04, 0.03, 0.5]);
        assert_eq!(adj, vec![0.04, 0.09, 0.09, 0.5]);
        assert_eq!(holm(&[0.6, 0.9]), vec![1.0, 1.0]);
    }

    #[test]
    fn no_verdict_for_the_same_model_no_spread_or_one_seed() {
        let mut g = simulation::Normal::new(9);
        let s = simulation::null_study(&mut g, 3).shifted(5.0);
        let i = s.interval().unwrap();
        assert_eq!(i.verdict(), Verdict::Significant);
        assert_eq!(i.flag_same_model(true).verdict(), Verdict::SameModel);
        assert!(!i.flag_same_model(true).significant());
        // Two models that differ by a constant 1e-9 on items of magnitude ~1: a spread far
        // below the tolerance, though the interval excludes 0.
        let items: Vec<Vec<(u32, f64, f64)>> = (0..3)
            .map(|s| {
                (0..40)
                    .map(|i| {
                        (
                            i / 10,
                            1.0 + i as f64 / 40.0,
                            1.0 + i as f64 / 40.0 + 1e-9 * (1.0 + 1e-3 * s as f64),
                        )
                    })
                    .collect()
            })
            .collect();
        let i = BlockSums::from_items(&items).interval().unwrap();
        assert!(!i.contains_zero(), "{i:?}");
        assert_eq!(i.verdict(), Verdict::NoSpread);
        let one = BlockSums::from_items(&items[..1]).interval().unwrap();
        assert!(one.no_spread);
        let mut s1 = BlockSums::new(2);
        s1.push_seed(vec![3.0, 5.0], vec![1.0, 1.0]);
        let i = s1.interval().unwrap();
        assert_eq!(i.verdict(), Verdict::OneSeed);
        assert!(i.verdict().text().contains("not two strategies"));
    }

    #[test]
    fn seeds_to_detect_scale_the_seed_term_only() {
        let mut g = simulation::Normal::new(21);
        let i = simulation::null_study(&mut g, 3).interval().unwrap();
        // The MDD at the current seeds is reached with the current seeds (or fewer).
        let n = i.seeds_to_detect(i.mdd80 * 1.0001, 0.95).unwrap();
        assert!(n <= 3, "{n}");
        // A target below the test-set term's own MDD is not reachable.
        let floor = (t_quantile(0.975, i.test_df) + t_quantile(0.8, i.test_df)) * i.test_var.sqrt();
        assert_eq!(i.seeds_to_detect(floor * 0.99, 0.95), Err(None));
        // Halving the target needs more seeds; a stricter level needs at least as many.
        let half = i.seeds_to_detect(i.mdd80 * 0.5, 0.95);
        if let Ok(h) = half {
            assert!(h > 3);
            assert!(
                i.seeds_to_detect(i.mdd80 * 0.5, 0.975)
                    .is_ok_and(|k| k >= h)
                    || i.seeds_to_detect(i.mdd80 * 0.5, 0.975).is_err()
            );
        }
        let mut s1 = BlockSums::new(2);
        s1.push_seed(vec![3.0, 5.0], vec![1.0, 1.0]);
        assert_eq!(
            s1.interval().unwrap().seeds_to_detect(1.0, 0.95),
            Err(Some(0))
        );
    }

    /// The coverage test on rows of the coverage table (the example's seeds: `100 + 10 k +
    /// seeds` for scenario `k`), 1,000 null studies each: at 20 blocks the interval must
    /// contain 0 in 92–98 % of them; at 4 and 8 blocks, where the few-blocks warning states
    /// the simulated range, within that range. Power grows with the shift.
    #[test]
    fn coverage_of_zero_is_near_95_percent_or_warned() {
        use simulation::SCENARIOS;
        for (k, seeds) in [
            (0, 3),
            (1, 3),
            (8, 3),
            (12, 3),
            (12, 5),
            (14, 3),
            (15, 3),
            (16, 3),
        ] {
            let sc = SCENARIOS[k];
            let c = sc.coverage(
                seeds,
                1000,
                &[1.0, 2.0, 4.0],
                100 + 10 * k as u64 + seeds as u64,
            );
            eprintln!("| {} {}", sc.label(), c.markdown_row());
            let (lo, hi) = if sc.blocks >= 20 {
                (0.92, 0.98)
            } else {
                let &(_, lo, hi) = SIMULATED_COVERAGE
                    .iter()
                    .find(|r| r.0 == sc.blocks)
                    .expect("a stated range");
                assert!(!coverage_note(sc.blocks).is_empty());
                (lo, hi)
            };
            assert!(
                (lo..=hi).contains(&c.coverage),
                "{}, {seeds} seeds: coverage {}",
                sc.label(),
                c.coverage
            );
            assert!(
                c.power.windows(2).all(|w| w[1].1 > w[0].1),
                "power must grow with the shift: {:?}",
                c.power
            );
            assert!(c.power[2].1 > 0.5, "{:?}", c.power);
        }
    }
}
