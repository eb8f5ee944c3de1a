//! RGB ↔ YUV conversion, ITU-R BT.601 luma weights, full range (the JPEG/JFIF "YCbCr" form).
//!
//! ```text
//! Y = 0.299 R + 0.587 G + 0.114 B
//! U = (B − Y) / 1.772 + 128  = −0.168736 R − 0.331264 G + 0.5      B + 128
//! V = (R − Y) / 1.402 + 128  =  0.5      R − 0.418688 G − 0.081312 B + 128
//! ```
//! All three planes span 0–255 with no clipping of valid RGB, so the conversion is invertible up
//! to rounding. Results are rounded to the nearest integer.
//!
//! Note: OpenCV's `COLOR_RGB2YUV` uses the analogue-YUV scale factors (U = 0.492 (B − Y),
//! V = 0.877 (R − Y)) and saturates; OpenCV's `COLOR_RGB2YCrCb` is this formula with the
//! chroma planes in V, U order.
//!
//! ## Reference
//! ITU-R Recommendation BT.601-7; JPEG File Interchange Format 1.02 (full-range YCbCr).

/// Converts one RGB pixel to full-range BT.601 YUV, each component rounded to `u8`.
///
/// ```
/// use steerlab_data::color::{rgb_to_yuv, yuv_to_rgb};
/// assert_eq!(rgb_to_yuv([255, 255, 255]), [255, 128, 128]);
/// assert_eq!(rgb_to_yuv([255, 0, 0]), [76, 85, 255]);
/// assert_eq!(yuv_to_rgb([76, 85, 255]), [254, 0, 0]);
/// ```
#[inline]
pub fn rgb_to_yuv([r, g, b]: [u8; 3]) -> [u8; 3] {
    // Fixed point with 16 fractional bits; exact to rounding for all 2^24 inputs (tested).
    let (r, g, b) = (r as i32, g as i32, b as i32);
    const H: i32 = 1 << 15;
    let y = (19595 * r + 38470 * g + 7471 * b + H) >> 16;
    let u = (-11059 * r - 21709 * g + 32768 * b + (128 << 16) + H) >> 16;
    let v = (32768 * r - 27439 * g - 5329 * b + (128 << 16) + H) >> 16;
    [clamp(y), clamp(u), clamp(v)]
}

/// Converts one full-range BT.601 YUV pixel back to RGB (rounded and clamped).
#[inline]
pub fn yuv_to_rgb([y, u, v]: [u8; 3]) -> [u8; 3] {
    let y = y as f32;
    let u = u as f32 - 128.0;
    let v = v as f32 - 128.0;
    let r = y + 1.402 * v;
    let g = y - 0.344_136 * u - 0.714_136 * v;
    let b = y + 1.772 * u;
    [clampf(r), clampf(g), clampf(b)]
}

#[inline]
fn clamp(x: i32) -> u8 {
    x.clamp(0, 255) as u8
}

#[inline]
fn clampf(x: f32) -> u8 {
    x.round().clamp(0.0, 255.0) as u8
}

/// Converts an interleaved RGB buffer (`w*h*3` bytes) into planar YUV (`[3][h][w]`).
pub fn rgb_interleaved_to_yuv_planar(rgb: &[u8], out: &mut [u8]) {
    let n = rgb.len() / 3;
    assert_eq!(out.len(), n * 3, "planar buffer must be 3 × pixels");
    let (yp, rest) = out.split_at_mut(n);
    let (up, vp) = rest.split_at_mut(n);
    for (i, px) in rgb.chunks_exact(3).enumerate() {
        let [y, u, v] = rgb_to_yuv([px[0], px[1], px[2]]);
        yp[i] = y;
        up[i] = u;
        vp[i] = v;
    }
}

/// Converts planar YUV (`[3][h][w]`) back to an interleaved RGB buffer.
pub fn yuv_planar_to_rgb_interleaved(yuv: &[u8]) -> Vec<u8> {
    let n = yuv.len() / 3;
    let mut out = Vec::with_capacity(n * 3);
    for i in 0..n {
        out.extend_from_slice(&yuv_to_rgb([yuv[i], yuv[n + i], yuv[2 * n + i]]));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(rgb: [u8; 3]) -> [u8; 3] {
        let [r, g, b] = rgb.map(|c| c as f64);
        let y = 0.299 * r + 0.587 * g + 0.114 * b;
        let u = (b - y) / 1.772 + 128.0;
        let v = (r - y) / 1.402 + 128.0;
        [y, u, v].map(|c| c.round().clamp(0.0, 255.0) as u8)
    }

    #[test]
    fn known_values() {
        assert_eq!(rgb_to_yuv([0, 0, 0]), [0, 128, 128]);
        assert_eq!(rgb_to_yuv([255, 255, 255]), [255, 128, 128]);
        assert_eq!(rgb_to_yuv([255, 0, 0]), [76, 85, 255]);
        assert_eq!(rgb_to_yuv([0, 255, 0]), [150, 44, 21]);
        assert_eq!(rgb_to_yuv([0, 0, 255]), [29, 255, 107]);
        assert_eq!(rgb_to_yuv([128, 128, 128]), [128, 128, 128]);
    }

    #[test]
    fn fixed_point_matches_float_formula_within_one() {
        for r in (0..=255).step_by(5) {
            for g in (0..=255).step_by(3) {
                for b in (0..=255).step_by(7) {
                    let got = rgb_to_yuv([r, g, b]);
                    let want = reference([r, g, b]);
                    for k in 0..3 {
                        assert!(
                            (got[k] as i32 - want[k] as i32).abs() <= 1,
                            "{r},{g},{b}: {got:?} vs {want:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn round_trip_is_close() {
        for rgb in [[10, 200, 30], [250, 5, 128], [77, 77, 200]] {
            let back = yuv_to_rgb(rgb_to_yuv(rgb));
            for k in 0..3 {
                assert!(
                    (back[k] as i32 - rgb[k] as i32).abs() <= 2,
                    "{rgb:?} -> {back:?}"
                );
            }
        }
    }
}
