//! The label-budget curve: test MSE and closed-loop autonomy against the number of labelled
//! target frames N, one line per label-using strategy (mean over seeds with its 95 % t
//! interval), N = 0 being the model each strategy starts from (Table I's row, not trained
//! again), and the study's label-free models as horizontal references. Also the budget
//! finding: the comparison `[budget] compare` names before any result.

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use steerlab_spec::Arch;
use steerlab_study::{BudgetRow, Results, Row, SeedRow, Strategy};

use crate::FIGURE_SIZE;
use crate::canvas::{self, DrawContext, Swatch};
use crate::error::Result;
use crate::interval::t_quantile;
use crate::palette;
use crate::validate::{finite, min_max, non_empty};

/// The mean of `values` and its 95 % t interval over them (the seeds): `(mean, lo, hi)`; one
/// value gives a zero-width interval.
pub fn mean_interval(values: &[f64]) -> Option<(f64, f64, f64)> {
    let n = values.len();
    if n == 0 {
        return None;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n == 1 {
        return Some((mean, mean, mean));
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let half = t_quantile(0.975, (n - 1) as f64) * (var / n as f64).sqrt();
    Some((mean, mean - half, mean + half))
}

/// One line of a budget figure: `(N, mean, lo, hi)` per budget, N ascending.
#[derive(Debug, Clone, PartialEq)]
pub struct BudgetLine {
    /// Legend label (the strategy).
    pub label: String,
    /// The points.
    pub points: Vec<(f64, f64, f64, f64)>,
}

/// A horizontal reference line: a model trained without the budget's labels.
#[derive(Debug, Clone, PartialEq)]
pub struct Reference {
    /// Legend label.
    pub label: String,
    /// Its mean over seeds.
    pub value: f64,
}

/// Which figure of a seed's model a curve shows.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Test MSE, deg².
    Mse,
    /// Closed-loop autonomy, %.
    Autonomy,
}

impl Metric {
    fn of(self, s: &SeedRow) -> Option<f64> {
        match self {
            Metric::Mse => Some(s.mse_deg2),
            Metric::Autonomy => s.autonomy_pct,
        }
    }

    fn axis(self) -> &'static str {
        match self {
            Metric::Mse => "test MSE (deg², lower is better)",
            Metric::Autonomy => "closed-loop autonomy (%, higher is better)",
        }
    }
}

fn row(results: &Results, arch: Arch, s: Strategy) -> Option<&Row> {
    results
        .rows
        .iter()
        .find(|r| r.arch == arch && r.strategy == s)
}

fn values(seeds: &[SeedRow], m: Metric) -> Vec<f64> {
    seeds.iter().filter_map(|s| m.of(s)).collect()
}

/// The lines and references of `arch`'s curve of `metric` (none when the study has no budget
/// rows for it or no values of the metric).
pub fn curve(results: &Results, arch: Arch, metric: Metric) -> (Vec<BudgetLine>, Vec<Reference>) {
    let rows: Vec<&BudgetRow> = results.budget.iter().filter(|r| r.arch == arch).collect();
    let mut lines: Vec<BudgetLine> = Vec::new();
    for s in Strategy::ALL {
        let mut points = Vec::new();
        // N = 0: the model the strategy starts from (joint training without target labels is
        // the source model).
        let start = s.starts_from().unwrap_or(Strategy::Source);
        if rows.iter().any(|r| r.strategy == s)
            && let Some(p) =
                row(results, arch, start).and_then(|r| mean_interval(&values(&r.seeds, metric)))
        {
            points.push((0.0, p.0, p.1, p.2));
        }
        for r in rows.iter().filter(|r| r.strategy == s) {
            if let Some(p) = mean_interval(&values(&r.seeds, metric)) {
                points.push((r.frames as f64, p.0, p.1, p.2));
            }
        }
        points.sort_by(|a, b| a.0.total_cmp(&b.0));
        if points.len() > 1 {
            lines.push(BudgetLine {
                label: s.to_string(),
                points,
            });
        }
    }
    let mut refs = Vec::new();
    if !lines.is_empty() {
        for s in [
            Strategy::Source,
            Strategy::SourceFlipped,
            Strategy::Coral,
            Strategy::Dann,
            Strategy::AdaBn,
        ] {
            if let Some((mean, _, _)) =
                row(results, arch, s).and_then(|r| mean_interval(&values(&r.seeds, metric)))
            {
                refs.push(Reference {
                    label: format!("{s} (no target labels)"),
                    value: mean,
                });
            }
        }
    }
    (lines, refs)
}

