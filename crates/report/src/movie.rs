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
//! ## Reference
//!
//! - Donkeycar, `donkey makemovie --salient` (saliency movies of a steering model).
//! - M. Bojarski et al., "VisualBackProp: efficient visualization of CNNs for autonomous
//!   driving", ICRA 2018, arXiv:1611.05418.
//! - FFmpeg documentation, <https://ffmpeg.org/ffmpeg.html> (rawvideo input, libx264).

use std::ffi::{OsStr, OsString};
use std::fs::{self, File};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::thread::JoinHandle;

use image::{Rgb, RgbImage};
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, VPos};

use crate::canvas;
use crate::colormap::inferno;
use crate::error::{ReportError, Result};
use crate::font;
use crate::palette;

/// The upscaling factor of `steerlab movie`: a 200 × 66 frame becomes 800 × 264 pixels.
pub const DEFAULT_SCALE: u32 = 4;

/// The largest upscaling factor [`compose`] accepts.
pub const MAX_SCALE: u32 = 16;

/// The largest movie side in pixels [`compose`] produces and [`VideoWriter`] accepts.
pub const MAX_SIDE: u32 = 8192;

/// Half the range of the lane-offset bar, metres: offsets beyond it sit at the bar's end.
pub const OFFSET_RANGE_M: f64 = 2.0;

/// Opacity of the heat map where the value reaches the scale.
const OVERLAY_ALPHA: f32 = 0.75;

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

/// One frame of a movie: what [`compose`] draws.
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

/// Size in pixels of the image [`compose`] returns for `width × height` frames at `scale`:
/// the upscaled frame (one column wider when its width is odd) above the panel, both sides
/// even (H.264 in yuv420p needs even sizes).
pub fn movie_size(width: u32, height: u32, scale: u32) -> (u32, u32) {
    let (cam_w, cam_h) = (width.saturating_mul(scale), height.saturating_mul(scale));
    let out_w = cam_w.saturating_add(cam_w % 2);
    let mut panel_h = ((PANEL_H * f64::from(out_w) / 800.0).round() as u32).max(48);
    if (cam_h.saturating_add(panel_h)) % 2 == 1 {
        panel_h += 1;
    }
    (out_w, cam_h.saturating_add(panel_h))
}

fn frame_err(arg: &str, reason: impl Into<String>) -> ReportError {
    ReportError::Frame {
        arg: arg.into(),
        reason: reason.into(),
    }
}

