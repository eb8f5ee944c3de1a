//! Coverage and power of the interventions-per-km interval on simulated **over-dispersed**
//! counts: the route-cluster sums of [`super::BlockSums`] (`Δ[s][b]` = count_B − count_A on
//! route `b`, the route's km its weight), as [`crate::driving::compare_drives`] computes them.
//!
//! A simulated study has `routes` routes of 0.5 km (the study's primary pair drives 0.5 km per
//! route) and `seeds` replicates of two strategies A and B. A route has a base rate
//! (log-normal, sd 0.8 on the log scale: routes differ, some curvy, some straight), each
//! strategy a route interaction (log-normal, sd 0.3), each model (strategy × replicate) a
//! training effect (log-normal, mean 1), and each drive (model × route) a gamma frailty of
//! mean 1 and shape `k`: the interventions of one drive cluster (a model that fails at a
//! bend fails there again after the reset), so a drive's count is negative binomial given the
//! route, with variance `μ + μ²/k`. Cases ([`Regime`]): common interventions (2 per route and
//! model, `k` = 1), rare ones (0.3 per route, `k` = 0.5: most drives have none), and unequal
//! strategies (2 per route; A with a large training effect, sd 0.8, and strongly clumped
//! drives, `k` = 0.5; B with a small one, sd 0.2, and `k` = 2; the same mean). Under the null
//! both strategies have the same mean rate; the power is measured with B's rate multiplied
//! by 0.5 and by 0.25 (B needs half, a quarter of the interventions).
//!
//! A study whose counts are all 0 on both sides has a zero-width interval at 0: the report says
//! "no interventions on either" and gives no verdict; coverage counts it as covered (nothing is
//! claimed). Coverage is the share of null studies for which the report claims no difference:
//! the 95 % interval contains 0, or there is no verdict (no spread).

use super::BlockSums;
use super::simulation::{Normal, poisson};

/// Route length of a simulated study, km.
pub const ROUTE_KM: f64 = 0.5;

/// The case of a count simulation (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Regime {
    /// 2 interventions per route and model, frailty shape 1.
    Common,
    /// 0.3 per route and model, frailty shape 0.5.
    Rare,
    /// 2 per route; the strategies' training effects and clumping differ.
    Unequal,
}

impl Regime {
    /// The case in words.
    pub fn describe(self) -> &'static str {
        match self {
            Regime::Common => "over-dispersed counts, 2 per route",
            Regime::Rare => "rare over-dispersed counts, 0.3 per route",
            Regime::Unequal => "over-dispersed counts, 2 per route, unequal strategies",
        }
    }

    /// (mean per route, [(training-effect sd, frailty shape) of A, of B]).
    fn parameters(self) -> (f64, [(f64, f64); 2]) {
        match self {
            Regime::Common => (2.0, [(0.5, 1.0), (0.5, 1.0)]),
            Regime::Rare => (0.3, [(0.5, 0.5), (0.5, 0.5)]),
            Regime::Unequal => (2.0, [(0.8, 0.5), (0.2, 2.0)]),
        }
    }
}

/// One case of the count simulation: routes and regime.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CountScenario {
    /// Routes per study.
    pub routes: usize,
    /// The regime.
    pub regime: Regime,
}

/// The cases of the count table: 4, 8 and 20 routes, each regime.
pub const COUNT_SCENARIOS: [CountScenario; 9] = {
    let mut out = [CountScenario {
        routes: 4,
        regime: Regime::Common,
    }; 9];
    let routes = [4, 8, 20];
    let regimes = [Regime::Common, Regime::Rare, Regime::Unequal];
    let mut i = 0;
    while i < 9 {
        out[i] = CountScenario {
            routes: routes[i / 3],
            regime: regimes[i % 3],
        };
        i += 1;
    }
    out
};

/// One measured row of the count table (docs/statistics.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CountCoverage {
    /// Routes.
    pub routes: usize,
    /// Replicates.
    pub seeds: usize,
    /// The regime.
    pub regime: Regime,
    /// Share of null studies for which no difference is claimed.
    pub coverage: f64,
    /// Share of null studies with no intervention at all.
    pub all_zero: f64,
    /// Power when B needs half the interventions.
    pub power_half: f64,
    /// Power when B needs a quarter.
    pub power_quarter: f64,
}

