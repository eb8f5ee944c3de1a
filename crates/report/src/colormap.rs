//! The inferno colour map (perceptually uniform, monotonic in lightness), as a 17-entry LUT.
//!
//! [`inferno`] interpolates linearly, in sRGB, between 17 of the 256 entries of matplotlib's
//! `inferno` table: entries 0, 16, 32, …, 240 and 255, quantised to 8 bits. Black is the
//! lowest value and pale yellow the highest; its lightness rises monotonically, so it reads
//! correctly in grey-scale print and for colour-blind readers.
//!
//! ## Reference
//!
//! - S. van der Walt and N. Smith, the "magma / inferno / plasma / viridis" colour maps,
//!   <https://bids.github.io/colormap/>; values from matplotlib `lib/matplotlib/_cm_listed.py`
//!   (`_inferno_data`), released under CC0.

/// (position in [0, 1], sRGB) control points: matplotlib `_inferno_data[i]` × 255, rounded, at
/// `i / 255`.
const INFERNO: [(f32, [u8; 3]); 17] = [
    (0.0 / 255.0, [0, 0, 4]),
    (16.0 / 255.0, [11, 7, 36]),
    (32.0 / 255.0, [33, 12, 74]),
    (48.0 / 255.0, [61, 9, 101]),
    (64.0 / 255.0, [87, 16, 110]),
    (80.0 / 255.0, [113, 25, 110]),
    (96.0 / 255.0, [138, 34, 106]),
    (112.0 / 255.0, [163, 44, 97]),
    (128.0 / 255.0, [188, 55, 84]),
    (144.0 / 255.0, [210, 70, 68]),
    (160.0 / 255.0, [228, 90, 49]),
    (176.0 / 255.0, [241, 115, 29]),
    (192.0 / 255.0, [249, 142, 9]),
    (208.0 / 255.0, [252, 172, 17]),
    (224.0 / 255.0, [249, 203, 53]),
    (240.0 / 255.0, [242, 234, 105]),
    (1.0, [252, 255, 164]), // 255 / 255
];

/// Returns the inferno colour (sRGB) of `t`, clamped to [0, 1]; NaN maps to 0 (black).
pub fn inferno(t: f32) -> [u8; 3] {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let hi = INFERNO
        .iter()
        .position(|&(p, _)| p >= t)
        .unwrap_or(INFERNO.len() - 1)
        .max(1);
    let (p0, c0) = INFERNO[hi - 1];
    let (p1, c1) = INFERNO[hi];
    let w = ((t - p0) / (p1 - p0)).clamp(0.0, 1.0);
    let mut out = [0u8; 3];
    for k in 0..3 {
        out[k] = (f32::from(c0[k]) + w * (f32::from(c1[k]) - f32::from(c0[k]))).round() as u8;
    }
    out
}

/// Relative luminance (0–1) of an sRGB colour, ITU-R BT.709 / sRGB (IEC 61966-2-1) weights on
/// linearised channels.
pub fn relative_luminance(rgb: [u8; 3]) -> f64 {
    let lin = |c: u8| {
        let c = f64::from(c) / 255.0;
        if c <= 0.04045 {
            c / 12.92
        } else {
            ((c + 0.055) / 1.055).powf(2.4)
        }
    };
    0.2126 * lin(rgb[0]) + 0.7152 * lin(rgb[1]) + 0.0722 * lin(rgb[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CIE 1976 lightness L* (0–100) of a relative luminance.
    fn lightness(y: f64) -> f64 {
        if y > 216.0 / 24389.0 {
            116.0 * y.cbrt() - 16.0
        } else {
            y * 24389.0 / 27.0
        }
    }

    #[test]
    fn test_inferno_is_monotonic_in_luminance() {
        // Sampled finely, lightness never drops by more than 0.1 L* (8-bit rounding of the
        // channels; a just-noticeable difference is about 1 L*), and it spans almost 0–100.
        let mut prev = f64::NEG_INFINITY;
        for i in 0..=1000 {
            let t = i as f32 / 1000.0;
            let l = lightness(relative_luminance(inferno(t)));
            assert!(l >= prev - 0.1, "lightness drops at t = {t}: {prev} -> {l}");
            prev = prev.max(l);
        }
        let l0 = lightness(relative_luminance(inferno(0.0)));
        assert!(l0 < 1.0 && prev > 97.0, "L* from {l0} to {prev}");
        // Strictly increasing between control points (not flat).
        for w in INFERNO.windows(2) {
            assert!(relative_luminance(w[1].1) > relative_luminance(w[0].1));
        }
    }

    #[test]
    fn test_inferno_end_points_and_clamping() {
        assert_eq!(inferno(0.0), [0, 0, 4]);
        assert_eq!(inferno(1.0), [252, 255, 164]);
        assert_eq!(inferno(-3.0), inferno(0.0));
        assert_eq!(inferno(7.0), inferno(1.0));
        assert_eq!(inferno(f32::NAN), inferno(0.0));
        // matplotlib inferno(0.5) = _inferno_data[128] = (0.735683, 0.215906, 0.330245)
        // ≈ (188, 55, 84); position 0.5 lies just below entry 128 (128/255 = 0.502).
        let mid = inferno(128.0 / 255.0);
        assert_eq!(mid, [188, 55, 84]);
    }
}
