//! The embedded DejaVu Sans font, registered with plotters' `ab_glyph` text renderer.
//!
//! Figures never depend on system fonts: [`register`] hands the font files compiled into this
//! crate (`assets/DejaVuSans.ttf`, `assets/DejaVuSans-Bold.ttf`, DejaVu 2.37) to
//! [`plotters::style::register_font`] under the family [`FAMILY`]. Every figure function calls
//! it first; calling it again is free. DejaVu Sans covers the glyphs the figures use ("²",
//! "°", "·", "—", "±", "×", superscript digits).
//!
//! ## Licence
//!
//! Bitstream Vera Fonts license, with the DejaVu changes in the public domain
//! (`assets/LICENSE-DejaVu.txt`, <https://dejavu-fonts.github.io/License.html>).

use std::sync::OnceLock;

use plotters::style::FontStyle;

/// Family name under which the font is registered, and which every figure uses.
pub const FAMILY: &str = "sans-serif";

/// DejaVu Sans (regular), TrueType bytes.
pub static DEJAVU_SANS: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// DejaVu Sans Bold, TrueType bytes.
pub static DEJAVU_SANS_BOLD: &[u8] = include_bytes!("../assets/DejaVuSans-Bold.ttf");

static REGISTERED: OnceLock<Result<(), &'static str>> = OnceLock::new();

/// Registers the embedded fonts with plotters (once per process).
///
/// Returns the file name of a font that could not be parsed (only possible if the crate was
/// built from corrupt assets).
pub fn register() -> Result<(), &'static str> {
    *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FAMILY, FontStyle::Normal, DEJAVU_SANS)
            .map_err(|_| "DejaVuSans.ttf")?;
        plotters::style::register_font(FAMILY, FontStyle::Bold, DEJAVU_SANS_BOLD)
            .map_err(|_| "DejaVuSans-Bold.ttf")?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_register_is_idempotent() {
        assert_eq!(register(), Ok(()));
        assert_eq!(register(), Ok(()));
    }
}