impl CountCoverage {
    /// The Markdown row `| case | routes | seeds | coverage | all zero | power ½ | power ¼ |`.
    pub fn markdown_row(&self) -> String {
        format!(
            "| {} | {} | {} | {:.1} % | {:.1} % | {:.1} % | {:.1} % |",
            self.regime.describe(),
            self.routes,
            self.seeds,
            100.0 * self.coverage,
            100.0 * self.all_zero,
            100.0 * self.power_half,
            100.0 * self.power_quarter
        )
    }
}

/// A gamma draw of shape `k` and mean 1 (Marsaglia and Tsang, 2000; for `k` < 1 the draw of
/// shape `k + 1` times `U^(1/k)`).
fn gamma_mean_one(g: &mut Normal, k: f64) -> f64 {
    if k < 1.0 {
        let u = g.uniform();
        return gamma_mean_one(g, k + 1.0) * (k + 1.0) / k * u.powf(1.0 / k);
    }
    let d = k - 1.0 / 3.0;
    let c = 1.0 / (9.0 * d).sqrt();
    loop {
        let x = g.draw();
        let v = (1.0 + c * x).powi(3);
        if v <= 0.0 {
            continue;
        }
        let u = g.uniform();
        if u.ln() < 0.5 * x * x + d - d * v + d * v.ln() {
            return d * v / k;
        }
    }
}

impl CountScenario {
    /// The case in words, e.g. `rare over-dispersed counts, 0.3 per route, 8 routes`.
    pub fn label(&self) -> String {
        format!("{}, {} routes", self.regime.describe(), self.routes)
    }

    /// One simulated study of `seeds` replicates, B's rate multiplied by `ratio` (1: the null).
    /// Also whether every count was 0.
    pub fn study(&self, g: &mut Normal, seeds: usize, ratio: f64) -> (BlockSums, bool) {
        let (mean, strat) = self.regime.parameters();
        let lognormal = |g: &mut Normal, sd: f64| (sd * g.draw() - sd * sd / 2.0).exp();
        let effect: Vec<[f64; 2]> = (0..seeds)
            .map(|_| [lognormal(g, strat[0].0), lognormal(g, strat[1].0)])
            .collect();
        let mut by_route = Vec::with_capacity(self.routes);
        let mut zero = true;
        for _ in 0..self.routes {
            let base = mean * lognormal(g, 0.8);
            let inter = [lognormal(g, 0.3), lognormal(g, 0.3)];
            let col: Vec<f64> = effect
                .iter()
                .map(|e| {
                    let count: [f64; 2] = std::array::from_fn(|x| {
                        let scale = if x == 1 { ratio } else { 1.0 };
                        let rate = base * inter[x] * e[x] * scale * gamma_mean_one(g, strat[x].1);
                        poisson(g, rate)
                    });
                    zero &= count == [0.0, 0.0];
                    count[1] - count[0]
                })
                .collect();
            by_route.push(col);
        }
        let mut sums = BlockSums::new(self.routes);
        for s in 0..seeds {
            sums.push_seed(
                by_route.iter().map(|c| c[s]).collect(),
                vec![ROUTE_KM; self.routes],
            );
        }
        (sums, zero)
    }

    /// Coverage (no difference claimed under the null), the share of all-zero studies and the
    /// power at B's rate × 0.5 and × 0.25 over `studies` studies of `seeds` replicates, seeded
    /// by `seed`.
    pub fn coverage(&self, seeds: usize, studies: usize, seed: u64) -> CountCoverage {
        let mut g = Normal::new(seed);
        let claims = |g: &mut Normal, ratio: f64| {
            let (mut claimed, mut zeros) = (0usize, 0usize);
            for _ in 0..studies {
                let (s, zero) = self.study(g, seeds, ratio);
                zeros += usize::from(zero);
                claimed += usize::from(s.interval().is_some_and(|i| i.significant()));
            }
            (
                claimed as f64 / studies as f64,
                zeros as f64 / studies as f64,
            )
        };
        let (false_claims, all_zero) = claims(&mut g, 1.0);
        let (power_half, _) = claims(&mut g, 0.5);
        let (power_quarter, _) = claims(&mut g, 0.25);
        CountCoverage {
            routes: self.routes,
            seeds,
            regime: self.regime,
            coverage: 1.0 - false_claims,
            all_zero,
            power_half,
            power_quarter,
        }
    }
}

/// The seed of the count simulation's row of `COUNT_SCENARIOS[k]` with `seeds` replicates.
pub fn row_seed(k: usize, seeds: usize) -> u64 {
    500 + 10 * k as u64 + seeds as u64
}

/// Studies per row of the count table.
pub const STUDIES: usize = 1000;

