//! The closed-loop figures beyond the first route's offsets: per strategy, small multiples of
//! every route's lateral offset over distance ([`route_offsets_figure`]); a bird's-eye map of
//! one route with each strategy's path ([`route_map_figure`]); and per strategy its test MSE
//! beside its interventions per km, each with its interval ([`drive_intervals_figure`]). Every
//! strategy is drawn in its own colour ([`crate::palette::strategy`]).

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use crate::canvas::{self, DrawContext, Swatch};
use crate::driving::{OffsetTrace, check_traces, draw_trace};
use crate::error::Result;
use crate::palette;
use crate::study::RouteMap;
use crate::validate::{finite, invalid, min_max, non_empty};

/// One route's panel of [`route_offsets_figure`]: the route's seed and each replicate's drive.
pub struct RoutePanel<'a> {
    /// The route's road seed.
    pub route: u64,
    /// Each replicate's drive of it (the first drawn solid, the others lighter).
    pub traces: Vec<OffsetTrace<'a>>,
}

/// Panels per row of [`route_offsets_figure`].
const GRID_COLUMNS: usize = 5;

/// Draws one strategy's lateral offset over distance on every route, a small panel per route
/// (shared axes), each replicate's drive in `colour` (the first solid, the others lighter),
/// crosses at the threshold where it intervened, the `± threshold_m` lines dashed. Writes a
/// PNG 1,600 px wide (and its SVG and CSV) to `out`.
///
/// # Errors
///
/// [`ReportError`](crate::ReportError) naming `out` and the argument when there is no panel,
/// a trace is empty, of mismatched lengths or not finite, or the threshold is not positive; or
/// when drawing or writing fails.
pub fn route_offsets_figure(
    panels: &[RoutePanel<'_>],
    colour: RGBColor,
    threshold_m: f64,
    title: &str,
    out: &Path,
) -> Result<PathBuf> {
    non_empty(out, "panels", panels.len())?;
    for p in panels {
        check_traces(&p.traces, threshold_m, out)?;
    }
    let all = || panels.iter().flat_map(|p| &p.traces);
    let (_, x1) = min_max(all().flat_map(|t| t.distance_m.iter().copied()));
    let x1 = x1.max(1.0);
    let (lo, hi) = min_max(
        all()
            .flat_map(|t| t.offset_m.iter().copied())
            .chain([-threshold_m, threshold_m]),
    );
    let pad = 0.1 * (hi - lo);
    let cols = GRID_COLUMNS.min(panels.len());
    let rows = panels.len().div_ceil(cols);
    let size = (1600, 130 + 250 * rows as u32);
    let items = vec![
        (
            "first replicate".to_string(),
            Swatch::Line(colour, 3, false),
        ),
        (
            "other replicates".to_string(),
            Swatch::Line(lighter(colour), 3, false),
        ),
        (
            format!("× intervention · threshold ±{threshold_m} m"),
            Swatch::Line(palette::GREY, 2, true),
        ),
    ];
    let data = routes_data(panels);
    canvas::figure_with_data(&data, out, size, Some(title), &items, |_, body, path| {
        let cells = body.split_evenly((rows, cols));
        for (cell, p) in cells.iter().zip(panels) {
            let axes = (x1, (lo - pad, hi + pad));
            draw_route_panel(cell, p, axes, (colour, threshold_m), path)?;
        }
        Ok(())
    })
}

/// One route's panel of [`route_offsets_figure`] on `cell`: the axes `0..x1` by `y`, each
/// replicate's trace (the first in `colour`, on top; the others lighter), the threshold.
fn draw_route_panel(
    cell: &canvas::Area<'_>,
    p: &RoutePanel<'_>,
    (x1, (y0, y1)): (f64, (f64, f64)),
    (colour, threshold_m): (RGBColor, f64),
    path: &Path,
) -> Result<()> {
    let mut chart = ChartBuilder::on(cell)
        .caption(format!("route {}", p.route), canvas::bold(18.0))
        .margin(6)
        .x_label_area_size(34)
        .y_label_area_size(46)
        .build_cartesian_2d(0.0..x1, y0..y1)
        .ctx(path)?;
    chart
        .configure_mesh()
        .x_labels(4)
        .y_labels(5)
        .x_label_formatter(&|v| canvas::fmt_tick(*v))
        .y_label_formatter(&|v| canvas::fmt_tick(*v))
        .label_style(canvas::text(14.0))
        .bold_line_style(RGBColor(230, 230, 230))
        .light_line_style(TRANSPARENT)
        .draw()
        .ctx(path)?;
    for y in [-threshold_m, threshold_m] {
        canvas::dashed_hline(&mut chart, y, (0.0, x1), palette::GREY, path)?;
    }
    for (k, t) in p.traces.iter().enumerate().rev() {
        let c = if k == 0 { colour } else { lighter(colour) };
        draw_trace(&mut chart, t, threshold_m, c, path)?;
    }
    Ok(())
}

/// The numbers of [`route_offsets_figure`]: per route and replicate its frames, then its
/// interventions.
fn routes_data(panels: &[RoutePanel<'_>]) -> canvas::FigureData {
    let mut data = canvas::FigureData::new(&[
        "route",
        "replicate",
        "kind",
        "distance_m",
        "lateral_offset_m",
    ]);
    for p in panels {
        for t in &p.traces {
            let row = |kind: &str, d: f64, o: String| {
                vec![
                    p.route.to_string(),
                    t.label.into(),
                    kind.into(),
                    canvas::num(d),
                    o,
                ]
            };
            for (d, o) in t.distance_m.iter().zip(t.offset_m) {
                data.row(row("frame", *d, canvas::num(*o)));
            }
            for d in t.interventions_m {
                data.row(row("intervention", *d, String::new()));
            }
        }
    }
    data
}

/// `c` mixed halfway with white: the other replicates' lines.
fn lighter(c: RGBColor) -> RGBColor {
    let m = |v: u8| ((u16::from(v) + 255) / 2) as u8;
    RGBColor(m(c.0), m(c.1), m(c.2))
}

/// A drive on the map: its label (a strategy's name: its colour), and the car's lateral offset
/// (m) at each distance (m) along the route, and where it intervened (m).
pub type MapTrace<'a> = OffsetTrace<'a>;

/// The lane-centre point and left normal of `map` at `distance_m` (linear between points,
/// clamped at the ends).
fn at(map: &RouteMap, distance_m: f64) -> ([f64; 2], [f64; 2]) {
    let u = (distance_m / map.step_m).clamp(0.0, (map.centre.len() - 1) as f64);
    let i = (u.floor() as usize).min(map.centre.len().saturating_sub(2));
    let f = u - i as f64;
    let j = (i + 1).min(map.centre.len() - 1);
    let lerp = |a: [f64; 2], b: [f64; 2]| [a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1])];
    (
        lerp(map.centre[i], map.centre[j]),
        lerp(map.left[i], map.left[j]),
    )
}

