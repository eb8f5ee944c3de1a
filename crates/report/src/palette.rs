//! Colours of the figures: the Okabe–Ito colour-blind-safe palette.
//!
//! ## Reference
//!
//! M. Okabe and K. Ito, "Color Universal Design (CUD): how to make figures and presentations
//! that are friendly to colorblind people", 2002, <https://jfly.uni-koeln.de/color/>.

use plotters::style::RGBColor;
use steerlab_study::Strategy;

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

/// Wine (P. Tol's muted scheme), for the ninth strategy colour beyond Okabe–Ito's seven line
/// colours.
pub const WINE: RGBColor = RGBColor(136, 34, 85);
/// Olive (P. Tol's muted scheme).
pub const OLIVE: RGBColor = RGBColor(153, 153, 51);
/// Indigo (P. Tol's muted scheme).
pub const INDIGO: RGBColor = RGBColor(51, 34, 136);

/// The colour of `strategy` in every figure that shows strategies (one colour each: the paper's
/// four are Okabe–Ito blue, sky blue, vermillion and bluish green, the primary pair
/// finetuned / finetuned-flipped the two most different; the baselines the remaining Okabe–Ito
/// line colours and three of P. Tol's muted scheme; none is the black of ground truth or the
/// grey of reference lines).
pub fn strategy(s: Strategy) -> RGBColor {
    match s {
        Strategy::Source => BLUE,
        Strategy::SourceFlipped => SKY_BLUE,
        Strategy::Finetuned => VERMILLION,
        Strategy::FinetunedFlipped => BLUISH_GREEN,
        Strategy::Joint => WINE,
        Strategy::Coral => REDDISH_PURPLE,
        Strategy::Dann => ORANGE,
        Strategy::AdaBn => OLIVE,
        Strategy::L2Sp => INDIGO,
    }
}

/// The strategy a series label names: its first word (up to a space or `(`), e.g.
/// `source-flipped (seed 1)`; `None` when it is not a strategy's name.
pub fn strategy_of_label(label: &str) -> Option<Strategy> {
    let word = label.split([' ', '(']).next()?;
    Strategy::ALL.into_iter().find(|s| s.as_str() == word)
}

/// The colour of the `k`-th series labelled `label`: its strategy's ([`strategy`]) when the
/// label names one, else the `k`-th series colour.
pub fn of_label(label: &str, k: usize) -> RGBColor {
    strategy_of_label(label).map_or_else(|| series(k), strategy)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_strategy_has_its_own_colour() {
        let colours: Vec<RGBColor> = Strategy::ALL.into_iter().map(strategy).collect();
        for (i, a) in colours.iter().enumerate() {
            for b in &colours[i + 1..] {
                assert_ne!(a, b, "two strategies share a colour");
            }
            assert_ne!(*a, BLACK);
            assert_ne!(*a, GREY);
        }
        assert_eq!(
            strategy_of_label("source-flipped (seed 1)"),
            Some(Strategy::SourceFlipped)
        );
        assert_eq!(strategy_of_label("finetuned"), Some(Strategy::Finetuned));
        assert_eq!(strategy_of_label("ground truth"), None);
        assert_eq!(of_label("dann", 0), ORANGE);
        assert_eq!(of_label("N = 50", 1), series(1));
    }
}
