//! Simulated studies for the coverage and power of [`super::BlockSums::interval`]: the model
//! of the coverage test, shared with `examples/interval_coverage.rs`.
//!
//! A [`Scenario`] names the test set's blocks (20 routes of the default study, 8 of the shift
//! ablation, 4 of the drives), the metric (skewed squared errors over AR(1)-correlated
//! frames; Poisson interventions per route, weighted by its length; bounded saliency shares
//! of a few images per route), whether the two strategies' variances differ (one with a large
//! training effect and little frame noise, the other the reverse, at the same population
//! mean) and whether every seed is its own world (a per-seed random scale shared by both
//! strategies' models: a world where every model errs more). In every scenario A and B are
//! exchangeable in the mean, so the population difference is 0.

use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};

use super::BlockSums;

/// Test blocks (routes) per simulated study: the default study's 20.
pub const BLOCKS: usize = 20;
/// Frames of a block: uniform in this range.
pub const FRAMES: (usize, usize) = (50, 100);
/// AR(1) correlation of neighbouring frames within a block.
pub const RHO: f64 = 0.9;

/// Standard normal draws (Box–Muller) from a seeded ChaCha8.
pub struct Normal {
    rng: ChaCha8Rng,
    spare: Option<f64>,
}

impl Normal {
    /// Seeded.
    pub fn new(seed: u64) -> Self {
        Self {
            rng: ChaCha8Rng::seed_from_u64(seed),
            spare: None,
        }
    }

    /// Uniform in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        ((self.rng.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// One N(0, 1) draw.
    pub fn draw(&mut self) -> f64 {
        if let Some(z) = self.spare.take() {
            return z;
        }
        let (u, v) = (self.uniform(), self.uniform());
        let r = (-2.0 * u.ln()).sqrt();
        let th = 2.0 * std::f64::consts::PI * v;
        self.spare = Some(r * th.sin());
        r * th.cos()
    }
}

/// The metric of a simulated study.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Per-frame squared errors, AR(1)-correlated frames, [`FRAMES`] per block.
    SquaredError,
    /// Interventions per route (Poisson counts), the route's length (2–4 km) its weight.
    Counts,
    /// Saliency shares in points (0–100, a logistic of a normal), 5–15 images per block.
    Shares,
}

/// One case of the coverage simulation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Scenario {
    /// Test blocks.
    pub blocks: usize,
    /// The metric.
    pub metric: Metric,
    /// Whether the strategies' variances differ (same population mean).
    pub unequal: bool,
    /// Whether each seed is its own world (a per-seed random effect shared by A and B).
    pub worlds: bool,
}

impl Scenario {
    /// The original case: squared errors over [`BLOCKS`] blocks, equal variances, one world.
    pub const DEFAULT: Scenario = Scenario {
        blocks: BLOCKS,
        metric: Metric::SquaredError,
        unequal: false,
        worlds: false,
    };

    /// The case in words, e.g. `squared errors, 8 blocks, unequal variances, world effect`.
    pub fn label(&self) -> String {
        let metric = match self.metric {
            Metric::SquaredError => "squared errors",
            Metric::Counts => "Poisson counts",
            Metric::Shares => "bounded shares",
        };
        let mut s = format!("{metric}, {} blocks", self.blocks);
        if self.unequal {
            s += ", unequal variances";
        }
        if self.worlds {
            s += ", world effect";
        }
        s
    }

    /// One simulated null study of `seeds` seeds.
    pub fn null_study(&self, g: &mut Normal, seeds: usize) -> BlockSums {
        // Per strategy: (sd of the seed's training effect, frame-noise coefficient).
        let spread: [(f64, f64); 2] = if self.unequal {
            [(0.7, 0.5), (0.3, 0.806)]
        } else {
            [(0.5, 0.7), (0.5, 0.7)]
        };
        let u: Vec<[f64; 2]> = (0..seeds)
            .map(|_| [spread[0].0 * g.draw(), spread[1].0 * g.draw()])
            .collect();
        let world: Vec<f64> = (0..seeds)
            .map(|_| {
                if self.worlds {
                    (0.4 * g.draw()).exp()
                } else {
                    1.0
                }
            })
            .collect();
        let mut delta = vec![vec![0.0; self.blocks]; seeds];
        let mut weight = vec![vec![0.0; self.blocks]; seeds];
        for b in 0..self.blocks {
            let cell = Cell {
                u: &u,
                world: &world,
                spread,
            };
            let block = match self.metric {
                Metric::SquaredError => squared_block(g, &cell),
                Metric::Counts => count_block(g, &cell),
                Metric::Shares => share_block(g, &cell),
            };
            for (s, (d, w)) in block.into_iter().enumerate() {
                delta[s][b] = d;
                weight[s][b] = w;
            }
        }
        let mut sums = BlockSums::new(self.blocks);
        for (d, w) in delta.into_iter().zip(weight) {
            sums.push_seed(d, w);
        }
        sums
    }

