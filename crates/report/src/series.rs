//! Fig. 6 (right): steering over time, and training curves (loss and validation MSE over
//! pretraining then fine-tuning).
//!
//! ## Reference
//!
//! Paper Fig. 6 (time-series tracking) and Sec. III (pretraining, then fine-tuning).

use std::path::{Path, PathBuf};

use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use crate::FIGURE_SIZE;
use crate::canvas::{self, Area, DrawContext, Scale, Swatch, TickedChart};
use crate::error::Result;
use crate::palette;
use crate::validate::{finite, invalid, min_max, non_empty, same_len};

/// One time-series panel: truth and predictions for `t` in [t0, t1].
#[allow(clippy::too_many_arguments)]
fn draw_time_panel(
    area: &Area<'_>,
    caption: &str,
    t_s: &[f64],
    truth: &[f64],
    preds: &[(&str, &[f64])],
    (t0, t1): (f64, f64),
    shade: Option<(f64, f64)>,
    path: &Path,
) -> Result<()> {
    let inside = |i: &usize| t_s[*i] >= t0 && t_s[*i] <= t1;
    let idx: Vec<usize> = (0..t_s.len()).filter(inside).collect();
    let (lo, hi) = min_max(
        idx.iter()
            .flat_map(|&i| std::iter::once(truth[i]).chain(preds.iter().map(move |p| p.1[i]))),
    );
    let pad = ((hi - lo) * 0.08).max(1.0);
    let mut builder = ChartBuilder::on(area);
    if !caption.is_empty() {
        builder.caption(caption, canvas::bold(canvas::SUBTITLE_PX));
    }
    let mut chart = builder
        .margin(16)
        .margin_right(30)
        .x_label_area_size(56)
        .y_label_area_size(90)
        .build_cartesian_2d(t0..t1, (lo - pad)..(hi + pad))
        .ctx(path)?;
    canvas::draw_mesh(&mut chart, "time (s)", "steering_deg (°)", path)?;
    if let Some((a, b)) = shade {
        chart
            .draw_series([Rectangle::new(
                [(a, lo - pad), (b, hi + pad)],
                RGBColor(200, 200, 200).mix(0.45).filled(),
            )])
            .ctx(path)?;
    }
    for (k, (label, values)) in preds.iter().enumerate() {
        let style = palette::of_label(label, k).stroke_width(2);
        chart
            .draw_series(LineSeries::new(
                idx.iter().map(|&i| (t_s[i], values[i])),
                style,
            ))
            .ctx(path)?;
    }
    let truth_style = palette::BLACK.stroke_width(3);
    chart
        .draw_series(LineSeries::new(
            idx.iter().map(|&i| (t_s[i], truth[i])),
            truth_style,
        ))
        .ctx(path)?;
    Ok(())
}

