//! A preview grid of a `.steer` dataset's frames (`steerlab inspect`).

use image::{Rgb, RgbImage};
use steerlab_data::preprocess::yuv_planar_to_image;
use steerlab_data::{FrameLanes, SteerDataset};

/// A grid of `count` frames evenly spaced through `ds` (RGB, 2× scale, 3 per row), optionally
/// mirrored, with a steering bar on each and the ground-truth lanes and ROI drawn when
/// present and `lanes` is set (`steerlab inspect --preview`).
pub fn dataset_preview(ds: &SteerDataset, count: usize, mirrored: bool, lanes: bool) -> RgbImage {
    let m = ds.meta();
    let (w, h) = (m.width, m.height);
    let scale = 2;
    let cols = 3u32;
    let count = count.min(ds.len());
    let rows = (count as u32).div_ceil(cols);
    let pad = 4;
    let mut grid = RgbImage::from_pixel(
        cols * (w * scale + pad) + pad,
        rows * (h * scale + pad) + pad,
        Rgb([30, 30, 30]),
    );
    for k in 0..count {
        let i = if count == 1 {
            0
        } else {
            k * (ds.len() - 1) / (count - 1)
        };
        let f = ds.frame(i, mirrored);
        let img = yuv_planar_to_image(&f.image, w, h);
        let mut big = image::imageops::resize(
            &img,
            w * scale,
            h * scale,
            image::imageops::FilterType::Nearest,
        );
        if lanes {
            if let Some(l) = &f.lanes {
                draw_lanes(&mut big, l, scale as f32);
            }
        }
        draw_steering_bar(&mut big, f.steering_deg);
        let (c, r) = (k as u32 % cols, k as u32 / cols);
        image::imageops::replace(
            &mut grid,
            &big,
            (pad + c * (w * scale + pad)) as i64,
            (pad + r * (h * scale + pad)) as i64,
        );
    }
    grid
}

fn draw_polyline(img: &mut RgbImage, pts: &[[f32; 2]], s: f32, color: Rgb<u8>, closed: bool) {
    let n = pts.len();
    let segs = if closed { n } else { n.saturating_sub(1) };
    for k in 0..segs {
        let a = pts[k];
        let b = pts[(k + 1) % n];
        imageproc::drawing::draw_line_segment_mut(
            img,
            (a[0] * s, a[1] * s),
            (b[0] * s, b[1] * s),
            color,
        );
    }
}

fn draw_lanes(img: &mut RgbImage, l: &FrameLanes, s: f32) {
    draw_polyline(img, &l.roi, s, Rgb([255, 60, 60]), true);
    draw_polyline(img, &l.left, s, Rgb([0, 255, 255]), false);
    draw_polyline(img, &l.right, s, Rgb([255, 0, 255]), false);
}

/// A bar at the top centre showing the steering angle (left of centre = left turn).
fn draw_steering_bar(img: &mut RgbImage, steering_deg: f32) {
    let w = img.width() as i32;
    let cx = w / 2;
    let len = ((steering_deg / 20.0).clamp(-1.0, 1.0) * (w as f32 / 2.0 - 4.0)) as i32;
    let (a, b) = if len >= 0 {
        (cx - len, cx)
    } else {
        (cx, cx - len)
    };
    for y in 2..6 {
        for x in a.max(0)..=b.min(w - 1) {
            img.put_pixel(x as u32, y, Rgb([255, 220, 0]));
        }
    }
    for y in 0..8 {
        img.put_pixel(cx as u32, y, Rgb([255, 255, 255]));
    }
}
