//! Driving statistics beside the MSE's, with the **route** as the test block and the trained
//! model (a replicate) as the unit of evidence: every interval here is a
//! [`crate::interval::BlockSums`] interval, which counts training randomness (the spread over
//! replicates) and route sampling (the cluster variance over routes, less the replicate × route
//! interaction the first already counts).
//!
//! - **Autonomy** of two strategies, paired by replicate: per route the difference of the two
//!   models' NVIDIA autonomies weighted by the route's driving time, so `d_s` is the difference
//!   of the time-weighted mean autonomies (the pooled autonomy where no route's autonomy is
//!   clamped at 0).
//! - **Interventions per km** of one strategy ([`StrategyDriving`]): the same sums with nothing
//!   subtracted (`Δ[s][b]` = the route's interventions, `w` its km), so the interval of the mean
//!   over replicates of the pooled rate counts replicates and routes: route-cluster sums, which
//!   allow any over-dispersion of the counts within a route. How that interval covers on
//!   over-dispersed counts was simulated ([`crate::interval::counts`]); where the study's case
//!   covered outside 92–98 %, the findings say so ([`count_warning`]).
//! - **Recovery** from starts off the lane centre: per model the recovered share with its
//!   Wilson interval (the trials taken as independent), beside the reference driver's; and two
//!   strategies' shares compared seed-paired, the route's trials as its weight.

use std::path::Path;

use steerlab_spec::run::files as run_files;
use steerlab_study::{Row, SeedRow, Strategy};

use crate::error::{ReportError, Result};
use crate::interval::{BlockSums, PairedInterval};

/// The paired seeds of rows `a` and `b` whose drives cover the same routes in the same order
/// (and as many routes as the first pair's).
pub(crate) fn drive_pairs<'r>(a: &'r Row, b: &'r Row) -> Vec<(&'r SeedRow, &'r SeedRow)> {
    let pairs: Vec<_> = a
        .seeds
        .iter()
        .filter_map(|sa| {
            let sb = b.seeds.iter().find(|sb| sb.seed == sa.seed)?;
            let same = !sa.drive_routes.is_empty()
                && sa.drive_routes.len() == sb.drive_routes.len()
                && sa
                    .drive_routes
                    .iter()
                    .zip(&sb.drive_routes)
                    .all(|(x, y)| x.route == y.route);
            same.then_some((sa, sb))
        })
        .collect();
    match pairs.first() {
        Some((first, _)) => {
            let routes: Vec<u64> = first.drive_routes.iter().map(|r| r.route).collect();
            pairs
                .into_iter()
                .filter(|(sa, _)| sa.drive_routes.iter().map(|r| r.route).eq(routes.clone()))
                .collect()
        }
        None => pairs,
    }
}

/// Seconds NVIDIA's autonomy charges an intervention (the study's drives: 6 s).
const PENALTY_S: f64 = 6.0;

/// NVIDIA's autonomy of one route's drive without the clamp at 0, %: `100·(1 − 6 s ·
/// interventions / seconds driven)`. Its mean over routes weighted by the seconds driven is
/// the pooled autonomy of all of them; a mean of the clamped per-route figures is not (a
/// 17-second route with three interventions would count 0 % instead of −6 %, so the mean
/// would rise with every route that clamps).
pub(crate) fn route_autonomy(d: &steerlab_study::RouteDrive) -> f64 {
    if d.elapsed_s <= 0.0 {
        return d.autonomy_pct;
    }
    100.0 * (1.0 - PENALTY_S * d.interventions as f64 / d.elapsed_s)
}