fn check(frame: &MovieFrame<'_>, scale: u32) -> Result<()> {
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

/// Draws one movie frame: the camera frame upscaled `scale`× (bilinear; [`DEFAULT_SCALE`]
/// turns 200 × 66 into 800 × 264) with the saliency heat map over it, and below it a panel
/// with the caption and the time, the predicted and the true (or reference) steering wheel
/// side by side, each turned by its angle and labelled with it in degrees (and the error of
/// the prediction), the lane-offset bar when [`MovieFrame::lateral_offset_m`] is set and the
/// intervention count when [`MovieFrame::interventions`] is. A frame with
/// [`MovieFrame::intervention_now`] gets a red border and an "INTERVENTION" banner over the
/// camera frame. The image is [`movie_size`] pixels, both sides even.
///
/// A non-finite angle or offset is shown as "—" (the wheel unturned and grey), not an error.
///
/// # Errors
///
/// [`ReportError::Frame`] naming the field when `scale` is outside 1..=[`MAX_SCALE`], the
/// frame is empty or the movie would exceed [`MAX_SIDE`], `rgb` or `saliency` has the wrong
/// length, a saliency value or `saliency_max` is negative or not finite.
pub fn compose(frame: &MovieFrame<'_>, scale: u32) -> Result<RgbImage> {
    check(frame, scale)?;
    font::register()
        .map_err(|f| frame_err("font", format!("the embedded font {f} could not be loaded")))?;
    let (w, h) = (frame.width, frame.height);
    let (cam_w, cam_h) = (w * scale, h * scale);
    let (out_w, out_h) = movie_size(w, h, scale);
    let mut img = RgbImage::from_pixel(out_w, out_h, PANEL_BG);

    let heat = frame.saliency.and_then(|map| {
        let vmax = frame
            .saliency_max
            .unwrap_or_else(|| map.iter().fold(0.0f32, |m, &v| m.max(v)));
        (vmax > 0.0).then_some((map, vmax))
    });
    draw_camera(&mut img, frame.rgb, heat, w, h, scale);

    let u = f64::from(out_w) / 800.0;
    let px = |v: f64| v * u;
    let panel_top = f64::from(cam_h);
    let header_h = px(32.0);
    let cy = panel_top + header_h + (f64::from(out_h) - panel_top - header_h) / 2.0;
    let r = px(50.0);
    let margin = px(14.0);
    let wheel_x = [margin + r + px(6.0), margin + r + px(6.0) + px(260.0)];
    let truth_finite = frame.truth_deg.filter(|t| t.is_finite());
    draw_wheel(
        &mut img,
        wheel_x[0],
        cy,
        r,
        finite(frame.predicted_deg),
        PREDICTED,
    );
    if frame.truth_deg.is_some() {
        draw_wheel(&mut img, wheel_x[1], cy, r, truth_finite, TRUTH);
    }
    if frame.intervention_now {
        let t = px(6.0).round().max(3.0) as u32;
        draw_border(&mut img, t, ALARM);
    }

    let (iw, ih) = img.dimensions();
    {
        let buf: &mut [u8] = &mut img;
        let area = BitMapBackend::with_buffer(buf, (iw, ih)).into_drawing_area();
        let at = |x: f64, y: f64| (x.round() as i32, y.round() as i32);
        let font_px = |v: f64| px(v).max(9.0);
        let left = |s: TextStyle<'static>| canvas::anchored(s, HPos::Left, VPos::Center);

        // Header: caption (shortened to fit) and time.
        let header_y = panel_top + header_h / 2.0 + px(2.0);
        let time = format!("t = {}", fmt_seconds(frame.time_s));
        let time_style =
            canvas::anchored(canvas::text(font_px(18.0)), HPos::Right, VPos::Center).color(&MUTED);
        let time_w = area
            .estimate_text_size(&time, &time_style)
            .map_or(0, |(w, _)| w);
        let cap_style = left(canvas::text(font_px(18.0))).color(&TEXT);
        let cap_room = (f64::from(out_w) - 2.0 * margin - f64::from(time_w) - px(24.0)).max(0.0);
        let caption = fit(&area, frame.caption, &cap_style, cap_room as u32);
        area.draw(&Text::new(caption, at(margin, header_y), cap_style))
            .map_err(draw_err)?;
        area.draw(&Text::new(
            time,
            at(f64::from(out_w) - margin, header_y),
            time_style,
        ))
        .map_err(draw_err)?;

        // Wheel labels: what, the angle, and (for the truth) the prediction's error.
        let label_style = left(canvas::text(font_px(17.0))).color(&MUTED);
        let value_style = |c: &'static RGBColor| left(canvas::bold(font_px(30.0))).color(c);
        let small_style = left(canvas::text(font_px(15.0))).color(&MUTED);
        let tx = |k: usize| wheel_x[k] + r + px(16.0);
        for (text, dy, style) in [
            ("predicted".to_string(), -px(30.0), label_style.clone()),
            (
                fmt_deg(frame.predicted_deg),
                px(2.0),
                value_style(&PREDICTED),
            ),
        ] {
            area.draw(&Text::new(text, at(tx(0), cy + dy), style))
                .map_err(draw_err)?;
        }
        let truth_label = if frame.truth_label.is_empty() {
            "true"
        } else {
            frame.truth_label
        };
        let (truth_text, error_text) = match frame.truth_deg {
            Some(t) => (
                fmt_deg(t),
                format!("error {}", fmt_deg(frame.predicted_deg - t)),
            ),
            None => ("—".to_string(), "not recorded".to_string()),
        };
        for (s, dy, style) in [
            (truth_label.to_string(), -px(30.0), label_style.clone()),
            (truth_text, px(2.0), value_style(&TRUTH)),
            (error_text, px(32.0), small_style.clone()),
        ] {
            area.draw(&Text::new(s, at(tx(1), cy + dy), style))
                .map_err(draw_err)?;
        }

        // Closed loop: the offset bar and the interventions.
        let bx0 = px(575.0);
        let bx1 = f64::from(out_w) - margin - px(6.0);
        if let Some(off) = frame.lateral_offset_m {
            let label = if off.is_finite() {
                let side = match off {
                    o if o >= 0.005 => " left",
                    o if o <= -0.005 => " right",
                    _ => "",
                };
                format!("lane offset {} m{side}", canvas::fmt_value(off.abs(), 2))
            } else {
                "lane offset —".into()
            };
            area.draw(&Text::new(
                label,
                at(bx0, cy - px(30.0)),
                label_style.clone(),
            ))
            .map_err(draw_err)?;
            let (y0, y1) = (cy - px(6.0), cy + px(6.0));
            area.draw(&Rectangle::new(
                [at(bx0, y0), at(bx1, y1)],
                RGBColor(70, 70, 78).filled(),
            ))
            .map_err(draw_err)?;
            // Positive = left: x decreases with the offset.
            let x_of = |m: f64| {
                let t = (m / OFFSET_RANGE_M).clamp(-1.0, 1.0);
                (bx0 + bx1) / 2.0 - t * (bx1 - bx0) / 2.0
            };
            for m in [-1.0, 0.0, 1.0] {
                let x = x_of(m);
                let (c, hh) = if m == 0.0 {
                    (TEXT, px(12.0))
                } else {
                    (MUTED, px(9.0))
                };
                area.draw(&Rectangle::new(
                    [at(x - px(1.0), cy - hh), at(x + px(1.0), cy + hh)],
                    c.filled(),
                ))
                .map_err(draw_err)?;
            }
            let tick_style = canvas::anchored(canvas::text(font_px(13.0)), HPos::Center, VPos::Top)
                .color(&MUTED);
            for (m, s) in [(1.0, "1 m L"), (0.0, "0"), (-1.0, "1 m R")] {
                area.draw(&Text::new(
                    s,
                    at(x_of(m), cy + px(14.0)),
                    tick_style.clone(),
                ))
                .map_err(draw_err)?;
            }
            if off.is_finite() {
                let c = match off.abs() {
                    a if a < 0.5 => palette::BLUISH_GREEN,
                    a if a < 1.0 => palette::ORANGE,
                    _ => ALARM,
                };
                let x = x_of(off);
                area.draw(&Polygon::new(
                    vec![
                        at(x, cy + px(2.0)),
                        at(x - px(9.0), cy - px(14.0)),
                        at(x + px(9.0), cy - px(14.0)),
                    ],
                    c.filled(),
                ))
                .map_err(draw_err)?;
            }
        }
        if let Some(n) = frame.interventions {
            let (s, style) = if frame.intervention_now {
                (
                    format!("intervention {n} now"),
                    left(canvas::bold(font_px(17.0))).color(&ALARM),
                )
            } else {
                (
                    format!("interventions {n}"),
                    left(canvas::text(font_px(17.0))).color(&TEXT),
                )
            };
            area.draw(&Text::new(s, at(bx0, cy + px(48.0)), style))
                .map_err(draw_err)?;
        }

        if frame.intervention_now {
            let banner = "INTERVENTION";
            let style = canvas::anchored(canvas::bold(font_px(30.0)), HPos::Center, VPos::Center)
                .color(&WHITE);
            let (tw, th) = area.estimate_text_size(banner, &style).unwrap_or((200, 30));
            let (cx, by) = (f64::from(cam_w) / 2.0, px(34.0));
            let (hw, hh) = (
                f64::from(tw) / 2.0 + px(14.0),
                f64::from(th) / 2.0 + px(7.0),
            );
            area.draw(&Rectangle::new(
                [at(cx - hw, by - hh), at(cx + hw, by + hh)],
                ALARM.mix(0.85).filled(),
            ))
            .map_err(draw_err)?;
            area.draw(&Text::new(banner, at(cx, by), style))
                .map_err(draw_err)?;
        }
        area.present().map_err(draw_err)?;
    }
    Ok(img)
}

fn draw_err<E: std::error::Error>(e: E) -> ReportError {
    frame_err("drawing", e.to_string())
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

/// An angle with its sign and one decimal, e.g. `+3.2°`, `−12.0°`; "—" when not finite.
fn fmt_deg(v: f64) -> String {
    if !v.is_finite() {
        return "—".into();
    }
    let r = (v * 10.0).round() / 10.0;
    if r == 0.0 {
        "0.0°".into()
    } else {
        format!("{r:+.1}°").replace('-', "−")
    }
}

/// Seconds with one decimal (`12.3 s`), or `m:ss.s` from a minute on.
fn fmt_seconds(t: f64) -> String {
    if !t.is_finite() {
        return "—".into();
    }
    if t.abs() < 60.0 {
        format!("{t:.1} s").replace('-', "−")
    } else {
        let sign = if t < 0.0 { "−" } else { "" };
        let a = t.abs();
        let m = (a / 60.0).floor();
        format!("{sign}{m}:{:04.1}", a - m * 60.0)
    }
}

/// `s`, shortened with "…" until it is at most `max_w` pixels wide in `style`.
fn fit(area: &canvas::Area<'_>, s: &str, style: &TextStyle<'_>, max_w: u32) -> String {
    let width = |t: &str| area.estimate_text_size(t, style).map_or(0, |(w, _)| w);
    if width(s) <= max_w {
        return s.to_string();
    }
    let mut chars: Vec<char> = s.chars().collect();
    while !chars.is_empty() {
        chars.pop();
        let t: String = chars.iter().collect::<String>().trim_end().to_string() + "…";
        if width(&t) <= max_w {
            return t;
        }
    }
    String::new()
}

/// Entries of the heat-map colour and opacity table of [`draw_camera`].
const HEAT_LUT: usize = 1024;

/// Source index pairs and weights of bilinear upscaling by `scale` (pixel centres aligned,
/// edges clamped): one `(i0, i1, weight of i1)` per output position.
fn bilinear_taps(n: u32, scale: u32) -> Vec<(usize, usize, f32)> {
    let last = (n - 1) as f32;
    (0..n * scale)
        .map(|o| {
            let s = ((o as f32 + 0.5) / scale as f32 - 0.5).clamp(0.0, last);
            let i0 = s.floor() as usize;
            (i0, (i0 + 1).min(n as usize - 1), s - i0 as f32)
        })
        .collect()
}

/// Draws the camera frame `rgb` (`w × h`) upscaled `scale`× (bilinear) into the top left of
/// `img`, with the heat map of `heat` = (map, value at full colour) blended over it: inferno
/// colour of `t` = value / scale, opacity [`OVERLAY_ALPHA`] · √t.
fn draw_camera(
    img: &mut RgbImage,
    rgb: &[u8],
    heat: Option<(&[f32], f32)>,
    w: u32,
    h: u32,
    scale: u32,
) {
    let (xs, ys) = (bilinear_taps(w, scale), bilinear_taps(h, scale));
    let lut: Vec<([f32; 3], f32)> = if heat.is_some() {
        (0..HEAT_LUT)
            .map(|k| {
                let t = k as f32 / (HEAT_LUT - 1) as f32;
                (inferno(t).map(f32::from), OVERLAY_ALPHA * t.sqrt())
            })
            .collect()
    } else {
        Vec::new()
    };
    let stride = img.width() as usize * 3;
    let src_stride = w as usize * 3;
    let wu = w as usize;
    let buf: &mut [u8] = img;
    for (py, &(y0, y1, fy)) in ys.iter().enumerate() {
        let (r0, r1) = (&rgb[y0 * src_stride..], &rgb[y1 * src_stride..]);
        let out = &mut buf[py * stride..py * stride + xs.len() * 3];
        for (o, &(x0, x1, fx)) in out.chunks_exact_mut(3).zip(&xs) {
            let mut px = [0f32; 3];
            for (c, v) in px.iter_mut().enumerate() {
                let top = f32::from(r0[x0 * 3 + c]) * (1.0 - fx) + f32::from(r0[x1 * 3 + c]) * fx;
                let bot = f32::from(r1[x0 * 3 + c]) * (1.0 - fx) + f32::from(r1[x1 * 3 + c]) * fx;
                *v = top * (1.0 - fy) + bot * fy;
            }
            if let Some((map, vmax)) = heat {
                let at = |x: usize, y: usize| map[y * wu + x];
                let v = (at(x0, y0) * (1.0 - fx) + at(x1, y0) * fx) * (1.0 - fy)
                    + (at(x0, y1) * (1.0 - fx) + at(x1, y1) * fx) * fy;
                let t = (v / vmax).clamp(0.0, 1.0);
                let (colour, alpha) = lut[(t * (HEAT_LUT - 1) as f32).round() as usize];
                for (v, c) in px.iter_mut().zip(colour) {
                    *v = (1.0 - alpha) * *v + alpha * c;
                }
            }
            for (o, v) in o.iter_mut().zip(px) {
                *o = v.round().clamp(0.0, 255.0) as u8;
            }
        }
    }
}

/// Distance from `p` to the segment `a`–`b`.
fn segment_distance(p: (f64, f64), a: (f64, f64), b: (f64, f64)) -> f64 {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 {
        (((p.0 - a.0) * dx + (p.1 - a.1) * dy) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let (qx, qy) = (a.0 + t * dx - p.0, a.1 + t * dy - p.1);
    (qx * qx + qy * qy).sqrt()
}

/// Blends `colour` into pixel `p` with coverage `cov` (0–1).
fn blend(p: &mut Rgb<u8>, colour: [u8; 3], cov: f64) {
    if cov <= 0.0 {
        return;
    }
    let cov = cov.min(1.0);
    for c in 0..3 {
        let v = (1.0 - cov) * f64::from(p[c]) + cov * f64::from(colour[c]);
        p[c] = v.round().clamp(0.0, 255.0) as u8;
    }
}

/// Draws a steering wheel of radius `r` centred at (`cx`, `cy`), anti-aliased: a rim, a hub
/// and three spokes (left, right, bottom) in `colour`, a white mark at the top of the rim,
/// all turned by `angle_deg` (positive = counter-clockwise on screen, i.e. turning left), and
/// a fixed grey tick above the wheel at the straight-ahead position. `None`: an unturned grey
/// wheel.
fn draw_wheel(
    img: &mut RgbImage,
    cx: f64,
    cy: f64,
    r: f64,
    angle_deg: Option<f64>,
    colour: RGBColor,
) {
    let (colour, a) = match angle_deg {
        Some(a) => ([colour.0, colour.1, colour.2], a.to_radians()),
        None => ([110, 110, 110], 0.0),
    };
    let (sin, cos) = a.sin_cos();
    let rim_hw = 0.09 * r;
    let rim_mid = r - rim_hw;
    let spoke_hw = 0.065 * r;
    let hub_r = 0.2 * r;
    let mark_hw = 0.075 * r;
    let (mark_a, mark_b) = ((0.0, -(rim_mid - 1.6 * rim_hw)), (0.0, -(r + 0.1 * rim_hw)));
    let tick = ((cx, cy - r - 0.28 * r), (cx, cy - r - 0.1 * r));
    let tick_hw = (0.03 * r).max(0.75);
    let (w, h) = img.dimensions();
    let reach = r * 1.35 + 2.0;
    let x0 = (cx - reach).floor().max(0.0) as u32;
    let x1 = ((cx + reach).ceil().max(0.0) as u32).min(w);
    let y0 = (cy - reach).floor().max(0.0) as u32;
    let y1 = ((cy + reach).ceil().max(0.0) as u32).min(h);
    for y in y0..y1 {
        for x in x0..x1 {
            let (px, py) = (f64::from(x) + 0.5 - cx, f64::from(y) + 0.5 - cy);
            // Into the wheel's own frame: undo the turn.
            let q = (px * cos - py * sin, px * sin + py * cos);
            let d = (q.0 * q.0 + q.1 * q.1).sqrt();
            let rim = (d - rim_mid).abs() - rim_hw;
            let hub = d - hub_r;
            let spokes = [(-rim_mid, 0.0), (rim_mid, 0.0), (0.0, rim_mid)]
                .iter()
                .map(|&end| segment_distance(q, (0.0, 0.0), end) - spoke_hw)
                .fold(f64::INFINITY, f64::min);
            let body = rim.min(hub).min(spokes);
            let mark = segment_distance(q, mark_a, mark_b) - mark_hw;
            let fixed = segment_distance((f64::from(x) + 0.5, f64::from(y) + 0.5), tick.0, tick.1)
                - tick_hw;
            let p = img.get_pixel_mut(x, y);
            blend(p, colour, 0.5 - body);
            blend(p, [255, 255, 255], 0.5 - mark);
            blend(p, [150, 150, 150], 0.5 - fixed);
        }
    }
}

/// Paints a border `t` pixels wide around `img`.
fn draw_border(img: &mut RgbImage, t: u32, c: RGBColor) {
    let (w, h) = img.dimensions();
    for y in 0..h {
        for x in 0..w {
            if x < t || y < t || x + t >= w || y + t >= h {
                img.put_pixel(x, y, Rgb([c.0, c.1, c.2]));
            }
        }
    }
}

/// How [`VideoWriter`] encodes, and where it and [`probe_with`] look for ffmpeg and ffprobe.
#[derive(Clone, Debug)]
pub struct VideoOptions {
    /// x264 constant rate factor, 0–51 (lower: better and larger). Default 23.
    pub crf: u8,
    /// x264 preset (`ultrafast` … `veryslow`). Default `veryfast`: for these frames (flat
    /// panel, smooth overlay) about 2.7× faster than `medium` for a file about 5 % larger.
    pub preset: String,
    /// Folders searched for the programs, in `PATH` syntax; `None` (the default): the `PATH`
    /// environment variable.
    pub search_path: Option<OsString>,
}

impl Default for VideoOptions {
    fn default() -> Self {
        Self {
            crf: 23,
            preset: "veryfast".into(),
            search_path: None,
        }
    }
}

/// x264's presets.
const PRESETS: [&str; 10] = [
    "ultrafast",
    "superfast",
    "veryfast",
    "faster",
    "fast",
    "medium",
    "slow",
    "slower",
    "veryslow",
    "placebo",
];

/// The executable `program` in the folders of `search_path` (`PATH` syntax; `None`: the
/// `PATH` environment variable), the first one found; `None` when there is none. Empty
/// entries (the current folder) are skipped.
pub fn find_program(program: &str, search_path: Option<&OsStr>) -> Option<PathBuf> {
    let env;
    let path = match search_path {
        Some(p) => p,
        None => {
            env = std::env::var_os("PATH")?;
            env.as_os_str()
        }
    };
    std::env::split_paths(path)
        .filter(|d| !d.as_os_str().is_empty())
        .map(|d| d.join(format!("{program}{}", std::env::consts::EXE_SUFFIX)))
        .find(|p| is_executable(p))
}

#[cfg(unix)]
fn is_executable(p: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    fs::metadata(p).is_ok_and(|m| m.is_file() && m.permissions().mode() & 0o111 != 0)
}

#[cfg(not(unix))]
fn is_executable(p: &Path) -> bool {
    p.is_file()
}

/// The ffmpeg muxer of a movie file name's extension.
fn muxer(path: &Path) -> Option<&'static str> {
    let ext = path.extension()?.to_str()?.to_ascii_lowercase();
    match ext.as_str() {
        "mp4" | "m4v" => Some("mp4"),
        "mov" => Some("mov"),
        "mkv" => Some("matroska"),
        _ => None,
    }
}

/// At most the last `max` bytes of `s` (at a line start when there is one), trimmed.
fn tail(s: &str, max: usize) -> String {
    let s = s.trim();
    if s.len() <= max {
        return s.to_string();
    }
    let mut start = s.len() - max;
    while !s.is_char_boundary(start) {
        start += 1;
    }
    let t = &s[start..];
    t.find('\n').map_or(t, |i| &t[i + 1..]).to_string()
}

/// An H.264 movie being written: frames are piped as raw RGB into
/// `ffmpeg -f rawvideo -pix_fmt rgb24 -s W×H -r FPS -i - -c:v libx264 -preset veryfast -crf 23
/// -pix_fmt yuv420p` (quiet, errors only), which writes a temporary file beside the target;
/// [`VideoWriter::finish`] waits for ffmpeg and renames it into place. Dropped without
/// `finish`, ffmpeg is stopped and the temporary file removed.
///
/// ```no_run
/// use steerlab_report::movie::{MovieFrame, VideoWriter, compose};
/// # fn main() -> steerlab_report::Result<()> {
/// let rgb = vec![90u8; 200 * 66 * 3];
/// let img = compose(&MovieFrame::new(&rgb, 200, 66), 4)?;
/// let mut movie = VideoWriter::create("movie.mp4".as_ref(), img.width(), img.height(), 10.0)?;
/// movie.push(&img)?;
/// assert_eq!(movie.finish()?, 1);
/// # Ok(()) }
/// ```
pub struct VideoWriter {
    path: PathBuf,
    tmp: PathBuf,
    width: u32,
    height: u32,
    frames: usize,
    child: Option<Child>,
    stdin: Option<ChildStdin>,
    stderr: Option<JoinHandle<String>>,
    done: bool,
}

impl std::fmt::Debug for VideoWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VideoWriter")
            .field("path", &self.path)
            .field("width", &self.width)
            .field("height", &self.height)
            .field("frames", &self.frames)
            .finish_non_exhaustive()
    }
}

impl VideoWriter {
    /// Starts writing the movie `path` (`.mp4`, `.m4v`, `.mov` or `.mkv`) of `width × height`
    /// frames at `fps` frames per second, with [`VideoOptions::default`]. Missing parent
    /// folders are created.
    ///
    /// # Errors
    ///
    /// [`ReportError`] naming `path`: [`ReportError::ToolMissing`] when `ffmpeg` is not on
    /// `PATH`; [`ReportError::Invalid`] for an odd or zero size (H.264 yuv420p needs even
    /// sides), a side over [`MAX_SIDE`], an `fps` that is not a positive finite number up to
    /// 1000, an unsupported extension; [`ReportError::Io`] when the folder cannot be created
    /// or written; [`ReportError::Tool`] when ffmpeg cannot be started.
    pub fn create(path: &Path, width: u32, height: u32, fps: f64) -> Result<Self> {
        Self::create_with(path, width, height, fps, &VideoOptions::default())
    }

    /// [`VideoWriter::create`] with `opts` (also invalid when `crf` is over 51 or `preset` is
    /// not one of x264's).
    pub fn create_with(
        path: &Path,
        width: u32,
        height: u32,
        fps: f64,
        opts: &VideoOptions,
    ) -> Result<Self> {
        let invalid = |arg: &str, reason: String| ReportError::Invalid {
            path: path.to_path_buf(),
            arg: arg.into(),
            reason,
        };
        if width == 0 || height == 0 || width % 2 == 1 || height % 2 == 1 {
            return Err(invalid(
                "width/height",
                format!("{width} × {height}: H.264 in yuv420p needs even, non-zero sides"),
            ));
        }
        if width > MAX_SIDE || height > MAX_SIDE {
            return Err(invalid(
                "width/height",
                format!("{width} × {height}: a side is over {MAX_SIDE} pixels"),
            ));
        }
        if !fps.is_finite() || fps <= 0.0 || fps > 1000.0 {
            return Err(invalid(
                "fps",
                format!("{fps}: the frame rate must be a number in (0, 1000]"),
            ));
        }
        let Some(format) = muxer(path) else {
            return Err(invalid(
                "path",
                "unsupported extension: name the movie .mp4, .m4v, .mov or .mkv".into(),
            ));
        };
        if opts.crf > 51 {
            return Err(invalid("crf", format!("{} is over 51", opts.crf)));
        }
        if !PRESETS.contains(&opts.preset.as_str()) {
            return Err(invalid(
                "preset",
                format!("{:?} is not one of {}", opts.preset, PRESETS.join(", ")),
            ));
        }
        let ffmpeg = find_program("ffmpeg", opts.search_path.as_deref()).ok_or_else(|| {
            ReportError::ToolMissing {
                path: path.to_path_buf(),
                tool: "ffmpeg",
                action: "write",
            }
        })?;
        let io = |action: &'static str| {
            move |source| ReportError::Io {
                path: path.to_path_buf(),
                action,
                source,
            }
        };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            fs::create_dir_all(dir)
                .map_err(|e| match dir.ancestors().find(|a| a.is_file()) {
                    // The OS says "File exists" or "Not a directory": name the culprit.
                    Some(f) => std::io::Error::new(
                        e.kind(),
                        format!("{} is a file, not a folder", f.display()),
                    ),
                    None => e,
                })
                .map_err(io("creating its folder"))?;
        }
        let tmp = steerlab_data::atomic::temp_path(path);
        // Created here, so an unwritable folder is our error, not a line of ffmpeg's.
        File::create(&tmp).map_err(io("creating the temporary file beside it"))?;
        let mut cmd = Command::new(&ffmpeg);
        cmd.args(["-hide_banner", "-loglevel", "error", "-nostats"])
            .args(["-f", "rawvideo", "-pix_fmt", "rgb24"])
            .arg("-s")
            .arg(format!("{width}x{height}"))
            .arg("-r")
            .arg(format!("{fps}"))
            .args(["-i", "-", "-an", "-c:v", "libx264", "-preset"])
            .arg(&opts.preset)
            .arg("-crf")
            .arg(opts.crf.to_string())
            .args(["-pix_fmt", "yuv420p"]);
        if format != "matroska" {
            cmd.args(["-movflags", "+faststart"]);
        }
        cmd.args(["-f", format, "-y"])
            .arg(&tmp)
            .stdin(Stdio::piped())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        let mut child = match cmd.spawn() {
            Ok(c) => c,
            Err(e) => {
                let _ = fs::remove_file(&tmp);
                return Err(ReportError::Tool {
                    path: path.to_path_buf(),
                    tool: "ffmpeg",
                    reason: format!("({}) could not be started: {e}", ffmpeg.display()),
                    stderr: String::new(),
                });
            }
        };
        let stdin = child.stdin.take();
        let stderr = child.stderr.take().map(|mut s| {
            std::thread::spawn(move || {
                let mut buf = Vec::new();
                let _ = s.read_to_end(&mut buf);
                tail(&String::from_utf8_lossy(&buf), 2000)
            })
        });
        Ok(Self {
            path: path.to_path_buf(),
            tmp,
            width,
            height,
            frames: 0,
            child: Some(child),
            stdin,
            stderr,
            done: false,
        })
    }

    /// The movie being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frames pushed so far.
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// Appends `frame`, which must be the movie's size.
    ///
    /// # Errors
    ///
    /// [`ReportError::Invalid`] for a frame of another size; [`ReportError::Tool`] naming the
    /// movie, with the end of ffmpeg's error output, when ffmpeg has died (the writer is then
    /// spent: later calls fail too, and nothing is left under the movie's name).
    pub fn push(&mut self, frame: &RgbImage) -> Result<()> {
        if frame.dimensions() != (self.width, self.height) {
            return Err(ReportError::Invalid {
                path: self.path.clone(),
                arg: "frame".into(),
                reason: format!(
                    "{} × {} differs from the movie's {} × {}",
                    frame.width(),
                    frame.height(),
                    self.width,
                    self.height
                ),
            });
        }
        let Some(stdin) = self.stdin.as_mut() else {
            return Err(self.tool_error("is no longer running".into(), String::new()));
        };
        if let Err(e) = stdin.write_all(frame.as_raw()) {
            let (status, stderr) = self.stop();
            let reason = match status {
                Some(s) => format!("stopped reading frames after {} ({e}) and {s}", self.frames),
                None => format!("stopped reading frames after {} ({e})", self.frames),
            };
            return Err(self.tool_error(reason, stderr));
        }
        self.frames += 1;
        Ok(())
    }

    /// Closes ffmpeg's input, waits for it, checks that it succeeded, and renames the
    /// temporary file to the movie's name. Returns the number of frames written.
    ///
    /// # Errors
    ///
    /// [`ReportError::Empty`] when no frame was pushed; [`ReportError::Tool`] with the end of
    /// ffmpeg's error output when it failed; [`ReportError::Io`] when the rename fails. On an
    /// error nothing is left under the movie's name.
    pub fn finish(mut self) -> Result<usize> {
        if self.frames == 0 {
            self.stop();
            return Err(ReportError::Empty {
                path: self.path.clone(),
                arg: "frames".into(),
            });
        }
        drop(self.stdin.take());
        let status = self.child.take().map(|mut c| c.wait());
        let stderr = self
            .stderr
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        match status {
            Some(Ok(s)) if s.success() => {}
            Some(Ok(s)) => return Err(self.tool_error(format!("{s}"), stderr)),
            Some(Err(e)) => {
                return Err(self.tool_error(format!("could not be waited for: {e}"), stderr));
            }
            None => return Err(self.tool_error("is no longer running".into(), stderr)),
        }
        let io = |action: &'static str, path: &Path| {
            let path = path.to_path_buf();
            move |source| ReportError::Io {
                path,
                action,
                source,
            }
        };
        File::open(&self.tmp)
            .and_then(|f| f.sync_all())
            .map_err(io("syncing the temporary file", &self.path))?;
        fs::rename(&self.tmp, &self.path).map_err(io("renaming into place", &self.path))?;
        self.done = true;
        Ok(self.frames)
    }

    /// Stops ffmpeg (closes its input, kills it if it still runs) and collects its status and
    /// error output; removes the temporary file.
    fn stop(&mut self) -> (Option<std::process::ExitStatus>, String) {
        drop(self.stdin.take());
        let status = self.child.take().and_then(|mut c| {
            // Exited already (it broke the pipe), or is stopped now.
            match c.try_wait() {
                Ok(Some(s)) => Some(s),
                _ => {
                    let _ = c.kill();
                    c.wait().ok()
                }
            }
        });
        let stderr = self
            .stderr
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        let _ = fs::remove_file(&self.tmp);
        (status, stderr)
    }

    fn tool_error(&self, reason: String, stderr: String) -> ReportError {
        let _ = fs::remove_file(&self.tmp);
        ReportError::Tool {
            path: self.path.clone(),
            tool: "ffmpeg",
            reason,
            stderr,
        }
    }
}

