//! Edges that adapt to the image ([`DetectionMode::Adaptive`]): the paper's Canny at fixed
//! thresholds 15 / 40 finds the simulator's clean lines, but on textured asphalt, cracks,
//! patches and shadows it finds edges everywhere, and under glare or dusk the lines' own
//! edges fall below the fixed thresholds. The adaptive mode keeps the Canny edges but
//!
//! 1. **smooths more where the image is noisy**: the noise σ is estimated from the median
//!    absolute horizontal difference of the ROI's luma (Immerkær-style MAD estimate); above
//!    [`NOISY_SIGMA`] the luma is blurred with a 3×3 binomial kernel first;
//! 2. **removes, row by row, what is wider than a painted line**: a white top-hat along each
//!    row (the luma minus its grey-scale opening with a flat horizontal window of half-width
//!    1.5 × the line's width + 3 px at that row, the pairing reach of item 5; J. Serra, *Image
//!    Analysis and Mathematical Morphology*, 1982; the top-hat is one of the road-marking
//!    extractors Veit et al. 2008 compare). Painted lines, narrower than the window, keep
//!    their contrast; the boundaries of shadow bands across the road, patch borders and wide
//!    bright blobs become flat. The reason is the shadows of sign gantries and poles: a far
//!    dash lying on a band's boundary had its Canny edges turned horizontal by the luma step
//!    (then dropped by item 6) or merged into the band's edge, and the side fell back to the
//!    previous frame. Within 4 px (300 frames each, `examples/condition_table.rs`): shadows
//!    88.3 → 96.7 %, patches 93.3 → 98.7 %, wet 72.3 → 78.0 %, clean 99.3 → 99.7 %, cracks
//!    99.0 → 98.7 %, dusk 53.7 → 51.7 %; half-widths of 1 × the line's half-width + 1.5 px,
//!    2 × and 4 × (+ 2 / 4 px) gave wet 70.7 / 65.7 / 69.3 % (shadows 98.0 / 96.7 / 96.3 %);
//! 3. **derives the thresholds from the frame**: the median `m` of the ROI's gradient
//!    magnitude of the top-hat image, on which Canny runs (σ = 1.4 blur, Sobel, L2, as Canny computes it) sets
//!    `low = clamp(2.5 m, 6, 15)`, `high = 2.5 low` (the median-based rule of thumb of
//!    automatic Canny, e.g. Fang et al. 2009; on the clean simulator `m` is ≈ 3–6, so the
//!    thresholds stay near the paper's). The cap at the paper's 15 / 37.5 matters: on coarse
//!    asphalt `m` is ≈ 12, and thresholds that rise with the texture lose the faint far dashes
//!    of a dashed line (within 4 px on `grain`: 75 % uncapped, 97 % capped, 300 frames); the
//!    texture's own edges are removed by the marking filters below instead;
//! 4. **keeps only edges of painted-line-like structures**: a pixel is on a marking when it is
//!    (in the luma itself, not the top-hat) brighter than both its neighbours at ± `d` columns by a margin (the "dark–light–dark"
//!    filter of road-marking extraction, Veit et al., ITSC 2008, with `d` the painted line's
//!    width at that row plus 2 px), in luma or in "yellowness" (`V − U` of the YUV input, so
//!    a yellow line stays a bar when glare washes out its luma); the margin is [`BAR_MARGIN_SIGMAS`] × the
//!    frame's robust σ of the filter response (at least [`MIN_BAR_MARGIN`]). An edge pixel is
//!    kept when a marking pixel lies within the line's half-width + 2 px on its row: dark
//!    cracks, shadow and patch borders (steps, not bright bars) drop out;
//! 5. **pairs the edges of a bar**: a painted line has a rising edge (dark → bright, going
//!    right) and a falling edge at most its width apart; an edge pixel is kept only when an
//!    edge pixel of the opposite polarity lies on its side of the bar within
//!    1.5 × the line's width + 3 px on the same row (the paired-edge test of lane-marking
//!    extraction, Veit et al. 2008). Bright blobs wider than a line — puddles reflecting the
//!    sky, pale patches, a glare sheen — have no partner edge close enough and drop out
//!    (within 4 px on `wet`: 52 % → 67 %, clean 98.7 % → 99.3 %; it costs some shadowed
//!    dashes, `shadows` 91 % → 88 %);
//! 6. **keeps edges oriented towards the vanishing region**: the edge's direction (normal to
//!    its gradient) extended to the horizon row must meet it within −20 … 120 % of the width
//!    (transverse cracks, shadow bands and patch ends point elsewhere);
//! 7. **drops short fragments**: 8-connected edge components with fewer than
//!    [`MIN_COMPONENT_PX`] pixels.
//!
//! The line fit and the fallbacks that follow are those of the fixed mode. Tracking differs:
//! in the adaptive mode a tracker restart must persist, the process noise is smaller, each
//! segment is smoothed and the split is tracked in both time directions
//! ([`crate::track`], items 2–5).
//!
//! ## References
//! J. Canny, IEEE TPAMI 8(6), 1986; J. Immerkær, "Fast noise variance estimation", CVIU
//! 64(2), 1996; T. Veit, J.-P. Tarel, P. Nicolle, P. Charbonnier, "Evaluation of road marking
//! feature extraction", IEEE ITSC 2008; M. Fang, G. X. Yue, Q. C. Yu, "The study on an
//! application of Otsu method in Canny operator", ISCSCT 2009; M. Aly, "Real time detection
//! of lane markers in urban streets", IEEE IV 2008 (orientation and length filtering);
//! J. Serra, *Image Analysis and Mathematical Morphology*, Academic Press, 1982 (top-hat).

