//! `--crop-top auto`: the crop chosen from a recording's own frames, and how it was chosen.
//!
//! This crate only samples the frames and records the choice; the choosing itself (the
//! horizon from the vanishing point of the road's lines) is `steerlab_lanes::horizon`, which
//! implements [`CropChooser`] and is passed to
//! [`prepare_auto_crop`](crate::prepare::prepare_auto_crop).
//!
//! The chosen crop is written into the `.steer` header as the preprocessing's
//! `crop_top_px` with `reference_height_px` = the frame height (so the crop is exact for that
//! height, and scales like any crop for another), and the [`AutoCrop`] record as the header's
//! `crop_auto`.

use image::RgbImage;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::preprocess::PreprocessConfig;

/// Frames [`prepare_auto_crop`](crate::prepare::prepare_auto_crop) samples for the estimate,
/// evenly over the frames kept.
pub const AUTO_CROP_FRAMES: usize = 48;

/// How `--crop-top auto` chose the crop: the `.steer` header's `crop_auto`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AutoCrop {
    /// Native frame size (width, height) the estimate was made on, pixels.
    pub frame_size: [u32; 2],
    /// Rows cropped from the top of a frame of that height.
    pub crop_top_px: u32,
    /// The estimated horizon row (native pixels from the top): the median over the frames of
    /// each frame's vanishing point of the road's lines.
    pub horizon_row: f64,
    /// Median absolute deviation of the frames' vanishing-point rows, native pixels.
    pub horizon_mad_px: f64,
    /// Frames examined.
    pub frames: usize,
    /// Frames in which a vanishing point of lines from both sides of the road was found.
    pub frames_with_vanishing_point: usize,
    /// Where the crop puts the horizon: rows of the prepared frame (the paper's camera:
    /// −1.65, just above the top row).
    pub prepared_horizon_y: f64,
}

impl AutoCrop {
    /// `base` with this crop: `crop_top_px` rows of a `frame_size[1]`-row frame.
    pub fn preprocess(&self, base: &PreprocessConfig) -> PreprocessConfig {
        PreprocessConfig {
            crop_top_px: self.crop_top_px,
            reference_height_px: self.frame_size[1],
            ..base.clone()
        }
    }
}

impl std::fmt::Display for AutoCrop {
    /// What was chosen and why, one line.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [w, h] = self.frame_size;
        write!(
            f,
            "--crop-top auto: cropping {} of {h} rows ({w}×{h} frames): the road's lines meet \
             at row {:.1} (median of {} of {} frames with a vanishing point, MAD {:.1} px), \
             and the crop puts that horizon at row {:.2} of the prepared frame, where the \
             paper's camera has it",
            self.crop_top_px,
            self.horizon_row,
            self.frames_with_vanishing_point,
            self.frames,
            self.horizon_mad_px,
            self.prepared_horizon_y
        )
    }
}

/// Chooses the crop from a recording's frames (`--crop-top auto`).
pub trait CropChooser: Sync {
    /// The crop for `frames` (native frames of one size, at least one), or an error saying
    /// why none can be chosen (no road visible, the frames disagree).
    fn choose(&self, frames: &[RgbImage], preprocess: &PreprocessConfig) -> Result<AutoCrop>;
}

/// `--crop-top`: rows cropped from the top of a 1200-row frame, or `auto` (the crop chosen
/// from the frames' horizon by a [`CropChooser`], `steerlab_lanes::horizon`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CropTop {
    /// Rows of a 1200-row frame (scaled for other heights).
    Rows(u32),
    /// Chosen from the frames.
    Auto,
}

impl std::str::FromStr for CropTop {
    type Err = String;

    /// `auto` or a whole number of rows.
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        if s == "auto" {
            return Ok(CropTop::Auto);
        }
        s.parse().map(CropTop::Rows).map_err(|_| {
            format!("{s:?}: expected a number of rows (of a 1200-row frame) or `auto`")
        })
    }
}

impl CropTop {
    /// The rows given, or the paper's 400 for `auto` (replaced by the chosen crop).
    pub fn rows_or_default(self) -> u32 {
        match self {
            CropTop::Rows(r) => r,
            CropTop::Auto => 400,
        }
    }
}
