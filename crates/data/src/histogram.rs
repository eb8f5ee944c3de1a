//! Histograms of steering angles, with plain-text rendering for logs and `steerlab inspect`.
//!
//! A [`Histogram`] has `n` bins between `n + 1` strictly increasing edges (degrees). Bin `i`
//! holds the values `v` with `edges[i] <= v < edges[i + 1]`; the last bin also holds its right
//! edge. Values outside `[edges[0], edges[n]]` and NaN are not counted.
//!
//! [`Histogram::symmetric_for`] builds edges symmetric about 0 with a "nice" bin width (1, 2,
//! 2.5, 3, 4, 5, 6 or 8 × 10^k degrees); with an odd number of bins the centre bin is centred on
//! 0, so straight driving falls in one bin of its own, which is what frame selection
//! ([`crate::select`]) flattens.

use crate::error::{DataError, Result};

/// Counts of values (degrees) in consecutive bins.
#[derive(Debug, Clone, PartialEq)]
pub struct Histogram {
    /// The `n + 1` strictly increasing bin edges, degrees.
    pub edges_deg: Vec<f32>,
    /// The `n` bin counts.
    pub counts: Vec<usize>,
}

impl Histogram {
    /// Counts `values` (degrees) into the bins between `edges` (strictly increasing, finite,
    /// at least two).
    ///
    /// Returns [`DataError::Invalid`] when the edges are not valid. Values outside the edges and
    /// NaN are not counted (see the module docs).
    pub fn new(values: &[f32], edges: Vec<f32>) -> Result<Self> {
        if edges.len() < 2 {
            return Err(DataError::Invalid(format!(
                "histogram needs at least 2 edges, got {}",
                edges.len()
            )));
        }
        if let Some(i) = edges.iter().position(|e| !e.is_finite()) {
            return Err(DataError::Invalid(format!(
                "histogram edge {i} is {}, not a finite number",
                edges[i]
            )));
        }
        if let Some(i) = edges.windows(2).position(|w| w[0] >= w[1]) {
            return Err(DataError::Invalid(format!(
                "histogram edges must increase strictly: edge {i} is {} and edge {} is {}",
                edges[i],
                i + 1,
                edges[i + 1]
            )));
        }
        let mut h = Histogram {
            counts: vec![0; edges.len() - 1],
            edges_deg: edges,
        };
        for &v in values {
            if let Some(b) = h.bin_of(v) {
                h.counts[b] += 1;
            }
        }
        Ok(h)
    }

    /// Counts `values` into `bins` equal bins over `[min, max]` (degrees).
    ///
    /// Returns [`DataError::Invalid`] unless `bins >= 1` and `min < max` are finite.
    pub fn uniform(values: &[f32], min: f32, max: f32, bins: usize) -> Result<Self> {
        if bins == 0 || !(min.is_finite() && max.is_finite() && min < max) {
            return Err(DataError::Invalid(format!(
                "uniform histogram needs bins >= 1 and finite min < max, got {bins} bins over [{min}, {max}]"
            )));
        }
        let (lo, hi) = (min as f64, max as f64);
        let mut edges: Vec<f32> = (0..=bins)
            .map(|i| (lo + (hi - lo) * i as f64 / bins as f64) as f32)
            .collect();
        edges[bins] = max;
        Self::new(values, edges)
    }

    /// Counts `values` into `bins` equal bins symmetric about 0 covering the largest |value|,
    /// with a nice bin width (see the module docs). An odd `bins` gives a bin centred on 0.
    ///
    /// Non-finite values are ignored when sizing the bins. Returns [`DataError::Invalid`] when
    /// `bins` is 0.
    pub fn symmetric_for(values: &[f32], bins: usize) -> Result<Self> {
        if bins == 0 {
            return Err(DataError::Invalid(
                "symmetric histogram needs at least 1 bin".into(),
            ));
        }
        let max_abs = values
            .iter()
            .filter(|v| v.is_finite())
            .fold(0.0f64, |m, v| m.max(v.abs() as f64));
        Self::new(values, symmetric_edges(max_abs, bins))
    }

    /// The bin holding `value`, or `None` when it lies outside the edges or is NaN.
    pub fn bin_of(&self, value: f32) -> Option<usize> {
        let e = &self.edges_deg;
        let n = e.len().checked_sub(1)?;
        if value.is_nan() || n == 0 || value < e[0] || value > e[n] {
            return None;
        }
        // First edge greater than value, minus one; the right edge belongs to the last bin.
        Some((e.partition_point(|&x| x <= value) - 1).min(n - 1))
    }

