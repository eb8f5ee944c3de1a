//! Closed-loop driving in the findings and the report: seed-paired intervals of the
//! interventions per km and of autonomy with the **route** as the test unit, offline MSE
//! against closed loop (the question of Codevilla et al., "On Offline Evaluation of
//! Vision-based Driving Models", ECCV 2018, asked of this study), and the driving figures.
//!
//! ## Interventions per km and autonomy
//!
//! Every model of a study drives the same held-out routes (`[drive] routes`, equal length).
//! For two strategies of one architecture and each seed both drove, the per-route difference
//! of interventions and the route's km are the block sums of [`crate::interval`], so `d_s` is
//! the difference of the pooled interventions per km and the test-set variance comes from the
//! routes (route-cluster sums, which allow over-dispersed counts): the interval counts
//! training randomness (seeds) and route sampling. Autonomy is paired the same way
//! ([`crate::drivestats`]). Where neither strategy needed an intervention the sentence says
//! "no interventions on either" and gives no verdict.
//!
//! ## MSE against closed loop
//!
//! The findings compare orderings within replicates among the fine-tuned strategies with a
//! stratified permutation test ([`crate::concordance`]). The figure of autonomy against test
//! MSE describes every model; its caption gives Spearman's ρ (Pearson's r of mid-ranks) over
//! all strategies and over the fine-tuned strategies only, as a description: its 95 %
//! intervals come from a cluster bootstrap over **strategies** ([`BOOTSTRAP_RESAMPLES`]
//! resamples of the strategies with replacement, each taking all of a drawn strategy's
//! models, seeded, percentile interval; resamples on which a coefficient is undefined are
//! dropped and counted), which with two to five strategies is only a rough guide, and the
//! source models' much larger MSE makes the all-strategies ρ trivially large.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use rand_chacha::ChaCha8Rng;
use rand_chacha::rand_core::{Rng, SeedableRng};
use steerlab_spec::Arch;
use steerlab_spec::run::files as run_files;
use steerlab_study::{Results, Row, Strategy};

use crate::FIGURE_SIZE;
use crate::canvas::{self, DrawContext, Swatch};
use crate::error::Result;
use crate::interval::{BlockSums, PairedInterval};
use crate::palette;
use crate::validate::{finite, invalid, min_max, non_empty};

/// Cluster-bootstrap resamples of the MSE–autonomy association.
pub const BOOTSTRAP_RESAMPLES: usize = 2000;

/// The seed of the cluster bootstrap (fixed: the report is deterministic).
const BOOTSTRAP_SEED: u64 = 0x5eed_d21e;

/// The seed-paired comparison of two strategies' drives.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveComparison {
    /// Baseline strategy.
    pub baseline: Strategy,
    /// Compared strategy.
    pub strategy: Strategy,
    /// Mean over the paired seeds of the baseline's pooled interventions per km.
    pub baseline_per_km: f64,
    /// Mean over the paired seeds of the compared strategy's pooled interventions per km.
    pub per_km: f64,
    /// Mean over the paired seeds of the baseline's autonomy, %.
    pub baseline_autonomy_pct: f64,
    /// Mean over the paired seeds of the compared strategy's autonomy, %.
    pub autonomy_pct: f64,
    /// Km each model drove (the routes together): the baseline's and the compared strategy's
    /// (they differ where one of them is a primary question's model, which drives farther).
    pub km: (f64, f64),
    /// Interventions of the baseline's and of the compared strategy's paired models, all
    /// routes together.
    pub interventions: (u64, u64),
    /// The seed-paired interval of `per_km − baseline_per_km` (negative = the compared
    /// strategy needs fewer interventions), routes as the test blocks.
    pub interval: PairedInterval,
    /// The seed-paired interval of the autonomy difference (points, compared − baseline), the
    /// routes' autonomies weighted by their driving time ([`crate::drivestats`]).
    pub autonomy: Option<PairedInterval>,
}

impl DriveComparison {
    /// Whether neither strategy's paired models needed a single intervention.
    pub fn no_interventions(&self) -> bool {
        self.interventions == (0, 0)
    }
}

