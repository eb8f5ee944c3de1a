//! Pictures: the edge map as PNG, an annotated overlay per frame, and the paper's Fig. 3
//! (regions without ROI) and Fig. 4 (ROI, ROI edges, ROI-cut regions) for a sample frame.
//!
//! Colours: Left region blue, Center green, Right orange (translucent), ROI outline red, edges
//! white (yellow inside the ROI), the left line cyan and the right line magenta, drawn solid
//! when detected and dotted when a fallback.

use std::path::Path;

use image::{GrayImage, Rgb, RgbImage};

use crate::detect::{EgoLanes, SideLine};
use crate::error::{LanesError, Result};
use crate::regions::{Region, RegionMasks};
use crate::roi::{Mask, Roi};

/// Region colours, RGB.
pub const LEFT_COLOR: [u8; 3] = [40, 110, 255];
/// Center region colour.
pub const CENTER_COLOR: [u8; 3] = [40, 200, 70];
/// Right region colour.
pub const RIGHT_COLOR: [u8; 3] = [255, 150, 0];
/// ROI outline colour.
pub const ROI_COLOR: [u8; 3] = [255, 0, 0];
/// Left line colour.
pub const LEFT_LINE_COLOR: [u8; 3] = [0, 255, 255];
/// Right line colour.
pub const RIGHT_LINE_COLOR: [u8; 3] = [255, 0, 255];

/// Saves an edge map as an 8-bit grey PNG, 0 and 255 only (any non-zero input becomes 255),
/// through a temporary file renamed into place.
pub fn save_edges_png(edges: &GrayImage, path: &Path) -> Result<()> {
    let bin = GrayImage::from_fn(edges.width(), edges.height(), |x, y| {
        image::Luma([if edges.get_pixel(x, y)[0] != 0 {
            255
        } else {
            0
        }])
    });
    write_png_atomic(
        path,
        bin.as_raw(),
        bin.width(),
        bin.height(),
        image::ExtendedColorType::L8,
    )
}

/// Saves an RGB image as PNG (atomically, as [`save_edges_png`]).
pub fn save_png(img: &RgbImage, path: &Path) -> Result<()> {
    write_png_atomic(
        path,
        img.as_raw(),
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgb8,
    )
}

/// Encodes a PNG in memory and writes it with [`steerlab_data::atomic::write_atomic`] (a
/// temporary file beside `path`, synced, renamed over it): a reader never sees a partial PNG.
fn write_png_atomic(
    path: &Path,
    buf: &[u8],
    width: u32,
    height: u32,
    color: image::ExtendedColorType,
) -> Result<()> {
    use image::ImageEncoder as _;
    let img_err = |source| LanesError::Image {
        path: path.to_path_buf(),
        source,
    };
    let mut png = Vec::new();
    image::codecs::png::PngEncoder::new(&mut png)
        .write_image(buf, width, height, color)
        .map_err(img_err)?;
    steerlab_data::atomic::write_atomic(path, &png)
        .map_err(|e| img_err(image::ImageError::IoError(e.source)))
}

fn upscale(rgb: &RgbImage, scale: u32) -> RgbImage {
    let s = scale.max(1);
    image::imageops::resize(
        rgb,
        rgb.width() * s,
        rgb.height() * s,
        image::imageops::FilterType::Nearest,
    )
}

fn blend(p: &mut Rgb<u8>, c: [u8; 3], alpha: f32) {
    for (v, &ck) in p.0.iter_mut().zip(&c) {
        *v = (*v as f32 * (1.0 - alpha) + ck as f32 * alpha).round() as u8;
    }
}

/// Tints each source pixel of `big` (scaled `s`×) by its region; pixels outside all three
/// (outside the ROI for cut masks) are darkened when `dim_outside`.
fn tint_regions(big: &mut RgbImage, regions: &RegionMasks, s: u32, dim_outside: bool) {
    for y in 0..big.height() {
        for x in 0..big.width() {
            let p = big.get_pixel_mut(x, y);
            match regions.region_at(x / s, y / s) {
                Some(Region::Left) => blend(p, LEFT_COLOR, 0.45),
                Some(Region::Center) => blend(p, CENTER_COLOR, 0.45),
                Some(Region::Right) => blend(p, RIGHT_COLOR, 0.45),
                None if dim_outside => blend(p, [0, 0, 0], 0.6),
                None => {}
            }
        }
    }
}

/// Draws `side`'s line on `big` (scaled `s`×), 3 px thick, dotted for a fallback.
fn draw_side(big: &mut RgbImage, side: &SideLine, color: [u8; 3], s: u32) {
    let Some(line) = side.line else { return };
    let (w, h) = (big.width() as i64, big.height() as i64);
    for yy in 0..h {
        if !side.is_detected() && (yy / 6) % 2 == 1 {
            continue;
        }
        let y = (yy as f32 + 0.5) / s as f32;
        let x = line.x_at(y) * s as f32;
        // Connect to the next row so flat lines stay continuous.
        let x2 = line.x_at(y + 1.0 / s as f32) * s as f32;
        let (a, b) = (x.min(x2).floor() as i64 - 1, x.max(x2).ceil() as i64 + 1);
        for xx in a.max(0)..=b.min(w - 1) {
            big.put_pixel(xx as u32, yy as u32, Rgb(color));
        }
    }
}