/// The seed-paired autonomy interval (points, B − A) of `pairs`: per route the difference of
/// the autonomies weighted by the mean of the two drives' seconds (module docs); `None` with
/// fewer than 2 routes.
pub(crate) fn autonomy_interval(pairs: &[(&SeedRow, &SeedRow)]) -> Option<PairedInterval> {
    let routes = pairs.first()?.0.drive_routes.len();
    let mut sums = BlockSums::new(routes);
    let (mut mag, mut n) = (0.0, 0usize);
    for (sa, sb) in pairs {
        let (mut delta, mut weight) = (Vec::with_capacity(routes), Vec::with_capacity(routes));
        for (x, y) in sa.drive_routes.iter().zip(&sb.drive_routes) {
            let w = 0.5 * (x.elapsed_s + y.elapsed_s);
            let (ax, ay) = (route_autonomy(x), route_autonomy(y));
            delta.push((ay - ax) * w);
            weight.push(w);
            mag += 0.5 * (ax.abs() + ay.abs());
            n += 1;
        }
        sums.push_seed(delta, weight);
    }
    sums.set_scale(mag / n.max(1) as f64);
    sums.interval()
}

/// One strategy's driving over its replicates: interventions per km and autonomy, each the
/// mean over replicates with its interval over replicates and routes (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct StrategyDriving {
    /// The strategy.
    pub strategy: Strategy,
    /// Replicates (seeds) that drove every route.
    pub seeds: usize,
    /// Routes.
    pub routes: usize,
    /// Km each model drove.
    pub km: f64,
    /// Interventions of every model together.
    pub interventions: u64,
    /// Mean over replicates of the pooled interventions per km, with its interval.
    pub per_km: PairedInterval,
    /// Mean over replicates of the time-weighted autonomy (%), with its interval.
    pub autonomy: PairedInterval,
}

/// [`StrategyDriving`] of `row`: the seeds that drove the routes of its first driving seed;
/// `None` when none drove or the routes are fewer than 2.
pub fn strategy_driving(row: &Row) -> Option<StrategyDriving> {
    let first = row.seeds.iter().find(|s| !s.drive_routes.is_empty())?;
    let routes: Vec<u64> = first.drive_routes.iter().map(|r| r.route).collect();
    let seeds: Vec<&SeedRow> = row
        .seeds
        .iter()
        .filter(|s| s.drive_routes.iter().map(|r| r.route).eq(routes.clone()))
        .collect();
    let (mut counts, mut aut) = (BlockSums::new(routes.len()), BlockSums::new(routes.len()));
    let (mut total, mut km, mut aut_mag) = (0u64, 0.0, 0.0);
    for s in &seeds {
        let r = &s.drive_routes;
        counts.push_seed(
            r.iter().map(|d| d.interventions as f64).collect(),
            r.iter().map(|d| d.km).collect(),
        );
        aut.push_seed(
            r.iter().map(|d| route_autonomy(d) * d.elapsed_s).collect(),
            r.iter().map(|d| d.elapsed_s).collect(),
        );
        total += r.iter().map(|d| d.interventions).sum::<u64>();
        km += r.iter().map(|d| d.km).sum::<f64>();
        aut_mag += r.iter().map(|d| route_autonomy(d).abs()).sum::<f64>() / r.len() as f64;
    }
    let n = seeds.len() as f64;
    km /= n;
    counts.set_scale(total as f64 / (n * km).max(1e-12));
    aut.set_scale(aut_mag / n);
    Some(StrategyDriving {
        strategy: row.strategy,
        seeds: seeds.len(),
        routes: routes.len(),
        km,
        interventions: total,
        per_km: counts.interval()?,
        autonomy: aut.interval()?,
    })
}

/// The Wilson score interval (95 %) of `k` successes in `n` trials: (share, low, high); `None`
/// for no trials.
pub fn wilson(k: u64, n: u64) -> Option<[f64; 3]> {
    if n == 0 {
        return None;
    }
    const Z: f64 = 1.959_963_984_540_054;
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let z2 = Z * Z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = Z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / (1.0 + z2 / n);
    Some([p, (centre - half).max(0.0), (centre + half).min(1.0)])
}

/// One route's recovery trials: the model's and the reference driver's (recovered, trials).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RouteRecovery {
    /// Trials the model recovered.
    pub recovered: u64,
    /// Trials the model ran.
    pub trials: u64,
    /// Trials the reference driver recovered.
    pub reference_recovered: u64,
    /// Trials the reference driver ran.
    pub reference_trials: u64,
}