/// The driving comparison of rows `a` (baseline) and `b` over the seeds whose models both
/// drove the same routes; `None` when no seed has both drives or there are fewer than 2
/// routes.
pub fn compare_drives(a: &Row, b: &Row) -> Option<DriveComparison> {
    let pairs = crate::drivestats::drive_pairs(a, b);
    let routes = pairs.first()?.0.drive_routes.len();
    let mut sums = BlockSums::new(routes);
    let (mut ka, mut kb, mut aa, mut ab, mut km) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut counts = (0u64, 0u64);
    let mut km_b = 0.0;
    for (sa, sb) in &pairs {
        // Per route the difference of the two rates, weighted by the mean of the two
        // distances: with equal distances, the difference of the counts over the km.
        let (mut delta, mut weight) = (Vec::new(), Vec::new());
        for (x, y) in sa.drive_routes.iter().zip(&sb.drive_routes) {
            let w = 0.5 * (x.km + y.km);
            let rate = |d: &steerlab_study::RouteDrive| d.interventions as f64 / d.km.max(1e-12);
            delta.push((rate(y) - rate(x)) * w);
            weight.push(w);
        }
        let total = |s: &steerlab_study::SeedRow| s.drive_routes.iter().map(|r| r.km).sum::<f64>();
        let n = |s: &steerlab_study::SeedRow| -> u64 {
            s.drive_routes.iter().map(|r| r.interventions).sum()
        };
        let (na, nb): (u64, u64) = (n(sa), n(sb));
        counts = (counts.0 + na, counts.1 + nb);
        ka += na as f64 / total(sa);
        kb += nb as f64 / total(sb);
        aa += sa.autonomy_pct.unwrap_or(f64::NAN);
        ab += sb.autonomy_pct.unwrap_or(f64::NAN);
        km += total(sa);
        km_b += total(sb);
        sums.push_seed(delta, weight);
    }
    let n = pairs.len() as f64;
    Some(DriveComparison {
        baseline: a.strategy,
        strategy: b.strategy,
        baseline_per_km: ka / n,
        per_km: kb / n,
        baseline_autonomy_pct: aa / n,
        autonomy_pct: ab / n,
        km: (km / n, km_b / n),
        interventions: counts,
        interval: sums.interval()?,
        autonomy: crate::drivestats::autonomy_interval(&pairs),
    })
}

/// The driving sentence of a comparison: interventions per km and autonomy with their
/// seed-paired intervals (routes as the test blocks), "no interventions on either" where
/// neither needed one, and the warnings of few routes and of the count simulation.
pub fn drive_sentence(c: &DriveComparison) -> String {
    let i = &c.interval;
    let over = crate::findings::over(i, "routes");
    let means = if i.one_seed() { "" } else { "mean over seeds " };
    // Drives of one length end within a few frames of it: the same length within 1 %.
    let km = if (c.km.0 - c.km.1).abs() <= 0.01 * c.km.0.max(c.km.1) {
        format!("{:.2} km per model", c.km.0)
    } else {
        format!(
            "{:.2} km per {} model, {:.2} per {} model",
            c.km.1, c.strategy, c.km.0, c.baseline
        )
    };
    let mut warnings = Vec::new();
    warnings.extend(crate::findings::few_blocks_note(
        "drive stage's route set",
        i.blocks,
    ));
    if c.no_interventions() {
        let head = format!(
            "Driving ({km}, the route as the test unit): no interventions on either: neither {} nor {} needed one on any route ({over}; autonomy 100 % each), no verdict.",
            c.strategy, c.baseline
        );
        return with_warnings(head, &warnings);
    }
    let mean_per_route = (c.interventions.0 + c.interventions.1) as f64
        / (2.0 * i.seeds.max(1) as f64 * i.blocks.max(1) as f64);
    warnings.extend(crate::drivestats::count_warning(
        i.blocks,
        i.seeds,
        mean_per_route,
    ));
    let autonomy = match &c.autonomy {
        Some(a) if a.diff == 0.0 && a.se == 0.0 => {
            "; autonomy difference 0 on every route: no verdict".to_string()
        }
        Some(a) => format!(
            "; autonomy difference {:+.1} points, 95 % interval [{:+.1}, {:+.1}], unadjusted: {}",
            a.diff,
            a.ci95[0],
            a.ci95[1],
            crate::findings::verdict(a)
        ),
        None => String::new(),
    };
    let head = format!(
        "Driving ({km}, the route as the test unit): {} needed {:.1} interventions/km against {}'s {:.1} ({means}autonomy {:.1} % vs {:.1} %; seed-paired difference {:+.1} /km, 95 % interval [{:+.1}, {:+.1}] {over}, route-cluster sums, unadjusted: {}; smallest difference detectable with 80 % power: {:.1} /km{autonomy}).",
        c.strategy,
        c.per_km,
        c.baseline,
        c.baseline_per_km,
        c.autonomy_pct,
        c.baseline_autonomy_pct,
        i.diff,
        i.ci95[0],
        i.ci95[1],
        crate::findings::verdict(i),
        i.mdd80,
    );
    with_warnings(head, &warnings)
}

