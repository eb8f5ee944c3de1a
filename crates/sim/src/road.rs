//! The divided highway: a reference line with clothoid-like curvature and the cross-section.
//!
//! The reference line is the median-side edge line of the ego carriageway. Its curvature κ(s)
//! (1/m, positive = curving left) is piecewise linear in arc length `s`: straights, linear
//! transitions (clothoids) and constant-radius arcs with radii drawn log-uniformly from
//! 400–2000 m, sometimes reversing directly into an S-bend. The ground is flat (no hills).
//!
//! Lateral positions are `d` (metres, positive = left of the direction of travel, ISO 8855) or
//! `q`, the distance from the median-side edge line *into* the carriageway: `d = side · q`
//! with `side = −1` in right-hand traffic (the carriageway lies right of the median) and `+1` in
//! left-hand traffic. The oncoming carriageway is the mirror image across the median's centre.
//!
//! ## Reference
//! Euler spiral (clothoid) transition curves: AASHTO, "A Policy on Geometric Design of Highways
//! and Streets" (the Green Book), ch. 3, "Transition design controls".

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use crate::Domain;

/// Sampling step of the reference polyline, metres.
const STEP: f64 = 1.0;

/// The cross-section of the highway (constant along the run).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Layout {
    /// Lanes per direction (2 or 3).
    pub lanes: u8,
    /// Lane width, m.
    pub lane_w: f64,
    /// Width of the grass median between the two inner shoulders' outer borders, m.
    pub median_w: f64,
    /// Paved inner (median-side) shoulder, m.
    pub inner_sh: f64,
    /// Paved outer shoulder, m.
    pub outer_sh: f64,
    /// Ego lane index, 0 = next to the median.
    pub ego_lane: u8,
    /// `d = side · q`: −1 right-hand traffic, +1 left-hand traffic.
    pub side: f64,
}

impl Layout {
    /// Width of the lanes of one direction, m.
    pub fn carriageway_w(&self) -> f64 {
        self.lanes as f64 * self.lane_w
    }

    /// `q` of the centre of lane `i`.
    pub fn lane_centre_q(&self, i: u8) -> f64 {
        (i as f64 + 0.5) * self.lane_w
    }

    /// `d` of a `q`.
    pub fn d_of_q(&self, q: f64) -> f64 {
        self.side * q
    }

    /// `q` of the oncoming carriageway's lanes measured from its own median edge line, to `d`.
    pub fn d_of_oncoming_q(&self, q: f64) -> f64 {
        self.side * (-(self.median_w + 2.0 * self.inner_sh) - q)
    }

    /// The `d` of the ego lane's left and right lines.
    pub fn ego_lines_d(&self) -> (f64, f64) {
        let a = self.d_of_q(self.ego_lane as f64 * self.lane_w);
        let b = self.d_of_q((self.ego_lane as f64 + 1.0) * self.lane_w);
        (a.max(b), a.min(b))
    }
}

/// The road: reference polyline, curvature profile and cross-section.
#[derive(Debug, Clone)]
pub(crate) struct Road {
    /// (x, y, heading) every [`STEP`] metres from s = 0.
    pts: Vec<[f64; 3]>,
    /// Curvature knots (s, κ), piecewise linear between them.
    knots: Vec<(f64, f64)>,
    /// Cross-section.
    pub layout: Layout,
    /// The mirror of the road its stream draws (curvature negated): a left-hand road of a
    /// shared world ([`crate::SimConfig::shared_world`]), so that it mirrors the right-hand
    /// road of the same seed. The driver's steering noise is mirrored with it.
    pub mirrored: bool,
}