/// Draws Fig. 6b: the true steering angle (black) and each model's prediction (colours,
/// legend) in steering-wheel degrees (`steering_deg`, positive = left) against time `t_s` in
/// seconds. With `zoom = Some((t0, t1))` the segment is shaded in the top panel and drawn
/// again, enlarged, in a panel below (top 55 % / bottom 45 % of the figure); with `None` the
/// figure has the one panel.
///
/// Writes a [`FIGURE_SIZE`] PNG to `out` and returns its path.
///
/// # Errors
///
/// [`ReportError`](crate::ReportError) naming `out` and the argument (e.g. `preds[1].values`)
/// when `t_s` or `preds` is empty, a series' length differs from `t_s`, a value is NaN or
/// infinite, `t_s` decreases, or the zoom is empty, reversed or holds no sample; or when
/// drawing or writing fails.
pub fn time_series(
    t_s: &[f64],
    truth: &[f64],
    preds: &[(&str, &[f64])],
    zoom: Option<(f64, f64)>,
    out: &Path,
) -> Result<PathBuf> {
    let full = check_time_series(t_s, truth, preds, zoom, out)?;
    let mut data = canvas::FigureData::new(&["series", "t_s", "steering_deg"]);
    for (label, values) in [("ground truth", truth)]
        .into_iter()
        .chain(preds.iter().copied())
    {
        for (t, v) in t_s.iter().zip(values) {
            data.row(vec![label.to_string(), canvas::num(*t), canvas::num(*v)]);
        }
    }
    let mut items = vec![(
        "ground truth".to_string(),
        Swatch::Line(palette::BLACK, 3, false),
    )];
    for (k, (label, _)) in preds.iter().enumerate() {
        items.push((
            label.to_string(),
            Swatch::Line(palette::of_label(label, k), 3, false),
        ));
    }
    canvas::figure_with_data(
        &data,
        out,
        FIGURE_SIZE,
        Some("Steering over time"),
        &items,
        |_, body, path| {
            match zoom {
                None => draw_time_panel(body, "", t_s, truth, preds, full, None, path)?,
                Some((a, b)) => {
                    let h = body.dim_in_pixel().1;
                    let (top, bottom) = body.split_vertically(h * 52 / 100);
                    draw_time_panel(&top, "", t_s, truth, preds, full, Some((a, b)), path)?;
                    let caption =
                        format!("Zoom: {}–{} s", canvas::fmt_tick(a), canvas::fmt_tick(b));
                    draw_time_panel(&bottom, &caption, t_s, truth, preds, (a, b), None, path)?;
                }
            }
            Ok(())
        },
    )
}

/// Checks [`time_series`]' inputs; returns the full time range drawn (half a second either
/// side of a single instant).
fn check_time_series(
    t_s: &[f64],
    truth: &[f64],
    preds: &[(&str, &[f64])],
    zoom: Option<(f64, f64)>,
    out: &Path,
) -> Result<(f64, f64)> {
    non_empty(out, "t_s", t_s.len())?;
    non_empty(out, "preds", preds.len())?;
    same_len(out, "truth", "t_s", t_s.len(), truth.len())?;
    finite(out, "t_s", t_s.iter().copied())?;
    finite(out, "truth", truth.iter().copied())?;
    for (k, (_, values)) in preds.iter().enumerate() {
        let arg = format!("preds[{k}].values");
        same_len(out, &arg, "t_s", t_s.len(), values.len())?;
        finite(out, &arg, values.iter().copied())?;
    }
    if let Some(i) = t_s.windows(2).position(|w| w[1] < w[0]) {
        return Err(invalid(
            out,
            "t_s",
            format!(
                "time decreases at index {}: {} s after {} s",
                i + 1,
                t_s[i + 1],
                t_s[i]
            ),
        ));
    }
    let (t_lo, t_hi) = (t_s[0], t_s[t_s.len() - 1]);
    let full = if t_hi > t_lo {
        (t_lo, t_hi)
    } else {
        (t_lo - 0.5, t_hi + 0.5)
    };
    if let Some((a, b)) = zoom {
        finite(out, "zoom", [a, b])?;
        if a >= b {
            return Err(invalid(
                out,
                "zoom",
                format!("start {a} s is not before end {b} s"),
            ));
        }
        if !t_s.iter().any(|&t| t >= a && t <= b) {
            return Err(invalid(
                out,
                "zoom",
                format!("{a}–{b} s holds no sample (data covers {t_lo}–{t_hi} s)"),
            ));
        }
    }
    Ok(full)
}

/// One model's training history for [`training_curves`].
#[derive(Clone, Copy, Debug)]
pub struct TrainingSeries<'a> {
    /// Legend label, e.g. `"PilotNet · finetuned-flipped"`.
    pub label: &'a str,
    /// `(epoch, train_loss_deg2, val_mse_deg2)` per completed epoch, in order, on one time
    /// axis: fine-tuning epochs already offset by the pretraining epochs (steerlab-nn's
    /// `metrics.csv` columns). A NaN validation MSE is "not computed" (a run without
    /// validation frames): that point of the validation curve is left out.
    pub points: &'a [(f64, f64, f64)],
    /// Epoch at which fine-tuning starts (a dashed vertical line), if the series has one.
    pub finetune_start: Option<f64>,
}