use image::GrayImage;
use serde::{Deserialize, Serialize};

use crate::canny::{CannyOptions, blur_padded, canny_luma};
use crate::detect::LINE_WIDTH_PER_V;
use crate::error::{LanesError, Result};
use crate::roi::Mask;

/// How edges are found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum DetectionMode {
    /// The paper's setting: Canny at the fixed [`CannyOptions`] thresholds on the luma plane.
    #[default]
    Fixed,
    /// Thresholds, smoothing and edge filtering adapted to the frame (module docs).
    Adaptive,
}

impl std::fmt::Display for DetectionMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            DetectionMode::Fixed => "fixed",
            DetectionMode::Adaptive => "adaptive",
        })
    }
}

impl std::str::FromStr for DetectionMode {
    type Err = LanesError;
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "fixed" | "paper" => Ok(DetectionMode::Fixed),
            "adaptive" => Ok(DetectionMode::Adaptive),
            _ => Err(LanesError::InvalidConfig {
                field: "mode",
                value: s.to_string(),
                reason: "expected fixed or adaptive",
            }),
        }
    }
}

/// Above this noise σ (luma levels) the adaptive mode blurs before Canny.
pub const NOISY_SIGMA: f32 = 4.0;
/// Smallest margin of the dark–light–dark test, luma levels.
pub const MIN_BAR_MARGIN: f32 = 4.0;
/// The dark–light–dark margin in robust σ of the response.
pub const BAR_MARGIN_SIGMAS: f32 = 3.0;
/// Edge components with fewer pixels are dropped.
pub const MIN_COMPONENT_PX: usize = 5;

/// What the adaptive mode measured on a frame (for overlays and tests).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct AdaptiveStats {
    /// Estimated noise σ of the ROI's luma.
    pub noise_sigma: f32,
    /// Whether the extra 3×3 blur was applied.
    pub smoothed: bool,
    /// The Canny thresholds used.
    pub canny: CannyOptions,
    /// Margin of the dark–light–dark test.
    pub bar_margin: f32,
    /// Canny edge pixels inside the ROI before filtering.
    pub edges_before: usize,
    /// After filtering.
    pub edges_after: usize,
}

fn median(mut v: Vec<f32>) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let k = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(k, f32::total_cmp);
    *m
}

