//! Fig. 2: the preprocessing steps of one frame — the raw camera frame with the sky crop
//! marked, the cropped frame, the frame resized to the network input, and its Y, U and V
//! planes.
//!
//! ## Reference
//!
//! Paper Fig. 2 ("Preprocessing steps"): the top 400 px of each 1920 × 1200 frame are cut off,
//! the rest is resized to 200 × 66 and converted to YUV (M. Bojarski et al., "End to End
//! Learning for Self-Driving Cars", arXiv:1604.07316).

use std::path::{Path, PathBuf};

use image::RgbImage;
use image::imageops::{self, FilterType};

use crate::canvas::{self, Canvas, DrawContext};
use crate::error::Result;
use crate::validate::{invalid, same_len};

/// Width in pixels of each panel of [`preprocessing_steps`].
const PANEL_W: u32 = 600;
const MARGIN: u32 = 24;
const TITLE_H: u32 = 40;
const GAP: u32 = 24;

/// A native camera frame: interleaved RGB bytes, row-major.
#[derive(Clone, Copy, Debug)]
pub struct RawFrame<'a> {
    /// `width × height × 3` bytes, interleaved **RGB**.
    pub rgb: &'a [u8],
    /// Width in pixels (1920 for the paper's camera).
    pub width: usize,
    /// Height in pixels (1200 for the paper's camera).
    pub height: usize,
    /// Rows cut off at the top (the sky; 400 for the paper's camera).
    pub crop_top_px: usize,
}

/// The inputs of [`preprocessing_steps`]: one frame before and after preprocessing.
#[derive(Clone, Copy, Debug)]
pub struct PreprocessSteps<'a> {
    /// The native frame, when it is still available (a prepared `.steer` file keeps only the
    /// prepared frames; the figure then shows the prepared steps alone).
    pub raw: Option<RawFrame<'a>>,
    /// The prepared frame converted back to RGB, `width × height × 3` bytes.
    pub prepared_rgb: &'a [u8],
    /// The prepared frame as planar YUV `[3][height][width]` bytes.
    pub yuv: &'a [u8],
    /// Prepared width in pixels (200).
    pub width: usize,
    /// Prepared height in pixels (66).
    pub height: usize,
}

/// A panel: title and image, placed at a pixel origin.
struct Panel {
    title: String,
    img: RgbImage,
    x: u32,
    y: u32,
}

/// Draws Fig. 2 into a PNG at `out` and returns its path: two columns of panels, each
/// 600 pixels wide — (a) the raw frame with the cropped sky shaded and the crop line
/// in red, (b) the cropped frame, (c) the prepared frame (RGB), (d–f) its Y, U and V planes as
/// grey levels (0 black, 255 white). Without a raw frame, (a) and (b) are left out. Prepared
/// images are enlarged with nearest-neighbour sampling, so each input pixel stays visible.
///
/// # Errors
///
/// [`ReportError`](crate::ReportError) naming `out` and the argument when a buffer length does
/// not match its stated size, a size is zero, or the crop leaves no rows; or when drawing or
/// writing fails.
pub fn preprocessing_steps(steps: &PreprocessSteps<'_>, out: &Path) -> Result<PathBuf> {
    check(steps, out)?;
    let mut imgs: Vec<(String, RgbImage)> = Vec::new();
    if let Some(raw) = &steps.raw {
        imgs.extend(raw_panels(raw));
    }
    imgs.extend(prepared_panels(steps));
    if steps.raw.is_none() {
        // Relabel (c)–(f) as (a)–(d).
        for (k, (t, _)) in imgs.iter_mut().enumerate() {
            let letter = (b'a' + k as u8) as char;
            *t = format!("({letter}){}", &t[3..]);
        }
    }
    let (panels, size) = layout(&imgs);
    let mut canvas = Canvas::new(out, size)?;
    let stride = size.0 as usize * 3;
    for p in &panels {
        for (px, py, v) in p.img.enumerate_pixels() {
            let o = (p.y + py) as usize * stride + (p.x + px) as usize * 3;
            canvas.buf[o..o + 3].copy_from_slice(&v.0);
        }
    }
    let path = canvas.path.clone();
    {
        let area = canvas.area();
        for p in &panels {
            let size = (p.img.width(), p.img.height());
            canvas::panel_frame(&area, &p.title, (p.x, p.y), size, TITLE_H, &path)?;
        }
        area.present().ctx(&path)?;
    }
    canvas.save()
}

