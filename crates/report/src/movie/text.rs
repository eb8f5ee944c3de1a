//! The texts of a movie frame: angles, times, and a caption shortened to fit.

use plotters::style::TextStyle;

use crate::canvas;

/// An angle with its sign and one decimal, e.g. `+3.2°`, `−12.0°`; "—" when not finite.
pub(super) fn fmt_deg(v: f64) -> String {
    if !v.is_finite() {
        return "—".into();
    }
    let r = (v * 10.0).round() / 10.0;
    if r == 0.0 {
        "0.0°".into()
    } else {
        format!("{r:+.1}°").replace('-', "−")
    }
}

/// Seconds with one decimal (`12.3 s`), or `m:ss.s` from a minute on.
pub(super) fn fmt_seconds(t: f64) -> String {
    if !t.is_finite() {
        return "—".into();
    }
    if t.abs() < 60.0 {
        format!("{t:.1} s").replace('-', "−")
    } else {
        let sign = if t < 0.0 { "−" } else { "" };
        let a = t.abs();
        let m = (a / 60.0).floor();
        format!("{sign}{m}:{:04.1}", a - m * 60.0)
    }
}

/// `s`, shortened with "…" until it is at most `max_w` pixels wide in `style`.
pub(super) fn fit(area: &canvas::Area<'_>, s: &str, style: &TextStyle<'_>, max_w: u32) -> String {
    let width = |t: &str| area.estimate_text_size(t, style).map_or(0, |(w, _)| w);
    if width(s) <= max_w {
        return s.to_string();
    }
    let mut chars: Vec<char> = s.chars().collect();
    while !chars.is_empty() {
        chars.pop();
        let t: String = chars.iter().collect::<String>().trim_end().to_string() + "…";
        if width(&t) <= max_w {
            return t;
        }
    }
    String::new()
}
