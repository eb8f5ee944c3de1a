//! Canny edges of a luma plane, computed as OpenCV does.
//!
//! The steps are those of `cv2.Canny(cv2.GaussianBlur(luma, (7, 7), 1.4,
//! borderType=cv2.BORDER_REPLICATE), low, high, apertureSize=3, L2gradient=True)`, so OpenCV
//! thresholds carry over and `bench/compare` checks the edge maps against OpenCV (F1 of edge
//! pixels within 1 px ≥ 0.95):
//!
//! 1. Gaussian blur σ = 1.4, a separable 7-tap kernel (radius 3) in OpenCV's 8-bit fixed point,
//!    borders replicated, rounded back to `u8` (bit-exact with OpenCV's);
//! 2. 3×3 Sobel gradients `gx`, `gy` (borders replicated) and the squared L2 magnitude
//!    `gx² + gy²`, compared with `low²` and `high²` (largest magnitude ≈ 1140);
//! 3. non-maximum suppression along the gradient direction quantised to 0/45/90/135° with
//!    OpenCV's tie rule (strictly greater than the neighbour before, ≥ the one after, on the
//!    horizontal and vertical directions; strictly greater than both on the diagonals) and
//!    `tan 22.5°` in 15-bit fixed point; pixels outside the image have magnitude 0;
//! 4. hysteresis: pixels with magnitude > `high` start edges, which grow through the 8
//!    neighbours with magnitude > `low` that survived step 3. Border pixels can be edges.
//!
//! Earlier versions called `imageproc::edges::canny`, which truncates the blur, follows
//! 6 of the 8 neighbours in hysteresis and never marks the border: on the 200×66 frames its
//! edges agreed with OpenCV's at F1 0.86–0.92 (measured by `bench/compare`), now ≥ 0.95. The
//! code below is also faster (integer Sobel and NMS on padded rows; see `bench/compare`).
//!
//! ## Reference
//! J. Canny, "A computational approach to edge detection", IEEE TPAMI 8(6), 1986;
//! OpenCV `modules/imgproc/src/canny.cpp`.

use image::GrayImage;
use serde::{Deserialize, Serialize};

use crate::error::{LanesError, Result};

/// Hysteresis thresholds of the Canny detector, on the L2 Sobel magnitude scale (0 to ≈ 1140).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CannyOptions {
    /// Weak-edge threshold (default 15).
    pub low: f32,
    /// Strong-edge threshold (default 40).
    pub high: f32,
}

impl Default for CannyOptions {
    /// `low = 15`, `high = 40`: chosen on the prepared 200×66 grid, where the downscale (9.6× in
    /// x) already smooths noise and distant dashes are faint after the σ = 1.4 blur (measured on
    /// simulator data: 30 / 70 lost a third of the dashed lines, 10 / 25 added texture edges that
    /// pulled fits). Raise both (e.g. OpenCV's usual 50 / 150) for noisy full-size frames.
    fn default() -> Self {
        Self {
            low: 15.0,
            high: 40.0,
        }
    }
}

impl CannyOptions {
    /// Thresholds `low`, `high`.
    pub fn new(low: f32, high: f32) -> Self {
        Self { low, high }
    }

    /// Checks `0 < low <= high`, both finite.
    pub fn validate(&self) -> Result<()> {
        if !(self.low.is_finite()
            && self.high.is_finite()
            && self.low > 0.0
            && self.low <= self.high)
        {
            return Err(LanesError::Thresholds {
                low: self.low,
                high: self.high,
            });
        }
        Ok(())
    }
}

/// Canny edges of `image`: a binary image of the same size, 255 on edges, 0 elsewhere.
///
/// Errors when the thresholds are invalid or the image is smaller than 3×3.
pub fn canny(image: &GrayImage, opts: &CannyOptions) -> Result<GrayImage> {
    opts.validate()?;
    let (width, height) = image.dimensions();
    if width < 3 || height < 3 {
        return Err(LanesError::ImageTooSmall { width, height });
    }
    let edges = canny_raw(image.as_raw(), width as usize, height as usize, opts);
    Ok(GrayImage::from_raw(width, height, edges).expect("one byte per pixel"))
}

/// σ of the Gaussian blur before the gradients (px).
pub const BLUR_SIGMA_PX: f64 = 1.4;
/// Radius of the blur kernel (7 taps).
const BLUR_RADIUS: usize = 3;

