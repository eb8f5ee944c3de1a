//! One movie frame's inputs ([`MovieFrame`]), their checks, and the size of the image drawn
//! from them ([`movie_size`]).

use crate::error::{ReportError, Result};

use super::{MAX_SCALE, MAX_SIDE, PANEL_H};

/// One frame of a movie: what [`compose`](super::compose()) draws.
#[derive(Clone, Copy, Debug)]
pub struct MovieFrame<'a> {
    /// The camera frame the model saw (e.g. the 200 × 66 prepared frame), `width × height × 3`
    /// bytes, row-major interleaved **RGB** (convert a planar YUV frame first).
    pub rgb: &'a [u8],
    /// Frame width in pixels.
    pub width: u32,
    /// Frame height in pixels.
    pub height: u32,
    /// Saliency map, `width × height` values, row-major, ≥ 0 in any unit; overlaid as a heat
    /// map. `None`: no overlay.
    pub saliency: Option<&'a [f32]>,
    /// The value drawn at full colour (e.g. a movie-wide 99th percentile, so the overlay does
    /// not flicker); `None`: this frame's maximum. 0 draws no overlay.
    pub saliency_max: Option<f32>,
    /// The model's steering-wheel angle, degrees, positive = left (ISO 8855).
    pub predicted_deg: f64,
    /// The recorded (or reference-driver) angle, degrees; `None`: not known.
    pub truth_deg: Option<f64>,
    /// What [`MovieFrame::truth_deg`] is: `"true"` or `"reference"`.
    pub truth_label: &'a str,
    /// Closed-loop drives: the car's offset from the lane centre, metres, positive = left.
    pub lateral_offset_m: Option<f64>,
    /// Closed-loop drives: the interventions so far.
    pub interventions: Option<u32>,
    /// Closed-loop drives: an intervention happens at this frame (a red border and banner).
    pub intervention_now: bool,
    /// The caption, e.g. `"pilotnet · finetuned-flipped · seed 1"`.
    pub caption: &'a str,
    /// Time of the frame, seconds.
    pub time_s: f64,
}

impl<'a> MovieFrame<'a> {
    /// A frame of `rgb` (`width × height` RGB pixels) with nothing else: no overlay, a
    /// predicted angle of 0, no true angle (labelled `"true"`), no closed-loop fields, no
    /// caption, time 0. Set the other fields with struct update syntax.
    pub fn new(rgb: &'a [u8], width: u32, height: u32) -> Self {
        Self {
            rgb,
            width,
            height,
            saliency: None,
            saliency_max: None,
            predicted_deg: 0.0,
            truth_deg: None,
            truth_label: "true",
            lateral_offset_m: None,
            interventions: None,
            intervention_now: false,
            caption: "",
            time_s: 0.0,
        }
    }
}

/// Size in pixels of the image [`compose`](super::compose()) returns for `width × height`
/// frames at `scale`: the upscaled frame (one column wider when its width is odd) above the
/// panel, both sides even (H.264 in yuv420p needs even sizes).
pub fn movie_size(width: u32, height: u32, scale: u32) -> (u32, u32) {
    let (cam_w, cam_h) = (width.saturating_mul(scale), height.saturating_mul(scale));
    let out_w = cam_w.saturating_add(cam_w % 2);
    let mut panel_h = ((PANEL_H * f64::from(out_w) / 800.0).round() as u32).max(48);
    if (cam_h.saturating_add(panel_h)) % 2 == 1 {
        panel_h += 1;
    }
    (out_w, cam_h.saturating_add(panel_h))
}

/// A [`ReportError::Frame`] of `arg`.
pub(super) fn frame_err(arg: &str, reason: impl Into<String>) -> ReportError {
    ReportError::Frame {
        arg: arg.into(),
        reason: reason.into(),
    }
}

/// Checks `frame` and `scale` for [`compose`](super::compose()): the scale and the sizes
/// first, then the pixel and saliency buffers.
pub(super) fn check(frame: &MovieFrame<'_>, scale: u32) -> Result<()> {
    if !(1..=MAX_SCALE).contains(&scale) {
        return Err(frame_err(
            "scale",
            format!("{scale} is outside 1..={MAX_SCALE}"),
        ));
    }
    let (w, h) = (frame.width, frame.height);
    if w == 0 || h == 0 {
        return Err(frame_err(
            "width/height",
            format!("the frame is {w} × {h}; both must be at least 1"),
        ));
    }
    let (mw, mh) = movie_size(w, h, scale);
    if mw > MAX_SIDE || mh > MAX_SIDE {
        return Err(frame_err(
            "width/height",
            format!("{w} × {h} at scale {scale} gives a {mw} × {mh} movie, over {MAX_SIDE} pixels"),
        ));
    }
    check_buffers(frame)
}

/// The lengths of `rgb` and `saliency`, the saliency values and `saliency_max`.
fn check_buffers(frame: &MovieFrame<'_>) -> Result<()> {
    let (w, h) = (frame.width, frame.height);
    let n = w as usize * h as usize;
    if frame.rgb.len() != n * 3 {
        return Err(frame_err(
            "rgb",
            format!(
                "has {} bytes, expected width × height × 3 = {w} × {h} × 3 = {}",
                frame.rgb.len(),
                n * 3
            ),
        ));
    }
    if let Some(map) = frame.saliency {
        if map.len() != n {
            return Err(frame_err(
                "saliency",
                format!(
                    "has {} values, expected width × height = {w} × {h} = {n}",
                    map.len()
                ),
            ));
        }
        if let Some((i, v)) = map
            .iter()
            .enumerate()
            .find(|(_, v)| !v.is_finite() || **v < 0.0)
        {
            return Err(frame_err(
                "saliency",
                format!("value {v} at index {i} is negative or not finite"),
            ));
        }
    }
    if let Some(m) = frame.saliency_max {
        if !m.is_finite() || m < 0.0 {
            return Err(frame_err(
                "saliency_max",
                format!("{m} is negative or not finite"),
            ));
        }
    }
    Ok(())
}