/// The count table as measured (`cargo run --release -p steerlab-report --example
/// interval_coverage`, [`STUDIES`] studies per row, seeds [`row_seed`]; docs/statistics.md).
/// A unit test re-simulates rows and checks them against it.
pub const COUNT_COVERAGE: [CountCoverage; 18] = [
    row(4, 3, Regime::Common, 0.987, 0.0, 0.031, 0.067),
    row(4, 5, Regime::Common, 0.987, 0.0, 0.048, 0.122),
    row(4, 3, Regime::Rare, 0.997, 0.03, 0.005, 0.011),
    row(4, 5, Regime::Rare, 0.979, 0.006, 0.014, 0.035),
    row(4, 3, Regime::Unequal, 0.973, 0.0, 0.018, 0.024),
    row(4, 5, Regime::Unequal, 0.972, 0.0, 0.014, 0.046),
    row(8, 3, Regime::Common, 0.979, 0.0, 0.055, 0.127),
    row(8, 5, Regime::Common, 0.974, 0.0, 0.093, 0.278),
    row(8, 3, Regime::Rare, 0.986, 0.001, 0.033, 0.054),
    row(8, 5, Regime::Rare, 0.982, 0.0, 0.045, 0.094),
    row(8, 3, Regime::Unequal, 0.944, 0.0, 0.031, 0.058),
    row(8, 5, Regime::Unequal, 0.938, 0.0, 0.028, 0.076),
    row(20, 3, Regime::Common, 0.956, 0.0, 0.139, 0.276),
    row(20, 5, Regime::Common, 0.962, 0.0, 0.187, 0.517),
    row(20, 3, Regime::Rare, 0.966, 0.0, 0.072, 0.135),
    row(20, 5, Regime::Rare, 0.966, 0.0, 0.116, 0.256),
    row(20, 3, Regime::Unequal, 0.89, 0.0, 0.057, 0.1),
    row(20, 5, Regime::Unequal, 0.907, 0.0, 0.047, 0.187),
];

#[allow(clippy::too_many_arguments)]
const fn row(
    routes: usize,
    seeds: usize,
    regime: Regime,
    coverage: f64,
    all_zero: f64,
    power_half: f64,
    power_quarter: f64,
) -> CountCoverage {
    CountCoverage {
        routes,
        seeds,
        regime,
        coverage,
        all_zero,
        power_half,
        power_quarter,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gamma_draws_have_mean_one_and_the_shapes_variance() {
        let mut g = Normal::new(7);
        for k in [0.5, 1.0, 2.0] {
            let v: Vec<f64> = (0..40_000).map(|_| gamma_mean_one(&mut g, k)).collect();
            let m = v.iter().sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64;
            assert!((m - 1.0).abs() < 0.03, "shape {k}: mean {m}");
            assert!((var - 1.0 / k).abs() < 0.1 / k, "shape {k}: variance {var}");
        }
    }

    #[test]
    fn a_null_study_pairs_the_routes_and_rare_counts_are_often_all_zero() {
        let mut g = Normal::new(3);
        let sc = CountScenario {
            routes: 4,
            regime: Regime::Rare,
        };
        let zeros = (0..400).filter(|_| sc.study(&mut g, 3, 1.0).1).count();
        assert!(zeros > 0, "some rare studies have no intervention at all");
        let (s, _) = COUNT_SCENARIOS[0].study(&mut g, 3, 1.0);
        assert_eq!((s.seeds(), s.blocks()), (3, 4));
    }

    /// The table the findings warn from is what the simulation gives: rows re-simulated with
    /// their seeds match [`COUNT_COVERAGE`] (4 routes, common and rare; 20 routes, unequal
    /// strategies, the case that covers least).
    #[test]
    fn the_count_table_is_what_the_simulation_measures() {
        for (k, seeds) in [(0, 3), (1, 3), (8, 3)] {
            let sc = COUNT_SCENARIOS[k];
            let c = sc.coverage(seeds, STUDIES, row_seed(k, seeds));
            let stated = COUNT_COVERAGE
                .iter()
                .find(|r| r.routes == sc.routes && r.regime == sc.regime && r.seeds == seeds)
                .expect("a stated row");
            let close = |x: f64, y: f64| (x - y).abs() < 1e-9;
            assert!(
                close(c.coverage, stated.coverage)
                    && close(c.all_zero, stated.all_zero)
                    && close(c.power_half, stated.power_half)
                    && close(c.power_quarter, stated.power_quarter),
                "{}: measured {c:?}, stated {stated:?}",
                sc.label()
            );
            assert!(c.power_quarter >= c.power_half, "{c:?}");
        }
    }
}