/// `head` followed by ` Warning: …` for each warning.
fn with_warnings(head: String, warnings: &[String]) -> String {
    warnings
        .iter()
        .fold(head, |s, w| format!("{s} Warning: {w}"))
}

/// Mid-ranks (1-based; tied values share the mean of their ranks).
fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let mid = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = mid;
        }
        i = j + 1;
    }
    r
}

/// Pearson's r; `None` when either side is constant or there are fewer than 2 points.
fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    let n = x.len() as f64;
    if x.len() < 2 || x.len() != y.len() {
        return None;
    }
    let (mx, my) = (x.iter().sum::<f64>() / n, y.iter().sum::<f64>() / n);
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        sxy += (a - mx) * (b - my);
        sxx += (a - mx).powi(2);
        syy += (b - my).powi(2);
    }
    (sxx > 0.0 && syy > 0.0).then(|| sxy / (sxx * syy).sqrt())
}

/// Spearman's ρ: Pearson's r of the mid-ranks; `None` when either side is constant.
pub fn spearman(x: &[f64], y: &[f64]) -> Option<f64> {
    pearson(&ranks(x), &ranks(y))
}

/// Kendall's τ_b: `(concordant − discordant) / √((n₀ − n₁)(n₀ − n₂))` with `n₀` the pairs and
/// `n₁`, `n₂` the pairs tied in x and in y; `None` when either side is constant.
pub fn kendall_tau_b(x: &[f64], y: &[f64]) -> Option<f64> {
    if x.len() != y.len() || x.len() < 2 {
        return None;
    }
    let (mut s, mut tx, mut ty, mut n0) = (0i64, 0i64, 0i64, 0i64);
    for i in 0..x.len() {
        for j in i + 1..x.len() {
            n0 += 1;
            let dx = (x[i] - x[j]).partial_cmp(&0.0)? as i64;
            let dy = (y[i] - y[j]).partial_cmp(&0.0)? as i64;
            if dx == 0 {
                tx += 1;
            }
            if dy == 0 {
                ty += 1;
            }
            s += dx * dy;
        }
    }
    let d = ((n0 - tx) as f64 * (n0 - ty) as f64).sqrt();
    (d > 0.0).then(|| s as f64 / d)
}

/// Which models an association is computed over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Subset {
    /// Every strategy of the architecture.
    All,
    /// The strategies that fine-tune a pretrained model on target labels (finetuned,
    /// finetuned-flipped, l2-sp; not AdaBN, which reads no label).
    FineTuned,
}

impl Subset {
    fn describe(self) -> &'static str {
        match self {
            Subset::All => "all strategies",
            Subset::FineTuned => "the fine-tuned strategies only",
        }
    }

    fn admits(self, s: Strategy) -> bool {
        match self {
            Subset::All => true,
            Subset::FineTuned => s.finetunes() && s.uses_target_labels(),
        }
    }
}

/// A rank coefficient and its cluster-bootstrap interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Coefficient {
    /// On all the models.
    pub value: f64,
    /// The 95 % percentile interval over the resamples where it was defined.
    pub ci95: [f64; 2],
    /// Resamples on which it was defined.
    pub resamples: usize,
}

/// The rank association between test MSE and autonomy of one architecture's models.
#[derive(Debug, Clone, PartialEq)]
pub struct Association {
    /// Architecture.
    pub arch: Arch,
    /// The models it is computed over.
    pub subset: Subset,
    /// Models (points).
    pub models: usize,
    /// Strategies (bootstrap clusters).
    pub strategies: usize,
    /// Models that drove at 100 % autonomy (ties).
    pub at_full_autonomy: usize,
    /// Spearman's ρ (`None`: MSE or autonomy constant over the models).
    pub spearman: Option<Coefficient>,
    /// Kendall's τ_b.
    pub kendall: Option<Coefficient>,
}

