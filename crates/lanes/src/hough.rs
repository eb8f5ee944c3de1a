//! The Hough line transform of `imageproc::hough::detect_lines`, with the same votes, the same
//! local-maximum rule and the same output order, computed faster.
//!
//! imageproc suppresses non-maxima over the whole accumulator (`suppress_non_maximum`, about
//! 35 % of the lane-detection time on 200×66 frames, measured with `perf` on `bench/compare`'s
//! `lanes` workload) and only then applies the vote threshold. Here only cells with at least
//! `vote_threshold` votes (≥ 1), usually a few dozen, are tested against their
//! `(2·radius + 1)²` window, with imageproc's tie rule: a cell survives when no cell of its
//! window has more votes, or as many at a lexicographically smaller (rho column, angle row).
//! `tests::equals_imageproc` checks the results are identical.

use image::GrayImage;
use imageproc::hough::PolarLine;

/// Lines `x·cos θ + y·sin θ = r` (θ in whole degrees 0..180, r in pixels) through at least
/// `vote_threshold` (≥ 1) non-zero pixels of `image` that are local maxima of the accumulator
/// within `suppression_radius`; in imageproc's order (by angle, then r).
pub fn detect_lines(
    image: &GrayImage,
    vote_threshold: u32,
    suppression_radius: u32,
) -> Vec<PolarLine> {
    let threshold = vote_threshold.max(1);
    let (width, height) = image.dimensions();
    // As imageproc: bins of 1 px × 1°, r in [-rmax, rmax].
    let rmax = ((width * width + height * height) as f64).sqrt() as i32;
    let aw = (2 * rmax + 1) as usize;
    let ah = 180usize;
    let lut: Vec<(f32, f32)> = (0..180u32)
        .map(|deg| (deg as f32).to_radians())
        .map(f32::sin_cos)
        .collect();
    let mut acc = vec![0u32; aw * ah];
    for (i, &p) in image.as_raw().iter().enumerate() {
        if p == 0 {
            continue;
        }
        let (x, y) = ((i % width as usize) as f32, (i / width as usize) as f32);
        for (m, &(s, c)) in lut.iter().enumerate() {
            let d = (x * c + y * s) as i32 + rmax;
            if (0..=2 * rmax).contains(&d) {
                acc[m * aw + d as usize] += 1;
            }
        }
    }
    let r = suppression_radius as usize;
    let mut lines = Vec::new();
    for m in 0..ah {
        for d in 0..aw {
            let v = acc[m * aw + d];
            if v < threshold {
                continue;
            }
            let (y0, y1) = (m.saturating_sub(r), (m + r + 1).min(ah));
            let (x0, x1) = (d.saturating_sub(r), (d + r + 1).min(aw));
            let beaten = (y0..y1).any(|cy| {
                (x0..x1).any(|cx| {
                    let c = acc[cy * aw + cx];
                    c > v || (c == v && (cx, cy) < (d, m))
                })
            });
            if !beaten {
                lines.push(PolarLine {
                    r: (d as i32 - rmax) as f32,
                    angle_in_degrees: m as u32,
                });
            }
        }
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use imageproc::hough::LineDetectionOptions;
    use proptest::prelude::*;

    proptest! {
        #[test]
        fn equals_imageproc(
            w in 3u32..80, h in 3u32..50, density in 1u64..40, votes in 1u32..12,
            radius in 0u32..5, seed in any::<u64>(),
        ) {
            let mut s = seed | 1;
            let img = GrayImage::from_fn(w, h, |x, y| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                // Random pixels plus a line, so that some cells pass the threshold.
                let on = s % 100 < density || (x as i64 - 2 * y as i64 - 3).abs() < 1;
                image::Luma([if on { 255 } else { 0 }])
            });
            let theirs = imageproc::hough::detect_lines(
                &img,
                LineDetectionOptions { vote_threshold: votes, suppression_radius: radius },
            );
            let ours = detect_lines(&img, votes, radius);
            prop_assert_eq!(ours, theirs);
        }
    }

    #[test]
    fn finds_a_vertical_and_a_horizontal_line() {
        let img = GrayImage::from_fn(40, 30, |x, y| {
            image::Luma([if x == 10 || y == 20 { 255 } else { 0 }])
        });
        let lines = detect_lines(&img, 20, 2);
        assert!(
            lines.contains(&PolarLine {
                r: 10.0,
                angle_in_degrees: 0
            }),
            "{lines:?}"
        );
        // r is truncated from x·cos θ + y·sin θ in f32, as imageproc does: y = 20 lands at
        // θ = 91°, r = 19.
        assert!(
            lines
                .iter()
                .any(|l| (89..=91).contains(&l.angle_in_degrees) && (19.0..=20.0).contains(&l.r)),
            "{lines:?}"
        );
    }
}