/// The recovery trials of `RUN/drive/route-<route>/drive.json`; `Ok(None)` when the drive ran
/// none (`"recovery": null`). An unreadable file or a bad field is an error naming the file
/// and the field.
pub fn read_recovery(path: &Path) -> Result<Option<RouteRecovery>> {
    let text = std::fs::read_to_string(path).map_err(|source| ReportError::File {
        action: "reading",
        path: path.to_path_buf(),
        source,
    })?;
    let bad = |arg: &str, reason: String| ReportError::Invalid {
        path: path.to_path_buf(),
        arg: arg.to_string(),
        reason,
    };
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| bad("drive.json", e.to_string()))?;
    let pair = |key: &str| -> Result<Option<(u64, u64)>> {
        match &v[key] {
            serde_json::Value::Null => Ok(None),
            r => {
                let field = |f: &str| {
                    r[f].as_u64()
                        .ok_or_else(|| bad(&format!("{key}.{f}"), format!("not a count: {}", r[f])))
                };
                let (k, n) = (field("recovered")?, field("trials")?);
                if k > n {
                    return Err(bad(
                        &format!("{key}.recovered"),
                        format!("{k} recovered of {n} trials"),
                    ));
                }
                Ok(Some((k, n)))
            }
        }
    };
    let (Some((recovered, trials)), reference) = (pair("recovery")?, pair("reference_recovery")?)
    else {
        return Ok(None);
    };
    let (reference_recovered, reference_trials) = reference.unwrap_or((0, 0));
    Ok(Some(RouteRecovery {
        recovered,
        trials,
        reference_recovered,
        reference_trials,
    }))
}

/// A model's recovery trials on every route of the drive stage, in route order; `Ok(None)`
/// when a route ran none or has no `drive.json`.
pub fn model_recovery(dir: &Path, s: &SeedRow) -> Result<Option<Vec<RouteRecovery>>> {
    let mut out = Vec::with_capacity(s.drive_routes.len());
    for r in &s.drive_routes {
        let path = crate::driving::route_dir(dir, &s.run, r.route).join(run_files::DRIVE_JSON);
        if !path.exists() {
            return Ok(None);
        }
        match read_recovery(&path)? {
            Some(x) => out.push(x),
            None => return Ok(None),
        }
    }
    Ok((!out.is_empty()).then_some(out))
}

/// One strategy's recovery: per replicate (seed, recovered, trials), and the reference
/// driver's (recovered, trials) on the same starts (of its first replicate's routes).
#[derive(Debug, Clone, PartialEq)]
pub struct StrategyRecovery {
    /// The strategy.
    pub strategy: Strategy,
    /// (seed, recovered, trials) per replicate.
    pub per_seed: Vec<(u64, u64, u64)>,
    /// The reference driver's (recovered, trials) on the first replicate's starts.
    pub reference: (u64, u64),
}

impl StrategyRecovery {
    /// Recovered and trials over every replicate.
    pub fn pooled(&self) -> (u64, u64) {
        self.per_seed
            .iter()
            .fold((0, 0), |(k, n), s| (k + s.1, n + s.2))
    }
}

/// The recovery of `row`'s models that ran trials (`Ok(None)`: none did).
pub fn strategy_recovery(dir: &Path, row: &Row) -> Result<Option<StrategyRecovery>> {
    let mut per_seed = Vec::new();
    let mut reference = None;
    for s in &row.seeds {
        let Some(routes) = model_recovery(dir, s)? else {
            continue;
        };
        let sum = |f: fn(&RouteRecovery) -> u64| routes.iter().map(f).sum::<u64>();
        per_seed.push((s.seed, sum(|r| r.recovered), sum(|r| r.trials)));
        reference.get_or_insert((sum(|r| r.reference_recovered), sum(|r| r.reference_trials)));
    }
    Ok(reference.map(|reference| StrategyRecovery {
        strategy: row.strategy,
        per_seed,
        reference,
    }))
}

