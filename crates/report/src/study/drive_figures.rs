//! The report's closed-loop figures beyond the first route's offsets: per strategy every
//! route's lateral offset (small multiples), the bird's-eye map of the first route, and every
//! strategy's test MSE beside its interventions per km.

use std::path::Path;

use steerlab_spec::Arch;
use steerlab_spec::run::files as run_files;
use steerlab_study::layout;
use steerlab_study::{Results, Row};

use super::{Collect, Figure, Simulator};
use crate::drivefigs::{self, IntervalRow, RoutePanel};
use crate::driving::{self, OffsetTrace};
use crate::error::{ReportError, full_chain};
use crate::interval::t_quantile;

/// A drive's (distances, offsets, intervention distances), as [`driving::read_offsets`] reads
/// it.
type Drive = (Vec<f64>, Vec<f64>, Vec<f64>);

/// Every drive of `row` (per route in the drive stage's order, per seed), labelled `seed N`;
/// a `drive.csv` that cannot be read is listed as missing.
fn read_drives(dir: &Path, row: &Row, c: &mut Collect) -> Vec<(u64, Vec<(String, Drive)>)> {
    let Some(first) = row.seeds.iter().find(|s| !s.drive_routes.is_empty()) else {
        return Vec::new();
    };
    let routes: Vec<u64> = first.drive_routes.iter().map(|r| r.route).collect();
    routes
        .into_iter()
        .map(|route| {
            let mut drives = Vec::new();
            for s in row.seeds.iter().filter(|s| !s.drive_routes.is_empty()) {
                let csv = driving::route_dir(dir, &s.run, route).join(run_files::DRIVE_CSV);
                match driving::read_offsets(&csv) {
                    Ok(d) => drives.push((format!("seed {}", s.seed), d)),
                    Err(e) => c
                        .missing
                        .push(format!("{}: {}", csv.display(), full_chain(&e))),
                }
            }
            (route, drives)
        })
        .collect()
}

/// Per strategy of `rows`, its lateral offsets on every route (`drive_routes_<run>.png`).
pub(super) fn route_figures(
    dir: &Path,
    arch: Arch,
    rows: &[&Row],
    threshold_m: f64,
    out: &Path,
    c: &mut Collect,
) {
    for r in rows {
        let drives = read_drives(dir, r, c);
        let panels: Vec<RoutePanel<'_>> = drives
            .iter()
            .filter(|(_, d)| !d.is_empty())
            .map(|(route, d)| RoutePanel {
                route: *route,
                traces: d
                    .iter()
                    .map(|(label, (dist, off, at))| OffsetTrace {
                        label,
                        distance_m: dist,
                        offset_m: off,
                        interventions_m: at,
                    })
                    .collect(),
            })
            .collect();
        if panels.is_empty() {
            continue;
        }
        let seeds = panels.iter().map(|p| p.traces.len()).max().unwrap_or(0);
        let file = format!("drive_routes_{}.png", layout::run_name(arch, r.strategy));
        let title = format!(
            "{} · {} · lateral offset (m, + = left) over distance (m), {} routes",
            arch.display_name(),
            r.strategy,
            panels.len()
        );
        let colour = crate::palette::strategy(r.strategy);
        let drawn =
            drivefigs::route_offsets_figure(&panels, colour, threshold_m, &title, &out.join(&file))
                .map(|_| Figure {
                    file: file.clone(),
                    caption: format!(
                        "Closed loop — {} · {}: the car's lateral offset from the lane centre (m, + = left) over distance (m) on every held-out route, one panel per route, each of the strategy's {seeds} replicates (the first solid, the others lighter); crosses mark interventions (the car reset to the reference driver's pose), dashed lines the ±{threshold_m} m threshold.",
                        arch.display_name(),
                        r.strategy
                    ),
                });
        c.add(drawn, &file);
    }
}