/// Adaptive edges of a frame: `luma` (`w × h`), optional chroma planes `u`, `v`, the ROI mask
/// and the horizon row. Returns the filtered edge image and what was measured.
pub(crate) fn adaptive_edges(
    luma: &[u8],
    chroma: Option<(&[u8], &[u8])>,
    w: u32,
    h: u32,
    roi: &Mask,
    horizon_y: f32,
) -> Result<(GrayImage, AdaptiveStats, Vec<[f32; 4]>)> {
    if w < 3 || h < 3 {
        return Err(LanesError::ImageTooSmall {
            width: w,
            height: h,
        });
    }
    let (wu, hu) = (w as usize, h as usize);
    let in_roi = |x: usize, y: usize| roi.get(x as u32, y as u32);
    // 1. Noise: MAD of horizontal differences inside the ROI (σ ≈ 1.4826 · MAD / √2).
    let diffs: Vec<f32> = (0..hu)
        .flat_map(|y| (1..wu).map(move |x| (x, y)))
        .filter(|&(x, y)| in_roi(x, y))
        .map(|(x, y)| (luma[y * wu + x] as f32 - luma[y * wu + x - 1] as f32).abs())
        .collect();
    let noise_sigma = 1.4826 * median(diffs) / std::f32::consts::SQRT_2;
    let smoothed = noise_sigma > NOISY_SIGMA;
    let src: Vec<u8> = if smoothed {
        binomial3(luma, wu, hu)
    } else {
        luma.to_vec()
    };
    // 2. Along each row, what is wider than a painted line goes: the white top-hat.
    let src = row_tophat(&src, wu, hu, horizon_y);
    // 3. Thresholds from the median gradient magnitude inside the ROI.
    let pb = blur_padded(&src, wu, hu);
    let pw = wu + 2;
    let at = |x: usize, y: usize| pb[(y + 1) * pw + x + 1] as i32;
    let grad = |x: usize, y: usize| -> (f32, f32) {
        let (xl, xr) = (x.saturating_sub(1), (x + 1).min(wu - 1));
        let (yu, yd) = (y.saturating_sub(1), (y + 1).min(hu - 1));
        let gx =
            (at(xr, yu) + 2 * at(xr, y) + at(xr, yd)) - (at(xl, yu) + 2 * at(xl, y) + at(xl, yd));
        let gy =
            (at(xl, yd) + 2 * at(x, yd) + at(xr, yd)) - (at(xl, yu) + 2 * at(x, yu) + at(xr, yu));
        (gx as f32, gy as f32)
    };
    let mags: Vec<f32> = (0..hu)
        .flat_map(|y| (0..wu).map(move |x| (x, y)))
        .filter(|&(x, y)| in_roi(x, y))
        .map(|(x, y)| {
            let (gx, gy) = grad(x, y);
            (gx * gx + gy * gy).sqrt()
        })
        .collect();
    let m = median(mags);
    let low = (2.5 * m).clamp(6.0, 15.0);
    let canny = CannyOptions::new(low, 2.5 * low);
    let edges = canny_luma(&src, w, h, &canny)?;
    // 4. Marking pixels: dark–light–dark in luma or yellowness.
    let bar_d = |y: usize| -> usize {
        let v = (y as f32 + 0.5 - horizon_y).max(0.0);
        (2.0 * LINE_WIDTH_PER_V * v + 2.0).round() as usize
    };
    let yellow: Option<Vec<f32>> = chroma.map(|(u, v)| {
        u.iter()
            .zip(v)
            .map(|(&u, &v)| (v as f32 - u as f32).max(0.0))
            .collect()
    });
    let dld = |plane: &dyn Fn(usize) -> f32, x: usize, y: usize| -> f32 {
        let d = bar_d(y);
        let c = plane(y * wu + x);
        let l = plane(y * wu + x.saturating_sub(d));
        let r = plane(y * wu + (x + d).min(wu - 1));
        (c - l).min(c - r)
    };
    let lum = |i: usize| luma[i] as f32;
    let mut resp_l = vec![0f32; wu * hu];
    let mut resp_y = vec![0f32; wu * hu];
    for y in 0..hu {
        for x in 0..wu {
            resp_l[y * wu + x] = dld(&lum, x, y);
            if let Some(yl) = &yellow {
                resp_y[y * wu + x] = dld(&|i| yl[i], x, y);
            }
        }
    }
    let sigma_of = |r: &[f32]| -> f32 {
        let v: Vec<f32> = (0..hu)
            .flat_map(|y| (0..wu).map(move |x| (x, y)))
            .filter(|&(x, y)| in_roi(x, y))
            .map(|(x, y)| r[y * wu + x].abs())
            .collect();
        1.4826 * median(v)
    };
    let bar_margin = (BAR_MARGIN_SIGMAS * sigma_of(&resp_l)).max(MIN_BAR_MARGIN);
    let y_margin = (BAR_MARGIN_SIGMAS * sigma_of(&resp_y)).max(MIN_BAR_MARGIN);
    let marking: Vec<bool> = (0..wu * hu)
        .map(|i| resp_l[i] > bar_margin || (yellow.is_some() && resp_y[i] > y_margin))
        .collect();
    // Horizontal gradient sign of each edge pixel: +1 dark → bright going right (a bar's
    // left edge), −1 bright → dark (its right edge), 0 no edge.
    let polarity: Vec<i8> = (0..wu * hu)
        .map(|i| {
            if edges.as_raw()[i] == 0 {
                return 0;
            }
            let gx = grad(i % wu, i / wu).0;
            if gx > 0.0 {
                1
            } else if gx < 0.0 {
                -1
            } else {
                0
            }
        })
        .collect();
    // 4–6. Filter the edge pixels (marking, orientation, pairing); those that pass the first
    // two, with their direction, are kept aside for verifying a tracked line (`crate::track`,
    // item 6).
    let mut keep = vec![0u8; wu * hu];
    let mut oriented: Vec<[f32; 4]> = Vec::new();
    let mut before = 0;
    for y in 0..hu {
        let reach = bar_d(y) / 2 + 2;
        let pair = pair_reach(y as f32 + 0.5 - horizon_y);
        for x in 0..wu {
            if edges.as_raw()[y * wu + x] == 0 || !in_roi(x, y) {
                continue;
            }
            before += 1;
            let (a, b) = (x.saturating_sub(reach), (x + reach).min(wu - 1));
            if !(a..=b).any(|k| marking[y * wu + k]) {
                continue;
            }
            let (gx, gy) = grad(x, y);
            // The edge runs along (−gy, gx); where does it meet the horizon row?
            let (dx, dy) = (-gy, gx);
            if dy.abs() < 1e-3 * (dx.abs() + 1e-3) {
                continue; // horizontal edge
            }
            let xh = x as f32 + 0.5 + (horizon_y - (y as f32 + 0.5)) * dx / dy;
            if !(-0.2 * w as f32..=1.2 * w as f32).contains(&xh) {
                continue;
            }
            let n = (dx * dx + dy * dy).sqrt();
            oriented.push([x as f32 + 0.5, y as f32 + 0.5, dx / n, dy / n]);
            // The bar's other edge, of the opposite polarity, within a line's width.
            let pol = polarity[y * wu + x];
            let partner = |k: usize| polarity[y * wu + k] == -pol;
            let paired = match pol {
                1 => (x + 1..=(x + pair).min(wu - 1)).any(partner),
                -1 => (x.saturating_sub(pair)..x).any(partner),
                _ => false,
            };
            if !paired {
                continue;
            }
            keep[y * wu + x] = 255;
        }
    }
    // 7. Short fragments.
    drop_small_components(&mut keep, wu, hu, MIN_COMPONENT_PX);
    let after = keep.iter().filter(|&&p| p != 0).count();
    let stats = AdaptiveStats {
        noise_sigma,
        smoothed,
        canny,
        bar_margin,
        edges_before: before,
        edges_after: after,
    };
    Ok((
        GrayImage::from_raw(w, h, keep).expect("one byte per pixel"),
        stats,
        oriented,
    ))
}