/// The clause of one strategy's recovery, e.g. `finetuned recovered 12 of 60 starts (20 %,
/// Wilson 95 % [12, 32]; per model (seed), Wilson 95 % in %: 4/20 [8, 42], 5/20 [11, 47],
/// 3/20 [5, 36])`: the pooled share and every model's, each with its Wilson interval.
pub fn recovery_clause(r: &StrategyRecovery) -> String {
    let (k, n) = r.pooled();
    let per: Vec<String> = r
        .per_seed
        .iter()
        .map(|s| match wilson(s.1, s.2) {
            Some([_, lo, hi]) => format!("{}/{} [{:.0}, {:.0}]", s.1, s.2, 100.0 * lo, 100.0 * hi),
            None => format!("{}/{}", s.1, s.2),
        })
        .collect();
    let share = wilson(k, n).map_or("no trials".to_string(), |[p, lo, hi]| {
        format!(
            "{:.0} %, Wilson 95 % [{:.0}, {:.0}]",
            100.0 * p,
            100.0 * lo,
            100.0 * hi
        )
    });
    format!(
        "{} recovered {k} of {n} starts ({share}; per model (seed), Wilson 95 % in %: {})",
        r.strategy,
        per.join(", ")
    )
}

/// A recovery comparison: the seed-paired interval of the recovered shares (points, B − A),
/// and the pooled (recovered, trials) of A and of B.
pub type RecoveryComparison = (PairedInterval, (u64, u64), (u64, u64));

/// The seed-paired comparison of two strategies' recovered shares (points, B − A), the
/// routes as blocks weighted by their trials; `None` when a paired model ran no trials or
/// the routes are fewer than 2. Also the pooled (recovered, trials) of A and B.
pub fn compare_recovery(dir: &Path, a: &Row, b: &Row) -> Result<Option<RecoveryComparison>> {
    let pairs = drive_pairs(a, b);
    let Some(routes) = pairs.first().map(|p| p.0.drive_routes.len()) else {
        return Ok(None);
    };
    let mut sums = BlockSums::new(routes);
    let (mut ka, mut na, mut kb, mut nb) = (0, 0, 0, 0);
    for (sa, sb) in &pairs {
        let (Some(ra), Some(rb)) = (model_recovery(dir, sa)?, model_recovery(dir, sb)?) else {
            return Ok(None);
        };
        let mut delta = Vec::with_capacity(routes);
        let mut weight = Vec::with_capacity(routes);
        for (x, y) in ra.iter().zip(&rb) {
            if x.trials != y.trials {
                return Ok(None);
            }
            delta.push(100.0 * (y.recovered as f64 - x.recovered as f64));
            weight.push(x.trials as f64);
            (ka, na, kb, nb) = (
                ka + x.recovered,
                na + x.trials,
                kb + y.recovered,
                nb + y.trials,
            );
        }
        sums.push_seed(delta, weight);
    }
    sums.set_scale(100.0);
    Ok(sums.interval().map(|i| (i, (ka, na), (kb, nb))))
}

/// The recovery clause of a comparison of A (baseline) and B: both shares and the
/// seed-paired difference with its interval, or why there is no verdict.
pub fn recovery_comparison_clause(
    a: Strategy,
    b: Strategy,
    (i, (ka, na), (kb, nb)): &RecoveryComparison,
) -> String {
    let pct = |k: u64, n: u64| 100.0 * k as f64 / n.max(1) as f64;
    let head = format!(
        "Recovery from starts off the lane centre: {b} {kb} of {nb} ({:.0} %) against {a}'s {ka} of {na} ({:.0} %)",
        pct(*kb, *nb),
        pct(*ka, *na)
    );
    if ka == kb && (*ka == 0 || *ka == *na) {
        let what = if *ka == 0 { "neither" } else { "both" };
        return format!(
            "{head}: {what} recovered {} start, no verdict.",
            if *ka == 0 { "a single" } else { "every" }
        );
    }
    format!(
        "{head}; seed-paired difference {:+.0} points, 95 % interval [{:+.0}, {:+.0}] {}, unadjusted: {}.",
        i.diff,
        i.ci95[0],
        i.ci95[1],
        crate::findings::over(i, "routes"),
        crate::findings::verdict(i)
    )
}

