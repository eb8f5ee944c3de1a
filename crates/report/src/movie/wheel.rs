//! The steering wheels of a movie frame's panel, drawn anti-aliased pixel by pixel
//! ([`draw_wheel`]), and the intervention border ([`draw_border`]).

use image::{Rgb, RgbImage};
use plotters::style::RGBColor;

/// Distance from `p` to the segment `a`–`b`.
fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a.0 + t * dx - p.0, a.1 + t * dy - p.1);
    (qx * qx + qy * qy).sqrt()
}

/// Blends `colour` into pixel `p` with coverage `cov` (0–1).
fn blend(p: &mut Rgb<u8>, colour: [u8; 3], cov: f64) {
    if cov <= 0.0 {
        return;
    }
    let cov = cov.min(1.0);
    for c in 0..3 {
        let v = (1.0 - cov) * f64::from(p[c]) + cov * f64::from(colour[c]);
        p[c] = v.round().clamp(0.0, 255.0) as u8;
    }
}

/// Draws a steering wheel of radius `r` centred at (`cx`, `cy`), anti-aliased: a rim, a hub
/// and three spokes (left, right, bottom) in `colour`, a white mark at the top of the rim,
/// all turned by `angle_deg` (positive = counter-clockwise on screen, i.e. turning left), and
/// a fixed grey tick above the wheel at the straight-ahead position. `None`: an unturned grey
/// wheel.
pub(super) fn draw_wheel(
    img: &mut RgbImage,
    cx: f64,
    cy: f64,
    r: f64,
    angle_deg: Option<f64>,
    colour: RGBColor,
) {
    let (colour, a) = match angle_deg {
        Some(a) => ([colour.0, colour.1, colour.2], a.to_radians()),
        None => ([110, 110, 110], 0.0),
    };
    let (sin, cos) = a.sin_cos();
    let rim_hw = 0.09 * r;
    let rim_mid = r - rim_hw;
    let spoke_hw = 0.065 * r;
    let hub_r = 0.2 * r;
    let mark_hw = 0.075 * r;
    let (mark_a, mark_b) = ((0.0, -(rim_mid - 1.6 * rim_hw)), (0.0, -(r + 0.1 * rim_hw)));
    let tick = ((cx, cy - r - 0.28 * r), (cx, cy - r - 0.1 * r));
    let tick_hw = (0.03 * r).max(0.75);
    let (w, h) = img.dimensions();
    let reach = r * 1.35 + 2.0;
    let x0 = (cx - reach).floor().max(0.0) as u32;
    let x1 = ((cx + reach).ceil().max(0.0) as u32).min(w);
    let y0 = (cy - reach).floor().max(0.0) as u32;
    let y1 = ((cy + reach).ceil().max(0.0) as u32).min(h);
    for y in y0..y1 {
        for x in x0..x1 {
            let (px, py) = (f64::from(x) + 0.5 - cx, f64::from(y) + 0.5 - cy);
            // Into the wheel's own frame: undo the turn.
            let q = (px * cos - py * sin, px * sin + py * cos);
            let d = (q.0 * q.0 + q.1 * q.1).sqrt();
            let rim = (d - rim_mid).abs() - rim_hw;
            let hub = d - hub_r;
            let spokes = [(-rim_mid, 0.0), (rim_mid, 0.0), (0.0, rim_mid)]
                .iter()
                .map(|&end| segment_distance(q, (0.0, 0.0), end) - spoke_hw)
                .fold(f64::INFINITY, f64::min);
            let body = rim.min(hub).min(spokes);
            let mark = segment_distance(q, mark_a, mark_b) - mark_hw;
            let fixed = segment_distance((f64::from(x) + 0.5, f64::from(y) + 0.5), tick.0, tick.1)
                - tick_hw;
            let p = img.get_pixel_mut(x, y);
            blend(p, colour, 0.5 - body);
            blend(p, [255, 255, 255], 0.5 - mark);
            blend(p, [150, 150, 150], 0.5 - fixed);
        }
    }
}

/// Paints a border `t` pixels wide around `img`.
pub(super) fn draw_border(img: &mut RgbImage, t: u32, c: RGBColor) {
    let (w, h) = img.dimensions();
    for y in 0..h {
        for x in 0..w {
            if x < t || y < t || x + t >= w || y + t >= h {
                img.put_pixel(x, y, Rgb([c.0, c.1, c.2]));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::PREDICTED;
    use super::*;

    /// Positive angles turn the wheel counter-clockwise on screen (left): its white mark
    /// leaves the top for the left side.
    #[test]
    fn test_wheel_turns_left_for_positive_angles() {
        let white = |img: &RgbImage, x: f64, y: f64| {
            let p = img.get_pixel(x as u32, y as u32);
            p[0] > 240 && p[1] > 240 && p[2] > 240
        };
        let (c, r) = (60.0, 40.0);
        let mark_r = r - 0.09 * r; // on the rim
        let mut img = RgbImage::from_pixel(120, 120, Rgb([0, 0, 0]));
        draw_wheel(&mut img, c, c, r, Some(0.0), PREDICTED);
        assert!(white(&img, c, c - mark_r));
        let mut img = RgbImage::from_pixel(120, 120, Rgb([0, 0, 0]));
        draw_wheel(&mut img, c, c, r, Some(90.0), PREDICTED);
        assert!(white(&img, c - mark_r, c), "mark not on the left");
        assert!(!white(&img, c + mark_r, c) && !white(&img, c, c - mark_r));
        let mut img = RgbImage::from_pixel(120, 120, Rgb([0, 0, 0]));
        draw_wheel(&mut img, c, c, r, Some(-90.0), PREDICTED);
        assert!(white(&img, c + mark_r, c), "mark not on the right");
    }
}