/// Largest horizontal distance, px, between the two edges of a painted line at `v` rows below
/// the horizon: 1.5 × its width ([`LINE_WIDTH_PER_V`] is the half-width) plus 3 px.
fn pair_reach(v: f32) -> usize {
    (3.0 * LINE_WIDTH_PER_V * v.max(0.0) + 3.0).round() as usize
}

/// Row-wise white top-hat (Serra 1982): each pixel minus the grey-scale opening (erosion,
/// then dilation) of its row with a flat window of half-width [`pair_reach`] at that row,
/// wider than a painted line there (module docs, item 2).
fn row_tophat(src: &[u8], w: usize, h: usize, horizon_y: f32) -> Vec<u8> {
    let mut out = vec![0u8; w * h];
    let mut ero = vec![0u8; w];
    for y in 0..h {
        let v = (y as f32 + 0.5 - horizon_y).max(0.0);
        let r = pair_reach(v);
        let row = &src[y * w..(y + 1) * w];
        let window = |x: usize| x.saturating_sub(r)..=(x + r).min(w - 1);
        for (x, e) in ero.iter_mut().enumerate() {
            *e = *row[window(x)].iter().min().expect("non-empty");
        }
        for (x, (o, &p)) in out[y * w..(y + 1) * w].iter_mut().zip(row).enumerate() {
            *o = p - *ero[window(x)].iter().max().expect("non-empty");
        }
    }
    out
}

