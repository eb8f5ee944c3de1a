//! Canny edges of a luma plane, via [`imageproc::edges::canny`].
//!
//! What imageproc 0.27 does (read from its source, `src/edges.rs`):
//!
//! 1. Gaussian blur with σ = 1.4 (`gaussian_blur_f32`: a separable 7-tap kernel, radius
//!    ⌈2σ⌉ = 3, normalised; borders replicate the edge pixel), truncated back to `u8`;
//! 2. 3×3 Sobel gradients `gx`, `gy` (borders clamped) and the L2 magnitude
//!    `sqrt(gx² + gy²)` (largest possible value ≈ 1140.39);
//! 3. non-maximum suppression along the gradient direction quantised to 0/45/90/135°
//!    (a pixel survives unless a neighbour across the edge is strictly stronger);
//! 4. hysteresis: pixels ≥ `high` start edges, which grow through neighbours ≥ `low`.
//!    The one-pixel image border is never an edge.
//!
//! As far as it is true this equals OpenCV's
//! `cv2.Canny(cv2.GaussianBlur(luma, (7, 7), 1.4, borderType=cv2.BORDER_REPLICATE), low, high,
//! apertureSize=3, L2gradient=True)`: the thresholds have the same scale (L2 magnitude of the
//! unnormalised 3×3 Sobel), so OpenCV thresholds carry over. Known differences: OpenCV picks a
//! 9-tap kernel for σ = 1.4 when the kernel size is left to it (`ksize=(0, 0)`), keeps ties in
//! non-maximum suppression on one side only, traces hysteresis through all 8 neighbours
//! (imageproc 0.27 follows 6 of them: it skips the upper and upper-right neighbour when
//! tracing), rounds the blur instead of truncating it, and may mark border pixels. On the 200×66 frames these move single edge pixels, not lines.
//!
//! ## Reference
//! J. Canny, "A computational approach to edge detection", IEEE TPAMI 8(6), 1986.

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

    /// Checks `0 < low <= high`, both finite (imageproc panics on `high < low`, and with
    /// `low = 0` its hysteresis walks off the image border).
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
/// Errors when the thresholds are invalid or the image is smaller than 3×3 (imageproc would
/// panic on both).
pub fn canny(image: &GrayImage, opts: &CannyOptions) -> Result<GrayImage> {
    opts.validate()?;
    let (width, height) = image.dimensions();
    if width < 3 || height < 3 {
        return Err(LanesError::ImageTooSmall { width, height });
    }
    Ok(imageproc::edges::canny(image, opts.low, opts.high))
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
