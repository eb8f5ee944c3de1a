//! The camera part of a movie frame: the frame upscaled (bilinear) with the saliency heat map
//! blended over it ([`draw_camera`]).

use image::RgbImage;

use super::frame::MovieFrame;
use crate::colormap::inferno;

/// Opacity of the heat map where the value reaches the scale.
const OVERLAY_ALPHA: f32 = 0.75;

/// The heat map of `frame` and the value drawn at full colour: its
/// [`MovieFrame::saliency_max`], else the map's maximum; `None` without a map or when that
/// value is 0.
pub(super) fn heat<'a>(frame: &MovieFrame<'a>) -> Option<(&'a [f32], f32)> {
    frame.saliency.and_then(|map| {
        let vmax = frame
            .saliency_max
            .unwrap_or_else(|| map.iter().fold(0.0f32, |m, &v| m.max(v)));
        (vmax > 0.0).then_some((map, vmax))
    })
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
pub(super) fn draw_camera(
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