/// Checks the buffer lengths against the sizes, and that the crop leaves rows.
fn check(steps: &PreprocessSteps<'_>, out: &Path) -> Result<()> {
    let (w, h) = (steps.width, steps.height);
    if w == 0 || h == 0 {
        return Err(invalid(
            out,
            "width/height",
            format!("the prepared size is {w} × {h}; both must be at least 1"),
        ));
    }
    same_len(
        out,
        "prepared_rgb",
        "width × height × 3",
        w * h * 3,
        steps.prepared_rgb.len(),
    )?;
    same_len(out, "yuv", "3 × width × height", 3 * w * h, steps.yuv.len())?;
    let Some(raw) = &steps.raw else {
        return Ok(());
    };
    same_len(
        out,
        "raw.rgb",
        "raw.width × raw.height × 3",
        raw.width * raw.height * 3,
        raw.rgb.len(),
    )?;
    if raw.width == 0 || raw.crop_top_px >= raw.height {
        return Err(invalid(
            out,
            "raw.crop_top_px",
            format!(
                "cropping {} rows of a {} × {} frame leaves nothing",
                raw.crop_top_px, raw.width, raw.height
            ),
        ));
    }
    Ok(())
}

/// Panels (a) and (b): the raw frame with the cut sky dimmed and the crop line in red, and the
/// cropped frame, both [`PANEL_W`] wide.
fn raw_panels(raw: &RawFrame<'_>) -> [(String, RgbImage); 2] {
    let full = RgbImage::from_raw(raw.width as u32, raw.height as u32, raw.rgb.to_vec())
        .expect("length checked");
    let scale = PANEL_W as f64 / raw.width as f64;
    let sh = ((raw.height as f64 * scale).round() as u32).max(1);
    let mut shown = imageops::resize(&full, PANEL_W, sh, FilterType::Triangle);
    let crop_y = ((raw.crop_top_px as f64 * scale).round() as u32).min(sh - 1);
    // The sky that is cut off, dimmed, and the crop line in red.
    for y in 0..crop_y {
        for x in 0..PANEL_W {
            let p = shown.get_pixel_mut(x, y);
            for c in p.0.iter_mut() {
                *c = (f32::from(*c) * 0.45 + 255.0 * 0.15) as u8;
            }
        }
    }
    for y in crop_y.saturating_sub(1)..(crop_y + 2).min(sh) {
        for x in 0..PANEL_W {
            shown.put_pixel(x, y, image::Rgb([220, 30, 30]));
        }
    }
    let cropped = imageops::crop_imm(
        &full,
        0,
        raw.crop_top_px as u32,
        raw.width as u32,
        (raw.height - raw.crop_top_px) as u32,
    )
    .to_image();
    let ch = ((cropped.height() as f64 * scale).round() as u32).max(1);
    let cropped = imageops::resize(&cropped, PANEL_W, ch, FilterType::Triangle);
    [
        (
            format!(
                "(a) raw {} × {}, top {} px cut",
                raw.width, raw.height, raw.crop_top_px
            ),
            shown,
        ),
        (
            format!(
                "(b) cropped {} × {}",
                raw.width,
                raw.height - raw.crop_top_px
            ),
            cropped,
        ),
    ]
}

/// Panels (c)–(f): the prepared frame and its Y, U, V planes, enlarged (nearest neighbour).
fn prepared_panels(steps: &PreprocessSteps<'_>) -> Vec<(String, RgbImage)> {
    let (w, h) = (steps.width, steps.height);
    let up = |img: RgbImage| {
        let s = (PANEL_W / img.width()).max(1);
        imageops::resize(&img, img.width() * s, img.height() * s, FilterType::Nearest)
    };
    let prepared = RgbImage::from_raw(w as u32, h as u32, steps.prepared_rgb.to_vec())
        .expect("length checked");
    let plane = |k: usize| {
        let p = &steps.yuv[k * w * h..(k + 1) * w * h];
        RgbImage::from_fn(w as u32, h as u32, |x, y| {
            let v = p[y as usize * w + x as usize];
            image::Rgb([v, v, v])
        })
    };
    let mut imgs = vec![(format!("(c) resized {w} × {h} (RGB view)"), up(prepared))];
    for (k, name) in ["Y (luma)", "U (B − Y)", "V (R − Y)"].iter().enumerate() {
        let letter = (b'd' + k as u8) as char;
        imgs.push((format!("({letter}) {name} plane"), up(plane(k))));
    }
    imgs
}