/// The clause of one strategy's driving, e.g. `finetuned 2.3 /km [0.9, 3.7], autonomy 85.1 %
/// [78.0, 92.2]` (the lower ends clamped at 0 km⁻¹, the autonomy's ends at 0 and 100 %).
pub fn driving_clause(d: &StrategyDriving) -> String {
    if d.interventions == 0 {
        return format!(
            "{} no intervention on any route (autonomy 100 %)",
            d.strategy
        );
    }
    let (p, a) = (&d.per_km, &d.autonomy);
    format!(
        "{} {:.1} /km [{:.1}, {:.1}], autonomy {:.1} % [{:.1}, {:.1}]",
        d.strategy,
        p.diff,
        p.ci95[0].max(0.0),
        p.ci95[1],
        a.diff,
        a.ci95[0].max(0.0),
        a.ci95[1].min(100.0)
    )
}

/// The closed-loop finding of `arch`: every strategy's interventions per km and autonomy with
/// their intervals over replicates and routes, and, where the drives ran recovery trials,
/// every strategy's recovered share (Wilson) beside the reference driver's. `None` without
/// drives; else the sentence and the intervals it states.
pub fn closed_loop_finding(
    dir: &Path,
    results: &steerlab_study::Results,
    arch: steerlab_spec::Arch,
) -> Option<(String, usize)> {
    let rows: Vec<&Row> = results.rows.iter().filter(|r| r.arch == arch).collect();
    let driving: Vec<StrategyDriving> = rows.iter().filter_map(|r| strategy_driving(r)).collect();
    let first = driving.first()?;
    let unit = if first.seeds > 1 {
        format!(
            "over {} replicates and {} routes",
            first.seeds, first.routes
        )
    } else {
        format!(
            "over {} routes (one replicate: training randomness not counted)",
            first.routes
        )
    };
    // Each strategy's distance when they differ (the primary questions' models drive farther).
    let same_km = driving
        .iter()
        .all(|d| (d.km - first.km).abs() <= 0.01 * d.km.max(first.km));
    let clauses: Vec<String> = driving
        .iter()
        .map(|d| match same_km {
            true => driving_clause(d),
            false => format!("{} ({:.2} km a model)", driving_clause(d), d.km),
        })
        .collect();
    let km = match same_km {
        true => format!("{:.2} km per model", first.km),
        false => "the distance of each strategy's models in brackets".into(),
    };
    let mut n = 2 * driving.len();
    let mut text = format!(
        "{}: interventions per km and autonomy (per route without the clamp at 0, weighted by time) per strategy, mean over replicates with 95 % intervals {unit} (route-cluster sums; {km}): {}.",
        arch.display_name(),
        clauses.join("; ")
    );
    let mut rec = Vec::new();
    let mut reference = None;
    for r in &rows {
        match strategy_recovery(dir, r) {
            Ok(Some(x)) => {
                reference.get_or_insert(x.reference);
                rec.push(recovery_clause(&x));
            }
            Ok(None) => {}
            Err(e) => rec.push(format!(
                "{}: not read ({})",
                r.strategy,
                crate::error::full_chain(&e)
            )),
        }
    }
    if let Some((k, m)) = reference {
        n += rec.len();
        let share = wilson(k, m).map_or(String::new(), |[p, lo, hi]| {
            format!(
                " ({:.0} %, Wilson 95 % [{:.0}, {:.0}])",
                100.0 * p,
                100.0 * lo,
                100.0 * hi
            )
        });
        text += &format!(
            " Recovery from starts off the lane centre (Wilson intervals treat a model's trials as independent): {}; the reference driver recovered {k} of {m}{share}.",
            rec.join("; ")
        );
    }
    if let Some(w) = crate::findings::few_blocks_note("drive stage's route set", first.routes) {
        text += &format!(" Warning: {w}");
    }
    Some((text, n))
}

/// Route counts the count-coverage simulation was run at, for [`count_warning`].
fn simulated_routes(routes: usize) -> usize {
    match routes {
        0..=5 => 4,
        6..=13 => 8,
        _ => 20,
    }
}