/// The models of `arch` in `subset` with both a test MSE and an autonomy, grouped by
/// strategy: `(strategy, [(mse, autonomy)])`.
fn points(results: &Results, arch: Arch, subset: Subset) -> Vec<(Strategy, Vec<(f64, f64)>)> {
    results
        .rows
        .iter()
        .filter(|r| r.arch == arch && subset.admits(r.strategy))
        .map(|r| {
            let p = r
                .seeds
                .iter()
                .filter_map(|s| Some((s.mse_deg2, s.autonomy_pct?)))
                .collect::<Vec<_>>();
            (r.strategy, p)
        })
        .filter(|(_, p)| !p.is_empty())
        .collect()
}

/// The association of `arch`'s models in `subset`; `None` with fewer than two strategies
/// or three models.
pub fn associate(results: &Results, arch: Arch, subset: Subset) -> Option<Association> {
    let clusters = points(results, arch, subset);
    let all: Vec<(f64, f64)> = clusters.iter().flat_map(|c| c.1.clone()).collect();
    if clusters.len() < 2 || all.len() < 3 {
        return None;
    }
    let split = |p: &[(f64, f64)]| -> (Vec<f64>, Vec<f64>) { p.iter().copied().unzip() };
    let (x, y) = split(&all);
    let mut rng = ChaCha8Rng::seed_from_u64(BOOTSTRAP_SEED);
    let (mut rhos, mut taus) = (Vec::new(), Vec::new());
    let k = clusters.len() as u64;
    for _ in 0..BOOTSTRAP_RESAMPLES {
        let mut draw = Vec::with_capacity(all.len());
        for _ in 0..k {
            draw.extend_from_slice(&clusters[(rng.next_u64() % k) as usize].1);
        }
        let (bx, by) = split(&draw);
        rhos.extend(spearman(&bx, &by));
        taus.extend(kendall_tau_b(&bx, &by));
    }
    let coefficient = |value: Option<f64>, mut boot: Vec<f64>| {
        let value = value?;
        if boot.is_empty() {
            return None;
        }
        boot.sort_by(f64::total_cmp);
        let q = |p: f64| boot[((p * (boot.len() - 1) as f64).round()) as usize];
        Some(Coefficient {
            value,
            ci95: [q(0.025), q(0.975)],
            resamples: boot.len(),
        })
    };
    Some(Association {
        arch,
        subset,
        models: all.len(),
        strategies: clusters.len(),
        at_full_autonomy: y.iter().filter(|&&a| a >= 100.0).count(),
        spearman: coefficient(spearman(&x, &y), rhos),
        kendall: coefficient(kendall_tau_b(&x, &y), taus),
    })
}

/// The sentence of an association.
pub fn association_sentence(a: &Association) -> String {
    let coef = |name: &str, c: &Option<Coefficient>| match c {
        Some(c) => format!(
            "{name} {:+.2} [{:+.2}, {:+.2}]",
            c.value, c.ci95[0], c.ci95[1]
        ),
        None => format!("{name} undefined (MSE or autonomy equal for every model)"),
    };
    let ties = if a.at_full_autonomy > 1 {
        format!(
            "; {} models tie at 100 % autonomy, which τ_b accounts for",
            a.at_full_autonomy
        )
    } else {
        String::new()
    };
    let coarse = if a.strategies < 4 {
        format!(
            "; with {} strategies as clusters the interval is a rough guide",
            a.strategies
        )
    } else {
        String::new()
    };
    format!(
        "Offline MSE against autonomy over {} ({} models of {} strategies): {}, {} (95 % cluster-bootstrap intervals over strategies, {} resamples{ties}{coarse}; negative = lower MSE goes with more autonomy).",
        a.subset.describe(),
        a.models,
        a.strategies,
        coef("Spearman's ρ", &a.spearman),
        coef("Kendall's τ_b", &a.kendall),
        BOOTSTRAP_RESAMPLES,
    )
}

