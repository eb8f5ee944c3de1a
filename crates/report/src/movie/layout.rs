//! Where everything of a movie frame goes: the positions and sizes
//! [`compose`](super::compose()) draws at, computed once from the frame size and the scale
//! ([`Layout::new`]).
//!
//! Lengths are given for an 800-pixel-wide movie and scaled with its width
//! ([`Layout::px`]); the panel below the camera frame has a header line (caption, time) and
//! one row of readouts centred at [`Layout::cy`]: the predicted wheel and its labels, the true
//! wheel and its labels, and (closed loop) the lane-offset bar with the intervention count
//! below it.

use super::frame::movie_size;

/// The positions of a movie frame, in pixels of the composed image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Layout {
    /// Movie width (the upscaled frame, padded to even).
    pub width: u32,
    /// Movie height (the upscaled frame above the panel).
    pub height: u32,
    /// Width of the upscaled camera frame.
    pub cam_w: u32,
    /// Pixels per unit of an 800-pixel-wide movie.
    unit: f64,
    /// Top of the panel (the camera frame's height).
    pub panel_top: f64,
    /// Centre line of the header (caption and time).
    pub header_y: f64,
    /// Centre line of the readouts (wheels, labels, offset bar).
    pub cy: f64,
    /// Wheel radius.
    pub r: f64,
    /// Left and right margin of the panel.
    pub margin: f64,
    /// Centres of the predicted and the true wheel.
    pub wheel_x: [f64; 2],
    /// Left ends of the two wheels' labels.
    pub label_x: [f64; 2],
    /// Left and right end of the lane-offset bar.
    pub bar: (f64, f64),
    /// Width of the intervention border.
    pub border: u32,
    /// Centre of the intervention banner.
    pub banner: (f64, f64),
}

impl Layout {
    /// The layout of `width × height` frames upscaled `scale`× (checked sizes).
    pub fn new(width: u32, height: u32, scale: u32) -> Self {
        let (cam_w, cam_h) = (width * scale, height * scale);
        let (out_w, out_h) = movie_size(width, height, scale);
        let unit = f64::from(out_w) / 800.0;
        let px = |v: f64| v * unit;
        let panel_top = f64::from(cam_h);
        let header_h = px(32.0);
        let cy = panel_top + header_h + (f64::from(out_h) - panel_top - header_h) / 2.0;
        let r = px(50.0);
        let margin = px(14.0);
        let wheel_x = [margin + r + px(6.0), margin + r + px(6.0) + px(260.0)];
        let label_x = wheel_x.map(|x| x + r + px(16.0));
        Self {
            width: out_w,
            height: out_h,
            cam_w,
            unit,
            panel_top,
            header_y: panel_top + header_h / 2.0 + px(2.0),
            cy,
            r,
            margin,
            wheel_x,
            label_x,
            bar: (px(575.0), f64::from(out_w) - margin - px(6.0)),
            border: px(6.0).round().max(3.0) as u32,
            banner: (f64::from(cam_w) / 2.0, px(34.0)),
        }
    }

    /// `v` pixels of an 800-pixel-wide movie in this one.
    pub fn px(&self, v: f64) -> f64 {
        v * self.unit
    }

    /// A font size of `v` pixels at 800 wide, at least 9 pixels.
    pub fn font_px(&self, v: f64) -> f64 {
        self.px(v).max(9.0)
    }

    /// The x of a lane offset of `m` metres on the bar (positive = left: x decreases with the
    /// offset; beyond [`OFFSET_RANGE_M`](super::OFFSET_RANGE_M) at the bar's end).
    pub fn offset_x(&self, m: f64) -> f64 {
        let (bx0, bx1) = self.bar;
        let t = (m / super::OFFSET_RANGE_M).clamp(-1.0, 1.0);
        (bx0 + bx1) / 2.0 - t * (bx1 - bx0) / 2.0
    }
}

/// A point rounded to the pixel grid of plotters.
pub(super) fn at(x: f64, y: f64) -> (i32, i32) {
    (x.round() as i32, y.round() as i32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn test_layout_of_the_default_movie() {
        let l = Layout::new(200, 66, 4);
        assert_eq!((l.width, l.height, l.cam_w), (800, 434, 800));
        assert_eq!((l.panel_top, l.header_y, l.cy), (264.0, 282.0, 365.0));
        assert_eq!((l.r, l.margin, l.wheel_x), (50.0, 14.0, [70.0, 330.0]));
        assert_eq!(l.label_x, [136.0, 396.0]);
        assert_eq!(
            (l.bar, l.border, l.banner),
            ((575.0, 780.0), 6, (400.0, 34.0))
        );
        assert_eq!(l.offset_x(0.0), 677.5);
        assert_eq!(l.offset_x(9.0), 575.0);
        assert_eq!(l.font_px(1.0), 9.0);
    }
}