/// Draws one budget figure: each line with its interval as error bars, the references dashed.
/// Writes a [`FIGURE_SIZE`] PNG to `out` and returns its path.
///
/// # Errors
///
/// [`ReportError`](crate::ReportError) naming `out` when there is no line or a value is not
/// finite; or when drawing or writing fails.
pub fn budget_figure(
    lines: &[BudgetLine],
    refs: &[Reference],
    metric: Metric,
    title: &str,
    out: &Path,
) -> Result<PathBuf> {
    non_empty(out, "lines", lines.len())?;
    let pts = || lines.iter().flat_map(|l| l.points.iter());
    finite(out, "points", pts().flat_map(|p| [p.0, p.1, p.2, p.3]))?;
    finite(out, "references", refs.iter().map(|r| r.value))?;
    let (_, x1) = min_max(pts().map(|p| p.0));
    let (lo, hi) = min_max(
        pts()
            .flat_map(|p| [p.2, p.3])
            .chain(refs.iter().map(|r| r.value)),
    );
    let pad = ((hi - lo) * 0.08).max(1e-3);
    let (lo, hi) = match metric {
        Metric::Autonomy => ((lo - pad).max(-4.0), (hi + pad).min(104.0)),
        Metric::Mse => ((lo - pad).max(0.0), hi + pad),
    };
    let x1 = x1.max(1.0) * 1.05;
    let mut items: Vec<(String, Swatch)> = lines
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let c = palette::of_label(&l.label, k);
            (l.label.clone(), Swatch::Line(c, 3, false))
        })
        .collect();
    let ref_colour = |k: usize| palette::of_label(&refs[k].label, lines.len() + k);
    items.extend(
        refs.iter()
            .enumerate()
            .map(|(k, r)| (r.label.clone(), Swatch::Line(ref_colour(k), 2, true))),
    );
    canvas::figure_with_data(
        &budget_data(lines, refs, metric),
        out,
        FIGURE_SIZE,
        Some(title),
        &items,
        |_, body, path| {
            let mut chart = canvas::chart(
                body,
                -0.02 * x1..x1,
                lo..hi,
                (
                    "labelled target frames N (0: the model it starts from)",
                    metric.axis(),
                ),
                path,
            )?;
            for (k, r) in refs.iter().enumerate() {
                canvas::dashed_hline(&mut chart, r.value, (0.0, x1), ref_colour(k), path)?;
            }
            for (k, l) in lines.iter().enumerate() {
                draw_line(&mut chart, l, palette::of_label(&l.label, k), path)?;
            }
            Ok(())
        },
    )
}

/// One budget line in colour `c`: the means joined, each interval a vertical bar, a dot at
/// each mean.
fn draw_line(
    chart: &mut canvas::Chart<'_, '_>,
    l: &BudgetLine,
    c: RGBColor,
    path: &Path,
) -> Result<()> {
    chart
        .draw_series(LineSeries::new(
            l.points.iter().map(|p| (p.0, p.1)),
            c.stroke_width(3),
        ))
        .ctx(path)?;
    // The interval of each point as a vertical bar.
    chart
        .draw_series(
            l.points
                .iter()
                .map(|p| PathElement::new(vec![(p.0, p.2), (p.0, p.3)], c.stroke_width(2))),
        )
        .ctx(path)?;
    chart
        .draw_series(
            l.points
                .iter()
                .map(|p| Circle::new((p.0, p.1), 6, c.filled())),
        )
        .ctx(path)?;
    Ok(())
}