/// Draws the closed polygon `poly` (pixels of the unscaled grid), 2 px thick.
fn draw_polygon(big: &mut RgbImage, poly: &[[f32; 2]], color: [u8; 3], s: u32) {
    let n = poly.len();
    let (w, h) = (big.width() as f32, big.height() as f32);
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        // Keep the outline inside the picture (vertices on the border would fall off).
        let cl = |p: [f32; 2]| {
            (
                (p[0] * s as f32).clamp(1.0, w - 2.0),
                (p[1] * s as f32).clamp(1.0, h - 2.0),
            )
        };
        let (p, q) = (cl(a), cl(b));
        for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)] {
            imageproc::drawing::draw_line_segment_mut(
                big,
                (p.0 + dx, p.1 + dy),
                (q.0 + dx, q.1 + dy),
                Rgb(color),
            );
        }
    }
}

/// Paints edge pixels (scaled `s`×): white, or yellow inside `roi` when given.
fn paint_edges(big: &mut RgbImage, edges: &GrayImage, roi: Option<&Mask>, s: u32) {
    for y in 0..big.height() {
        for x in 0..big.width() {
            let (sx, sy) = (x / s, y / s);
            if sx < edges.width() && sy < edges.height() && edges.get_pixel(sx, sy)[0] != 0 {
                let c = if roi.is_some_and(|m| m.get(sx, sy)) {
                    [255, 230, 0]
                } else {
                    [255, 255, 255]
                };
                big.put_pixel(x, y, Rgb(c));
            }
        }
    }
}

/// The annotated overlay of one frame, `scale`× larger (nearest neighbour): regions tinted
/// (when both lines exist), edges, ROI outline and both lines.
pub fn render_overlay(
    rgb: &RgbImage,
    edges: &GrayImage,
    lanes: &EgoLanes,
    roi: &Roi,
    scale: u32,
) -> RgbImage {
    let s = scale.max(1);
    let (w, h) = rgb.dimensions();
    let mut big = upscale(rgb, s);
    let roi_mask = roi.mask(w, h);
    if let Ok(reg) = RegionMasks::from_lanes(w, h, lanes) {
        tint_regions(&mut big, &reg, s, false);
    }
    paint_edges(&mut big, edges, Some(&roi_mask), s);
    draw_polygon(&mut big, &roi.pixels(w, h), ROI_COLOR, s);
    draw_side(&mut big, &lanes.left, LEFT_LINE_COLOR, s);
    draw_side(&mut big, &lanes.right, RIGHT_LINE_COLOR, s);
    big
}

/// [`render_overlay`] with each line's confidence: a bar along the top border per side (left
/// half for the left line, right half for the right line) whose length is the score (0–1) and
/// whose colour says the frame's status under `policy`: green = trusted, orange = both lines
/// detected but not confident enough, red = a fallback or missing line; a white tick marks
/// the policy's threshold.
pub fn render_overlay_confidence(
    rgb: &RgbImage,
    edges: &GrayImage,
    lanes: &EgoLanes,
    conf: &crate::confidence::FrameConfidence,
    roi: &Roi,
    policy: &crate::confidence::TrustPolicy,
    scale: u32,
) -> RgbImage {
    let mut big = render_overlay(rgb, edges, lanes, roi, scale);
    let colour = if policy.is_trusted(lanes, conf) {
        [40, 200, 60]
    } else if lanes.both_detected() {
        [255, 150, 0]
    } else {
        [230, 30, 30]
    };
    let (bw, bh) = (big.width(), (2 * scale.max(1)).min(big.height()));
    let half = bw / 2;
    for (k, c) in [conf.left, conf.right].into_iter().enumerate() {
        let x0 = k as u32 * half;
        let score = c.map_or(0.0, |c| c.score.clamp(0.0, 1.0));
        let len = (score * (half.saturating_sub(2)) as f32) as u32;
        for y in 0..bh {
            for x in x0..x0 + half.saturating_sub(2) {
                let col = if x - x0 < len { colour } else { [30, 30, 30] };
                big.put_pixel(x, y, Rgb(col));
            }
            let tick = x0
                + (policy.min_confidence.clamp(0.0, 1.0) * (half.saturating_sub(2)) as f32) as u32;
            if tick < bw {
                big.put_pixel(tick, y, Rgb([255, 255, 255]));
            }
        }
    }
    big
}

/// Stacks panels vertically with a 4-px dark gap.
fn stack(panels: &[RgbImage]) -> RgbImage {
    tile(panels, 1)
}