/// Draws training curves: per series (colour), the training loss (solid) and the validation
/// MSE (dashed) in deg² against the epoch, on a logarithmic y axis, with a dashed vertical line
/// where fine-tuning starts.
///
/// Writes a [`FIGURE_SIZE`] PNG to `out` and returns its path.
///
/// # Errors
///
/// [`ReportError`](crate::ReportError) naming `out` and the argument (e.g.
/// `series[0].points[..].val_mse`) when `series` or a series' points are empty, a value is NaN
/// or infinite, a loss is ≤ 0 (no logarithm), or epochs decrease; or when drawing or writing
/// fails.
pub fn training_curves(series: &[TrainingSeries<'_>], out: &Path) -> Result<PathBuf> {
    check_training(series, out)?;
    let mut data = canvas::FigureData::new(&[
        "series",
        "epoch",
        "train_loss_deg2",
        "val_mse_deg2",
        "finetune_start_epoch",
    ]);
    for s in series {
        for p in s.points {
            data.row(vec![
                s.label.to_string(),
                canvas::num(p.0),
                canvas::num(p.1),
                canvas::num(p.2),
                s.finetune_start.map(canvas::num).unwrap_or_default(),
            ]);
        }
    }
    let (e0, e1) = min_max(series.iter().flat_map(|s| s.points.iter().map(|p| p.0)));
    // Half an epoch of room on both sides keeps the first and last markers inside the plot.
    let (e0, e1) = (e0 - 0.5, e1 + 0.5);
    let (lo, hi) = min_max(
        series
            .iter()
            .flat_map(|s| s.points.iter().flat_map(|p| [p.1, p.2]))
            .filter(|v| !v.is_nan()),
    );
    let axis = canvas::TickedAxis::new(Scale::Log10, lo / 1.5, hi * 1.5);
    let (a0, a1) = (axis.lo, axis.hi);

    let mut items = Vec::new();
    for (k, s) in series.iter().enumerate() {
        let c = palette::series(k);
        items.push((
            format!("{} — train loss", s.label),
            Swatch::Line(c, 3, false),
        ));
        items.push((
            format!("{} — validation MSE", s.label),
            Swatch::Line(c, 2, true),
        ));
    }
    let title = "Training: pretraining, then fine-tuning";
    canvas::figure_with_data(
        &data,
        out,
        FIGURE_SIZE,
        Some(title),
        &items,
        |root, body, path| {
            let mut chart = log_chart(body, e0..e1, axis, path)?;
            let mut starts: Vec<f64> = series.iter().filter_map(|s| s.finetune_start).collect();
            starts.sort_by(f64::total_cmp);
            starts.dedup();
            for &f in &starts {
                chart
                    .draw_series(DashedLineSeries::new(
                        [(f, a0), (f, a1)],
                        8,
                        6,
                        palette::GREY.stroke_width(2),
                    ))
                    .ctx(path)?;
                let (px, py) = chart.backend_coord(&(f, a1));
                root.draw(&Text::new(
                    "fine-tuning →",
                    (px + 8, py + 10),
                    canvas::anchored(canvas::text(canvas::LEGEND_PX), HPos::Left, VPos::Top),
                ))
                .ctx(path)?;
            }
            for (k, s) in series.iter().enumerate() {
                draw_training_series(&mut chart, s, palette::series(k), path)?;
            }
            Ok(())
        },
    )
}

/// Checks [`training_curves`]' series.
fn check_training(series: &[TrainingSeries<'_>], out: &Path) -> Result<()> {
    non_empty(out, "series", series.len())?;
    for (k, s) in series.iter().enumerate() {
        let arg = |f: &str| format!("series[{k}].{f}");
        non_empty(out, &arg("points"), s.points.len())?;
        finite(out, &arg("points[..].epoch"), s.points.iter().map(|p| p.0))?;
        finite(
            out,
            &arg("points[..].train_loss"),
            s.points.iter().map(|p| p.1),
        )?;
        // NaN is "not computed" (a run without validation frames); infinities are errors.
        finite(
            out,
            &arg("points[..].val_mse"),
            s.points.iter().map(|p| p.2).filter(|v| !v.is_nan()),
        )?;
        if let Some(f) = s.finetune_start {
            finite(out, &arg("finetune_start"), [f])?;
        }
        if let Some((i, p)) = s
            .points
            .iter()
            .enumerate()
            .find(|(_, p)| p.1 <= 0.0 || p.2 <= 0.0)
        {
            return Err(invalid(
                out,
                &arg(&format!("points[{i}]")),
                format!("loss {} / MSE {} must be > 0 for the log scale", p.1, p.2),
            ));
        }
        if let Some(i) = s.points.windows(2).position(|w| w[1].0 < w[0].0) {
            return Err(invalid(
                out,
                &arg("points[..].epoch"),
                format!("epoch decreases at index {}", i + 1),
            ));
        }
    }
    Ok(())
}

/// The training curves' chart on `body`: epochs against MSE on a log axis, meshed like
/// [`canvas::draw_mesh`] (which takes linear axes only).
fn log_chart<'a, 'b>(
    body: &'a Area<'b>,
    epochs: std::ops::Range<f64>,
    axis: canvas::TickedAxis,
    path: &Path,
) -> Result<TickedChart<'a, 'b>> {
    let mut chart = ChartBuilder::on(body)
        .margin(20)
        .margin_right(40)
        .x_label_area_size(70)
        .y_label_area_size(100)
        .build_cartesian_2d(epochs, axis)
        .ctx(path)?;
    chart
        .configure_mesh()
        .x_desc("epoch (pretraining then fine-tuning)")
        .y_desc("MSE (deg², log scale)")
        .x_label_formatter(&|v| canvas::fmt_tick(*v))
        .y_label_formatter(&|v| canvas::fmt_tick(10f64.powf(*v)))
        .label_style(canvas::text(canvas::TICK_PX))
        .axis_desc_style(canvas::text(canvas::AXIS_PX))
        .bold_line_style(RGBColor(225, 225, 225))
        .light_line_style(TRANSPARENT)
        .draw()
        .ctx(path)?;
    Ok(chart)
}

/// One series in colour `c`: the train loss solid, the validation MSE dashed, with markers.
fn draw_training_series(
    chart: &mut TickedChart<'_, '_>,
    s: &TrainingSeries<'_>,
    c: RGBColor,
    path: &Path,
) -> Result<()> {
    let solid = c.stroke_width(3);
    chart
        .draw_series(LineSeries::new(
            s.points.iter().map(|p| (p.0, p.1.log10())),
            solid,
        ))
        .ctx(path)?;
    let dashed = c.stroke_width(2);
    chart
        .draw_series(DashedLineSeries::new(
            s.points
                .iter()
                .filter(|p| !p.2.is_nan())
                .map(|p| (p.0, p.2.log10())),
            9,
            6,
            dashed,
        ))
        .ctx(path)?;
    // Markers at every epoch, so a curve of one epoch is still visible: filled for the
    // train loss, hollow for the validation MSE.
    chart
        .draw_series(
            s.points
                .iter()
                .map(|p| Circle::new((p.0, p.1.log10()), 4, c.filled())),
        )
        .ctx(path)?;
    chart
        .draw_series(
            s.points
                .iter()
                .filter(|p| !p.2.is_nan())
                .map(|p| Circle::new((p.0, p.2.log10()), 5, c.stroke_width(2))),
        )
        .ctx(path)?;
    Ok(())
}