/// "Does the better offline strategy also drive better?" for `arch`: of the paper's two
/// fine-tuned strategies, the one of lower mean test MSE against the other in closed loop,
/// with the within-replicate comparison of the fine-tuned strategies' orderings
/// ([`crate::concordance`]). `None` when the architecture has not both fine-tuned rows, or
/// they did not drive.
pub fn offline_vs_driving(results: &Results, arch: Arch) -> Option<String> {
    let tuned: Vec<&Row> = results
        .rows
        .iter()
        .filter(|r| r.arch == arch && r.strategy.finetunes() && r.strategy.is_papers())
        .collect();
    let [x, y] = tuned[..] else { return None };
    let mse = |r: &Row| r.summary(|s| Some(s.mse_deg2)).map(|s| s.mean);
    let (mx, my) = (mse(x)?, mse(y)?);
    let (better, other) = if mx <= my { (x, y) } else { (y, x) };
    let c = compare_drives(other, better)?;
    let i = &c.interval;
    let verdict = if i.ci95[1] < 0.0 {
        "yes: it also needs significantly fewer interventions"
    } else if i.ci95[0] > 0.0 {
        "no: it needs significantly more interventions"
    } else {
        "not measurably: no significant difference in interventions"
    };
    let mut s = format!(
        "{}: {} has the lower test MSE ({:.3} vs {:.3} deg², mean over seeds); in closed loop, {verdict}. {}",
        arch.display_name(),
        better.strategy,
        mse(better)?,
        mse(other)?,
        drive_sentence(&c)
    );
    if let Some(c) = crate::concordance::concordance(results, arch) {
        let text = crate::concordance::concordance_sentence(&c);
        // The few-blocks warning once, where the driving sentence already gave it.
        let text = match text.split_once(" Warning: ") {
            Some((head, w)) if s.contains(w) => head.to_string(),
            _ => text,
        };
        s += " ";
        s += &text;
    }
    Some(s)
}

/// One strategy's drive in the lateral-offset figure: distance (m), lateral offset (m,
/// positive = left of the lane centre) per camera frame, and the distances of its
/// interventions.
pub struct OffsetTrace<'a> {
    /// Legend label.
    pub label: &'a str,
    /// Distance along the route, m.
    pub distance_m: &'a [f64],
    /// Lateral offset from the lane centre, m.
    pub offset_m: &'a [f64],
    /// Where interventions happened, m.
    pub interventions_m: &'a [f64],
}