/// The bird's-eye map of `route` with each strategy's first replicate's path
/// (`drive_map_<arch>.png`), where the simulator gives the route's lane centre.
pub(super) fn map_figure(
    dir: &Path,
    results: &Results,
    arch: Arch,
    rows: &[&Row],
    (sim, route): (&dyn Simulator, u64),
    out: &Path,
    c: &mut Collect,
) {
    let file = format!("drive_map_{arch}.png");
    let map = match sim.route_map(&results.config, route) {
        None => return,
        Some(Err(source)) => {
            let e = ReportError::Simulator {
                action: "computing the route's lane centre",
                source,
            };
            c.missing.push(format!("{file}: {}", full_chain(&e)));
            return;
        }
        Some(Ok(m)) => m,
    };
    let mut read = Vec::new();
    for r in rows {
        let Some(first) = r.seeds.iter().find(|s| !s.drive_routes.is_empty()) else {
            continue;
        };
        let csv = driving::route_dir(dir, &first.run, route).join(run_files::DRIVE_CSV);
        match driving::read_offsets(&csv) {
            Ok(d) => read.push((r.strategy.to_string(), first.seed, d)),
            Err(e) => c
                .missing
                .push(format!("{}: {}", csv.display(), full_chain(&e))),
        }
    }
    if read.is_empty() {
        return;
    }
    let traces: Vec<OffsetTrace<'_>> = read
        .iter()
        .map(|(label, _, (d, off, at))| OffsetTrace {
            label,
            distance_m: d,
            offset_m: off,
            interventions_m: at,
        })
        .collect();
    let ex = drivefigs::exaggeration(&map);
    let scale = if ex > 1.0 {
        format!(
            "are drawn {ex}× wider than they are, so that they can be told apart on a route this long"
        )
    } else {
        "are drawn at true scale".to_string()
    };
    let threshold_m = sim.intervention_threshold_m();
    let title = format!("{} · route {route} from above", arch.display_name());
    let drawn = drivefigs::route_map_figure(&map, &traces, threshold_m, &title, &out.join(&file))
        .map(|_| Figure {
            file: file.clone(),
            caption: format!(
                "Closed loop — {}: held-out route {route} from above (x, y in m), with each strategy's path (its first replicate); the car's lateral offsets, the lane (solid grey edges) and the ±{threshold_m} m intervention threshold (dashed) {scale}; crosses mark interventions, the dot the start.",
                arch.display_name()
            ),
        });
    c.add(drawn, &file);
}

/// (mean, low, high) of `values` with the 95 % t interval over them (a point for one value).
fn t_interval(values: &[f64]) -> Option<[f64; 3]> {
    let n = values.len();
    let m = values.iter().sum::<f64>() / n.max(1) as f64;
    match n {
        0 => None,
        1 => Some([m, m, m]),
        _ => {
            let var = values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1) as f64;
            let h = t_quantile(0.975, (n - 1) as f64) * (var / n as f64).sqrt();
            Some([m, m - h, m + h])
        }
    }
}

/// Every strategy's test MSE beside its interventions per km (`drive_intervals_<arch>.png`).
pub(super) fn intervals_figure(arch: Arch, rows: &[&Row], out: &Path, c: &mut Collect) {
    let mut table = Vec::new();
    for r in rows {
        let mse: Vec<f64> = r.seeds.iter().map(|s| s.mse_deg2).collect();
        let Some(mse) = t_interval(&mse) else {
            continue;
        };
        let per_km = crate::drivestats::strategy_driving(r).map(|d| {
            let i = d.per_km;
            [i.diff, i.ci95[0], i.ci95[1]]
        });
        table.push((r.strategy.to_string(), mse, per_km));
    }
    if table.iter().all(|t| t.2.is_none()) {
        return;
    }
    let rows_drawn: Vec<IntervalRow<'_>> = table
        .iter()
        .map(|(label, mse, per_km)| IntervalRow {
            label,
            mse: *mse,
            per_km: *per_km,
        })
        .collect();
    let file = format!("drive_intervals_{arch}.png");
    let title = format!(
        "{} · test MSE (Table I) beside interventions per km",
        arch.display_name()
    );
    let drawn = drivefigs::drive_intervals_figure(
        &rows_drawn,
        (
            "test MSE (deg²), mean and 95 % t interval over replicates",
            "interventions per km, mean and 95 % interval",
        ),
        &title,
        &out.join(&file),
    )
    .map(|_| Figure {
        file: file.clone(),
        caption: format!(
            "Closed loop — {}: per strategy (its own colour), Table I's test MSE (left: mean over replicates, 95 % t interval over replicates) beside its interventions per km in closed loop (right: mean over replicates of the pooled rate, 95 % interval over replicates and routes from route-cluster sums, which allow over-dispersed counts; lower ends clamped at 0).",
            arch.display_name()
        ),
    });
    c.add(drawn, &file);
}