/// The 7-tap Gaussian kernel of σ = [`BLUR_SIGMA_PX`] in 8-bit fixed point (taps sum to 256):
/// `round(256 · k)` of the normalised kernel, any rounding excess taken from the centre tap.
/// For σ = 1.4 this is `[7, 27, 57, 74, 57, 27, 7]`, and with it the two passes below equal
/// `cv2.GaussianBlur(u8, (7, 7), 1.4, borderType=BORDER_REPLICATE)` bit for bit (OpenCV's
/// fixed-point path for `u8`; checked on random images), where a float blur rounded at the end
/// differs from it on 14 % of the pixels by one level.
fn blur_kernel() -> [u32; 2 * BLUR_RADIUS + 1] {
    let w: Vec<f64> = (0..=2 * BLUR_RADIUS)
        .map(|i| {
            let x = i as f64 - BLUR_RADIUS as f64;
            (-x * x / (2.0 * BLUR_SIGMA_PX * BLUR_SIGMA_PX)).exp()
        })
        .collect();
    let sum: f64 = w.iter().sum();
    let mut k = [0u32; 2 * BLUR_RADIUS + 1];
    for (o, v) in k.iter_mut().zip(&w) {
        *o = (256.0 * v / sum).round() as u32;
    }
    let total: u32 = k.iter().sum();
    k[BLUR_RADIUS] = (k[BLUR_RADIUS] + 256).saturating_sub(total);
    k
}

/// The blurred image with a one-pixel replicated border: `(w + 2) × (h + 2)` bytes.
fn blur_padded(src: &[u8], w: usize, h: usize) -> Vec<u8> {
    let k = blur_kernel();
    let r = BLUR_RADIUS;
    // Horizontal pass (8 fractional bits; ≤ 255 · 256 fits u16), borders replicated through a
    // padded row.
    let mut tmp = vec![0u16; w * h];
    let mut row = vec![0u8; w + 2 * r];
    for y in 0..h {
        let s = &src[y * w..(y + 1) * w];
        row[r..r + w].copy_from_slice(s);
        for i in 0..r {
            row[i] = s[0];
            row[r + w + i] = s[w - 1];
        }
        let t = &mut tmp[y * w..(y + 1) * w];
        for (x, o) in t.iter_mut().enumerate() {
            let p = &row[x..x + 2 * r + 1];
            let mut acc = 0u32;
            for (kv, &pv) in k.iter().zip(p) {
                acc += kv * pv as u32;
            }
            *o = acc as u16;
        }
    }
    // Vertical pass (16 fractional bits), rounded, into the padded output.
    let pw = w + 2;
    let mut out = vec![0u8; pw * (h + 2)];
    let mut acc = vec![0u32; w];
    for y in 0..h {
        acc.iter_mut().for_each(|a| *a = 0);
        for (i, &kv) in k.iter().enumerate() {
            let sy = (y + i).saturating_sub(r).min(h - 1);
            let t = &tmp[sy * w..(sy + 1) * w];
            for (a, &tv) in acc.iter_mut().zip(t) {
                *a += kv * tv as u32;
            }
        }
        let o = &mut out[(y + 1) * pw..(y + 2) * pw];
        for (ov, &a) in o[1..=w].iter_mut().zip(&acc) {
            *ov = ((a + (1 << 15)) >> 16).min(255) as u8;
        }
        o[0] = o[1];
        o[w + 1] = o[w];
    }
    out.copy_within(pw..2 * pw, 0);
    out.copy_within(h * pw..(h + 1) * pw, (h + 1) * pw);
    out
}

/// `tan 22.5°` in 15-bit fixed point, as OpenCV.
const TG22: i64 = 13_573;
const CANNY_SHIFT: u32 = 15;

