//! Frames for the movie module's tests.

use image::RgbImage;

/// A 200 × 66 frame: sky-blue top, grey road with a white centre line.
pub(super) fn road() -> Vec<u8> {
    let (w, h) = (200usize, 66usize);
    let mut v = Vec::with_capacity(w * h * 3);
    for y in 0..h {
        for x in 0..w {
            let px = if y < 20 {
                [120, 170, 220]
            } else if (x as i64 - 100).abs() < 2 + (y as i64 - 20) / 8 {
                [240, 240, 240]
            } else {
                [90, 90, 95]
            };
            v.extend_from_slice(&px);
        }
    }
    v
}

/// A blob of saliency around (`cx`, `cy`).
pub(super) fn blob(cx: f32, cy: f32) -> Vec<f32> {
    (0..66 * 200)
        .map(|i| {
            let (x, y) = ((i % 200) as f32, (i / 200) as f32);
            (-((x - cx).powi(2) + (y - cy).powi(2)) / 120.0).exp()
        })
        .collect()
}

pub(super) fn differing(a: &RgbImage, b: &RgbImage, rows: std::ops::Range<u32>) -> usize {
    rows.flat_map(|y| (0..a.width()).map(move |x| (x, y)))
        .filter(|&(x, y)| a.get_pixel(x, y) != b.get_pixel(x, y))
        .count()
}