/// Places the panels in two columns, each row as tall as its tallest panel; returns them and
/// the figure size.
fn layout(imgs: &[(String, RgbImage)]) -> (Vec<Panel>, (u32, u32)) {
    let mut panels = Vec::new();
    let mut y = MARGIN;
    for row in imgs.chunks(2) {
        let row_h = row.iter().map(|(_, i)| i.height()).max().unwrap_or(0);
        for (c, (title, img)) in row.iter().enumerate() {
            panels.push(Panel {
                title: title.clone(),
                img: img.clone(),
                x: MARGIN + c as u32 * (PANEL_W + GAP),
                y: y + TITLE_H,
            });
        }
        y += TITLE_H + row_h + GAP;
    }
    (panels, (2 * MARGIN + 2 * PANEL_W + GAP, y - GAP + MARGIN))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn prepared() -> (Vec<u8>, Vec<u8>) {
        let (w, h) = (200, 66);
        let rgb: Vec<u8> = (0..w * h * 3).map(|i| (i % 251) as u8).collect();
        let yuv: Vec<u8> = (0..w * h * 3).map(|i| (i / (w * h) * 80) as u8).collect();
        (rgb, yuv)
    }

    #[test]
    fn draws_all_six_panels_with_a_raw_frame() {
        let dir = tempfile::tempdir().unwrap();
        let (rgb, yuv) = prepared();
        let raw: Vec<u8> = (0..192 * 120 * 3).map(|i| (i % 7 * 30) as u8).collect();
        let steps = PreprocessSteps {
            raw: Some(RawFrame {
                rgb: &raw,
                width: 192,
                height: 120,
                crop_top_px: 40,
            }),
            prepared_rgb: &rgb,
            yuv: &yuv,
            width: 200,
            height: 66,
        };
        let out = preprocessing_steps(&steps, &dir.path().join("fig2.png")).unwrap();
        let img = image::open(&out).unwrap().to_rgb8();
        // Rows: raw (375) + cropped (250), resized + Y, U + V (198 each at 3×).
        assert_eq!(img.width(), 2 * MARGIN + 2 * PANEL_W + GAP);
        assert_eq!(
            img.height(),
            MARGIN + 3 * TITLE_H + 375 + 2 * 198 + 2 * GAP + MARGIN
        );
        // The V plane (value 160) fills the bottom-right panel.
        let p = img.get_pixel(MARGIN + PANEL_W + GAP + 300, img.height() - MARGIN - 99);
        assert_eq!(p.0, [160, 160, 160]);
    }

    #[test]
    fn without_a_raw_frame_draws_the_prepared_steps_only() {
        let dir = tempfile::tempdir().unwrap();
        let (rgb, yuv) = prepared();
        let steps = PreprocessSteps {
            raw: None,
            prepared_rgb: &rgb,
            yuv: &yuv,
            width: 200,
            height: 66,
        };
        let out = preprocessing_steps(&steps, &dir.path().join("fig2.png")).unwrap();
        let img = image::open(&out).unwrap();
        assert_eq!(img.height(), MARGIN + 2 * TITLE_H + 2 * 198 + GAP + MARGIN);
    }

    #[test]
    fn a_short_buffer_or_a_crop_past_the_frame_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("fig2.png");
        let (rgb, yuv) = prepared();
        let e = preprocessing_steps(
            &PreprocessSteps {
                raw: None,
                prepared_rgb: &rgb[1..],
                yuv: &yuv,
                width: 200,
                height: 66,
            },
            &out,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("prepared_rgb") && e.contains("fig2.png"), "{e}");
        let raw = vec![0u8; 10 * 10 * 3];
        let e = preprocessing_steps(
            &PreprocessSteps {
                raw: Some(RawFrame {
                    rgb: &raw,
                    width: 10,
                    height: 10,
                    crop_top_px: 10,
                }),
                prepared_rgb: &rgb,
                yuv: &yuv,
                width: 200,
                height: 66,
            },
            &out,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("crop_top_px"), "{e}");
        assert!(!out.exists());
    }
}
