//! The ground truth of a frame: the ego lane's lines and the road region of interest projected
//! into the image (labels, not pixels), clipped to the frame.

use steerlab_data::FrameLanes;

use super::{Scene, to_cam};
use crate::driver::FrameState;

/// Ground-truth lanes of one frame in native pixels: the ego lane's lines from the bottom of
/// the image up to `max_dist_m` ahead, and the ego carriageway as a polygon of ≤ 8 vertices.
pub(crate) fn frame_lanes(scene: &Scene, st: &FrameState, max_dist_m: f64) -> FrameLanes {
    let lay = &scene.road.layout;
    let (dl, dr) = lay.ego_lines_d();
    let dists: Vec<f64> = {
        let mut v = Vec::new();
        let mut d = 0.5;
        while d < max_dist_m {
            v.push(d);
            d *= 1.12;
        }
        v.push(max_dist_m);
        v
    };
    let cam = &scene.cam;
    let line = |dd: f64| -> Vec<[f64; 2]> {
        dists
            .iter()
            .filter_map(|&k| {
                let (fwd, lat) = to_cam(scene.road, st, st.s_cam + k, dd);
                cam.project(fwd, lat, 0.0)
            })
            .collect()
    };
    let (w, h) = (cam.width, cam.height);
    let left = clip_polyline(&line(dl), w, h);
    let right = clip_polyline(&line(dr), w, h);
    let a = lay.d_of_q(0.0);
    let b = lay.d_of_q(lay.carriageway_w());
    let mut poly = line(a.max(b));
    let mut rr = line(a.min(b));
    rr.reverse();
    poly.extend(rr);
    let poly = clip_polygon(&poly, w, h);
    let roi = simplify_polygon(poly, steerlab_data::lanes::ROI_POINTS);
    let cv = |v: Vec<[f64; 2]>| v.into_iter().map(|[x, y]| [x as f32, y as f32]).collect();
    FrameLanes {
        left: cv(left),
        right: cv(right),
        roi: cv(roi),
    }
}

fn inside(p: [f64; 2], w: f64, h: f64) -> bool {
    p[0] >= 0.0 && p[0] <= w && p[1] >= 0.0 && p[1] <= h
}

/// Where segment `a → b` (a outside, b inside or vice versa) crosses the image border.
fn border_crossing(a: [f64; 2], b: [f64; 2], w: f64, h: f64) -> [f64; 2] {
    // Bisection is robust for every border and cheap for a handful of points.
    let (mut lo, mut hi) = (0.0, 1.0);
    let ain = inside(a, w, h);
    for _ in 0..40 {
        let m = 0.5 * (lo + hi);
        let p = [a[0] + m * (b[0] - a[0]), a[1] + m * (b[1] - a[1])];
        if inside(p, w, h) == ain {
            lo = m;
        } else {
            hi = m;
        }
    }
    let t = if ain { lo } else { hi };
    [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]
}

/// The first inside run of a polyline, with its entry and exit points on the border.
fn clip_polyline(pts: &[[f64; 2]], w: f64, h: f64) -> Vec<[f64; 2]> {
    let mut out = Vec::new();
    for (k, &p) in pts.iter().enumerate() {
        if inside(p, w, h) {
            if out.is_empty() && k > 0 {
                out.push(border_crossing(pts[k - 1], p, w, h));
            }
            out.push(p);
        } else if !out.is_empty() {
            out.push(border_crossing(pts[k - 1], p, w, h));
            break;
        }
    }
    out
}

/// Sutherland–Hodgman clipping of a polygon to the image rectangle.
fn clip_polygon(poly: &[[f64; 2]], w: f64, h: f64) -> Vec<[f64; 2]> {
    let mut pts = poly.to_vec();
    type Edge = (fn([f64; 2], f64) -> f64, f64);
    // Signed "inside" measures for the four borders: ≥ 0 inside.
    let edges: [Edge; 4] = [
        (|p, _| p[0], 0.0),
        (|p, w| w - p[0], w),
        (|p, _| p[1], 0.0),
        (|p, h| h - p[1], h),
    ];
    for (f, lim) in edges {
        if pts.is_empty() {
            break;
        }
        let mut out = Vec::with_capacity(pts.len() + 4);
        for k in 0..pts.len() {
            let a = pts[k];
            let b = pts[(k + 1) % pts.len()];
            let (fa, fb) = (f(a, lim), f(b, lim));
            if fa >= 0.0 {
                out.push(a);
            }
            if (fa >= 0.0) != (fb >= 0.0) {
                let t = fa / (fa - fb);
                out.push([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])]);
            }
        }
        pts = out;
    }
    pts
}

/// Visvalingam–Whyatt simplification to at most `cap` vertices.
fn simplify_polygon(mut pts: Vec<[f64; 2]>, cap: usize) -> Vec<[f64; 2]> {
    pts.dedup_by(|a, b| (a[0] - b[0]).abs() < 1e-6 && (a[1] - b[1]).abs() < 1e-6);
    while pts.len() > cap {
        let n = pts.len();
        let mut best = (f64::INFINITY, 0);
        for k in 0..n {
            let a = pts[(k + n - 1) % n];
            let b = pts[k];
            let c = pts[(k + 1) % n];
            let area = ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1])).abs();
            if area < best.0 {
                best = (area, k);
            }
        }
        pts.remove(best.1);
    }
    pts
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn polygon_clip_and_simplify() {
        let poly = vec![
            [-100.0, 1300.0],
            [900.0, 400.0],
            [1000.0, 400.0],
            [2100.0, 1300.0],
        ];
        let c = clip_polygon(&poly, 1920.0, 1200.0);
        assert!(c.iter().all(|p| inside(*p, 1920.0 + 1e-9, 1200.0 + 1e-9)));
        assert!(c.len() >= 4);
        let s = simplify_polygon(c, 4);
        assert_eq!(s.len(), 4);
    }

    #[test]
    fn polyline_clip_starts_on_border() {
        let pts = vec![
            [0.0, 1500.0],
            [100.0, 1100.0],
            [200.0, 900.0],
            [300.0, 700.0],
        ];
        let c = clip_polyline(&pts, 1920.0, 1200.0);
        assert!((c[0][1] - 1200.0).abs() < 1e-3);
        assert_eq!(c.len(), 4);
    }
}
