//! Saliency movies (`steerlab movie`, like Donkeycar's `makemovie --salient`): each camera
//! frame the model saw, upscaled, with its saliency map overlaid as a heat map, above a panel
//! with two steering wheels (the model's angle and the recorded or reference one), the lane
//! offset and interventions of a closed-loop drive, a caption and the time ([`compose`]); and
//! an H.264 writer that pipes the frames into `ffmpeg` ([`VideoWriter`]), with [`probe`] to
//! read a movie back with `ffprobe`.
//!
//! Angles are steering-wheel degrees, positive = turning left (ISO 8855): a wheel is drawn
//! turned by its angle, counter-clockwise on screen for a positive one, with a white mark at
//! its top and a fixed grey tick above it at the straight-ahead position. Lateral offsets are
//! metres from the lane centre, positive = left, drawn left of the bar's centre.
//!
//! The heat map uses the inferno colour map ([`crate::colormap`]) with an opacity that grows
//! with the value (`0.75 · √t` for `t` = value / scale), so the camera frame stays visible
//! where the model does not look. Give every frame of a movie one scale
//! ([`MovieFrame::saliency_max`], e.g. a movie-wide 99th percentile) so the overlay does
//! not flicker; larger values saturate.
//!
//! [`VideoWriter`] needs the `ffmpeg` program (with libx264) on `PATH` and [`probe`] needs
//! `ffprobe` (both in Debian's and Ubuntu's `ffmpeg` package). The movie is written to a
//! temporary name beside the target ([`steerlab_data::atomic::temp_path`]) and renamed when
//! ffmpeg has finished successfully, so a failed or interrupted run never leaves a half movie
//! under the final name.
//!
//! ## Parts
//!
//! - `frame`: the inputs of a frame ([`MovieFrame`]), their checks, [`movie_size`];
//! - `layout`: the positions of everything in a frame, computed once from its size;
//! - `compose`: [`compose`], the pixels then the panel, one function per part;
//! - `camera`: the upscaled camera frame and its heat map; `wheel`: the wheels and the
//!   intervention border; `text`: angles, times and a caption shortened to fit;
//! - `writer`: [`VideoWriter`] and its [`VideoOptions`]; `probe`: [`probe`];
//! - `tool`: ffmpeg's and ffprobe's errors as [`ReportError`](crate::ReportError)s. Finding
//!   the programs and probing a video live in [`steerlab_data::process`], shared with the
//!   video reader ([`find_program`], [`VideoInfo`] are its).
//!
//! ## Reference
//!
//! - Donkeycar, `donkey makemovie --salient` (saliency movies of a steering model).
//! - M. Bojarski et al., "VisualBackProp: efficient visualization of CNNs for autonomous
//!   driving", ICRA 2018, arXiv:1611.05418.
//! - FFmpeg documentation, <https://ffmpeg.org/ffmpeg.html> (rawvideo input, libx264).

mod camera;
mod compose;
#[cfg(test)]
mod fixtures;
mod frame;
mod layout;
mod probe;
mod text;
mod tool;
mod wheel;
mod writer;

use image::Rgb;
use plotters::style::RGBColor;

use crate::palette;

pub use compose::compose;
pub use frame::{MovieFrame, movie_size};
pub use probe::{probe, probe_with};
pub use steerlab_data::process::{VideoInfo, find_program};
pub use writer::{VideoOptions, VideoWriter};

/// The upscaling factor of `steerlab movie`: a 200 × 66 frame becomes 800 × 264 pixels.
pub const DEFAULT_SCALE: u32 = 4;

/// The largest upscaling factor [`compose`] accepts.
pub const MAX_SCALE: u32 = 16;

/// The largest movie side in pixels [`compose`] produces and [`VideoWriter`] accepts.
pub const MAX_SIDE: u32 = 8192;

/// Half the range of the lane-offset bar, metres: offsets beyond it sit at the bar's end.
pub const OFFSET_RANGE_M: f64 = 2.0;

/// Panel height in pixels for an 800-pixel-wide movie (scaled with the width).
const PANEL_H: f64 = 170.0;
/// Panel background and text colours.
const PANEL_BG: Rgb<u8> = Rgb([28, 28, 32]);
const TEXT: RGBColor = RGBColor(235, 235, 235);
const MUTED: RGBColor = RGBColor(170, 170, 178);
/// The intervention marking: border, banner and text.
const ALARM: RGBColor = RGBColor(225, 30, 30);
/// Colours of the predicted and the true / reference wheel (Okabe–Ito, readable on dark).
const PREDICTED: RGBColor = palette::SKY_BLUE;
const TRUTH: RGBColor = palette::ORANGE;
