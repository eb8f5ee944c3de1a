//! A tiny hand-drawn 5×7 bitmap font for the text on road signs.
//!
//! Only upper-case letters, digits, space and `-` are drawn; anything else renders as a blank.
//! Text is what makes a sign read wrongly in a mirrored frame.
//!
//! ## Reference
//! The layout follows the classic 5×7 dot-matrix character cell (e.g. the Hitachi HD44780
//! character generator ROM, 1987 data sheet).

/// Glyph width in cells.
pub(crate) const GLYPH_W: usize = 5;
/// Glyph height in cells.
pub(crate) const GLYPH_H: usize = 7;

/// The rows of a glyph, top first, bit 4 = leftmost cell.
pub(crate) fn glyph(c: char) -> [u8; GLYPH_H] {
    let rows: [&str; GLYPH_H] = match c {
        'A' => [
            " ### ", "#   #", "#   #", "#####", "#   #", "#   #", "#   #",
        ],
        'B' => [
            "#### ", "#   #", "#   #", "#### ", "#   #", "#   #", "#### ",
        ],
        'C' => [
            " ### ", "#   #", "#    ", "#    ", "#    ", "#   #", " ### ",
        ],
        'D' => [
            "#### ", "#   #", "#   #", "#   #", "#   #", "#   #", "#### ",
        ],
        'E' => [
            "#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#####",
        ],
        'F' => [
            "#####", "#    ", "#    ", "#### ", "#    ", "#    ", "#    ",
        ],
        'G' => [
            " ### ", "#   #", "#    ", "# ###", "#   #", "#   #", " ####",
        ],
        'H' => [
            "#   #", "#   #", "#   #", "#####", "#   #", "#   #", "#   #",
        ],
        'I' => [
            " ### ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### ",
        ],
        'J' => [
            "  ###", "   # ", "   # ", "   # ", "   # ", "#  # ", " ##  ",
        ],
        'K' => [
            "#   #", "#  # ", "# #  ", "##   ", "# #  ", "#  # ", "#   #",
        ],
        'L' => [
            "#    ", "#    ", "#    ", "#    ", "#    ", "#    ", "#####",
        ],
        'M' => [
            "#   #", "## ##", "# # #", "# # #", "#   #", "#   #", "#   #",
        ],
        'N' => [
            "#   #", "##  #", "# # #", "#  ##", "#   #", "#   #", "#   #",
        ],
        'O' => [
            " ### ", "#   #", "#   #", "#   #", "#   #", "#   #", " ### ",
        ],
        'P' => [
            "#### ", "#   #", "#   #", "#### ", "#    ", "#    ", "#    ",
        ],
        'Q' => [
            " ### ", "#   #", "#   #", "#   #", "# # #", "#  # ", " ## #",
        ],
        'R' => [
            "#### ", "#   #", "#   #", "#### ", "# #  ", "#  # ", "#   #",
        ],
        'S' => [
            " ####", "#    ", "#    ", " ### ", "    #", "    #", "#### ",
        ],
        'T' => [
            "#####", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ", "  #  ",
        ],
        'U' => [
            "#   #", "#   #", "#   #", "#   #", "#   #", "#   #", " ### ",
        ],
        'V' => [
            "#   #", "#   #", "#   #", "#   #", "#   #", " # # ", "  #  ",
        ],
        'W' => [
            "#   #", "#   #", "#   #", "# # #", "# # #", "# # #", " # # ",
        ],
        'X' => [
            "#   #", "#   #", " # # ", "  #  ", " # # ", "#   #", "#   #",
        ],
        'Y' => [
            "#   #", "#   #", " # # ", "  #  ", "  #  ", "  #  ", "  #  ",
        ],
        'Z' => [
            "#####", "    #", "   # ", "  #  ", " #   ", "#    ", "#####",
        ],
        '0' => [
            " ### ", "#   #", "#  ##", "# # #", "##  #", "#   #", " ### ",
        ],
        '1' => [
            "  #  ", " ##  ", "  #  ", "  #  ", "  #  ", "  #  ", " ### ",
        ],
        '2' => [
            " ### ", "#   #", "    #", "   # ", "  #  ", " #   ", "#####",
        ],
        '3' => [
            "#####", "   # ", "  #  ", "   # ", "    #", "#   #", " ### ",
        ],
        '4' => [
            "   # ", "  ## ", " # # ", "#  # ", "#####", "   # ", "   # ",
        ],
        '5' => [
            "#####", "#    ", "#### ", "    #", "    #", "#   #", " ### ",
        ],
        '6' => [
            "  ## ", " #   ", "#    ", "#### ", "#   #", "#   #", " ### ",
        ],
        '7' => [
            "#####", "    #", "   # ", "  #  ", " #   ", " #   ", " #   ",
        ],
        '8' => [
            " ### ", "#   #", "#   #", " ### ", "#   #", "#   #", " ### ",
        ],
        '9' => [
            " ### ", "#   #", "#   #", " ####", "    #", "   # ", " ##  ",
        ],
        '-' => [
            "     ", "     ", "     ", "#####", "     ", "     ", "     ",
        ],
        _ => ["     "; GLYPH_H],
    };
    let mut out = [0u8; GLYPH_H];
    for (o, r) in out.iter_mut().zip(rows) {
        for (i, ch) in r.bytes().enumerate() {
            if ch == b'#' {
                *o |= 1 << (GLYPH_W - 1 - i);
            }
        }
    }
    out
}

/// A line of text rasterised to cells: `(width_cells, bits)` with one cell of spacing between
/// glyphs; `bits[row]` holds the row's cells as a bool vector.
pub(crate) fn rasterise(text: &str) -> (usize, Vec<Vec<bool>>) {
    let n = text.chars().count();
    let w = if n == 0 { 0 } else { n * (GLYPH_W + 1) - 1 };
    let mut rows = vec![vec![false; w]; GLYPH_H];
    for (k, c) in text.chars().enumerate() {
        let g = glyph(c.to_ascii_uppercase());
        for (r, bits) in g.iter().enumerate() {
            for i in 0..GLYPH_W {
                if bits & (1 << (GLYPH_W - 1 - i)) != 0 {
                    rows[r][k * (GLYPH_W + 1) + i] = true;
                }
            }
        }
    }
    (w, rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn letters_are_not_mirror_symmetric() {
        // Text reads wrongly when mirrored: most glyphs differ from their mirror image.
        let asym = "EXIT SPEED"
            .chars()
            .filter(|&c| {
                let g = glyph(c);
                g.iter().any(|r| r.reverse_bits() >> (8 - GLYPH_W) != *r)
            })
            .count();
        assert!(asym >= 6, "{asym}");
    }

    #[test]
    fn rasterise_has_spacing() {
        let (w, rows) = rasterise("EXIT 23");
        assert_eq!(w, 7 * 6 - 1);
        assert_eq!(rows.len(), GLYPH_H);
        assert!(rows.iter().all(|r| !r[5]), "gap column after E");
    }
}