    /// Coverage and power over `studies` simulated studies of `seeds` seeds (seeded by
    /// `seed`), the power at `shifts` (in sd of the per-seed paired difference).
    pub fn coverage(&self, seeds: usize, studies: usize, shifts: &[f64], seed: u64) -> Coverage {
        let mut g = Normal::new(seed);
        let all: Vec<BlockSums> = (0..studies)
            .map(|_| self.null_study(&mut g, seeds))
            .collect();
        let intervals: Vec<_> = all.iter().filter_map(BlockSums::interval).collect();
        let n = intervals.len().max(1) as f64;
        let covered = intervals.iter().filter(|i| i.contains_zero()).count();
        let var_sum: f64 = intervals
            .iter()
            .map(|i| i.seed_var.unwrap_or(0.0) * seeds as f64)
            .sum();
        let seed_sd = (var_sum / n).sqrt();
        let mut mdd: Vec<f64> = intervals.iter().map(|i| i.mdd80).collect();
        mdd.sort_by(f64::total_cmp);
        let median = mdd.get(mdd.len() / 2).copied().unwrap_or(f64::NAN);
        let power = shifts
            .iter()
            .map(|&k| {
                let hits = all
                    .iter()
                    .filter_map(|s| s.shifted(k * seed_sd).interval())
                    .filter(|i| !i.contains_zero())
                    .count();
                (k, hits as f64 / n)
            })
            .collect();
        Coverage {
            seeds,
            studies: intervals.len(),
            coverage: covered as f64 / n,
            seed_sd,
            power,
            median_mdd80: median / seed_sd,
        }
    }
}

/// The scenarios of the coverage table (docs/statistics.md): at 4, 8 and 20 blocks, squared
/// errors, Poisson counts and bounded shares, then squared errors with unequal variances, with a
/// world per seed, and with both.
pub const SCENARIOS: [Scenario; 18] = {
    let mut out = [Scenario::DEFAULT; 18];
    let blocks = [4, 8, 20];
    let mut i = 0;
    while i < 18 {
        let (b, k) = (blocks[i / 6], i % 6);
        out[i] = Scenario {
            blocks: b,
            metric: match k {
                1 => Metric::Counts,
                2 => Metric::Shares,
                _ => Metric::SquaredError,
            },
            unequal: k == 3 || k == 5,
            worlds: k == 4 || k == 5,
        };
        i += 1;
    }
    out
};

/// The per-seed effects a block's simulation reads.
struct Cell<'a> {
    u: &'a [[f64; 2]],
    world: &'a [f64],
    spread: [(f64, f64); 2],
}

/// One block of squared errors: per seed (Σ (e_B² − e_A²), frames). A block has `m` frames,
/// a difficulty scale `σ` (log-normal) and per strategy an interaction `γ_X`; frame `t`'s error
/// of strategy X, seed s is `ω_s σ (h_t + γ_X + u_{X,s} + c_X ε_{X,s,t})`, with `h` (shared by
/// every model) and `ε` AR(1) with ρ = [`RHO`] and `ω_s` the world's scale.
fn squared_block(g: &mut Normal, c: &Cell) -> Vec<(f64, f64)> {
    let seeds = c.u.len();
    let m = FRAMES.0 + (g.uniform() * (FRAMES.1 - FRAMES.0 + 1) as f64) as usize;
    let m = m.min(FRAMES.1);
    let sigma = (0.4 * g.draw()).exp();
    let gamma = [0.4 * g.draw(), 0.4 * g.draw()];
    let innov = (1.0 - RHO * RHO).sqrt();
    let mut h = g.draw();
    let mut eps: Vec<[f64; 2]> = (0..seeds).map(|_| [g.draw(), g.draw()]).collect();
    let mut out = vec![(0.0, 0.0); seeds];
    for t in 0..m {
        if t > 0 {
            h = RHO * h + innov * g.draw();
            for e in eps.iter_mut() {
                e[0] = RHO * e[0] + innov * g.draw();
                e[1] = RHO * e[1] + innov * g.draw();
            }
        }
        for (s, o) in out.iter_mut().enumerate() {
            let err = |x: usize| {
                c.world[s] * sigma * (h + gamma[x] + c.u[s][x] + c.spread[x].1 * eps[s][x])
            };
            let (ea, eb) = (err(0), err(1));
            o.0 += eb * eb - ea * ea;
            o.1 += 1.0;
        }
    }
    out
}