/// 3×3 binomial blur (1 2 1)² / 16, borders replicated.
fn binomial3(src: &[u8], w: usize, h: usize) -> Vec<u8> {
    let at = |x: isize, y: isize| -> u32 {
        let xc = x.clamp(0, w as isize - 1) as usize;
        let yc = y.clamp(0, h as isize - 1) as usize;
        src[yc * w + xc] as u32
    };
    let mut out = vec![0u8; w * h];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let s = at(x - 1, y - 1)
                + 2 * at(x, y - 1)
                + at(x + 1, y - 1)
                + 2 * at(x - 1, y)
                + 4 * at(x, y)
                + 2 * at(x + 1, y)
                + at(x - 1, y + 1)
                + 2 * at(x, y + 1)
                + at(x + 1, y + 1);
            out[y as usize * w + x as usize] = ((s + 8) / 16) as u8;
        }
    }
    out
}

/// Clears the 8-connected components of non-zero pixels with fewer than `min` pixels.
fn drop_small_components(img: &mut [u8], w: usize, h: usize, min: usize) {
    let mut seen = vec![false; w * h];
    let mut stack = Vec::new();
    let mut comp = Vec::new();
    for start in 0..w * h {
        if img[start] == 0 || seen[start] {
            continue;
        }
        comp.clear();
        stack.push(start);
        seen[start] = true;
        while let Some(i) = stack.pop() {
            comp.push(i);
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                        continue;
                    }
                    let j = ny as usize * w + nx as usize;
                    if img[j] != 0 && !seen[j] {
                        seen[j] = true;
                        stack.push(j);
                    }
                }
            }
        }
        if comp.len() < min {
            for &i in &comp {
                img[i] = 0;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mode_parses() {
        assert_eq!(
            "adaptive".parse::<DetectionMode>().unwrap(),
            DetectionMode::Adaptive
        );
        assert_eq!(
            "fixed".parse::<DetectionMode>().unwrap(),
            DetectionMode::Fixed
        );
        assert!("smart".parse::<DetectionMode>().is_err());
        assert_eq!(DetectionMode::default(), DetectionMode::Fixed);
    }

    #[test]
    fn uniform_and_saturated_frames_have_no_edges() {
        for v in [0u8, 128, 255] {
            let luma = vec![v; 200 * 66];
            let roi = Mask::filled(200, 66, true);
            let (e, s, _) = adaptive_edges(&luma, None, 200, 66, &roi, -1.65).unwrap();
            assert_eq!(e.as_raw().iter().filter(|&&p| p != 0).count(), 0);
            assert_eq!(s.edges_after, 0);
        }
        let roi = Mask::filled(2, 2, true);
        assert!(adaptive_edges(&[0; 4], None, 2, 2, &roi, 0.0).is_err());
    }

    #[test]
    fn small_components_are_dropped() {
        let mut img = vec![0u8; 10 * 10];
        img[0] = 255;
        for y in 2..9 {
            img[y * 10 + 5] = 255;
        }
        drop_small_components(&mut img, 10, 10, 5);
        assert_eq!(img[0], 0);
        assert_eq!(img[50 + 5], 255);
    }
}