/// Tiles panels row by row, `cols` to a row (at least 1), with a 4-px dark gap; each cell is
/// as large as the largest panel, panels are placed at its top left.
pub fn tile(panels: &[RgbImage], cols: usize) -> RgbImage {
    let gap = 4;
    let cols = cols.max(1).min(panels.len().max(1));
    let rows = panels.len().div_ceil(cols);
    let cw = panels.iter().map(|p| p.width()).max().unwrap_or(0);
    let ch = panels.iter().map(|p| p.height()).max().unwrap_or(0);
    let span = |n: usize, cell: u32| n as u32 * cell + gap * n.saturating_sub(1) as u32;
    let mut out = RgbImage::from_pixel(span(cols, cw), span(rows, ch), Rgb([20, 20, 20]));
    for (k, p) in panels.iter().enumerate() {
        let (x, y) = (
            (k % cols) as u32 * (cw + gap),
            (k / cols) as u32 * (ch + gap),
        );
        image::imageops::replace(&mut out, p, x as i64, y as i64);
    }
    out
}

/// Fig. 3: the frame with its detected lines (top) and the Left / Center / Right region
/// masks without ROI (bottom), `scale`× larger. Errors when a line is missing.
pub fn render_fig3(rgb: &RgbImage, lanes: &EgoLanes, scale: u32) -> Result<RgbImage> {
    let s = scale.max(1);
    let (w, h) = rgb.dimensions();
    let reg = RegionMasks::from_lanes(w, h, lanes)?;
    let mut top = upscale(rgb, s);
    draw_side(&mut top, &lanes.left, LEFT_LINE_COLOR, s);
    draw_side(&mut top, &lanes.right, RIGHT_LINE_COLOR, s);
    let mut bottom = upscale(rgb, s);
    tint_regions(&mut bottom, &reg, s, false);
    draw_side(&mut bottom, &lanes.left, LEFT_LINE_COLOR, s);
    draw_side(&mut bottom, &lanes.right, RIGHT_LINE_COLOR, s);
    Ok(stack(&[top, bottom]))
}

/// Fig. 4: the frame with the ROI outlined in red (top), the Canny edges inside the ROI
/// (middle) and the ROI-cut Left / Center / Right regions, outside darkened (bottom),
/// `scale`× larger. Errors when a line is missing.
pub fn render_fig4(
    rgb: &RgbImage,
    edges: &GrayImage,
    lanes: &EgoLanes,
    roi: &Roi,
    scale: u32,
) -> Result<RgbImage> {
    let s = scale.max(1);
    let (w, h) = rgb.dimensions();
    let roi_mask = roi.mask(w, h);
    let reg = RegionMasks::from_lanes(w, h, lanes)?.with_roi(&roi_mask);
    let poly = roi.pixels(w, h);
    let mut top = upscale(rgb, s);
    draw_polygon(&mut top, &poly, ROI_COLOR, s);
    let roi_edges = GrayImage::from_fn(w, h, |x, y| {
        image::Luma([if edges.get_pixel(x, y)[0] != 0 && roi_mask.get(x, y) {
            255
        } else {
            0
        }])
    });
    let mut mid = upscale(&image::DynamicImage::ImageLuma8(roi_edges).to_rgb8(), s);
    draw_polygon(&mut mid, &poly, ROI_COLOR, s);
    let mut bottom = upscale(rgb, s);
    tint_regions(&mut bottom, &reg, s, true);
    draw_polygon(&mut bottom, &poly, ROI_COLOR, s);
    draw_side(&mut bottom, &lanes.left, LEFT_LINE_COLOR, s);
    draw_side(&mut bottom, &lanes.right, RIGHT_LINE_COLOR, s);
    Ok(stack(&[top, mid, bottom]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tile_places_panels_row_by_row_with_gaps() {
        let panel = |v: u8, w: u32, h: u32| RgbImage::from_pixel(w, h, Rgb([v, v, v]));
        let panels = [
            panel(100, 10, 5),
            panel(150, 10, 5),
            panel(200, 8, 5),
            panel(250, 10, 3),
            panel(50, 10, 5),
        ];
        let t = tile(&panels, 2);
        // 2 columns of 10 px, 3 rows of 5 px, 4-px gaps.
        assert_eq!(t.dimensions(), (24, 23));
        assert_eq!(t.get_pixel(0, 0)[0], 100);
        assert_eq!(t.get_pixel(14, 0)[0], 150);
        assert_eq!(t.get_pixel(0, 9)[0], 200);
        assert_eq!(
            t.get_pixel(9, 9)[0],
            20,
            "a narrower panel leaves its cell's rest dark"
        );
        assert_eq!(t.get_pixel(14, 11)[0], 250);
        assert_eq!(t.get_pixel(14, 13)[0], 20, "a shorter panel too");
        assert_eq!(t.get_pixel(0, 18)[0], 50);
        assert_eq!(t.get_pixel(14, 18)[0], 20, "the last row's empty cell");
        assert_eq!(t.get_pixel(11, 2)[0], 20, "the gap between columns");
        // One column is the vertical stack of Figs. 3 and 4; more columns than panels shrink.
        assert_eq!(tile(&panels[..2], 1).dimensions(), (10, 14));
        assert_eq!(tile(&panels[..2], 8).dimensions(), (24, 5));
        assert_eq!(tile(&[], 3).dimensions(), (0, 0));
    }
}