/// Draws the lateral offset of each trace over distance, the intervention threshold
/// (`± threshold_m`, dashed) and each intervention (a cross at the threshold on the side it
/// left). Writes a [`FIGURE_SIZE`] PNG to `out` and returns its path.
///
/// # Errors
///
/// [`ReportError`](crate::ReportError) naming `out` and the argument when there is no trace,
/// a trace is empty or of mismatched lengths, a value is not finite, or the threshold is not
/// positive; or when drawing or writing fails.
pub fn lateral_offset_figure(
    traces: &[OffsetTrace<'_>],
    threshold_m: f64,
    title: &str,
    out: &Path,
) -> Result<PathBuf> {
    check_traces(traces, threshold_m, out)?;
    let (x0, x1) = min_max(traces.iter().flat_map(|t| t.distance_m.iter().copied()));
    let x1 = if x1 > x0 { x1 } else { x0 + 1.0 };
    let (lo, hi) = min_max(
        traces
            .iter()
            .flat_map(|t| t.offset_m.iter().copied())
            .chain([-threshold_m, threshold_m]),
    );
    let pad = (hi - lo) * 0.08;
    let mut items: Vec<(String, Swatch)> = traces
        .iter()
        .enumerate()
        .map(|(k, t)| {
            let n = t.interventions_m.len();
            let label = format!(
                "{} ({n} intervention{})",
                t.label,
                if n == 1 { "" } else { "s" }
            );
            (label, Swatch::Line(palette::of_label(t.label, k), 3, false))
        })
        .collect();
    items.push((
        format!("intervention threshold ±{threshold_m} m"),
        Swatch::Line(palette::GREY, 2, true),
    ));
    canvas::figure_with_data(
        &offset_data(traces, threshold_m),
        out,
        FIGURE_SIZE,
        Some(title),
        &items,
        |_, body, path| {
            let mut chart = canvas::chart(
                body,
                x0..x1,
                (lo - pad)..(hi + pad),
                (
                    "distance along the route (m)",
                    "lateral offset from the lane centre (m, + = left)",
                ),
                path,
            )?;
            for y in [-threshold_m, threshold_m] {
                canvas::dashed_hline(&mut chart, y, (x0, x1), palette::GREY, path)?;
            }
            for (k, t) in traces.iter().enumerate() {
                draw_trace(
                    &mut chart,
                    t,
                    threshold_m,
                    palette::of_label(t.label, k),
                    path,
                )?;
            }
            Ok(())
        },
    )
}

/// Checks [`lateral_offset_figure`]'s traces and threshold.
pub(crate) fn check_traces(traces: &[OffsetTrace<'_>], threshold_m: f64, out: &Path) -> Result<()> {
    non_empty(out, "traces", traces.len())?;
    if !(threshold_m > 0.0 && threshold_m.is_finite()) {
        return Err(invalid(
            out,
            "threshold_m",
            format!("must be positive and finite, got {threshold_m}"),
        ));
    }
    for t in traces {
        non_empty(out, t.label, t.distance_m.len())?;
        crate::validate::same_len(
            out,
            "offset_m",
            "distance_m",
            t.distance_m.len(),
            t.offset_m.len(),
        )?;
        finite(out, "distance_m", t.distance_m.iter().copied())?;
        finite(out, "offset_m", t.offset_m.iter().copied())?;
        finite(out, "interventions_m", t.interventions_m.iter().copied())?;
    }
    Ok(())
}

/// One trace in `colour`, a cross at `± threshold_m` for each intervention, on the side the
/// car left the lane.
pub(crate) fn draw_trace(
    chart: &mut canvas::Chart<'_, '_>,
    t: &OffsetTrace<'_>,
    threshold_m: f64,
    colour: RGBColor,
    path: &Path,
) -> Result<()> {
    chart
        .draw_series(LineSeries::new(
            t.distance_m.iter().copied().zip(t.offset_m.iter().copied()),
            colour.stroke_width(2),
        ))
        .ctx(path)?;
    // The side it left on: the offset of the last frame before the intervention (the frame at
    // the intervention's distance is already reset to the lane centre).
    let at = |d: f64| {
        let i = t.distance_m.partition_point(|&x| x < d);
        t.offset_m[i.saturating_sub(1).min(t.offset_m.len() - 1)]
    };
    chart
        .draw_series(t.interventions_m.iter().map(|&d| {
            let y = if at(d) >= 0.0 {
                threshold_m
            } else {
                -threshold_m
            };
            Cross::new((d, y), 7, colour.stroke_width(3))
        }))
        .ctx(path)?;
    Ok(())
}

/// One strategy's models in the MSE–autonomy figure.
pub struct ModelPoints<'a> {
    /// Legend label.
    pub label: &'a str,
    /// (test MSE deg², autonomy %) per model (seed).
    pub points: &'a [(f64, f64)],
}

/// Draws autonomy against test MSE, one dot per model, one colour per strategy. Writes a
/// [`FIGURE_SIZE`] PNG to `out` and returns its path.
///
/// # Errors
///
/// [`ReportError`](crate::ReportError) naming `out` when there are no points or a value is
/// not finite; or when drawing or writing fails.
pub fn mse_autonomy_figure(groups: &[ModelPoints<'_>], title: &str, out: &Path) -> Result<PathBuf> {
    let all: Vec<(f64, f64)> = groups
        .iter()
        .flat_map(|g| g.points.iter().copied())
        .collect();
    non_empty(out, "points", all.len())?;
    finite(out, "points", all.iter().flat_map(|p| [p.0, p.1]))?;
    let (x0, x1) = min_max(all.iter().map(|p| p.0));
    let xpad = ((x1 - x0) * 0.08).max(0.05 * x1.abs().max(1e-3));
    let mut data = canvas::FigureData::new(&["series", "mse_deg2", "autonomy_pct"]);
    for g in groups {
        for p in g.points {
            data.row(vec![g.label.into(), canvas::num(p.0), canvas::num(p.1)]);
        }
    }
    let items: Vec<(String, Swatch)> = groups
        .iter()
        .enumerate()
        .map(|(k, g)| {
            (
                format!("{} (n = {})", g.label, g.points.len()),
                Swatch::Dot(palette::of_label(g.label, k)),
            )
        })
        .collect();
    canvas::figure_with_data(
        &data,
        out,
        FIGURE_SIZE,
        Some(title),
        &items,
        |_, body, path| {
            let mut chart = canvas::chart(
                body,
                (x0 - xpad)..(x1 + xpad),
                -4.0..104.0,
                ("offline test MSE (deg²)", "closed-loop autonomy (%)"),
                path,
            )?;
            for (k, g) in groups.iter().enumerate() {
                let dot = palette::of_label(g.label, k).mix(0.8).filled();
                chart
                    .draw_series(g.points.iter().map(|&p| Circle::new(p, 7, dot)))
                    .ctx(path)?;
            }
            Ok(())
        },
    )
}

/// A drive's `drive.csv` of a study run: distances, lateral offsets and the distances at
/// which the intervention count went up.
pub fn read_offsets(path: &Path) -> Result<(Vec<f64>, Vec<f64>, Vec<f64>)> {
    let cols =
        crate::study::read_columns(path, &["distance_m", "lateral_offset_m", "interventions"])?;
    let [d, off, n]: [Vec<f64>; 3] = cols.try_into().expect("three columns");
    if d.is_empty() {
        return Err(crate::ReportError::NoRows {
            path: path.to_path_buf(),
            what: "frames",
        });
    }
    let mut at = Vec::new();
    let mut last = 0.0;
    for (k, &c) in n.iter().enumerate() {
        if c > last {
            at.push(d[k]);
        }
        last = c;
    }
    Ok((d, off, at))
}

/// A study run's drive folder of `route`: `RUN/drive/route-<seed>/`.
pub fn route_dir(dir: &Path, run: &str, route: u64) -> PathBuf {
    dir.join(run)
        .join(run_files::DRIVE_DIR)
        .join(format!("route-{route}"))
}

/// The numbers of [`lateral_offset_figure`]: each trace's frames, then its interventions.
fn offset_data(traces: &[OffsetTrace<'_>], threshold_m: f64) -> canvas::FigureData {
    let mut data = canvas::FigureData::new(&[
        "series",
        "kind",
        "distance_m",
        "lateral_offset_m",
        "threshold_m",
    ]);
    for t in traces {
        for (d, o) in t.distance_m.iter().zip(t.offset_m) {
            let row = vec![
                t.label.into(),
                "frame".into(),
                canvas::num(*d),
                canvas::num(*o),
            ];
            data.row([row, vec![canvas::num(threshold_m)]].concat());
        }
        for d in t.interventions_m {
            let row = vec![
                t.label.into(),
                "intervention".into(),
                canvas::num(*d),
                String::new(),
            ];
            data.row([row, vec![canvas::num(threshold_m)]].concat());
        }
    }

    data
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fine_tuned_subset_is_the_strategies_fine_tuning_on_target_labels() {
        let admitted: Vec<Strategy> = Strategy::ALL
            .into_iter()
            .filter(|&s| Subset::FineTuned.admits(s))
            .collect();
        assert_eq!(
            admitted,
            [
                Strategy::Finetuned,
                Strategy::FinetunedFlipped,
                Strategy::L2Sp
            ]
        );
        assert!(Strategy::ALL.into_iter().all(|s| Subset::All.admits(s)));
    }

    #[test]
    fn mid_ranks_share_ties() {
        assert_eq!(ranks(&[3.0, 1.0, 3.0, 2.0]), vec![3.5, 1.0, 3.5, 2.0]);
    }

    #[test]
    fn rank_coefficients_match_hand_computed_values() {
        // Perfectly monotone decreasing: ρ = τ = −1.
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let y = [9.0, 7.0, 5.0, 2.0, 1.0];
        assert_eq!(spearman(&x, &y), Some(-1.0));
        assert_eq!(kendall_tau_b(&x, &y), Some(-1.0));
        // One swapped pair of five: τ = (9 − 1)/10 = 0.8; ρ = 1 − 6·2/(5·24) = 0.9.
        let y = [1.0, 3.0, 2.0, 4.0, 5.0];
        assert!((kendall_tau_b(&x, &y).unwrap() - 0.8).abs() < 1e-12);
        assert!((spearman(&x, &y).unwrap() - 0.9).abs() < 1e-12);
        // Ties in y (three models at 100 %): of the 6 pairs of x = [1, 2, 3, 4] and
        // y = [50, 100, 100, 100], the three with the first model are concordant and the
        // other three tied in y: S = 3, n1 = 0, n2 = 3, so τ_b = 3/√(6·3).
        let t = kendall_tau_b(&[1.0, 2.0, 3.0, 4.0], &[50.0, 100.0, 100.0, 100.0]).unwrap();
        assert!((t - 3.0 / 18f64.sqrt()).abs() < 1e-12, "{t}");
        assert_eq!(spearman(&x, &[1.0; 5]), None);
        assert_eq!(kendall_tau_b(&x, &[1.0; 5]), None);
    }
}