impl Road {
    /// Generates a road at least `length_m` long for `domain`; `mirror`: negate its curvature
    /// ([`Road::mirrored`]).
    pub fn generate(
        rng: &mut ChaCha8Rng,
        domain: Domain,
        length_m: f64,
        lanes: Option<u8>,
        mirror: bool,
    ) -> Road {
        let n = lanes.unwrap_or_else(|| if rng.random_bool(0.5) { 2 } else { 3 });
        // Keep-right (keep-left) rule: the ego car drives in the kerb-side lane, or with three
        // lanes possibly the middle one; never in the median-side lane of a two-lane road.
        let middle = rng.random_bool(0.5);
        let ego_lane = if n >= 3 && middle { n - 2 } else { n - 1 };
        let layout = Layout {
            lanes: n,
            lane_w: rng.random_range(3.5..3.75),
            median_w: rng.random_range(5.0..14.0),
            inner_sh: rng.random_range(0.8..1.5),
            outer_sh: rng.random_range(2.4..3.2),
            ego_lane,
            side: match domain {
                Domain::RightHand => -1.0,
                Domain::LeftHand => 1.0,
            },
        };
        // Curvature profile.
        let mut knots = vec![(0.0, 0.0)];
        let mut s = 0.0;
        let mut k = 0.0_f64;
        let lr = |rng: &mut ChaCha8Rng| -> f64 {
            let r = (400f64.ln() + rng.random::<f64>() * (2000f64.ln() - 400f64.ln())).exp();
            1.0 / r
        };
        while s < length_m + 1000.0 {
            if k == 0.0 {
                s += rng.random_range(150.0..700.0);
                knots.push((s, 0.0));
                let sign = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
                k = sign * lr(rng);
            }
            // Transition into the arc, the arc, then out (or reverse into an S-bend).
            s += rng.random_range(80.0..250.0);
            knots.push((s, k));
            s += rng.random_range(100.0..600.0);
            knots.push((s, k));
            if rng.random_bool(0.25) {
                k = -k.signum() * lr(rng);
            } else {
                s += rng.random_range(80.0..250.0);
                knots.push((s, 0.0));
                k = 0.0;
            }
        }
        if mirror {
            for k in &mut knots {
                k.1 = -k.1;
            }
        }
        let mut road = Road::with_knots(knots, length_m, layout);
        road.mirrored = mirror;
        road
    }

    /// The road whose curvature is piecewise linear through `knots` (s, κ), integrated every
    /// [`STEP`] metres (midpoint rule) from the origin heading along +x.
    pub fn with_knots(knots: Vec<(f64, f64)>, length_m: f64, layout: Layout) -> Road {
        let n_pts = (length_m / STEP).ceil() as usize + 2;
        let mut pts = Vec::with_capacity(n_pts);
        let (mut x, mut y, mut th) = (0.0_f64, 0.0_f64, 0.0_f64);
        let mut ki = 0;
        for i in 0..n_pts {
            pts.push([x, y, th]);
            let sm = (i as f64 + 0.5) * STEP;
            while ki + 1 < knots.len() && knots[ki + 1].0 < sm {
                ki += 1;
            }
            let kap = interp_knots(&knots, ki, sm);
            let mid = th + 0.5 * kap * STEP;
            x += mid.cos() * STEP;
            y += mid.sin() * STEP;
            th += kap * STEP;
        }
        Road {
            pts,
            knots,
            layout,
            mirrored: false,
        }
    }

    /// Length of the reference polyline, m.
    pub fn length(&self) -> f64 {
        (self.pts.len() - 1) as f64 * STEP
    }

    /// Curvature at `s`, 1/m (positive = left).
    pub fn curvature(&self, s: f64) -> f64 {
        let i = self.knots.partition_point(|k| k.0 <= s).saturating_sub(1);
        interp_knots(&self.knots, i, s)
    }