/// The lateral exaggeration of the map: a round factor (1, 2, 5, 10, 20, 50, …) that makes
/// the lane about 6 % of the route's extent, at least 1.
pub fn exaggeration(map: &RouteMap) -> f64 {
    let (x0, x1) = min_max(map.centre.iter().map(|p| p[0]));
    let (y0, y1) = min_max(map.centre.iter().map(|p| p[1]));
    let want = 0.06 * (x1 - x0).max(y1 - y0) / map.lane_width_m;
    if want.is_nan() || want <= 1.0 {
        return 1.0;
    }
    let mut f = 1.0;
    for step in [2.0, 2.5, 2.0].iter().cycle() {
        if f * step > want {
            break;
        }
        f *= step;
    }
    f
}

/// Checks a [`RouteMap`].
fn check_map(map: &RouteMap, out: &Path) -> Result<()> {
    non_empty(out, "map.centre", map.centre.len())?;
    if map.centre.len() != map.left.len() || map.centre.len() < 2 {
        return Err(invalid(
            out,
            "map",
            format!(
                "{} centre points and {} normals (at least 2 each)",
                map.centre.len(),
                map.left.len()
            ),
        ));
    }
    if !(map.step_m > 0.0 && map.lane_width_m > 0.0) {
        return Err(invalid(
            out,
            "map",
            format!(
                "step {} m, lane width {} m: both must be positive",
                map.step_m, map.lane_width_m
            ),
        ));
    }
    finite(
        out,
        "map",
        map.centre.iter().chain(&map.left).flatten().copied(),
    )
}

