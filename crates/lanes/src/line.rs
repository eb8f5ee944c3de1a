//! The lane-line model: one branch of the "hyperbola pair" of a flat road seen by a pinhole
//! camera.
//!
//! A road line at lateral offset `d` (m) on a road of curvature `C` (1/m), seen from height
//! `h` by a camera with heading error `θ`, projects (small angles, constant curvature) to
//!
//! ```text
//! x(y) = c + k·v + a / v,        v = y − horizon_y  (rows below the horizon)
//! ```
//!
//! with `c = cx + f·θ` (the vanishing point's column) and `a ∝ f²·h·C / 2` shared by every line
//! of the road, and `k ∝ d / h` its own. [`crate::detect::LaneDetector`] fits the ego lane's two
//! lines jointly with shared `c` and `a`, so a sparsely dashed line borrows the vanishing point
//! and curvature of the other one.
//!
//! ## Reference
//! Q. Chen, H. Wang, "A real-time lane detection algorithm based on a hyperbola-pair model",
//! IEEE Intelligent Vehicles Symposium, 2006.

use serde::{Deserialize, Serialize};

/// Smallest `v = y − horizon_y` used in the curvature term; above that row the line continues
/// with the curvature term frozen (the model has no meaning above the horizon).
pub const MIN_V: f32 = 1.0;

/// One lane line `x(y) = c + k·(y − horizon_y) + a / max(y − horizon_y, MIN_V)`, in continuous
/// pixel coordinates of the prepared grid (x from the left border, y down from the top).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LaneLine {
    /// Row of the horizon (px; may be negative, above the image).
    pub horizon_y: f32,
    /// Column of the vanishing point of the line's tangent at infinity, px.
    pub c: f32,
    /// Horizontal px per row below the horizon (negative for a line left of the camera).
    pub k: f32,
    /// Curvature term, px² (0 for a straight line).
    pub a: f32,
}

impl LaneLine {
    /// The straight line through `p0` and `p1` (continuous pixels; `p0[1] != p1[1]`, else a
    /// vertical line through `p0` is returned).
    pub fn straight(p0: [f32; 2], p1: [f32; 2]) -> Self {
        let dy = p1[1] - p0[1];
        let k = if dy.abs() > 1e-6 {
            (p1[0] - p0[0]) / dy
        } else {
            0.0
        };
        LaneLine {
            horizon_y: 0.0,
            c: p0[0] - k * p0[1],
            k,
            a: 0.0,
        }
    }

    /// The column of the line at row `y` (continuous pixels; may lie outside the image).
    pub fn x_at(&self, y: f32) -> f32 {
        let v = y - self.horizon_y;
        self.c + self.k * v + self.a / v.max(MIN_V)
    }

    /// `dx/dy` at row `y`.
    pub fn slope_at(&self, y: f32) -> f32 {
        let v = y - self.horizon_y;
        if v > MIN_V {
            self.k - self.a / (v * v)
        } else {
            self.k
        }
    }

    /// The line of the horizontally mirrored image `width` px wide (x ↦ width − x).
    pub fn mirrored(&self, width: f32) -> Self {
        LaneLine {
            horizon_y: self.horizon_y,
            c: width - self.c,
            k: -self.k,
            a: -self.a,
        }
    }

    /// `n ≥ 2` points from row `y_bottom` up to row `y_top`, bottom first (the order of
    /// [`steerlab_data::FrameLanes`]).
    pub fn polyline(&self, y_bottom: f32, y_top: f32, n: usize) -> Vec<[f32; 2]> {
        let n = n.max(2);
        (0..n)
            .map(|i| {
                let y = y_bottom + (y_top - y_bottom) * i as f32 / (n - 1) as f32;
                [self.x_at(y), y]
            })
            .collect()
    }

    /// The line through three points `(x_i, y_i)` with the given horizon (solves for `c, k, a`);
    /// `None` when the rows are not distinct or lie above the horizon.
    pub fn through3(horizon_y: f32, pts: [[f32; 2]; 3]) -> Option<Self> {
        let mut m = [[0.0f64; 4]; 3];
        for (row, [x, y]) in m.iter_mut().zip(pts) {
            let v = (y - horizon_y) as f64;
            if v < MIN_V as f64 {
                return None;
            }
            *row = [1.0, v, 1.0 / v, x as f64];
        }
        let s = crate::solve::solve(&mut m.iter().map(|r| r.to_vec()).collect::<Vec<_>>())?;
        Some(LaneLine {
            horizon_y,
            c: s[0] as f32,
            k: s[1] as f32,
            a: s[2] as f32,
        })
    }
}

/// The x of polyline `pts` (any order of rows) at row `y`: linear interpolation on the segment
/// spanning `y`, else linear extrapolation of the end segment nearest to `y`. `None` for fewer
/// than two points or a horizontal end segment.
pub fn polyline_x_at(pts: &[[f32; 2]], y: f32) -> Option<f32> {
    if pts.len() < 2 {
        return None;
    }
    for w in pts.windows(2) {
        let (a, b) = (w[0], w[1]);
        let (lo, hi) = (a[1].min(b[1]), a[1].max(b[1]));
        if y >= lo && y <= hi && (b[1] - a[1]).abs() > 1e-6 {
            return Some(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]));
        }
    }
    // Outside: extend the end segment whose end row is nearer to y.
    let n = pts.len();
    let first = (pts[0], pts[1]);
    let last = (pts[n - 2], pts[n - 1]);
    let (a, b) = if (pts[0][1] - y).abs() <= (pts[n - 1][1] - y).abs() {
        first
    } else {
        last
    };
    if (b[1] - a[1]).abs() <= 1e-6 {
        return None;
    }
    Some(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_line_passes_through_its_points_and_mirrors() {
        let l = LaneLine::straight([10.0, 60.0], [90.0, 10.0]);
        assert!((l.x_at(60.0) - 10.0).abs() < 1e-4 && (l.x_at(10.0) - 90.0).abs() < 1e-4);
        let m = l.mirrored(200.0);
        assert!((m.x_at(60.0) - 190.0).abs() < 1e-4);
        assert!((l.slope_at(30.0) + 1.6).abs() < 1e-5);
    }

    #[test]
    fn through3_recovers_a_curved_line() {
        let l = LaneLine {
            horizon_y: -1.65,
            c: 101.0,
            k: -1.6,
            a: 20.0,
        };
        let p = |y: f32| [l.x_at(y), y];
        let r = LaneLine::through3(-1.65, [p(60.0), p(30.0), p(8.0)]).unwrap();
        for y in [5.0, 20.0, 66.0] {
            assert!((r.x_at(y) - l.x_at(y)).abs() < 1e-3);
        }
    }

    #[test]
    fn polyline_interpolates_and_extrapolates() {
        let pts = [[0.0, 50.0], [50.0, 25.0], [90.0, 5.0]];
        assert_eq!(polyline_x_at(&pts, 50.0), Some(0.0));
        assert_eq!(polyline_x_at(&pts, 37.5), Some(25.0));
        assert_eq!(polyline_x_at(&pts, 66.0), Some(-32.0));
        assert_eq!(polyline_x_at(&pts[..1], 10.0), None);
    }
}