    /// Number of bins.
    pub fn bins(&self) -> usize {
        self.counts.len()
    }

    /// Number of counted values.
    pub fn total(&self) -> usize {
        self.counts.iter().sum()
    }

    /// Share of the counted values (0 to 1) in each bin; all 0 when nothing was counted.
    pub fn shares(&self) -> Vec<f64> {
        let t = self.total();
        self.counts
            .iter()
            .map(|&c| if t == 0 { 0.0 } else { c as f64 / t as f64 })
            .collect()
    }

    /// One line per bin: its range in degrees, a bar of `#` up to `bar_width` characters long
    /// (the fullest bin gets the full width), the count and the share, e.g.
    /// `  -12.0 ..   -8.0 deg | ######             412  (4.1%)`.
    pub fn render_text(&self, bar_width: usize) -> String {
        let max = self.counts.iter().copied().max().unwrap_or(0);
        let shares = self.shares();
        let mut out = String::new();
        for (i, (&c, s)) in self.counts.iter().zip(&shares).enumerate() {
            out.push_str(&format!(
                "{} | {} {c:>8}  ({:.1}%)\n",
                self.range_label(i),
                bar(c as f64, max as f64, bar_width),
                100.0 * s
            ));
        }
        out
    }

    fn range_label(&self, i: usize) -> String {
        format!(
            "{:>7.1} .. {:>6.1} deg",
            self.edges_deg[i],
            self.edges_deg[i + 1]
        )
    }
}

/// Renders `before` and `after` (same edges) next to each other, one line per bin, each column's
/// bars scaled to its own fullest bin (the shares are printed to compare sizes), e.g.
/// `   -4.0 ..    0.0 deg | ########      1200 (60.0%) | ###         300 (15.0%)`.
///
/// Returns [`DataError::Invalid`] when the edges differ.
pub fn render_side_by_side(
    before: &Histogram,
    after: &Histogram,
    bar_width: usize,
) -> Result<String> {
    if before.edges_deg != after.edges_deg {
        return Err(DataError::Invalid(format!(
            "cannot compare histograms with different bins ({} and {} bins, or different edges)",
            before.bins(),
            after.bins()
        )));
    }
    let (sb, sa) = (before.shares(), after.shares());
    let max = |s: &[f64]| s.iter().fold(0.0f64, |m, &x| m.max(x));
    let (mb, ma) = (max(&sb), max(&sa));
    let label_w = before.range_label(0).len();
    let col_w = bar_width + 18;
    let mut out = format!(
        "{:>label_w$} | {:<col_w$} | after ({} frames)\n",
        "",
        format!("before ({} frames)", before.total()),
        after.total()
    );
    for i in 0..before.bins() {
        let cell = |h: &Histogram, s: &[f64], max: f64| {
            format!(
                "{} {:>8} ({:>4.1}%)",
                bar(s[i], max, bar_width),
                h.counts[i],
                100.0 * s[i]
            )
        };
        out.push_str(&format!(
            "{} | {} | {}\n",
            before.range_label(i),
            cell(before, &sb, mb),
            cell(after, &sa, ma)
        ));
    }
    Ok(out)
}

/// A left-aligned bar of `#`, `width` characters wide in total, filled to `value / max`.
fn bar(value: f64, max: f64, width: usize) -> String {
    let n = if max > 0.0 {
        ((value / max) * width as f64).round() as usize
    } else {
        0
    };
    let n = n.min(width);
    format!("{}{}", "#".repeat(n), " ".repeat(width - n))
}

/// `bins + 1` edges symmetric about 0 covering `max_abs`, with a nice bin width.
pub(crate) fn symmetric_edges(max_abs: f64, bins: usize) -> Vec<f32> {
    let max_abs = if max_abs.is_finite() && max_abs > 0.0 {
        max_abs
    } else {
        1.0
    };
    let w = nice_ceil(2.0 * max_abs / bins as f64);
    let half = bins as f64 * w / 2.0;
    (0..=bins).map(|i| (-half + i as f64 * w) as f32).collect()
}