/// Draws a bird's-eye map of one route: its lane (edges solid grey, the intervention threshold
/// dashed) and each trace's path in its strategy's colour, interventions crossed, the lateral
/// offsets (and the lane) widened by [`exaggeration`] so they can be seen on a route hundreds
/// of metres long (the title says by how much); equal scales on both axes otherwise. Writes a
/// [`crate::FIGURE_SIZE`] PNG (and its SVG and CSV) to `out`.
///
/// # Errors
///
/// [`ReportError`](crate::ReportError) naming `out` and the argument when the map or a trace
/// is empty, mismatched or not finite; or when drawing or writing fails.
pub fn route_map_figure(
    map: &RouteMap,
    traces: &[MapTrace<'_>],
    threshold_m: f64,
    title: &str,
    out: &Path,
) -> Result<PathBuf> {
    check_map(map, out)?;
    check_traces(traces, threshold_m, out)?;
    let ex = exaggeration(map);
    let place = |d: f64, off: f64| {
        let (c, n) = at(map, d);
        (c[0] + ex * off * n[0], c[1] + ex * off * n[1])
    };
    let length = (map.centre.len() - 1) as f64 * map.step_m;
    let band = |off: f64| -> Vec<(f64, f64)> {
        (0..map.centre.len())
            .map(|k| place(k as f64 * map.step_m, off))
            .collect()
    };
    let half = 0.5 * map.lane_width_m;
    let (x0, x1) = min_max(band(half).into_iter().chain(band(-half)).map(|p| p.0));
    let (y0, y1) = min_max(band(half).into_iter().chain(band(-half)).map(|p| p.1));
    let title = if ex > 1.0 {
        format!("{title} (lateral offsets and lane ×{ex})")
    } else {
        format!("{title} (true scale)")
    };
    let mut items: Vec<(String, Swatch)> = traces
        .iter()
        .enumerate()
        .map(|(k, t)| {
            (
                t.label.to_string(),
                Swatch::Line(palette::of_label(t.label, k), 3, false),
            )
        })
        .collect();
    items.push(("lane edges".into(), Swatch::Line(palette::GREY, 2, false)));
    items.push((
        format!("±{threshold_m} m threshold · × intervention"),
        Swatch::Line(palette::GREY, 2, true),
    ));
    let data = map_data(traces, &place);
    canvas::figure_with_data(
        &data,
        out,
        crate::FIGURE_SIZE,
        Some(&title),
        &items,
        |_, body, path| {
            let (w, h) = body.dim_in_pixel();
            let (w, h) = ((w as f64 - 130.0).max(1.0), (h as f64 - 90.0).max(1.0));
            // Equal scales: widen the narrower extent.
            let (sx, sy) = ((x1 - x0).max(1.0) * 1.06, (y1 - y0).max(1.0) * 1.06);
            let scale = (sx / w).max(sy / h);
            let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
            let (hx, hy) = (0.5 * scale * w, 0.5 * scale * h);
            let mut chart = canvas::chart(
                body,
                (cx - hx)..(cx + hx),
                (cy - hy)..(cy + hy),
                ("x (m)", "y (m)"),
                path,
            )?;
            let lanes = [half, -half, threshold_m, -threshold_m].map(band);
            draw_map(&mut chart, &lanes, traces, &place, length, path)
        },
    )
}

/// The map's lane (edges solid, `lanes[0..2]`; threshold dashed, `lanes[2..4]`), each trace's
/// path through `place` with its interventions crossed, and the start.
fn draw_map(
    chart: &mut canvas::Chart<'_, '_>,
    lanes: &[Vec<(f64, f64)>; 4],
    traces: &[MapTrace<'_>],
    place: &dyn Fn(f64, f64) -> (f64, f64),
    length: f64,
    path: &Path,
) -> Result<()> {
    for (k, lane) in lanes.iter().enumerate() {
        if k < 2 {
            chart
                .draw_series(LineSeries::new(lane.clone(), palette::GREY.stroke_width(2)))
                .ctx(path)?;
        } else {
            chart
                .draw_series(DashedLineSeries::new(
                    lane.clone(),
                    8,
                    6,
                    palette::GREY.stroke_width(1),
                ))
                .ctx(path)?;
        }
    }
    for (k, t) in traces.iter().enumerate() {
        let c = palette::of_label(t.label, k);
        let pts: Vec<(f64, f64)> = t
            .distance_m
            .iter()
            .zip(t.offset_m)
            .map(|(&d, &o)| place(d, o))
            .collect();
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .ctx(path)?;
        chart
            .draw_series(
                t.interventions_m
                    .iter()
                    .map(|&d| Cross::new(place(d, 0.0), 8, c.stroke_width(3))),
            )
            .ctx(path)?;
    }
    let start = place(0.0, 0.0);
    chart
        .draw_series([Circle::new(start, 7, BLACK.filled())])
        .ctx(path)?;
    chart
        .draw_series([Text::new(
            format!("start (route {length:.0} m)"),
            start,
            canvas::anchored(canvas::text(16.0), HPos::Left, VPos::Bottom),
        )])
        .ctx(path)?;
    Ok(())
}

/// The numbers of the map: each trace's drawn points (m, the offsets exaggerated as drawn).
fn map_data(traces: &[MapTrace<'_>], place: &dyn Fn(f64, f64) -> (f64, f64)) -> canvas::FigureData {
    let mut data = canvas::FigureData::new(&[
        "series",
        "kind",
        "distance_m",
        "lateral_offset_m",
        "x_m",
        "y_m",
    ]);
    for t in traces {
        for (&d, &o) in t.distance_m.iter().zip(t.offset_m) {
            let (x, y) = place(d, o);
            data.row(vec![
                t.label.into(),
                "frame".into(),
                canvas::num(d),
                canvas::num(o),
                canvas::num(x),
                canvas::num(y),
            ]);
        }
        for &d in t.interventions_m {
            let (x, y) = place(d, 0.0);
            data.row(vec![
                t.label.into(),
                "intervention".into(),
                canvas::num(d),
                String::new(),
                canvas::num(x),
                canvas::num(y),
            ]);
        }
    }
    data
}

/// One strategy's row of [`drive_intervals_figure`]: (mean, low, high) of its test MSE and of
/// its interventions per km (`None`: it did not drive).
pub struct IntervalRow<'a> {
    /// The strategy's name (its colour).
    pub label: &'a str,
    /// Test MSE, deg²: mean over replicates and its 95 % interval.
    pub mse: [f64; 3],
    /// Interventions per km: mean over replicates and its 95 % interval.
    pub per_km: Option<[f64; 3]>,
}

/// Draws, per strategy (a row each, in its colour), its test MSE (left) beside its
/// interventions per km (right): a bar to the mean and the interval as a whisker, lower ends
/// clamped at 0. Writes a PNG 1,400 px wide (and its SVG and CSV) to `out`.
///
/// # Errors
///
/// [`ReportError`](crate::ReportError) naming `out` when there is no row or a value is not
/// finite; or when drawing or writing fails.
pub fn drive_intervals_figure(
    rows: &[IntervalRow<'_>],
    (mse_desc, km_desc): (&str, &str),
    title: &str,
    out: &Path,
) -> Result<PathBuf> {
    non_empty(out, "rows", rows.len())?;
    finite(
        out,
        "rows",
        rows.iter()
            .flat_map(|r| r.mse.into_iter().chain(r.per_km.into_iter().flatten())),
    )?;
    let mut data = canvas::FigureData::new(&["strategy", "metric", "mean", "low", "high"]);
    for r in rows {
        let v = |m: &str, x: [f64; 3]| {
            vec![
                r.label.to_string(),
                m.to_string(),
                canvas::num(x[0]),
                canvas::num(x[1]),
                canvas::num(x[2]),
            ]
        };
        data.row(v("test_mse_deg2", r.mse));
        if let Some(k) = r.per_km {
            data.row(v("interventions_per_km", k));
        }
    }
    let size = (1400, 190 + 56 * rows.len() as u32);
    canvas::figure_with_data(&data, out, size, Some(title), &[], |root, body, path| {
        let (w, _) = body.dim_in_pixel();
        let (left, right) = body.split_horizontally(w * 56 / 100);
        let mse: Vec<Option<[f64; 3]>> = rows.iter().map(|r| Some(r.mse)).collect();
        let km: Vec<Option<[f64; 3]>> = rows.iter().map(|r| r.per_km).collect();
        let colours: Vec<RGBColor> = rows
            .iter()
            .enumerate()
            .map(|(k, r)| palette::of_label(r.label, k))
            .collect();
        let y = interval_panel(&left, &mse, &colours, mse_desc, 250, path)?;
        interval_panel(&right, &km, &colours, km_desc, 20, path)?;
        for (r, (px, py)) in rows.iter().zip(y) {
            root.draw(&Text::new(
                r.label.to_string(),
                (px - 12, py),
                canvas::anchored(canvas::bold(canvas::LEGEND_PX), HPos::Right, VPos::Center),
            ))
            .ctx(path)?;
        }
        Ok(())
    })
}

/// One panel of [`drive_intervals_figure`] with `label_px` left for labels; returns each row's
/// left edge in pixels (for the labels).
fn interval_panel(
    area: &canvas::Area<'_>,
    rows: &[Option<[f64; 3]>],
    colours: &[RGBColor],
    x_desc: &str,
    label_px: u32,
    path: &Path,
) -> Result<Vec<(i32, i32)>> {
    let n = rows.len();
    let (_, hi) = min_max(
        rows.iter()
            .flatten()
            .flat_map(|v| [v[0], v[2]])
            .chain([0.0]),
    );
    let hi = if hi > 0.0 { hi * 1.08 } else { 1.0 };
    let mut chart = ChartBuilder::on(area)
        .margin(14)
        .margin_right(30)
        .x_label_area_size(64)
        .y_label_area_size(label_px)
        .build_cartesian_2d(0.0..hi, -0.5..n as f64 - 0.5)
        .ctx(path)?;
    chart
        .configure_mesh()
        .x_desc(x_desc)
        .x_label_formatter(&|v| canvas::fmt_tick(*v))
        .y_labels(0)
        .label_style(canvas::text(canvas::TICK_PX))
        .axis_desc_style(canvas::text(canvas::AXIS_PX))
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(TRANSPARENT)
        .draw()
        .ctx(path)?;
    let mut edges = Vec::with_capacity(n);
    for (k, (r, &c)) in rows.iter().zip(colours).enumerate() {
        let y = (n - 1 - k) as f64;
        edges.push(chart.backend_coord(&(0.0, y)));
        let Some([m, lo, h]) = *r else {
            chart
                .draw_series([Text::new(
                    "did not drive",
                    (0.0, y),
                    canvas::anchored(canvas::text(16.0), HPos::Left, VPos::Center),
                )])
                .ctx(path)?;
            continue;
        };
        chart
            .draw_series([Rectangle::new(
                [(0.0, y - 0.3), (m, y + 0.3)],
                c.mix(0.35).filled(),
            )])
            .ctx(path)?;
        chart
            .draw_series([PathElement::new(
                vec![(lo.max(0.0), y), (h, y)],
                c.stroke_width(3),
            )])
            .ctx(path)?;
        for e in [lo.max(0.0), h] {
            chart
                .draw_series([PathElement::new(
                    vec![(e, y - 0.18), (e, y + 0.18)],
                    c.stroke_width(3),
                )])
                .ctx(path)?;
        }
        chart
            .draw_series([Circle::new((m, y), 7, c.filled())])
            .ctx(path)?;
    }
    Ok(edges)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn straight(len: usize) -> RouteMap {
        RouteMap {
            step_m: 1.0,
            centre: (0..len).map(|k| [k as f64, 0.0]).collect(),
            left: vec![[0.0, 1.0]; len],
            lane_width_m: 3.6,
        }
    }

    #[test]
    fn the_map_places_offsets_along_the_left_normal_exaggerated() {
        let map = straight(501);
        let ex = exaggeration(&map);
        assert_eq!(ex, 5.0, "0.06 · 500 / 3.6 = 8.3 → 5");
        let (c, n) = at(&map, 10.5);
        assert_eq!((c, n), ([10.5, 0.0], [0.0, 1.0]));
        assert_eq!(at(&map, 1e6).0, [500.0, 0.0]);
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("map.png");
        let dist: Vec<f64> = (0..100).map(|k| 5.0 * k as f64).collect();
        let off: Vec<f64> = dist.iter().map(|d| (d / 50.0).sin()).collect();
        let t = [MapTrace {
            label: "finetuned",
            distance_m: &dist,
            offset_m: &off,
            interventions_m: &[120.0],
        }];
        route_map_figure(&map, &t, 1.0, "route 1001", &out).unwrap();
        let img = image::open(&out).unwrap().to_rgb8();
        let c = palette::strategy(steerlab_study::Strategy::Finetuned);
        let hits = img.pixels().filter(|p| p.0 == [c.0, c.1, c.2]).count();
        assert!(hits > 300, "{hits} pixels of finetuned's colour");
        let csv = std::fs::read_to_string(out.with_extension("csv")).unwrap();
        assert!(
            csv.lines()
                .any(|l| l.starts_with("finetuned,intervention,120")),
            "{csv}"
        );
        let mut bad = straight(3);
        bad.left.pop();
        assert!(route_map_figure(&bad, &t, 1.0, "x", &out).is_err());
    }

    #[test]
    fn small_multiples_and_the_interval_figure_are_drawn_in_the_strategys_colour() {
        let d = tempfile::tempdir().unwrap();
        let dist: Vec<f64> = (0..50).map(|k| 10.0 * k as f64).collect();
        let off: Vec<f64> = dist.iter().map(|d| 0.5 * (d / 40.0).sin()).collect();
        let trace = |label| OffsetTrace {
            label,
            distance_m: &dist,
            offset_m: &off,
            interventions_m: &[],
        };
        let panels: Vec<RoutePanel<'_>> = (0..7)
            .map(|k| RoutePanel {
                route: 1001 + k,
                traces: vec![trace("seed 1"), trace("seed 2")],
            })
            .collect();
        let c = palette::strategy(steerlab_study::Strategy::Dann);
        let out = d.path().join("routes.png");
        route_offsets_figure(&panels, c, 1.0, "dann", &out).unwrap();
        let img = image::open(&out).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (1600, 130 + 250 * 2));
        assert!(img.pixels().filter(|p| p.0 == [c.0, c.1, c.2]).count() > 500);
        assert!(route_offsets_figure(&[], c, 1.0, "x", &out).is_err());
        let rows = [
            IntervalRow {
                label: "finetuned",
                mse: [1.0, 0.8, 1.2],
                per_km: Some([2.0, -0.5, 4.0]),
            },
            IntervalRow {
                label: "dann",
                mse: [3.0, 2.0, 4.0],
                per_km: None,
            },
        ];
        let out = d.path().join("iv.png");
        drive_intervals_figure(&rows, ("test MSE", "interventions/km"), "PilotNet", &out).unwrap();
        let img = image::open(&out).unwrap().to_rgb8();
        let f = palette::strategy(steerlab_study::Strategy::Finetuned);
        assert!(img.pixels().filter(|p| p.0 == [f.0, f.1, f.2]).count() > 100);
        let nan = [IntervalRow {
            label: "x",
            mse: [f64::NAN, 0.0, 1.0],
            per_km: None,
        }];
        assert!(drive_intervals_figure(&nan, ("a", "b"), "t", &out).is_err());
    }
}