/// Canny edges (0 / 255) of a `w`×`h` luma plane; `w, h ≥ 1`.
fn canny_raw(src: &[u8], w: usize, h: usize, opts: &CannyOptions) -> Vec<u8> {
    let b = blur_padded(src, w, h);
    let pw = w + 2;
    // Squared magnitude and gradients on a grid padded by one pixel of zero magnitude.
    let mut mag = vec![0i32; pw * (h + 2)];
    let mut gx = vec![0i32; pw * (h + 2)];
    let mut gy = vec![0i32; pw * (h + 2)];
    for y in 1..=h {
        let (up, mid, dn) = (
            &b[(y - 1) * pw..y * pw],
            &b[y * pw..(y + 1) * pw],
            &b[(y + 1) * pw..(y + 2) * pw],
        );
        let base = y * pw;
        for x in 1..=w {
            let p = |r: &[u8], dx: usize| r[x + dx - 1] as i32;
            let dx = (p(up, 2) + 2 * p(mid, 2) + p(dn, 2)) - (p(up, 0) + 2 * p(mid, 0) + p(dn, 0));
            let dy = (p(dn, 0) + 2 * p(dn, 1) + p(dn, 2)) - (p(up, 0) + 2 * p(up, 1) + p(up, 2));
            gx[base + x] = dx;
            gy[base + x] = dy;
            mag[base + x] = dx * dx + dy * dy;
        }
    }
    // OpenCV: thresholds squared, then floored.
    let low = (opts.low as f64 * opts.low as f64).floor() as i32;
    let high = (opts.high as f64 * opts.high as f64).floor() as i32;
    // 0: candidate (weak), 1: not an edge, 2: edge.
    let mut map = vec![1u8; pw * (h + 2)];
    let mut stack = Vec::new();
    for y in 1..=h {
        for x in 1..=w {
            let j = y * pw + x;
            let m = mag[j];
            if m <= low {
                continue;
            }
            let (dx, dy) = (gx[j] as i64, gy[j] as i64);
            let xs = dx.abs();
            let ys = dy.abs() << CANNY_SHIFT;
            let tg22x = xs * TG22;
            let keep = if ys < tg22x {
                m > mag[j - 1] && m >= mag[j + 1]
            } else {
                let tg67x = tg22x + (xs << (CANNY_SHIFT + 1));
                if ys > tg67x {
                    m > mag[j - pw] && m >= mag[j + pw]
                } else if (dx ^ dy) < 0 {
                    m > mag[j - pw + 1] && m > mag[j + pw - 1]
                } else {
                    m > mag[j - pw - 1] && m > mag[j + pw + 1]
                }
            };
            if keep {
                if m > high {
                    map[j] = 2;
                    stack.push(j);
                } else {
                    map[j] = 0;
                }
            }
        }
    }
    // Hysteresis through the 8 neighbours (the padding is 1: never entered).
    let offsets = [
        -(pw as isize) - 1,
        -(pw as isize),
        -(pw as isize) + 1,
        -1,
        1,
        pw as isize - 1,
        pw as isize,
        pw as isize + 1,
    ];
    while let Some(j) = stack.pop() {
        for o in offsets {
            let n = (j as isize + o) as usize;
            if map[n] == 0 {
                map[n] = 2;
                stack.push(n);
            }
        }
    }
    let mut out = vec![0u8; w * h];
    for y in 0..h {
        let m = &map[(y + 1) * pw + 1..(y + 1) * pw + 1 + w];
        for (o, &v) in out[y * w..(y + 1) * w].iter_mut().zip(m) {
            *o = if v == 2 { 255 } else { 0 };
        }
    }
    out
}

/// Canny edges of a luma plane `luma` (row-major, `width`×`height` bytes; e.g. the Y plane of
/// a prepared planar YUV frame, its first `width * height` bytes).
pub fn canny_luma(luma: &[u8], width: u32, height: u32, opts: &CannyOptions) -> Result<GrayImage> {
    let expected = width as usize * height as usize;
    if luma.len() != expected {
        return Err(LanesError::BufferSize {
            what: "luma plane",
            width,
            height,
            expected,
            got: luma.len(),
        });
    }
    let img = GrayImage::from_raw(width, height, luma.to_vec()).ok_or(LanesError::BufferSize {
        what: "luma plane",
        width,
        height,
        expected,
        got: luma.len(),
    })?;
    canny(&img, opts)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn test_canny_finds_a_step_and_nothing_on_flat() {
        let mut img = GrayImage::from_pixel(40, 20, image::Luma([50]));
        for y in 0..20 {
            for x in 20..40 {
                img.put_pixel(x, y, image::Luma([200]));
            }
        }
        let e = canny(&img, &CannyOptions::default()).unwrap();
        let cols: Vec<u32> = (0..40).filter(|&x| e.get_pixel(x, 10)[0] == 255).collect();
        assert!(
            !cols.is_empty() && cols.iter().all(|&x| (19..=20).contains(&x)),
            "{cols:?}"
        );
        let flat = GrayImage::from_pixel(40, 20, image::Luma([90]));
        assert!(
            canny(&flat, &CannyOptions::default())
                .unwrap()
                .iter()
                .all(|&p| p == 0)
        );
    }

    #[test]
    fn bad_thresholds_and_tiny_images_are_errors_not_panics() {
        let img = GrayImage::new(10, 10);
        let e = canny(&img, &CannyOptions::new(80.0, 20.0)).unwrap_err();
        assert!(e.to_string().contains("low 80"), "{e}");
        assert!(canny(&img, &CannyOptions::new(f32::NAN, 20.0)).is_err());
        assert!(canny(&GrayImage::new(2, 10), &CannyOptions::default()).is_err());
        assert!(canny(&GrayImage::new(0, 0), &CannyOptions::default()).is_err());
        let e = canny_luma(&[0; 10], 4, 4, &CannyOptions::default()).unwrap_err();
        assert!(e.to_string().contains("expected 16"), "{e}");
    }

    proptest! {
        #[test]
        fn canny_output_is_binary_and_same_size(w in 3u32..24, h in 3u32..24, seed in any::<u64>()) {
            let mut s = seed | 1;
            let data: Vec<u8> = (0..w * h).map(|_| { s ^= s << 13; s ^= s >> 7; s ^= s << 17; (s >> 56) as u8 }).collect();
            let e = canny_luma(&data, w, h, &CannyOptions::default()).unwrap();
            prop_assert_eq!(e.dimensions(), (w, h));
            prop_assert!(e.iter().all(|&p| p == 0 || p == 255));
        }
    }
}