/// The smallest nice number (1, 2, 2.5, 3, 4, 5, 6, 8 × 10^k) at least `x` (> 0).
fn nice_ceil(x: f64) -> f64 {
    let p = 10f64.powf(x.log10().floor());
    for m in [1.0, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0] {
        // Tolerance: 2.0000000001 should still give 2.
        if m * p >= x * (1.0 - 1e-9) {
            return m * p;
        }
    }
    10.0 * p
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_values_into_half_open_bins_last_closed() {
        let h = Histogram::new(
            &[-1.0, 0.0, 0.5, 1.0, 2.0, 3.0, f32::NAN],
            vec![0.0, 1.0, 2.0],
        )
        .unwrap();
        assert_eq!(h.counts, vec![2, 2]);
        assert_eq!(h.total(), 4);
        assert_eq!(h.bin_of(2.0), Some(1));
        assert_eq!(h.bin_of(2.1), None);
    }

    #[test]
    fn rejects_bad_edges() {
        assert!(Histogram::new(&[], vec![0.0]).is_err());
        assert!(Histogram::new(&[], vec![0.0, 0.0]).is_err());
        assert!(Histogram::new(&[], vec![0.0, f32::NAN]).is_err());
        assert!(Histogram::uniform(&[], 1.0, 1.0, 3).is_err());
        assert!(Histogram::uniform(&[], 0.0, 1.0, 0).is_err());
        assert!(Histogram::symmetric_for(&[], 0).is_err());
    }

    #[test]
    fn uniform_edges() {
        let h = Histogram::uniform(&[0.1, 0.9, 0.5], 0.0, 1.0, 4).unwrap();
        assert_eq!(h.edges_deg, vec![0.0, 0.25, 0.5, 0.75, 1.0]);
        assert_eq!(h.counts, vec![1, 0, 1, 1]);
    }

    #[test]
    fn symmetric_covers_max_and_centres_zero() {
        let v = [-29.0, -3.0, 0.0, 0.2, 4.0, 17.5];
        let h = Histogram::symmetric_for(&v, 21).unwrap();
        assert_eq!(h.bins(), 21);
        assert_eq!(h.total(), v.len());
        let (lo, hi) = (h.edges_deg[0], h.edges_deg[21]);
        assert_eq!(lo, -hi);
        assert!(hi >= 29.0, "{hi}");
        // Centre bin is centred on 0 and gets both near-zero values.
        assert_eq!(h.edges_deg[10], -h.edges_deg[11]);
        assert_eq!(h.counts[10], 2);
        // Width 3 (60 / 21 = 2.86 rounded up to a nice 3).
        assert!((h.edges_deg[1] - h.edges_deg[0] - 3.0).abs() < 1e-4);
        // All zero values still give usable bins.
        let z = Histogram::symmetric_for(&[0.0, 0.0], 5).unwrap();
        assert_eq!(z.counts[2], 2);
    }

    #[test]
    fn nice_widths() {
        assert_eq!(nice_ceil(2.857), 3.0);
        assert_eq!(nice_ceil(2.0), 2.0);
        assert_eq!(nice_ceil(0.011), 0.02);
        assert_eq!(nice_ceil(9.0), 10.0);
    }

    #[test]
    fn render_text_has_one_line_per_bin() {
        let h = Histogram::new(&[-10.0, -9.0, 1.0], vec![-12.0, -8.0, 0.0, 8.0]).unwrap();
        let s = h.render_text(10);
        let lines: Vec<&str> = s.lines().collect();
        assert_eq!(lines.len(), 3);
        assert_eq!(
            lines[0],
            "  -12.0 ..   -8.0 deg | ##########        2  (66.7%)"
        );
        assert_eq!(
            lines[1],
            format!("   -8.0 ..    0.0 deg | {}0  (0.0%)", " ".repeat(18))
        );
        assert!(lines[2].contains("#####      "), "{}", lines[2]);
    }

    #[test]
    fn side_by_side_needs_same_edges() {
        let e = vec![-1.0, 0.0, 1.0];
        let a = Histogram::new(&[-0.5, 0.5, 0.5, 0.5], e.clone()).unwrap();
        let b = Histogram::new(&[-0.5, 0.5], e).unwrap();
        let s = render_side_by_side(&a, &b, 8).unwrap();
        assert_eq!(s.lines().count(), 3);
        assert!(s.lines().next().unwrap().contains("before (4 frames)"));
        assert!(s.contains("(75.0%)") && s.contains("(50.0%)"), "{s}");
        let c = Histogram::uniform(&[], -1.0, 1.0, 3).unwrap();
        assert!(render_side_by_side(&a, &c, 8).is_err());
    }
}
