//! The paper's preprocessing: crop the sky, resize to 200×66, convert to YUV.
//!
//! Each step is a parameter with the paper's value as default: the top 400 px of a
//! 1920×1200 frame are removed, the rest is resized to 200×66 with an area-averaging (box)
//! filter, and converted to full-range BT.601 YUV ([`crate::color`]), stored as `u8`, planar
//! `[3][66][200]` (the model-input layout). Conversion to float and the PilotNet scaling
//! (x / 127.5 − 1) happen at batch time, in the neural crate.
//!
//! A frame that is not 1200 px high has its crop scaled by height: `crop = round(crop_top_px ·
//! H / reference_height_px)`, so a 960×600 frame loses its top 200 px and the prepared image
//! shows the same part of the scene.

use fast_image_resize as fr;
use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::error::{DataError, Result};

/// Resize filter of [`PreprocessConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum ResizeFilter {
    /// Area averaging (box filter scaled to the reduction; like OpenCV's `INTER_AREA`).
    #[default]
    Area,
    /// Bilinear (triangle filter scaled to the reduction).
    Bilinear,
    /// Lanczos3.
    Lanczos3,
}

impl ResizeFilter {
    fn algorithm(self) -> fr::ResizeAlg {
        match self {
            ResizeFilter::Area => fr::ResizeAlg::Convolution(fr::FilterType::Box),
            ResizeFilter::Bilinear => fr::ResizeAlg::Convolution(fr::FilterType::Bilinear),
            ResizeFilter::Lanczos3 => fr::ResizeAlg::Convolution(fr::FilterType::Lanczos3),
        }
    }
}

/// Preprocessing parameters; the defaults are the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PreprocessConfig {
    /// Rows removed from the top of a frame of `reference_height_px` rows (paper: 400).
    pub crop_top_px: u32,
    /// Frame height the crop refers to (paper: 1200); other heights scale the crop.
    pub reference_height_px: u32,
    /// Output width in pixels (paper: 200).
    pub width: u32,
    /// Output height in pixels (paper: 66).
    pub height: u32,
    /// Resize filter.
    pub filter: ResizeFilter,
}

impl Default for PreprocessConfig {
    fn default() -> Self {
        Self {
            crop_top_px: 400,
            reference_height_px: 1200,
            width: 200,
            height: 66,
            filter: ResizeFilter::Area,
        }
    }
}

impl PreprocessConfig {
    /// Rows cropped from the top of a frame `frame_height` rows high.
    ///
    /// ```
    /// let cfg = steerlab_data::PreprocessConfig::default();
    /// assert_eq!(cfg.crop_for_height(1200), 400); // the paper's crop
    /// assert_eq!(cfg.crop_for_height(600), 200); // scaled by height
    /// ```
    pub fn crop_for_height(&self, frame_height: u32) -> u32 {
        let c = (self.crop_top_px as f64 * frame_height as f64 / self.reference_height_px as f64)
            .round() as u32;
        c.min(frame_height.saturating_sub(1))
    }

    /// Bytes of one prepared frame (`3 · height · width`).
    pub fn frame_bytes(&self) -> usize {
        3 * self.width as usize * self.height as usize
    }

    /// Checks the parameters.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 {
            return Err(DataError::Invalid(format!(
                "output size {}×{} must be positive",
                self.width, self.height
            )));
        }
        if self.reference_height_px == 0 || self.crop_top_px >= self.reference_height_px {
            return Err(DataError::option(
                "preprocess.crop_top_px",
                self.crop_top_px,
                format!(
                    "must be below the reference height {}",
                    self.reference_height_px
                ),
            ));
        }
        Ok(())
    }

    /// Maps a point of the native frame (`frame_w`×`frame_h`, pixels) to the prepared grid.
    pub fn map_point(&self, frame_w: u32, frame_h: u32, x: f32, y: f32) -> (f32, f32) {
        let crop = self.crop_for_height(frame_h) as f32;
        let sx = self.width as f32 / frame_w as f32;
        let sy = self.height as f32 / (frame_h as f32 - crop);
        (x * sx, (y - crop) * sy)
    }
}

/// Reusable preprocessing state (resizer buffers); one per thread.
#[derive(Default)]
pub struct Preprocessor {
    resizer: fr::Resizer,
}

impl Preprocessor {
    /// A new preprocessor.
    pub fn new() -> Self {
        Self::default()
    }

    /// Crops, resizes and converts `frame` (interleaved RGB) to planar YUV `[3][h][w]`.
    ///
    /// `out` must hold [`PreprocessConfig::frame_bytes`] bytes.
    pub fn prepare_into(&mut self, frame: &RgbImage, cfg: &PreprocessConfig, out: &mut [u8]) {
        let rgb = self.crop_resize(frame, cfg);
        crate::color::rgb_interleaved_to_yuv_planar(rgb.as_raw(), out);
    }