impl Drop for VideoWriter {
    fn drop(&mut self) {
        if !self.done {
            self.stop();
        }
    }
}

/// What [`probe`] reads from a movie's first video stream.
#[derive(Clone, Debug, PartialEq)]
pub struct VideoInfo {
    /// Frames, counted by decoding (`ffprobe -count_frames`).
    pub frames: usize,
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Codec name, e.g. `h264`.
    pub codec: String,
    /// Pixel format, e.g. `yuv420p`.
    pub pix_fmt: String,
    /// Average frame rate, when the container states one.
    pub fps: Option<f64>,
}

/// Reads the first video stream of the movie `path` with `ffprobe -count_frames`.
///
/// # Errors
///
/// [`ReportError`] naming `path`: [`ReportError::ToolMissing`] when `ffprobe` is not on
/// `PATH`, [`ReportError::Io`] when the file cannot be read, [`ReportError::Tool`] when
/// ffprobe fails or finds no video stream.
pub fn probe(path: &Path) -> Result<VideoInfo> {
    probe_with(path, None)
}

/// [`probe`], looking for `ffprobe` in `search_path` (`PATH` syntax; `None`: `PATH`).
pub fn probe_with(path: &Path, search_path: Option<&OsStr>) -> Result<VideoInfo> {
    let ffprobe = find_program("ffprobe", search_path).ok_or_else(|| ReportError::ToolMissing {
        path: path.to_path_buf(),
        tool: "ffprobe",
        action: "read",
    })?;
    File::open(path).map_err(|source| ReportError::Io {
        path: path.to_path_buf(),
        action: "opening the movie",
        source,
    })?;
    let tool = |reason: String, stderr: String| ReportError::Tool {
        path: path.to_path_buf(),
        tool: "ffprobe",
        reason,
        stderr,
    };
    let out = Command::new(&ffprobe)
        .args(["-v", "error", "-count_frames", "-select_streams", "v:0"])
        .args([
            "-show_entries",
            "stream=codec_name,width,height,pix_fmt,avg_frame_rate,nb_read_frames",
            "-of",
            "json",
        ])
        .arg(path)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| {
            tool(
                format!("({}) could not be started: {e}", ffprobe.display()),
                String::new(),
            )
        })?;
    let stderr = tail(&String::from_utf8_lossy(&out.stderr), 2000);
    if !out.status.success() {
        return Err(tool(format!("{}", out.status), stderr));
    }
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).map_err(|e| {
        tool(
            format!("printed output that is not JSON: {e}"),
            stderr.clone(),
        )
    })?;
    let Some(s) = json["streams"].get(0) else {
        return Err(tool("found no video stream".into(), stderr));
    };
    let num = |k: &str| -> Option<u64> {
        s[k].as_u64()
            .or_else(|| s[k].as_str().and_then(|v| v.parse().ok()))
    };
    let field = |k: &str| {
        num(k).ok_or_else(|| {
            tool(
                format!("reported no `{k}` for the video stream"),
                stderr.clone(),
            )
        })
    };
    let fps = s["avg_frame_rate"].as_str().and_then(|r| {
        let (a, b) = r.split_once('/')?;
        let (a, b): (f64, f64) = (a.parse().ok()?, b.parse().ok()?);
        (b > 0.0 && a > 0.0).then(|| a / b)
    });
    Ok(VideoInfo {
        frames: field("nb_read_frames")? as usize,
        width: field("width")? as u32,
        height: field("height")? as u32,
        codec: s["codec_name"].as_str().unwrap_or_default().to_string(),
        pix_fmt: s["pix_fmt"].as_str().unwrap_or_default().to_string(),
        fps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 200 × 66 frame: sky-blue top, grey road with a white centre line.
    fn road() -> Vec<u8> {
        let (w, h) = (200usize, 66usize);
        let mut v = Vec::with_capacity(w * h * 3);
        for y in 0..h {
            for x in 0..w {
                let px = if y < 20 {
                    [120, 170, 220]
                } else if (x as i64 - 100).abs() < 2 + (y as i64 - 20) / 8 {
                    [240, 240, 240]
                } else {
                    [90, 90, 95]
                };
                v.extend_from_slice(&px);
            }
        }
        v
    }

    /// A blob of saliency around (`cx`, `cy`).
    fn blob(cx: f32, cy: f32) -> Vec<f32> {
        (0..66 * 200)
            .map(|i| {
                let (x, y) = ((i % 200) as f32, (i / 200) as f32);
                (-((x - cx).powi(2) + (y - cy).powi(2)) / 120.0).exp()
            })
            .collect()
    }

    fn differing(a: &RgbImage, b: &RgbImage, rows: std::ops::Range<u32>) -> usize {
        rows.flat_map(|y| (0..a.width()).map(move |x| (x, y)))
            .filter(|&(x, y)| a.get_pixel(x, y) != b.get_pixel(x, y))
            .count()
    }

    #[test]
    fn test_compose_size_is_the_upscaled_frame_over_an_even_panel() {
        let rgb = road();
        let img = compose(&MovieFrame::new(&rgb, 200, 66), DEFAULT_SCALE).unwrap();
        assert_eq!(img.dimensions(), movie_size(200, 66, 4));
        assert_eq!(img.width(), 800);
        assert!(img.height() > 264 + 100, "{:?}", img.dimensions());
        assert_eq!(img.height() % 2, 0);
        // Odd sides are padded to even ones.
        let small = vec![100u8; 33 * 21 * 3];
        for scale in [1, 3] {
            let img = compose(&MovieFrame::new(&small, 33, 21), scale).unwrap();
            assert_eq!(img.dimensions(), movie_size(33, 21, scale));
            assert_eq!((img.width() % 2, img.height() % 2), (0, 0), "scale {scale}");
            assert!(img.width() >= 33 * scale && img.height() > 21 * scale);
        }
        // The camera part is the upscaled frame (a uniform frame stays uniform).
        let img = compose(&MovieFrame::new(&small, 33, 21), 3).unwrap();
        assert_eq!(*img.get_pixel(50, 30), Rgb([100, 100, 100]));
    }

    #[test]
    fn test_compose_draws_the_angles_and_the_overlay() {
        let rgb = road();
        let map = blob(100.0, 40.0);
        let base = MovieFrame {
            saliency: Some(&map),
            truth_deg: Some(2.0),
            caption: "pilotnet · source · seed 1",
            time_s: 3.5,
            ..MovieFrame::new(&rgb, 200, 66)
        };
        let a = compose(&base, 4).unwrap();
        let b = compose(
            &MovieFrame {
                predicted_deg: 30.0,
                ..base
            },
            4,
        )
        .unwrap();
        // A different predicted angle changes the panel (wheel and number), not the camera.
        assert!(differing(&a, &b, 264..a.height()) > 200);
        assert_eq!(differing(&a, &b, 0..264), 0);
        // The overlay colours the salient region and leaves the rest alone.
        let plain = compose(
            &MovieFrame {
                saliency: None,
                ..base
            },
            4,
        )
        .unwrap();
        assert_ne!(a.get_pixel(360, 160), plain.get_pixel(360, 160));
        assert_eq!(a.get_pixel(20, 20), plain.get_pixel(20, 20));
        // A larger movie-wide scale draws the same map fainter.
        let faint = compose(
            &MovieFrame {
                saliency_max: Some(4.0),
                ..base
            },
            4,
        )
        .unwrap();
        let dist = |p: &Rgb<u8>, q: &Rgb<u8>| {
            (0..3)
                .map(|c| (i32::from(p[c]) - i32::from(q[c])).abs())
                .sum::<i32>()
        };
        let (p, q, o) = (
            a.get_pixel(360, 160),
            faint.get_pixel(360, 160),
            plain.get_pixel(360, 160),
        );
        assert!(dist(q, o) < dist(p, o), "{p:?} {q:?} {o:?}");
        // A zero scale draws no overlay.
        let none = compose(
            &MovieFrame {
                saliency_max: Some(0.0),
                ..base
            },
            4,
        )
        .unwrap();
        assert_eq!(differing(&none, &plain, 0..264), 0);
    }

    #[test]
    fn test_intervention_marks_the_frame_red() {
        let rgb = road();
        let base = MovieFrame {
            lateral_offset_m: Some(0.4),
            interventions: Some(2),
            ..MovieFrame::new(&rgb, 200, 66)
        };
        let calm = compose(&base, 4).unwrap();
        let alarm = compose(
            &MovieFrame {
                intervention_now: true,
                interventions: Some(3),
                ..base
            },
            4,
        )
        .unwrap();
        let red = Rgb([ALARM.0, ALARM.1, ALARM.2]);
        for (x, y) in [(0, 0), (799, 100), (400, alarm.height() - 1)] {
            assert_eq!(*alarm.get_pixel(x, y), red, "({x}, {y})");
            assert_ne!(*calm.get_pixel(x, y), red, "({x}, {y})");
        }
        // The banner over the camera frame.
        assert!(differing(&calm, &alarm, 10..60) > 2000);
        // The offset bar moves with the offset.
        let moved = compose(
            &MovieFrame {
                lateral_offset_m: Some(-1.2),
                ..base
            },
            4,
        )
        .unwrap();
        assert!(differing(&calm, &moved, 264..calm.height()) > 50);
    }

    /// Positive angles turn the wheel counter-clockwise on screen (left): its white mark
    /// leaves the top for the left side.
    #[test]
    fn test_wheel_turns_left_for_positive_angles() {
        let white = |img: &RgbImage, x: f64, y: f64| {
            let p = img.get_pixel(x as u32, y as u32);
            p[0] > 240 && p[1] > 240 && p[2] > 240
        };
        let (c, r) = (60.0, 40.0);
        let mark_r = r - 0.09 * r; // on the rim
        let mut img = RgbImage::from_pixel(120, 120, Rgb([0, 0, 0]));
        draw_wheel(&mut img, c, c, r, Some(0.0), PREDICTED);
        assert!(white(&img, c, c - mark_r));
        let mut img = RgbImage::from_pixel(120, 120, Rgb([0, 0, 0]));
        draw_wheel(&mut img, c, c, r, Some(90.0), PREDICTED);
        assert!(white(&img, c - mark_r, c), "mark not on the left");
        assert!(!white(&img, c + mark_r, c) && !white(&img, c, c - mark_r));
        let mut img = RgbImage::from_pixel(120, 120, Rgb([0, 0, 0]));
        draw_wheel(&mut img, c, c, r, Some(-90.0), PREDICTED);
        assert!(white(&img, c + mark_r, c), "mark not on the right");
    }

    #[test]
    fn test_compose_rejects_bad_frames_and_tolerates_nan_angles() {
        let rgb = road();
        let err = |f: MovieFrame<'_>, scale: u32| compose(&f, scale).unwrap_err().to_string();
        let f = MovieFrame::new(&rgb, 200, 66);
        assert!(err(MovieFrame { width: 199, ..f }, 4).contains("`rgb`"));
        assert!(err(f, 0).contains("`scale`"));
        assert!(err(f, MAX_SCALE + 1).contains("`scale`"));
        let short = vec![0.0f32; 10];
        assert!(
            err(
                MovieFrame {
                    saliency: Some(&short),
                    ..f
                },
                4
            )
            .contains("`saliency`")
        );
        let mut neg = blob(10.0, 10.0);
        neg[7] = -1.0;
        assert!(
            err(
                MovieFrame {
                    saliency: Some(&neg),
                    ..f
                },
                4
            )
            .contains("index 7")
        );
        assert!(
            err(
                MovieFrame {
                    saliency_max: Some(f32::NAN),
                    ..f
                },
                4
            )
            .contains("saliency_max")
        );
        let nan = compose(
            &MovieFrame {
                predicted_deg: f64::NAN,
                truth_deg: Some(f64::INFINITY),
                lateral_offset_m: Some(f64::NAN),
                time_s: f64::NAN,
                ..f
            },
            4,
        );
        assert!(nan.is_ok());
        assert_eq!(fmt_deg(-3.25), "−3.3°");
        assert_eq!(fmt_deg(0.04), "0.0°");
        assert_eq!(fmt_deg(12.0), "+12.0°");
        assert_eq!(fmt_seconds(75.25), "1:15.2");
    }

    fn frames(n: usize) -> Vec<RgbImage> {
        let rgb = road();
        (0..n)
            .map(|i| {
                let map = blob(20.0 + 13.0 * i as f32, 40.0);
                compose(
                    &MovieFrame {
                        saliency: Some(&map),
                        predicted_deg: i as f64 * 3.0 - 15.0,
                        truth_deg: Some(0.0),
                        time_s: i as f64 / 10.0,
                        caption: "round trip",
                        ..MovieFrame::new(&rgb, 200, 66)
                    },
                    4,
                )
                .unwrap()
            })
            .collect()
    }

    #[test]
    fn test_round_trip_through_ffmpeg_and_ffprobe() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("sub").join("movie.mp4");
        let imgs = frames(12);
        let (w, h) = imgs[0].dimensions();
        let mut v = VideoWriter::create(&out, w, h, 10.0).unwrap();
        for img in &imgs {
            v.push(img).unwrap();
        }
        assert!(!out.exists(), "the movie appeared before finish");
        assert_eq!(v.finish().unwrap(), 12);
        let info = probe(&out).unwrap();
        assert_eq!(info.frames, 12);
        assert_eq!((info.width, info.height), (w, h));
        assert_eq!(info.codec, "h264");
        assert_eq!(info.pix_fmt, "yuv420p");
        assert!((info.fps.unwrap() - 10.0).abs() < 1e-6, "{info:?}");
        // Only the movie is left in the folder: no temporary file.
        let names: Vec<_> = fs::read_dir(out.parent().unwrap())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, vec![OsString::from("movie.mp4")]);
    }

    #[test]
    fn test_missing_ffmpeg_and_ffprobe_are_named() {
        let dir = tempfile::tempdir().unwrap();
        let empty = dir.path().join("empty-bin");
        fs::create_dir(&empty).unwrap();
        assert_eq!(find_program("ffmpeg", Some(empty.as_os_str())), None);
        assert!(
            find_program("ffmpeg", None).is_some(),
            "ffmpeg must be on PATH for the tests"
        );
        let out = dir.path().join("m.mp4");
        let opts = VideoOptions {
            search_path: Some(empty.clone().into_os_string()),
            ..VideoOptions::default()
        };
        let e = VideoWriter::create_with(&out, 800, 434, 10.0, &opts).unwrap_err();
        assert!(matches!(e, ReportError::ToolMissing { tool: "ffmpeg", .. }));
        let msg = e.to_string();
        assert!(
            msg.starts_with(
                "ffmpeg not found on PATH: install ffmpeg (apt install ffmpeg) to write "
            ) && msg.contains("m.mp4"),
            "{msg}"
        );
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "a file was left"
        );
        let msg = probe_with(&out, Some(empty.as_os_str()))
            .unwrap_err()
            .to_string();
        assert!(
            msg.starts_with("ffprobe not found on PATH") && msg.contains("m.mp4"),
            "{msg}"
        );
    }

    #[test]
    fn test_bad_writer_arguments_name_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("m.mp4");
        let msg = |r: Result<VideoWriter>| r.unwrap_err().to_string();
        assert!(msg(VideoWriter::create(&out, 801, 434, 10.0)).contains("even"));
        assert!(msg(VideoWriter::create(&out, 0, 434, 10.0)).contains("even"));
        for fps in [0.0, -1.0, f64::NAN, f64::INFINITY] {
            let m = msg(VideoWriter::create(&out, 800, 434, fps));
            assert!(m.contains("`fps`") && m.contains("m.mp4"), "{m}");
        }
        assert!(
            msg(VideoWriter::create(
                &dir.path().join("m.gif"),
                800,
                434,
                10.0
            ))
            .contains("unsupported extension")
        );
        let bad = VideoOptions {
            preset: "ludicrous".into(),
            ..VideoOptions::default()
        };
        assert!(msg(VideoWriter::create_with(&out, 800, 434, 10.0, &bad)).contains("`preset`"));
        // A folder that cannot be made: its parent is a file.
        let file = dir.path().join("plain.txt");
        fs::write(&file, "x").unwrap();
        let m = msg(VideoWriter::create(&file.join("m.mp4"), 800, 434, 10.0));
        assert!(
            m.contains("plain.txt is a file, not a folder") && m.contains("creating its folder"),
            "{m}"
        );
        // Wrong frame size, and finishing without frames.
        let mut v = VideoWriter::create(&out, 64, 48, 10.0).unwrap();
        let e = v.push(&RgbImage::new(32, 48)).unwrap_err().to_string();
        assert!(e.contains("32 × 48") && e.contains("m.mp4"), "{e}");
        let e = v.finish().unwrap_err().to_string();
        assert!(e.contains("frames") && e.contains("empty"), "{e}");
        assert!(!out.exists());
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "a temporary file was left"
        );
    }

    /// An ffmpeg that fails: its error output is in the message and no movie is left.
    #[cfg(unix)]
    #[test]
    fn test_failing_ffmpeg_is_reported_with_its_output() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let bin = dir.path().join("bin");
        fs::create_dir(&bin).unwrap();
        let fake = bin.join("ffmpeg");
        fs::write(
            &fake,
            "#!/bin/sh\necho 'Unknown encoder libx264 (fake)' >&2\nexit 3\n",
        )
        .unwrap();
        fs::set_permissions(&fake, fs::Permissions::from_mode(0o755)).unwrap();
        let opts = VideoOptions {
            search_path: Some(bin.into_os_string()),
            ..VideoOptions::default()
        };
        let out = dir.path().join("m.mp4");
        let mut v = VideoWriter::create_with(&out, 800, 434, 10.0, &opts).unwrap();
        let frame = RgbImage::new(800, 434);
        // The pipe may take a frame or two before ffmpeg's exit breaks it.
        let mut err = None;
        for _ in 0..50 {
            if let Err(e) = v.push(&frame) {
                err = Some(e);
                break;
            }
        }
        let e = match err {
            Some(e) => e,
            None => v.finish().unwrap_err(),
        };
        let m = e.to_string();
        assert!(m.contains("m.mp4") && m.contains("ffmpeg"), "{m}");
        assert!(m.contains("Unknown encoder libx264 (fake)"), "{m}");
        assert!(m.contains("exit status: 3"), "{m}");
        assert!(!out.exists());
        assert_eq!(
            fs::read_dir(dir.path()).unwrap().count(),
            1,
            "a temporary file was left"
        );
    }
}
