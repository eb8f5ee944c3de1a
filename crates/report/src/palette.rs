//! Colours of the figures: the Okabe–Ito colour-blind-safe palette.
//!
//! ## Reference
//!
//! M. Okabe and K. Ito, "Color Universal Design (CUD): how to make figures and presentations
//! that are friendly to colorblind people", 2002, <https://jfly.uni-koeln.de/color/>.

use plotters::style::RGBColor;

/// Black, for ground truth and reference lines.
pub const BLACK: RGBColor = RGBColor(0, 0, 0);
/// Orange.
pub const ORANGE: RGBColor = RGBColor(230, 159, 0);
/// Sky blue.
pub const SKY_BLUE: RGBColor = RGBColor(86, 180, 233);
/// Bluish green.
pub const BLUISH_GREEN: RGBColor = RGBColor(0, 158, 115);
/// Yellow (only for fills: too light for lines on white).
pub const YELLOW: RGBColor = RGBColor(240, 228, 66);
/// Blue.
pub const BLUE: RGBColor = RGBColor(0, 114, 178);
/// Vermillion.
pub const VERMILLION: RGBColor = RGBColor(213, 94, 0);
/// Reddish purple.
pub const REDDISH_PURPLE: RGBColor = RGBColor(204, 121, 167);
/// Grey for grids, reference lines and error bars.
pub const GREY: RGBColor = RGBColor(110, 110, 110);

/// Series colours in the order they are handed out (yellow left out: unreadable as a line).
pub const SERIES: [RGBColor; 6] = [
    BLUE,
    VERMILLION,
    BLUISH_GREEN,
    REDDISH_PURPLE,
    ORANGE,
    SKY_BLUE,
];

/// Colours of the Left, Center and Right regions in [`crate::region_share_bars`].
pub const REGIONS: [RGBColor; 3] = [BLUE, BLUISH_GREEN, VERMILLION];

/// The `i`-th series colour, cycling through [`SERIES`].
pub fn series(i: usize) -> RGBColor {
    SERIES[i % SERIES.len()]
}