/// The warning for an interventions-per-km comparison over `routes` routes and `seeds`
/// replicates with `mean_per_route` interventions per route and model: where the coverage
/// simulation's matching cases ([`crate::interval::counts::COUNT_COVERAGE`]) covered outside
/// 92–98 %, the clause naming them; else `None`.
pub fn count_warning(routes: usize, seeds: usize, mean_per_route: f64) -> Option<String> {
    use crate::interval::counts::{COUNT_COVERAGE, Regime};
    let r = simulated_routes(routes);
    let s = if seeds <= 4 { 3 } else { 5 };
    let regimes: &[Regime] = if mean_per_route < 1.0 {
        &[Regime::Rare]
    } else {
        &[Regime::Common, Regime::Unequal]
    };
    let off: Vec<String> = COUNT_COVERAGE
        .iter()
        .filter(|c| c.routes == r && c.seeds == s && regimes.contains(&c.regime))
        .filter(|c| !(0.92..=0.98).contains(&c.coverage))
        .map(|c| format!("{:.1} % ({})", 100.0 * c.coverage, c.regime.describe()))
        .collect();
    (!off.is_empty()).then(|| {
        format!(
            "in the coverage simulation of over-dispersed interventions (docs/statistics.md) at {r} routes and {s} replicates, the 95 % interval of interventions/km covered {}, outside 92–98 %: read it with care.",
            off.join(", ")
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_matches_hand_computed_values() {
        // 0 of 20: [0, 16.1 %]; 20 of 20: [83.9 %, 100 %]; 5 of 10: [23.7 %, 76.3 %].
        let [p, lo, hi] = wilson(0, 20).unwrap();
        assert_eq!((p, lo), (0.0, 0.0));
        assert!((hi - 0.161_134).abs() < 1e-5, "{hi}");
        let [_, lo, hi] = wilson(20, 20).unwrap();
        assert!((lo - 0.838_866).abs() < 1e-5 && hi == 1.0, "{lo} {hi}");
        let [_, lo, hi] = wilson(5, 10).unwrap();
        assert!((lo - 0.236_593).abs() < 1e-5 && (hi - 0.763_407).abs() < 1e-5);
        assert_eq!(wilson(0, 0), None);
    }

    #[test]
    fn recovery_is_read_from_drive_json_and_bad_fields_are_named() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("drive.json");
        std::fs::write(
            &p,
            r#"{"recovery": {"trials": 20, "recovered": 3}, "reference_recovery": {"trials": 20, "recovered": 20}}"#,
        )
        .unwrap();
        assert_eq!(
            read_recovery(&p).unwrap(),
            Some(RouteRecovery {
                recovered: 3,
                trials: 20,
                reference_recovered: 20,
                reference_trials: 20
            })
        );
        std::fs::write(&p, r#"{"recovery": null, "reference_recovery": null}"#).unwrap();
        assert_eq!(read_recovery(&p).unwrap(), None);
        std::fs::write(&p, r#"{"recovery": {"trials": 2, "recovered": 3}}"#).unwrap();
        let e = read_recovery(&p).unwrap_err().to_string();
        assert!(
            e.contains("recovery.recovered") && e.contains("drive.json"),
            "{e}"
        );
        std::fs::write(&p, r#"{"recovery": {"trials": -1, "recovered": 0}}"#).unwrap();
        let e = read_recovery(&p).unwrap_err().to_string();
        assert!(e.contains("recovery.trials"), "{e}");
    }

    #[test]
    fn the_count_warning_names_the_cases_outside_92_to_98_percent() {
        use crate::interval::counts::COUNT_COVERAGE;
        for c in COUNT_COVERAGE {
            let mean = if c.regime == crate::interval::counts::Regime::Rare {
                0.3
            } else {
                2.0
            };
            let w = count_warning(c.routes, c.seeds, mean);
            if !(0.92..=0.98).contains(&c.coverage) {
                let w = w.expect("a case outside 92–98 % warns");
                assert!(w.contains(&format!("{:.1} %", 100.0 * c.coverage)), "{w}");
            }
        }
        assert_eq!(simulated_routes(6), 8);
        assert_eq!(simulated_routes(24), 20);
    }
}