/// One route's interventions: per seed (count_B − count_A, km). The route has a length of
/// 2–4 km, a base rate (log-normal, about 1 per km) and per strategy an interaction; a model's
/// rate multiplies them by its seed's effect `exp(u − sd²/2)` (mean 1) and the world's scale.
fn count_block(g: &mut Normal, c: &Cell) -> Vec<(f64, f64)> {
    let km = 2.0 + 2.0 * g.uniform();
    let base = (0.5 * g.draw()).exp();
    let gamma = [0.3 * g.draw() - 0.045, 0.3 * g.draw() - 0.045];
    (0..c.u.len())
        .map(|s| {
            let rate = |x: usize| {
                let sd = c.spread[x].0;
                base * km * c.world[s] * (gamma[x] + c.u[s][x] - sd * sd / 2.0).exp()
            };
            let (a, b) = (poisson(g, rate(0)), poisson(g, rate(1)));
            (b - a, km)
        })
        .collect()
}

/// One block's saliency shares: per seed (Σ (share_B − share_A), images). A block has 5–15
/// images (AR(1) within the block), a level `μ` symmetric about 0 (so both strategies' mean
/// share is 50 points whatever their spread), per strategy an interaction; the world shifts
/// both models' logit.
fn share_block(g: &mut Normal, c: &Cell) -> Vec<(f64, f64)> {
    let seeds = c.u.len();
    let m = 5 + (g.uniform() * 11.0) as usize;
    let mu = 0.8 * g.draw();
    let gamma = [0.3 * g.draw(), 0.3 * g.draw()];
    let innov = (1.0 - RHO * RHO).sqrt();
    let mut h = g.draw();
    let mut eps: Vec<[f64; 2]> = (0..seeds).map(|_| [g.draw(), g.draw()]).collect();
    let mut out = vec![(0.0, 0.0); seeds];
    for t in 0..m {
        if t > 0 {
            h = RHO * h + innov * g.draw();
            for e in eps.iter_mut() {
                e[0] = RHO * e[0] + innov * g.draw();
                e[1] = RHO * e[1] + innov * g.draw();
            }
        }
        for (s, o) in out.iter_mut().enumerate() {
            let shift = (c.world[s]).ln();
            let share = |x: usize| {
                let z = mu + 0.5 * h + gamma[x] + c.u[s][x] + shift + c.spread[x].1 * eps[s][x];
                100.0 / (1.0 + (-z).exp())
            };
            o.0 += share(1) - share(0);
            o.1 += 1.0;
        }
    }
    out
}

/// A Poisson draw of mean `lambda` (Knuth's product of uniforms below 30, else the rounded
/// normal approximation).
pub(crate) fn poisson(g: &mut Normal, lambda: f64) -> f64 {
    if lambda > 30.0 {
        return (lambda + lambda.sqrt() * g.draw()).round().max(0.0);
    }
    let limit = (-lambda).exp();
    let (mut k, mut p) = (0.0, g.uniform());
    while p > limit {
        k += 1.0;
        p *= g.uniform();
    }
    k
}

/// One simulated study of the original case ([`Scenario::DEFAULT`]) with `seeds` seeds and a
/// true difference of 0: the per-block sums of the paired squared-error differences (B − A).
pub fn null_study(g: &mut Normal, seeds: usize) -> BlockSums {
    Scenario::DEFAULT.null_study(g, seeds)
}

/// Coverage and power of the interval over `studies` simulated studies of `seeds` seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Coverage {
    /// Seeds per study.
    pub seeds: usize,
    /// Studies with an interval.
    pub studies: usize,
    /// Share of null studies whose interval contains 0.
    pub coverage: f64,
    /// The sd of the per-seed paired difference `d_s` (√ of the mean over studies of the
    /// within-study variance of `d_s`): the unit of the power's shifts.
    pub seed_sd: f64,
    /// (shift in units of `seed_sd`, share of studies whose interval excludes 0 when B's
    /// per-item metric is shifted by it).
    pub power: Vec<(f64, f64)>,
    /// Median over studies of the minimum detectable difference, in units of `seed_sd` (the
    /// median: with 3 seeds a few studies' Satterthwaite ν is near 1 and their MDD huge).
    pub median_mdd80: f64,
}

impl Coverage {
    /// A Markdown table row: `| seeds | coverage | power at each shift … | median MDD |`.
    pub fn markdown_row(&self) -> String {
        let power: Vec<String> = self
            .power
            .iter()
            .map(|(_, p)| format!("{:.1} %", 100.0 * p))
            .collect();
        format!(
            "| {} | {:.1} % | {} | {:.2} sd |",
            self.seeds,
            100.0 * self.coverage,
            power.join(" | "),
            self.median_mdd80
        )
    }
}

/// Simulates `studies` studies of the original case with `seeds` seeds (seeded by `seed`) and
/// measures the coverage of 0 and the power at `shifts` (in sd of the per-seed paired
/// difference).
pub fn coverage(seeds: usize, studies: usize, shifts: &[f64], seed: u64) -> Coverage {
    Scenario::DEFAULT.coverage(seeds, studies, shifts, seed)
}