    /// Reference pose (x, y, heading) at `s`; straight extrapolation beyond the ends.
    pub fn pose(&self, s: f64) -> [f64; 3] {
        let last = self.pts.len() - 1;
        let u = s / STEP;
        if u <= 0.0 {
            let [x, y, t] = self.pts[0];
            return [x + u * STEP * t.cos(), y + u * STEP * t.sin(), t];
        }
        if u >= last as f64 {
            let [x, y, t] = self.pts[last];
            let e = (u - last as f64) * STEP;
            return [x + e * t.cos(), y + e * t.sin(), t];
        }
        let i = u.floor() as usize;
        let f = u - i as f64;
        let a = self.pts[i];
        let b = self.pts[i + 1];
        // Arc interpolation: exact for constant curvature between samples.
        let dth = b[2] - a[2];
        let th = a[2] + f * dth;
        let mid = a[2] + 0.5 * f * dth;
        let len = f * STEP;
        [a[0] + mid.cos() * len, a[1] + mid.sin() * len, th]
    }

    /// The world point at arc length `s`, lateral offset `d` (left positive).
    pub fn point(&self, s: f64, d: f64) -> [f64; 2] {
        let [x, y, t] = self.pose(s);
        [x - d * t.sin(), y + d * t.cos()]
    }

    /// Projects a world point onto the reference line near `s_hint`: returns (s, d).
    pub fn project(&self, x: f64, y: f64, s_hint: f64) -> (f64, f64) {
        let mut s = s_hint;
        for _ in 0..4 {
            let [px, py, t] = self.pose(s);
            let along = (x - px) * t.cos() + (y - py) * t.sin();
            s += along;
            if along.abs() < 1e-6 {
                break;
            }
        }
        let [px, py, t] = self.pose(s);
        let d = -(x - px) * t.sin() + (y - py) * t.cos();
        (s, d)
    }
}

fn interp_knots(knots: &[(f64, f64)], i: usize, s: f64) -> f64 {
    if i + 1 >= knots.len() {
        return knots.last().map_or(0.0, |k| k.1);
    }
    let (s0, k0) = knots[i];
    let (s1, k1) = knots[i + 1];
    if s1 <= s0 || s <= s0 {
        return k0;
    }
    let f = ((s - s0) / (s1 - s0)).clamp(0.0, 1.0);
    k0 + f * (k1 - k0)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::rng::{Stream, stream_rng};

    pub(crate) fn test_layout(side: f64) -> Layout {
        Layout {
            lanes: 3,
            lane_w: 3.6,
            median_w: 8.0,
            inner_sh: 1.0,
            outer_sh: 3.0,
            ego_lane: 2,
            side,
        }
    }

    #[test]
    fn radii_are_in_range_and_curvature_is_continuous() {
        let mut rng = stream_rng(3, 0, Stream::Road);
        let road = Road::generate(&mut rng, Domain::RightHand, 20_000.0, None, false);
        let mut prev = road.curvature(0.0);
        let mut max_k: f64 = 0.0;
        for i in 1..20_000 {
            let k = road.curvature(i as f64);
            assert!((k - prev).abs() < 1.0 / 400.0 / 50.0, "jump at {i}");
            max_k = max_k.max(k.abs());
            prev = k;
        }
        assert!(max_k <= 1.0 / 400.0 + 1e-9 && max_k > 1.0 / 2000.0);
    }

    #[test]
    fn projection_inverts_point() {
        let mut rng = stream_rng(5, 0, Stream::Road);
        let road = Road::generate(&mut rng, Domain::LeftHand, 5000.0, Some(2), false);
        for s in [10.0, 777.7, 2500.0, 4100.3] {
            let [x, y] = road.point(s, 5.5);
            let (s2, d2) = road.project(x, y, s + 3.0);
            assert!(
                (s2 - s).abs() < 0.05 && (d2 - 5.5).abs() < 0.02,
                "{s} {s2} {d2}"
            );
        }
    }

    #[test]
    fn ego_lines_are_ordered_left_right() {
        for side in [-1.0, 1.0] {
            let l = test_layout(side);
            let (a, b) = l.ego_lines_d();
            assert!(a > b);
            assert!((a - b - l.lane_w).abs() < 1e-9);
        }
    }
}