    /// Crops and resizes `frame` to the prepared size, still RGB (for previews and figures).
    pub fn crop_resize(&mut self, frame: &RgbImage, cfg: &PreprocessConfig) -> RgbImage {
        let crop = cfg.crop_for_height(frame.height());
        let mut dst = RgbImage::new(cfg.width, cfg.height);
        let opts = fr::ResizeOptions::new()
            .resize_alg(cfg.filter.algorithm())
            .crop(
                0.0,
                crop as f64,
                frame.width() as f64,
                (frame.height() - crop) as f64,
            );
        self.resizer
            .resize(frame, &mut dst, &opts)
            .expect("RGB8 to RGB8 resize cannot fail");
        dst
    }

    /// Like [`Preprocessor::prepare_into`], returning a new buffer.
    pub fn prepare(&mut self, frame: &RgbImage, cfg: &PreprocessConfig) -> Vec<u8> {
        let mut out = vec![0; cfg.frame_bytes()];
        self.prepare_into(frame, cfg, &mut out);
        out
    }
}

/// An image file that [`load_frames`] cannot turn into a model input frame.
#[derive(Debug, thiserror::Error)]
pub enum LoadFrameError {
    /// The image could not be read or decoded.
    #[error("reading image {}", path.display())]
    Read {
        /// The image.
        path: std::path::PathBuf,
        /// The cause.
        #[source]
        source: image::ImageError,
    },
    /// An image given as prepared is not of the prepared size.
    #[error(
        "{}: a prepared frame must be {}×{}, this one is {}×{}",
        path.display(),
        expected.0,
        expected.1,
        found.0,
        found.1
    )]
    PreparedSize {
        /// The image.
        path: std::path::PathBuf,
        /// The prepared width and height.
        expected: (u32, u32),
        /// The image's width and height.
        found: (u32, u32),
    },
}

/// Camera images as prepared planar YUV frames (`pre.frame_bytes()` each): raw frames go
/// through [`Preprocessor::prepare`]; with `prepared`, each image must already be
/// `pre.width × pre.height` RGB and is only converted to YUV.
pub fn load_frames(
    paths: &[std::path::PathBuf],
    prepared: bool,
    pre: &PreprocessConfig,
) -> std::result::Result<Vec<Vec<u8>>, LoadFrameError> {
    let mut p = Preprocessor::new();
    paths
        .iter()
        .map(|path| {
            let img = image::open(path)
                .map_err(|source| LoadFrameError::Read {
                    path: path.clone(),
                    source,
                })?
                .to_rgb8();
            if !prepared {
                return Ok(p.prepare(&img, pre));
            }
            if img.dimensions() != (pre.width, pre.height) {
                return Err(LoadFrameError::PreparedSize {
                    path: path.clone(),
                    expected: (pre.width, pre.height),
                    found: img.dimensions(),
                });
            }
            let mut buf = vec![0u8; pre.frame_bytes()];
            crate::color::rgb_interleaved_to_yuv_planar(img.as_raw(), &mut buf);
            Ok(buf)
        })
        .collect()
}

/// Converts a prepared planar YUV frame back to an RGB image (for previews).
pub fn yuv_planar_to_image(yuv: &[u8], width: u32, height: u32) -> RgbImage {
    let rgb = crate::color::yuv_planar_to_rgb_interleaved(yuv);
    RgbImage::from_raw(width, height, rgb).expect("buffer size matches")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crop_scales_with_height() {
        let c = PreprocessConfig::default();
        assert_eq!(c.crop_for_height(1200), 400);
        assert_eq!(c.crop_for_height(600), 200);
        assert_eq!(c.crop_for_height(480), 160);
    }

    #[test]
    fn sky_is_removed_and_size_is_200x66() {
        // Top third red ("sky"), bottom two thirds grey ("road").
        let img = RgbImage::from_fn(1920, 1200, |_, y| {
            if y < 400 {
                image::Rgb([255, 0, 0])
            } else {
                image::Rgb([100, 100, 100])
            }
        });
        let cfg = PreprocessConfig::default();
        let out = Preprocessor::new().prepare(&img, &cfg);
        assert_eq!(out.len(), 3 * 200 * 66);
        // No red left: every U and V value is neutral grey.
        assert!(
            out[200 * 66..].iter().all(|&v| v == 128),
            "sky leaked into the crop"
        );
        assert!(out[..200 * 66].iter().all(|&y| y == 100));
    }

    #[test]
    fn map_point_maps_corners() {
        let c = PreprocessConfig::default();
        assert_eq!(c.map_point(1920, 1200, 0.0, 400.0), (0.0, 0.0));
        assert_eq!(c.map_point(1920, 1200, 1920.0, 1200.0), (200.0, 66.0));
    }
}