/// The file names of `arch`'s two budget figures in `figures/`.
pub fn figure_names(arch: Arch) -> [String; 2] {
    [
        format!("budget_mse_{arch}.png"),
        format!("budget_autonomy_{arch}.png"),
    ]
}

/// Draws every architecture's budget figures (MSE, and autonomy where the models drove) into
/// `figures`; returns the paths written.
pub fn budget_figures(results: &Results, figures: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for &arch in &results.config.archs {
        let names = figure_names(arch);
        for (metric, name) in [Metric::Mse, Metric::Autonomy].into_iter().zip(names) {
            let (lines, refs) = curve(results, arch, metric);
            if lines.is_empty() {
                continue;
            }
            let what = match metric {
                Metric::Mse => "test MSE",
                Metric::Autonomy => "autonomy",
            };
            let title = format!(
                "{} · {what} vs labelled target frames (mean, 95 % t interval over seeds)",
                arch.display_name()
            );
            out.push(budget_figure(
                &lines,
                &refs,
                metric,
                &title,
                &figures.join(name),
            )?);
        }
    }
    Ok(out)
}

/// The numbers of [`budget_figure`]: each line's points, then the references.
fn budget_data(lines: &[BudgetLine], refs: &[Reference], metric: Metric) -> canvas::FigureData {
    let (value, low, high) = match metric {
        Metric::Mse => ("mse_deg2", "ci95_low_mse_deg2", "ci95_high_mse_deg2"),
        Metric::Autonomy => (
            "autonomy_pct",
            "ci95_low_autonomy_pct",
            "ci95_high_autonomy_pct",
        ),
    };
    let mut data =
        canvas::FigureData::new(&["series", "kind", "labelled_frames", value, low, high]);
    for l in lines {
        for p in &l.points {
            data.row(vec![
                l.label.clone(),
                "budget".into(),
                canvas::num(p.0),
                canvas::num(p.1),
                canvas::num(p.2),
                canvas::num(p.3),
            ]);
        }
    }
    for r in refs {
        let v = canvas::num(r.value);
        data.row(vec![
            r.label.clone(),
            "reference".into(),
            String::new(),
            v,
            String::new(),
            String::new(),
        ]);
    }

    data
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_interval_is_the_t_interval_over_seeds() {
        let (m, lo, hi) = mean_interval(&[1.0, 2.0, 3.0]).unwrap();
        assert_eq!(m, 2.0);
        // sd 1, n 3: half-width t(0.975, 2) / sqrt(3) = 4.303 / 1.732.
        assert!((hi - m - 4.302_652_7 / 3f64.sqrt()).abs() < 1e-5, "{hi}");
        assert!((m - lo - (hi - m)).abs() < 1e-12);
        assert_eq!(mean_interval(&[5.0]), Some((5.0, 5.0, 5.0)));
        assert_eq!(mean_interval(&[]), None);
    }

    #[test]
    fn a_figure_of_two_lines_and_references_is_drawn() {
        let dir = tempfile::tempdir().unwrap();
        let lines = vec![
            BudgetLine {
                label: "finetuned".into(),
                points: vec![
                    (0.0, 2.5, 2.3, 2.7),
                    (50.0, 2.2, 2.0, 2.4),
                    (150.0, 1.9, 1.7, 2.1),
                ],
            },
            BudgetLine {
                label: "finetuned-flipped".into(),
                points: vec![
                    (0.0, 2.4, 1.7, 3.1),
                    (50.0, 1.8, 1.5, 2.1),
                    (150.0, 1.5, 1.3, 1.7),
                ],
            },
        ];
        let refs = vec![Reference {
            label: "coral (no target labels)".into(),
            value: 2.1,
        }];
        let p = budget_figure(
            &lines,
            &refs,
            Metric::Mse,
            "budget",
            &dir.path().join("b.png"),
        )
        .unwrap();
        let img = image::open(&p).unwrap();
        assert_eq!((img.width(), img.height()), FIGURE_SIZE);
        let e = budget_figure(&[], &refs, Metric::Mse, "t", &dir.path().join("c.png"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("lines"), "{e}");
    }
}
